//! Acceptance 2 of issue 7 (fitting): the real Vicon capture `ThomasFechten.csm` (43 markers,
//! 2,439 frames at 120 Hz) fitted with the built-in body. Prints the marker RMS overall and
//! per marker and writes a PNG contact sheet (to `$LINGO_FIT_SHEET_DIR` when set, else a
//! temporary directory) for a person to look at.

mod fit_support;

use std::path::Path;

use lingo_body::{BodyModel, MarkerLayout};
use lingo_postprocess::fit::{FitConfig, Fitter, sheet};

const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

#[test]
fn thomas_fechten_is_fitted_with_the_builtin_body() {
    if lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS).is_none() {
        return;
    }
    let csm = fit_support::read_csm(Path::new(CSM)).expect("read CSM");
    let layout = MarkerLayout::builtin();
    assert_eq!(csm.names, layout.names(), "the CSM marker order is the layout's");
    assert_eq!(csm.frames.len(), 2439);
    let model = BodyModel::builtin();
    let mut fitter = Fitter::new(model, layout, FitConfig::default()).expect("fitter");
    let actor = fitter.calibrate(&csm.frames).expect("calibrate");
    let fits = fitter.fit_sequence(&csm.frames).expect("fit");

    let mut all = Vec::new();
    let mut per_marker: Vec<Vec<f64>> = vec![Vec::new(); layout.markers.len()];
    for fit in &fits {
        for (i, r) in fit.marker_residual_m.iter().enumerate() {
            if let Some(r) = r {
                all.push(*r);
                per_marker[i].push(*r);
            }
        }
    }
    let overall = fit_support::rms(&all);
    let worst_frame = fits.iter().map(|f| f.marker_rms_m).fold(0.0f64, f64::max);
    println!(
        "ThomasFechten: {} frames, marker RMS {:.2} mm overall, worst frame {:.2} mm; \
         calibration RMS {:.2} mm, betas {:.2?}",
        fits.len(),
        overall * 1e3,
        worst_frame * 1e3,
        actor.marker_rms_m * 1e3,
        actor.betas
    );
    let table: Vec<String> = layout
        .names()
        .iter()
        .zip(&per_marker)
        .map(|(n, r)| format!("{n} {:.1}", fit_support::rms(r) * 1e3))
        .collect();
    println!("per-marker RMS (mm): {}", table.join(", "));

    // the store's rate: every 4th frame (30 fps), as the pipeline fits after resampling
    let sub: Vec<_> = csm.frames.iter().step_by(4).cloned().collect();
    let fits30 = fitter.fit_sequence(&sub).expect("fit at 30 fps");
    let r30: Vec<f64> =
        fits30.iter().flat_map(|f| f.marker_residual_m.iter().flatten().copied()).collect();
    println!(
        "at 30 fps: {} frames, marker RMS {:.2} mm overall",
        fits30.len(),
        fit_support::rms(&r30) * 1e3
    );

    let dir = match std::env::var_os("LINGO_FIT_SHEET_DIR") {
        Some(d) => std::path::PathBuf::from(d),
        None => std::env::temp_dir().join("lingo-fit-sheet"),
    };
    std::fs::create_dir_all(&dir).expect("sheet dir");
    let picks: Vec<usize> = (0..6).map(|k| k * (fits.len() - 1) / 5).collect();
    let frames: Vec<_> = picks.iter().map(|&f| (&csm.frames[f], &fits[f])).collect();
    let img = sheet::draw(&frames, model.parents());
    let path = dir.join("thomas_fechten_fit.png");
    sheet::write_png(&path, &img).expect("write sheet");
    println!("sheet (frames {picks:?}): {}", path.display());
    assert!(std::fs::metadata(&path).map(|m| m.len() > 1000).unwrap_or(false));

    assert!(fits.iter().all(|f| f.fitted), "every frame sees all 43 markers, so all are fitted");
    // Markers the fit leaves far off must be ones the data show loose on the body: the
    // distance to their nearest neighbour (at frame 0) varies by more than 30 mm over the
    // take (RANK and STRN in this capture; rigidly attached markers vary by under 20 mm).
    let names = layout.names();
    let loose: Vec<usize> =
        (0..names.len()).filter(|&i| fit_support::rms(&per_marker[i]) > 0.04).collect();
    for &i in &loose {
        let s = fit_support::neighbour_spread(&csm.frames, i);
        println!(
            "{} fits at {:.1} mm RMS; its nearest-neighbour distance varies by {:.1} mm (std)",
            names[i],
            fit_support::rms(&per_marker[i]) * 1e3,
            s * 1e3
        );
        assert!(
            s > 0.03,
            "{} is fitted badly ({:.1} mm) but is not loose in the data",
            names[i],
            fit_support::rms(&per_marker[i]) * 1e3
        );
    }
    assert!(loose.len() <= 3, "{} markers fitted worse than 40 mm", loose.len());
    let rest: Vec<f64> = (0..names.len())
        .filter(|i| !loose.contains(i))
        .flat_map(|i| per_marker[i].iter().copied())
        .collect();
    let rest_rms = fit_support::rms(&rest);
    println!("marker RMS without the loose markers: {:.2} mm", rest_rms * 1e3);
    assert!(rest_rms < 0.015, "marker RMS {:.2} mm without the loose markers", rest_rms * 1e3);
}
