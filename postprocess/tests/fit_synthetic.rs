//! Acceptance 1 of issue 7 (fitting): markers made from known body motion (CMU 01_01
//! retargeted to the built-in body with a non-mean shape, 1 mm noise, 5% occlusion) are
//! fitted with calibration then tracking; the mean per-joint position error must be at most
//! 15 mm and the marker RMS at most 5 mm.

mod fit_support;

use std::path::Path;

use lingo_body::bvh::{Bvh, CMU_BVH_DIR};
use lingo_body::{BodyModel, MOTION_JOINTS, MarkerLayout};
use lingo_postprocess::fit::{FitConfig, Fitter};

#[test]
fn synthetic_cmu_clip_is_fitted_within_tolerance() {
    let Some(path) = lingo_testdata::existing(
        Path::new(CMU_BVH_DIR).join("01_01.bvh"),
        lingo_testdata::ASSIMP_TESTMODELS,
    ) else {
        return;
    };
    let model = BodyModel::builtin();
    let layout = MarkerLayout::builtin();
    let betas = [0.8, -0.6, 0.4, 0.3, -0.3, 0.2, 0.0, 0.1, -0.1, 0.0];
    let bvh = Bvh::load(&path).expect("bvh");
    let clip = lingo_body::retarget::retarget_bvh_shaped(&bvh, model, &betas).expect("retarget");
    let syn = fit_support::synthesize(model, layout, &betas, &clip, 0.001, 0.05, 7);

    let mut fitter = Fitter::new(model, layout, FitConfig::default()).expect("fitter");
    let actor = fitter.calibrate(&syn.observed).expect("calibrate");
    let fits = fitter.fit_sequence(&syn.observed).expect("fit");
    assert_eq!(fits.len(), syn.observed.len());

    let mut body_err = Vec::new();
    let mut motion_err = Vec::new();
    let mut res_obs = Vec::new();
    let mut res_clean = Vec::new();
    for (f, fit) in fits.iter().enumerate() {
        assert!(fit.fitted, "frame {f} was not fitted");
        for j in 0..22 {
            body_err.push(dist(fit.joints[j], syn.joints[f][j]));
        }
        for &j in &MOTION_JOINTS {
            motion_err.push(dist(fit.joints[j], syn.joints[f][j]));
        }
        for (i, o) in syn.observed[f].iter().enumerate() {
            if let Some(o) = o {
                res_obs.push(dist(fit.model_markers[i], *o));
                res_clean.push(dist(fit.model_markers[i], syn.clean[f][i]));
            }
        }
    }
    let bad: Vec<(usize, f64, u32)> = fits
        .iter()
        .enumerate()
        .filter(|(_, f)| f.marker_rms_m > 0.01)
        .map(|(i, f)| (i, f.marker_rms_m * 1e3, f.iterations))
        .collect();
    println!("frames with RMS > 10 mm: {} {:?}", bad.len(), &bad[..bad.len().min(20)]);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let mpjpe = mean(&body_err);
    let mpjpe28 = mean(&motion_err);
    let rms_obs = fit_support::rms(&res_obs);
    let rms_clean = fit_support::rms(&res_clean);
    let beta_err: f64 =
        actor.betas.iter().zip(&betas).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
    println!(
        "synthetic 01_01: {} frames, mean joint error {:.2} mm (22 body joints), {:.2} mm (28 \
         motion joints), max {:.2} mm; marker RMS {:.2} mm vs observed, {:.2} mm vs clean; \
         calibration RMS {:.2} mm; |betas - truth| {:.3}; betas {:.2?}",
        fits.len(),
        mpjpe * 1e3,
        mpjpe28 * 1e3,
        body_err.iter().fold(0.0f64, |m, &e| m.max(e)) * 1e3,
        rms_obs * 1e3,
        rms_clean * 1e3,
        actor.marker_rms_m * 1e3,
        beta_err,
        actor.betas
    );
    assert!(mpjpe <= 0.015, "mean per-joint error {:.2} mm > 15 mm", mpjpe * 1e3);
    assert!(mpjpe28 <= 0.015, "mean 28-joint error {:.2} mm > 15 mm", mpjpe28 * 1e3);
    assert!(rms_obs <= 0.005, "marker RMS {:.2} mm > 5 mm", rms_obs * 1e3);
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The first `frames` frames of CMU 01_01 on `model` with `betas`, or None when the data are
/// missing.
fn short_clip(
    model: &BodyModel,
    betas: &[f64],
    frames: usize,
) -> Option<lingo_body::clip::MotionClip> {
    let path = lingo_testdata::existing(
        Path::new(CMU_BVH_DIR).join("01_01.bvh"),
        lingo_testdata::ASSIMP_TESTMODELS,
    )?;
    let bvh = Bvh::load(&path).expect("bvh");
    let mut clip = lingo_body::retarget::retarget_bvh_shaped(&bvh, model, betas).expect("retarget");
    // frame 0 of the cgspeed files is a T-pose reference, not part of the motion
    clip.poses = clip.poses[1..=frames].to_vec();
    clip.trans = clip.trans[1..=frames].to_vec();
    Some(clip)
}

fn mean_joint_error(fits: &[lingo_postprocess::fit::FrameFit], truth: &[Vec<[f64; 3]>]) -> f64 {
    let mut e = Vec::new();
    for (fit, t) in fits.iter().zip(truth) {
        e.extend(fit.joints.iter().zip(t).take(22).map(|(a, b)| dist(*a, *b)));
    }
    e.iter().sum::<f64>() / e.len() as f64
}

#[test]
fn spikes_are_rejected_by_the_robust_loss() {
    let model = BodyModel::builtin();
    let layout = MarkerLayout::builtin();
    let betas = [0.5, 0.3];
    let Some(clip) = short_clip(model, &betas, 600) else { return };
    let mut syn = fit_support::synthesize(model, layout, &betas, &clip, 0.001, 0.0, 11);
    // 3% of samples jump 10-30 cm in a random direction (spikes, one-frame mislabels)
    let mut rng = fit_support::Rng(99);
    let mut spiked = Vec::new();
    for (f, frame) in syn.observed.iter_mut().enumerate() {
        for (i, o) in frame.iter_mut().enumerate() {
            if rng.unit() < 0.03
                && let Some(p) = o
            {
                let d = [rng.normal(), rng.normal(), rng.normal()];
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
                let len = 0.1 + 0.2 * rng.unit();
                *p = [0, 1, 2].map(|k| p[k] + d[k] / n * len);
                spiked.push((f, i));
            }
        }
    }
    let run = |robust: f64| {
        let cfg = FitConfig { robust_scale_m: robust, ..FitConfig::default() };
        let mut fitter = Fitter::new(model, layout, cfg).expect("fitter");
        fitter.calibrate(&syn.observed).expect("calibrate");
        fitter.fit_sequence(&syn.observed).expect("fit")
    };
    let robust = run(FitConfig::default().robust_scale_m);
    let plain = run(100.0); // effectively least squares
    let e_robust = mean_joint_error(&robust, &syn.joints);
    let e_plain = mean_joint_error(&plain, &syn.joints);
    let followed = spiked
        .iter()
        .filter(|&&(f, i)| robust[f].marker_residual_m[i].is_some_and(|r| r < 0.05))
        .count();
    println!(
        "spikes: {} samples; mean joint error {:.2} mm robust, {:.2} mm least squares; {} spikes \
         followed within 5 cm",
        spiked.len(),
        e_robust * 1e3,
        e_plain * 1e3,
        followed
    );
    assert!(e_robust <= 0.015, "joint error {:.2} mm with spikes", e_robust * 1e3);
    assert!(e_robust < e_plain, "the robust loss does not help");
    assert!(followed * 20 < spiked.len(), "{followed} of {} spikes were followed", spiked.len());
}

#[test]
fn markers_from_a_body_with_pose_correctives_fit_without_them() {
    // The fitter skips pose correctives; official SMPL-X files have them. Give the built-in
    // body dense correctives (up to about ±5 mm at full bend), make markers with them, fit.
    let base = BodyModel::builtin();
    let n = base.num_vertices() * 3 * 486;
    let mut rng = fit_support::Rng(5);
    let pd: Vec<f32> = (0..n).map(|_| ((rng.unit() - 0.5) * 4e-4) as f32).collect();
    let model = base.with_posedirs(pd).expect("posedirs");
    assert!(model.info().has_pose_correctives);
    let layout = MarkerLayout::builtin();
    let betas = [-0.4, 0.6];
    let Some(clip) = short_clip(&model, &betas, 600) else { return };
    let syn = fit_support::synthesize(&model, layout, &betas, &clip, 0.001, 0.05, 3);
    let mut fitter = Fitter::new(&model, layout, FitConfig::default()).expect("fitter");
    fitter.calibrate(&syn.observed).expect("calibrate");
    let fits = fitter.fit_sequence(&syn.observed).expect("fit");
    let e = mean_joint_error(&fits, &syn.joints);
    let r: Vec<f64> =
        fits.iter().flat_map(|f| f.marker_residual_m.iter().flatten().copied()).collect();
    let rms = fit_support::rms(&r);
    println!(
        "with pose correctives: mean joint error {:.2} mm, marker RMS {:.2} mm",
        e * 1e3,
        rms * 1e3
    );
    assert!(e <= 0.015 && rms <= 0.005, "joint error {:.2} mm, RMS {:.2} mm", e * 1e3, rms * 1e3);
}
