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
    let path = Path::new(CMU_BVH_DIR).join("01_01.bvh");
    if !path.exists() {
        println!("SKIP: {} is missing (apt-get install assimp-testmodels)", path.display());
        return;
    }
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
