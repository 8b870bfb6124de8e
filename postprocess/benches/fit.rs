//! Fitting benchmark (issue 7, DESIGN.md §6: fit a 40–60 marker set at ≥ 120 frames/s on
//! one core). Prints JSON lines like `lingo bench`: per-frame tracking speed on the real
//! `ThomasFechten.csm` capture (43 markers, 2,439 frames) with the built-in body, and the
//! per-actor calibration time. Run: `cargo bench -p lingo-postprocess --bench fit`.
//! Everything runs on the calling thread.

#[path = "../tests/fit_support/mod.rs"]
mod fit_support;

use std::path::Path;
use std::time::Instant;

use lingo_body::{BodyModel, MarkerLayout};
use lingo_postprocess::fit::{FitConfig, Fitter};

const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!(
        "{{\"cpu\":{},\"cores\":{cores},\"os\":\"{}\",\"threads_used\":1}}",
        json_str(&cpu),
        std::env::consts::OS
    )
}

fn json_str(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

fn main() {
    if !Path::new(CSM).exists() {
        println!("SKIP: {CSM} is missing (apt-get install assimp-testmodels)");
        return;
    }
    let csm = match fit_support::read_csm(Path::new(CSM)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("reading {CSM}: {e}");
            std::process::exit(1);
        }
    };
    let model = BodyModel::builtin();
    let layout = MarkerLayout::builtin();
    let machine = machine();
    let mut fitter = match Fitter::new(model, layout, FitConfig::default()) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("fitter: {e}");
            std::process::exit(1);
        }
    };

    // calibration: median of 3
    let mut cal = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        if let Err(e) = fitter.calibrate(&csm.frames) {
            eprintln!("calibration: {e}");
            std::process::exit(1);
        }
        cal.push(t.elapsed().as_secs_f64());
    }
    cal.sort_by(f64::total_cmp);
    let frames_used = fitter.actor().map_or(0, |a| a.calibration_frames.len());
    println!(
        "{{\"bench\":\"fit.calibration_per_actor\",\"value\":{:.4},\"unit\":\"s\",\"stat\":\"median\",\
         \"samples\":3,\"detail\":{{\"calibration_frames\":{frames_used},\"markers\":43,\
         \"model\":\"built-in\"}},\"machine\":{machine}}}",
        cal[1]
    );

    // tracking: whole sequence, repeated for about 3 s
    let mut per_run = Vec::new();
    let mut iters = 0u64;
    let start = Instant::now();
    while per_run.len() < 3 || start.elapsed().as_secs_f64() < 3.0 {
        let t = Instant::now();
        match fitter.fit_sequence(&csm.frames) {
            Ok(fits) => iters += fits.iter().map(|f| u64::from(f.iterations)).sum::<u64>(),
            Err(e) => {
                eprintln!("fit: {e}");
                std::process::exit(1);
            }
        }
        per_run.push(t.elapsed().as_secs_f64());
    }
    per_run.sort_by(f64::total_cmp);
    let median = per_run[per_run.len() / 2];
    let n = csm.frames.len() as f64;
    let fps = n / median;
    println!(
        "{{\"bench\":\"fit.frames_per_second\",\"value\":{fps:.1},\"unit\":\"frames/s\",\
         \"stat\":\"median over runs\",\"target\":120,\"met\":{},\"samples\":{},\"detail\":{{\
         \"ms_per_frame\":{:.4},\"frames\":{},\"markers\":43,\"mean_iterations\":{:.2},\
         \"take\":\"ThomasFechten.csm\",\"model\":\"built-in\",\"pose_correctives\":false}},\
         \"machine\":{machine}}}",
        fps >= 120.0,
        per_run.len(),
        1e3 * median / n,
        csm.frames.len(),
        iters as f64 / (n * per_run.len() as f64)
    );
}
