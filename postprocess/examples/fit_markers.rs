//! The fitter on its own: markers of the built-in 43-marker layout are made from a known
//! motion of the built-in body (an arm swing and a knee bend, with a non-mean shape and 1 mm
//! of noise), then calibrated (shape and marker offsets) and tracked frame by frame, and the
//! fitted joints compared with the true ones. No take, daemon or store is involved.
//! Run with `cargo run --release -p lingo-postprocess --example fit_markers`.

use lingo_body::{BodyModel, BodyParams, MarkerLayout};
use lingo_planner::rng::SplitMix64;
use lingo_postprocess::fit::{FitConfig, Fitter, MarkerObs};

/// Pose of frame `f`: the left shoulder swings and the right knee bends.
fn pose(f: usize) -> Vec<f64> {
    let t = f as f64 / 30.0;
    let mut p = vec![0.0; 165];
    p[3 * 16 + 2] = -1.1 + 0.6 * (2.0 * t).sin(); // left shoulder, about z
    p[3 * 5] = 0.5 + 0.5 * (1.5 * t).sin(); // right knee, about x
    p
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = BodyModel::builtin();
    let layout = MarkerLayout::builtin();
    let markers = layout.bind(model)?;
    let betas = [0.6, -0.4, 0.2, 0.0, 0.1];
    let mut rng = SplitMix64(3);
    let mut noise = || rng.uniform(-0.001, 0.001);

    let mut ws = model.workspace();
    let (mut observed, mut truth) = (Vec::new(), Vec::new());
    for f in 0..90 {
        let pose = pose(f);
        let params = BodyParams { betas: &betas, pose: &pose, trans: [0.0, 0.95, 0.0] };
        let mut pos = Vec::new();
        markers.pose_into(model, &params, &mut ws, &mut pos)?;
        let obs: MarkerObs =
            pos.iter().map(|p| Some([p[0] + noise(), p[1] + noise(), p[2] + noise()])).collect();
        observed.push(obs);
        truth.push(model.skin(&params)?.joints);
    }

    let mut fitter = Fitter::new(model, layout, FitConfig::default())?;
    let actor = fitter.calibrate(&observed)?;
    println!(
        "calibrated betas {:.2?} (true {betas:?}), marker RMS {:.1} mm",
        &actor.betas[..5],
        actor.marker_rms_m * 1e3
    );
    let fits = fitter.fit_sequence(&observed)?;
    let mut err = 0.0;
    let mut n = 0usize;
    for (fit, joints) in fits.iter().zip(&truth) {
        for (fitted, true_joint) in fit.joints.iter().zip(joints).take(22) {
            let d: f64 = (0..3).map(|c| (fitted[c] - true_joint[c]).powi(2)).sum();
            err += d.sqrt();
            n += 1;
        }
    }
    let rms: f64 = fits.iter().map(|f| f.marker_rms_m).sum::<f64>() / fits.len() as f64;
    println!(
        "{} frames fitted: mean body-joint error {:.1} mm, mean marker RMS {:.1} mm",
        fits.len(),
        1e3 * err / n as f64,
        rms * 1e3
    );
    Ok(())
}
