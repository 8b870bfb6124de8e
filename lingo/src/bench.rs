//! `lingo bench`: the performance targets of DESIGN.md §6 as JSON lines.
//!
//! Each line holds one figure: its name, value, unit, the target where DESIGN.md or an issue
//! gives one, whether it was met, and the machine it ran on. Everything runs on one thread.

use std::hint::black_box;
use std::time::{Duration, Instant};

use anyhow::Result;
use serde::Serialize;

use crate::machine::Machine;

/// Arguments of `lingo bench`.
///
/// Benchmarks: `scene.precompute_grid`, `scene.dual_voxels`, `body.skin_full_mesh`,
/// Skins `params` on `model` once (so a bad input fails before timing), then times repeated
/// skinning into one workspace for `budget`.
fn measure_skinning(
    model: &lingo_body::BodyModel,
    params: &lingo_body::BodyParams,
    budget: Duration,
) -> Result<Samples> {
    let mut ws = model.workspace();
    model.skin_into(params, &mut ws)?;
    Ok(Samples::measure(budget, || {
        let _ = model.skin_into(black_box(params), &mut ws);
        black_box(ws.vertices());
    }))
}

/// `body.skin_full_mesh_dense_correctives`, and `capture.*` (100 markers at 2,000 Hz plus a
/// 90 Hz headset through the real recorder into a scratch take, at the default 50 ms flush
/// interval and at 1 ms), and `vicon.*` (with `--features vicon`: real-SDK throughput into the
/// recorder and the latency the SDK path adds at 2,000 Hz, against our DataStream emulator),
/// and `fit.*` (SMPL-X fitting of the real `ThomasFechten.csm` capture, 43 markers, with the
/// built-in body: tracking frames per second and calibration time per actor), and
/// `consoles.*` (a console message's ack round trip through a real daemon, and one software
/// render of a console frame), and `train.*` (training steps/s of burn on the CPU for `tiny`
/// and `paper` at batch 32, beside the same step in PyTorch from scripts/bench_torch.py), and
/// `synth.*` (seconds of motion per wall second for `tiny` and `paper`, DDPM 100 and DDIM 10),
/// and `corpus.*` (minutes of simulated motion per wall minute of `lingo corpus`, recording
/// and post-processing apart, extrapolated to the hour over 9 rooms).
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Run only the benchmarks whose name contains this text (e.g. `capture`, `scene`, `body`).
    pub filter: Option<String>,
    /// Same as the positional filter.
    #[arg(long, conflicts_with = "filter")]
    pub only: Option<String>,
    /// Seconds of recording for each capture configuration.
    #[arg(long, default_value_t = 60.0)]
    pub capture_seconds: f64,
    /// Directory for the capture benchmark's scratch takes (a temporary directory by default;
    /// put it on the disk you will record to).
    #[arg(long)]
    pub capture_dir: Option<std::path::PathBuf>,
    /// Seconds to spend measuring each benchmark (after one warm-up call).
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Training steps timed for the `paper` config in `train` (tiny times 20).
    #[arg(long, default_value_t = 3)]
    pub train_steps: usize,
    /// Minutes of motion of the `corpus` benchmark's small corpus.
    #[arg(long, default_value_t = 2.0)]
    pub corpus_minutes: f64,
    /// Let `train` create the PyTorch venv of scripts/bench_torch.py if it is missing
    /// (downloads torch from PyPI, once).
    #[arg(long)]
    pub torch_setup: bool,
}

/// One benchmark figure, printed as a JSON line.
#[derive(Debug, Serialize)]
struct Figure<'a> {
    bench: &'a str,
    value: f64,
    unit: &'a str,
    stat: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    target: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    met: Option<bool>,
    samples: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    detail: Option<serde_json::Value>,
    machine: &'a Machine,
}

/// Timing samples of one benchmark, in milliseconds per call.
struct Samples(Vec<f64>);

impl Samples {
    /// Calls `f` once to warm up, then repeatedly for about `budget` (at least 5 calls).
    fn measure(budget: Duration, mut f: impl FnMut()) -> Samples {
        f();
        let mut out = Vec::new();
        let start = Instant::now();
        while out.len() < 5 || (start.elapsed() < budget && out.len() < 100_000) {
            let t = Instant::now();
            f();
            out.push(t.elapsed().as_secs_f64() * 1e3);
        }
        out.sort_by(f64::total_cmp);
        Samples(out)
    }

    fn quantile(&self, q: f64) -> f64 {
        let i = ((self.0.len() - 1) as f64 * q).round() as usize;
        self.0[i.min(self.0.len() - 1)]
    }
}

/// Prints the median (with p99 and `extra` in the detail) of `samples` against an optional
/// target in ms.
fn report(
    machine: &Machine,
    bench: &str,
    samples: &Samples,
    target_ms: Option<f64>,
    extra: serde_json::Value,
) {
    let median = samples.quantile(0.5);
    let mut detail = serde_json::json!({
        "p99_ms": samples.quantile(0.99),
        "min_ms": samples.quantile(0.0),
    });
    if let (Some(d), serde_json::Value::Object(e)) = (detail.as_object_mut(), extra) {
        d.extend(e);
    }
    let fig = Figure {
        bench,
        value: median,
        unit: "ms",
        stat: "median",
        target: target_ms,
        met: target_ms.map(|t| median <= t),
        samples: samples.0.len(),
        detail: Some(detail),
        machine,
    };
    println!("{}", serde_json::to_string(&fig).unwrap_or_default());
}

/// Runs the benchmarks and prints one JSON line per figure on stdout.
pub fn run(args: &BenchArgs) -> Result<()> {
    let machine = Machine::detect();
    let budget = Duration::from_secs_f64(args.seconds.max(0.05));
    let filter = args.filter.as_deref().or(args.only.as_deref());
    let wanted = |name: &str| filter.is_none_or(|o| name.contains(o));

    if wanted("scene.precompute_grid") || wanted("scene.dual_voxels") {
        bench_scene(&machine, budget, &wanted)?;
    }
    if wanted("body.skin_full_mesh") {
        bench_skin(&machine, budget)?;
    }
    if wanted("body.skin_full_mesh_dense_correctives") {
        bench_skin_dense(&machine, budget)?;
    }
    if wanted("capture") {
        bench_capture(&machine, args)?;
    }
    if wanted("fit.frames_per_second") || wanted("fit.calibration_per_actor") {
        bench_fit(&machine, budget, &wanted)?;
    }
    if wanted("vicon") {
        #[cfg(feature = "vicon")]
        crate::bench_vicon::run(&machine, args)?;
        #[cfg(not(feature = "vicon"))]
        eprintln!(
            "bench vicon: skipped (needs a build with --features vicon; see scripts/build-vicon-sdk)"
        );
    }
    if wanted("consoles") {
        bench_consoles(&machine, budget, &wanted)?;
    }
    let train_configs: Vec<&str> =
        ["tiny", "paper"].into_iter().filter(|c| wanted(&format!("train.{c}"))).collect();
    if !train_configs.is_empty() {
        crate::bench_train::run(&machine, &train_configs, args.train_steps, args.torch_setup)?;
    }
    let synth_configs: Vec<&str> =
        ["tiny", "paper"].into_iter().filter(|c| wanted(&format!("synth.{c}"))).collect();
    if !synth_configs.is_empty() {
        crate::bench_synth::run(&machine, &synth_configs)?;
    }
    if wanted("corpus.minutes_per_wall_minute") {
        crate::bench_corpus::run(&machine, args.corpus_minutes)?;
    }
    Ok(())
}

/// The scene: `scene.precompute_grid` (the built-in default room's occupancy grid) and
/// `scene.dual_voxels` (the two voxel grids around a pelvis, against 5 ms).
fn bench_scene(machine: &Machine, budget: Duration, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    let scene = lingo_scene::builtin::load(lingo_scene::builtin::DEFAULT)?;
    let grid = crate::scene_cmd::precompute(&scene)?;
    if wanted("scene.precompute_grid") {
        let s = Samples::measure(budget, || {
            black_box(crate::scene_cmd::precompute(black_box(&scene)).ok());
        });
        let extra = serde_json::json!({
            "scene": scene.id,
            "cells": grid.dims(),
            "cell_m": grid.cell(),
            "triangles": scene.meshes.iter().map(|m| m.triangles.len()).sum::<usize>(),
        });
        report(machine, "scene.precompute_grid", &s, None, extra);
    }
    if wanted("scene.dual_voxels") {
        let pelvis = scene_pelvis(&scene);
        let goal = [pelvis[0] + 2.0, pelvis[1], pelvis[2] + 1.0];
        let stage = lingo_scene::voxel::VoxelStage::Locomotion { goal };
        let s = Samples::measure(budget, || {
            black_box(lingo_scene::voxel::dual_voxels(&grid, pelvis, 30.0, stage));
        });
        let extra = serde_json::json!({"grids": 2, "voxels_per_grid": 32 * 32 * 32});
        report(machine, "scene.dual_voxels", &s, Some(5.0), extra);
    }
    Ok(())
}

/// `body.skin_full_mesh`: skinning the built-in body's full mesh in one pose, against 2 ms.
fn bench_skin(machine: &Machine, budget: Duration) -> Result<()> {
    let model = lingo_body::BodyModel::builtin();
    let mut pose = vec![0.0f64; lingo_body::POSE_LEN];
    for (i, p) in pose.iter_mut().enumerate() {
        *p = 0.3 * ((i as f64) * 0.7).sin();
    }
    let betas = [0.5f64, -0.3];
    let params = lingo_body::BodyParams { betas: &betas, pose: &pose, trans: [0.1, 0.9, 0.2] };
    let s = measure_skinning(model, &params, budget)?;
    let extra = serde_json::json!({
        "model": "built-in",
        "vertices": model.num_vertices(),
        "pose_correctives": model.info().has_pose_correctives,
    });
    report(machine, "body.skin_full_mesh", &s, Some(2.0), extra);
    Ok(())
}

/// `body.skin_full_mesh_dense_correctives`: the same skinning with dense pose correctives.
fn bench_skin_dense(machine: &Machine, budget: Duration) -> Result<()> {
    // The built-in body ships without pose correctives; official SMPL-X files have dense
    // ones (V x 3 x 486). Fill them with small pseudo-random values to measure that cost.
    let base = lingo_body::BodyModel::builtin();
    let n = base.num_vertices() * 3 * 486;
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let pd: Vec<f32> = (0..n)
        .map(|_| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 1e-3
        })
        .collect();
    let model = base.with_posedirs(pd)?;
    let pose: Vec<f64> =
        (0..lingo_body::POSE_LEN).map(|i| 0.3 * ((i as f64) * 0.7).sin()).collect();
    let params = lingo_body::BodyParams { betas: &[0.5], pose: &pose, trans: [0.0; 3] };
    let s = measure_skinning(&model, &params, budget)?;
    let extra = serde_json::json!({
        "model": "built-in with dense pose correctives",
        "vertices": model.num_vertices(),
        "pose_features": 486,
    });
    report(machine, "body.skin_full_mesh_dense_correctives", &s, None, extra);
    Ok(())
}

/// The consoles: `consoles.ack_round_trip` (a console message through a real daemon until its
/// ack is back, against one 60 Hz frame, the "within one frame") and
/// `consoles.render_frame` (one 1280×720 controller frame by the software renderer that makes
/// the screenshots; no target).
fn bench_consoles(
    machine: &Machine,
    budget: Duration,
    wanted: &dyn Fn(&str) -> bool,
) -> Result<()> {
    use lingo_consoles::client::{Client, ClientConfig, TokenSource};
    if wanted("consoles.ack_round_trip") {
        let scratch = tempfile::tempdir()?;
        let rt =
            tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
        let cfg = lingo_capture::daemon::DaemonConfig {
            takes_dir: scratch.path().to_path_buf(),
            markers: "synthetic:240".into(),
            headset: "synthetic".into(),
            ..Default::default()
        };
        let daemon = rt.block_on(lingo_capture::daemon::Daemon::start(cfg))?;
        let url = format!("ws://{}", daemon.addr());
        let token = daemon.tokens().controller.clone();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = rt.spawn(daemon.run(async {
            let _ = stopped.await;
        }));
        let client = Client::start(ClientConfig::new(
            url,
            TokenSource::Literal(token),
            lingo_schemas::Role::Controller,
        ))?;
        let since = Instant::now();
        while !client.connection().is_connected() {
            anyhow::ensure!(since.elapsed() < Duration::from_secs(10), "console never connected");
            std::thread::sleep(Duration::from_millis(5));
        }
        let s = Samples::measure(budget, || {
            client.send(lingo_schemas::ClientBody::Ping);
            while client.unacknowledged() > 0 {
                std::thread::yield_now();
            }
        });
        drop(client);
        let _ = stop.send(());
        let _ = rt.block_on(task);
        let extra = serde_json::json!({"sources": "synthetic 240 Hz markers + 90 Hz headset"});
        report(machine, "consoles.ack_round_trip", &s, Some(1000.0 / 60.0), extra);
    }
    if wanted("consoles.render_frame") {
        let spec = lingo_scene::builtin::spec(lingo_scene::builtin::DEFAULT)?;
        let mut c =
            lingo_consoles::screenshot::sample_console(lingo_schemas::Role::Controller, &spec);
        let size = lingo_consoles::screenshot::DEFAULT_SIZE;
        let s = Samples::measure(budget, || {
            black_box(lingo_consoles::screenshot::render_console(&mut c, size));
        });
        let extra = serde_json::json!({"pixels": [size[0], size[1]], "passes_per_frame": 4});
        report(machine, "consoles.render_frame", &s, None, extra);
    }
    Ok(())
}

/// The fitting benchmark (DESIGN.md §6: a 40–60 marker set at ≥ 120 frames/s on one core):
/// calibration of the actor on `ThomasFechten.csm`, then tracking all 2,439 frames, repeated
/// for about `budget`. Skipped with a message when the file is missing.
fn bench_fit(machine: &Machine, budget: Duration, wanted: &dyn Fn(&str) -> bool) -> Result<()> {
    use lingo_postprocess::fit::{FitConfig, Fitter, MarkerObs};
    let path = std::path::Path::new("/usr/share/assimp/models/CSM/ThomasFechten.csm");
    if !path.exists() {
        eprintln!(
            "bench fit: skipped ({} is missing: apt-get install assimp-testmodels)",
            path.display()
        );
        return Ok(());
    }
    let csm = lingo_capture::source::csm::CsmFile::load(path)?;
    let table = &csm.table;
    let nm = table.marker_names.len();
    // VICON (Z up, mm) to the canonical world (Y up, m)
    let frames: Vec<MarkerObs> = table
        .positions
        .chunks(nm)
        .map(|row| row.iter().map(|p| p.map(|[x, y, z]| [x / 1e3, z / 1e3, -y / 1e3])).collect())
        .collect();
    let model = lingo_body::BodyModel::builtin();
    let layout = lingo_body::MarkerLayout::builtin();
    anyhow::ensure!(
        layout.names() == table.marker_names,
        "{}: marker order differs from the built-in layout",
        path.display()
    );
    let mut fitter = Fitter::new(model, layout, FitConfig::default())?;
    let cal = Samples::measure(budget, || {
        black_box(fitter.calibrate(&frames).ok());
    });
    if wanted("fit.calibration_per_actor") {
        let calibration_frames = fitter.actor().map_or(0, |a| a.calibration_frames.len());
        let s = Samples(cal.0.iter().map(|ms| ms / 1e3).collect());
        let fig = Figure {
            bench: "fit.calibration_per_actor",
            value: s.quantile(0.5),
            unit: "s",
            stat: "median",
            target: None,
            met: None,
            samples: s.0.len(),
            detail: Some(serde_json::json!({
                "calibration_frames": calibration_frames,
                "markers": nm,
                "model": "built-in",
                "take": "ThomasFechten.csm",
            })),
            machine,
        };
        println!("{}", serde_json::to_string(&fig).unwrap_or_default());
    }
    if wanted("fit.frames_per_second") {
        let mut iterations = 0u64;
        let mut runs = 0u64;
        let s = Samples::measure(budget, || {
            if let Ok(fits) = fitter.fit_sequence(black_box(&frames)) {
                iterations += fits.iter().map(|f| u64::from(f.iterations)).sum::<u64>();
                runs += 1;
            }
        });
        let n = frames.len() as f64;
        let fps = n / (s.quantile(0.5) / 1e3);
        let fig = Figure {
            bench: "fit.frames_per_second",
            value: fps,
            unit: "frames/s",
            stat: "median over whole-take runs",
            target: Some(120.0),
            met: Some(fps >= 120.0),
            samples: s.0.len(),
            detail: Some(serde_json::json!({
                "ms_per_frame": s.quantile(0.5) / n,
                "frames": frames.len(),
                "markers": nm,
                "mean_iterations": iterations as f64 / (n * runs.max(1) as f64),
                "model": "built-in",
                "pose_correctives": false,
                "take": "ThomasFechten.csm",
            })),
            machine,
        };
        println!("{}", serde_json::to_string(&fig).unwrap_or_default());
    }
    Ok(())
}

/// A free spot in the scene for the benchmark's body position: the first stand anchor.
fn scene_pelvis(scene: &lingo_scene::Scene) -> [f32; 3] {
    scene
        .spec
        .objects
        .iter()
        .flat_map(|o| o.interactions.iter().flat_map(|i| i.anchors.iter()))
        .find(|a| a.kind == lingo_scene::AnchorKind::Stand)
        .map(|a| a.position)
        .unwrap_or_else(|| scene.spec.bounds.center())
}

/// One JSON line per figure of a capture run. A latency target counts as met only where
/// syncs reach a device (not on tmpfs).
fn capture_lines(
    machine: &Machine,
    r: &lingo_capture::recorder::bench::RecorderBenchReport,
    config: &serde_json::Value,
    tag: &str,
) {
    let line = |bench: &str, value: f64, unit: &str, target: Option<f64>, met: Option<bool>| {
        let fig = Figure {
            bench,
            value,
            unit,
            stat: "run",
            target,
            met,
            samples: r.latency.count as usize,
            detail: Some(config.clone()),
            machine,
        };
        println!("{}", serde_json::to_string(&fig).unwrap_or_default());
    };
    let durable = !r.disk.sync_is_noop;
    let name = |what: &str| format!("capture.{tag}.{what}");
    let lost = r.frames_lost as f64;
    line(&name("frames_lost"), lost, "frames", Some(0.0), Some(lost == 0.0));
    let headset_lost = r.headset_offered.saturating_sub(r.headset_written) as f64;
    line(&name("headset_offered"), r.headset_offered as f64, "samples", None, None);
    line(&name("headset_written"), r.headset_written as f64, "samples", None, None);
    line(&name("headset_lost"), headset_lost, "samples", Some(0.0), Some(headset_lost == 0.0));
    line(&name("late_offers"), r.late_offers as f64, "frames", None, None);
    let l = &r.latency;
    line(&name("durable_latency_p50"), l.p50_ms, "ms", None, None);
    let met = durable.then_some(l.p99_ms < 2.0);
    line(&name("durable_latency_p99"), l.p99_ms, "ms", Some(2.0), met);
    line(&name("durable_latency_p999"), l.p999_ms, "ms", None, None);
    line(&name("durable_latency_max"), l.max_ms, "ms", None, None);
    line(&name("disk_fdatasync_p50"), r.disk.fdatasync.p50_ms, "ms", None, None);
    line(&name("disk_fdatasync_p99"), r.disk.fdatasync.p99_ms, "ms", None, None);
    if let Some(ratio) = r.p99_over_disk_p99 {
        line(&name("durable_p99_over_disk_fdatasync_p99"), ratio, "ratio", None, None);
    }
    line(&name("disk_stalls"), r.disk_stalls as f64, "stalls", Some(0.0), Some(r.disk_stalls == 0));
    line(&name("frames_held_back"), r.frames_held_back as f64, "rows", None, None);
    line(&name("cpu"), r.cpu_s_per_s, "cpu_s/s", None, None);
    line(&name("bytes_per_s"), r.bytes_per_s, "B/s", None, None);
    let fs = r.disk.filesystem.as_ref();
    eprintln!(
        "capture {tag}: take dir on {} ({}, mounted at {}); disk fdatasync p50 {:.3} ms p99 {:.3} ms; recorder p99 {:.3} ms = {} x the disk's p99{}",
        fs.map_or("?", |f| f.fstype.as_str()),
        fs.map_or("?", |f| f.device.as_str()),
        fs.map_or("?", |f| f.mount_point.as_str()),
        r.disk.fdatasync.p50_ms,
        r.disk.fdatasync.p99_ms,
        l.p99_ms,
        r.p99_over_disk_p99.map_or("?".into(), |x| format!("{x:.2}")),
        if durable { "" } else { "; NOT a durability figure: fsync reaches no device here" },
    );
}

/// The capture benchmark: one JSON line per figure and flush interval.
fn bench_capture(machine: &Machine, args: &BenchArgs) -> Result<()> {
    let scratch = match &args.capture_dir {
        Some(d) => {
            std::fs::create_dir_all(d)?;
            tempfile::tempdir_in(d)?
        }
        None => tempfile::tempdir()?,
    };
    let seconds = args.capture_seconds.max(1.0);
    for flush_ms in [50u64, 1] {
        let dir = scratch.path().join(format!("flush-{flush_ms}ms"));
        std::fs::create_dir_all(&dir)?;
        let r = lingo_capture::recorder::bench::bench_recorder(
            seconds,
            2000.0,
            100,
            90.0,
            &dir,
            Duration::from_millis(flush_ms),
        )?;
        let fs = r.disk.filesystem.as_ref();
        let config = serde_json::json!({
            "flush_interval_ms": r.flush_interval_ms,
            "marker_rate_hz": r.marker_rate_hz,
            "markers": r.markers,
            "headset_hz": r.headset_hz,
            "seconds": r.elapsed_s,
            "frames_offered": r.frames_offered,
            "frames_written": r.frames_written,
            "take_dir": dir.display().to_string(),
            "filesystem": fs.map(|f| f.fstype.clone()),
            "device": fs.map(|f| f.device.clone()),
            "mount_point": fs.map(|f| f.mount_point.clone()),
            "sync_is_noop": r.disk.sync_is_noop,
            "durability": if r.disk.sync_is_noop {
                "NOT a durability figure: fsync on this filesystem reaches no device"
            } else {
                "durable on the device named"
            },
        });
        capture_lines(machine, &r, &config, &format!("flush_{flush_ms}ms"));
    }
    Ok(())
}
