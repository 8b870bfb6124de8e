//! `lingo capture`: run the capture daemon, and the tools around takes (repair, replay,
//! validate).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use lingo_capture::daemon::{DaemonConfig, DaemonReport, parse_speed, run_daemon};
use lingo_capture::repair::repair_take;
use lingo_capture::take::TakeReader;
use lingo_capture::validate::validate_take;

/// The capture subcommands.
#[derive(Debug, Subcommand)]
pub enum CaptureCommand {
    /// Run the capture daemon: sources -> crash-safe take recorder, plus the WebSocket control
    /// server for the actor, controller and assistant consoles.
    ///
    /// On start it prints `listening ws://ADDR` and `tokens DIR` (one line each). DIR is a
    /// private (0700) directory with one 0600 file per role, ROLE.token = {role, token}, each
    /// holding one fresh random token: give each console machine only its own role's file.
    /// Consoles send theirs as `Authorization: Bearer TOKEN` (or `?token=TOKEN`). The
    /// controller starts and stops takes (`start_take{name}` makes takes/<date>-<seq>-<name>/),
    /// advances instructions and sends locomotion hints; the assistant marks grasp/release;
    /// the actor receives. Status goes to every console at 10 Hz. Ctrl-C (or SIGTERM) stops
    /// the running take cleanly and exits.
    ///
    /// Example: lingo capture serve --takes takes --markers synthetic:240 --plan plan.json
    #[command(verbatim_doc_comment)]
    Serve(ServeArgs),
    /// Cut the truncated tail of a take's segments after a crash (kill -9, power loss).
    ///
    /// Each segment is cut just after its last whole record batch; the cut bytes are kept in a
    /// `<segment>.cut` side file, and the report says what was cut from which file. Running it
    /// again on a repaired take cuts nothing.
    Repair {
        /// The take directory (takes/<take-id>).
        take: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Play a recorded take through the same pipeline (sources -> recorder) into a new take.
    ///
    /// The new take is named replay-<original take id> and written under --out (default: the
    /// directory holding TAKE). It holds the original's instructions, grasp/release marks,
    /// hints, notes and corrections at the same frames; at a speed factor two replays of a
    /// take differ only by their start (`max` stamps frames as they are pulled). Consoles may connect while it plays (address and tokens are
    /// printed as for `serve`). It exits when the replay ends.
    Replay(ReplayArgs),
    /// Check a take against its schemas and report frame gaps and event ordering.
    ///
    /// Exits non-zero when the take has a schema error, an unexplained frame gap or events out
    /// of order. A take that needs repair is reported as such (run `lingo capture repair`).
    Validate {
        /// The take directory (takes/<take-id>).
        take: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// VR-to-VICON calibration of a recorded take: the stage -> VICON world transform and the
    /// headset <-> rigid-body offset from its headset samples and the VICON segment of the
    /// headset's rigid body (hand-eye AX = YB, RANSAC, Gauss-Newton).
    ///
    /// Pairs are VICON frames (at most one per --interval-ms) with the tracked VIEW pose
    /// interpolated at their capture time. It re-estimates every --every pairs over a sliding
    /// window of --window pairs, as the daemon does live, and prints each estimate with its
    /// residuals: a line per estimate, or JSON lines with --json (the last is the final one).
    ///
    /// With --write the final estimate becomes the take's calibration (take.json), which
    /// `lingo postprocess` then uses to map the markers to the stage.
    ///
    /// Example: lingo capture calibrate takes/2026-12-14-001-warmup --segment HMD --write
    #[command(verbatim_doc_comment)]
    Calibrate(CalibrateArgs),
    /// Import a C3D or CSM marker file into a new take, offline (no daemon, no consoles).
    ///
    /// The take (TAKES/<date>-<seq>-<file stem>) is written by the recorder like a recorded
    /// one, its markers in the VICON frame (Z up, millimetres): C3D POINT:UNITS (mm, cm, m)
    /// and the vertical axis of POINT:Y_SCREEN are honoured, or --up overrides the axis. The
    /// manifest lists the file's own frame and units, and the scene and marker layout given
    /// here; C3D EVENT entries become note events. `Subject:Marker` labels become subject
    /// `Subject` (the one with the most labels) and marker names without the prefix.
    ///
    /// Example: lingo capture import trial01.c3d --out takes --scene living_room --up y
    #[command(verbatim_doc_comment)]
    Import(ImportArgs),
}

/// Flags of `lingo capture import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The marker file: FILE.c3d or FILE.csm.
    pub file: PathBuf,
    /// Directory of takes to write the new take under.
    #[arg(long, value_name = "TAKES")]
    pub out: PathBuf,
    /// Scene id the take is of.
    #[arg(long, value_name = "ID", default_value = "none")]
    pub scene: String,
    /// Marker layout: a shipped layout (`builtin`, `plug-in-gait`, `mosh-53`,
    /// `qualisys-sports`) or a layout JSON file (its `name` is recorded).
    #[arg(long, value_name = "NAME|FILE", default_value = "builtin")]
    pub layout: String,
    /// The file's vertical axis (y or z, optionally signed: -y), overriding POINT:Y_SCREEN.
    #[arg(long, value_name = "y|z")]
    pub up: Option<String>,
    /// Actor id for the manifest.
    #[arg(long, default_value = "unknown")]
    pub actor: String,
}

/// Flags of `lingo capture calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// The take directory (takes/<take-id>).
    pub take: PathBuf,
    /// The headset's rigid body: SEGMENT or SUBJECT/SEGMENT [default: the only segment].
    #[arg(long, value_name = "NAME")]
    pub segment: Option<String>,
    /// Fewest milliseconds between two pairs.
    #[arg(long, default_value_t = 50, value_name = "MS")]
    pub interval_ms: u64,
    /// Re-estimate after this many new pairs (0: once, over all pairs).
    #[arg(long, default_value_t = 200, value_name = "N")]
    pub every: usize,
    /// Pairs in the sliding window of each estimate.
    #[arg(long, default_value_t = 1200, value_name = "N")]
    pub window: usize,
    /// Print JSON lines instead of text.
    #[arg(long)]
    pub json: bool,
    /// Store the final estimate as the take's calibration in its take.json, so that
    /// `lingo postprocess` maps the markers to the stage with it instead of the fixed turn.
    #[arg(long)]
    pub write: bool,
    /// With --write: also write a take that has no stop time (one that crashed; a take still
    /// being recorded would overwrite the manifest when it stops).
    #[arg(long, requires = "write")]
    pub force: bool,
}

/// Flags of `lingo capture serve`; each overrides the config file.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Config file, TOML (or JSON if it ends in .json), with the keys of the flags below
    /// (bind, takes_dir, token_dir, markers, headset, scene_id, planner, auto_take,
    /// [recorder] flush_interval_ms, segment_max_bytes, segment_max_age_s, queue_capacity,
    /// [server] handshake_timeout_ms, max_connections, max_handshaking, max_per_role).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Address of the control server [default: 127.0.0.1:0, a free port; the chosen one is
    /// printed]. Bind another interface only on a trusted network.
    #[arg(long, value_name = "ADDR")]
    pub bind: Option<std::net::SocketAddr>,
    /// Directory of the takes [default: takes].
    #[arg(long, value_name = "DIR")]
    pub takes: Option<PathBuf>,
    /// Private directory (0700) for the role tokens, one ROLE.token file (0600) per role
    /// [default: TAKES/tokens]. (Replaces --token-file, one file of every role's token.)
    #[arg(long, value_name = "DIR")]
    pub token_dir: Option<PathBuf>,
    /// Marker source: sim[:SCENE] (a simulated actor performing a seeded plan; length from
    /// --synthetic-seconds) | synthetic[:RATE_HZ] | replay:TAKE_DIR | csm:FILE | c3d:FILE |
    /// vicon:HOST[:PORT][?mode=pull] (a VICON DataStream server, port 801, ServerPush; needs a
    /// build with --features vicon, e.g. against `lingo vicon-emu`). Required (here or as
    /// `markers` in --config): there is no default, so a take never holds test markers by mistake.
    #[arg(long, value_name = "SPEC")]
    pub markers: Option<String>,
    /// Markers per frame of the synthetic marker source [default: 53].
    #[arg(long, value_name = "N")]
    pub synthetic_markers: Option<usize>,
    /// Length of the synthetic sources, s [default: endless]; with --take and
    /// --exit-when-sources-end this records a take of exactly RATE x SECONDS frames.
    #[arg(long, value_name = "SECONDS")]
    pub synthetic_seconds: Option<f64>,
    /// Headset source: sim (the simulated actor's head) | synthetic | replay:TAKE_DIR |
    /// openxr[:RATE_HZ] (an OpenXR runtime, 90 Hz by default; build with --features openxr,
    /// the loader finds the runtime through XR_RUNTIME_JSON or active_runtime.json) | none
    /// [default: synthetic].
    #[arg(long, value_name = "SPEC")]
    pub headset: Option<String>,
    /// Replay speed of replay sources: 1 (as recorded), a factor N, or max.
    #[arg(long, value_name = "SPEED")]
    pub replay_speed: Option<String>,
    /// Scene id written to each take's manifest.
    #[arg(long, value_name = "ID")]
    pub scene: Option<String>,
    /// Instruction plan: a JSON list of {index, text, motion_type, target_object, goal}.
    #[arg(long, value_name = "FILE")]
    pub plan: Option<PathBuf>,
    /// Start a take of this name at once (before the sources start).
    #[arg(long, value_name = "NAME")]
    pub take: Option<String>,
    /// Recorder flush + fsync interval, ms: bounds what a crash can lose [default: 50].
    #[arg(long, value_name = "MS")]
    pub flush_ms: Option<u64>,
    /// Exit (stopping the take) once every source has ended, e.g. after a file or a replay.
    #[arg(long)]
    pub exit_when_sources_end: bool,
}

/// Flags of `lingo capture replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The take to replay (takes/<take-id>).
    pub take: PathBuf,
    /// Replay speed: 1 (as recorded), a factor N (2 = twice as fast), or max.
    #[arg(long, default_value = "1", value_name = "1|N|max")]
    pub speed: String,
    /// Directory for the new take [default: the directory holding TAKE].
    #[arg(long, value_name = "TAKES_DIR")]
    pub out: Option<PathBuf>,
    /// Address of the control server for live consoles.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:0")]
    pub bind: std::net::SocketAddr,
}

/// Runs a capture subcommand.
pub fn run(cmd: CaptureCommand) -> anyhow::Result<()> {
    match cmd {
        CaptureCommand::Serve(args) => serve(args),
        CaptureCommand::Repair { take, json } => repair(&take, json),
        CaptureCommand::Replay(args) => replay(args),
        CaptureCommand::Validate { take, json } => validate(&take, json),
        CaptureCommand::Calibrate(args) => calibrate(&args),
        CaptureCommand::Import(args) => import(&args),
    }
}

/// The layout name a take records for `--layout` (a shipped name or a layout JSON file).
fn layout_name(arg: &str) -> anyhow::Result<String> {
    let layout = lingo_body::markers::MarkerLayout::from_arg(arg)
        .with_context(|| format!("--layout {arg}"))?;
    Ok(layout.name)
}

fn import(args: &ImportArgs) -> anyhow::Result<()> {
    use lingo_capture::c3d::axes::Axis;
    use lingo_capture::import::{ImportOptions, import_take};
    let up = match args.up.as_deref() {
        None => None,
        Some(s) => match Axis::parse(s) {
            Some(a) if a.index != 0 => Some(a),
            _ => anyhow::bail!("--up {s}: expected y or z (optionally signed, e.g. -y)"),
        },
    };
    if args.scene.trim().is_empty() {
        anyhow::bail!("--scene: expected a scene id");
    }
    let opts = ImportOptions {
        scene_id: args.scene.clone(),
        marker_layout: layout_name(&args.layout)?,
        actor_id: args.actor.clone(),
        up,
    };
    let take = import_take(&args.file, &args.out, &opts)?;
    println!(
        "imported {}: {} frames of {} markers, {} events; file frame {} ({})",
        args.file.display(),
        take.frames,
        take.markers,
        take.events,
        take.origin.frame,
        take.origin.units
    );
    println!("take {}", take.dir.display());
    Ok(())
}

fn calibrate(args: &CalibrateArgs) -> anyhow::Result<()> {
    use lingo_capture::calibrate::{Calibrator, CalibratorConfig, pairs_from_take};
    let reader = TakeReader::open(&args.take)
        .with_context(|| format!("opening take {}", args.take.display()))?;
    let interval_ns = i64::try_from(args.interval_ms.saturating_mul(1_000_000)).unwrap_or(i64::MAX);
    let (pairs, segment) = pairs_from_take(&reader, args.segment.as_deref(), interval_ns)?;
    if !args.json {
        println!("take {}: {} pose pairs of segment {segment}", args.take.display(), pairs.len());
    }
    let mut cal = Calibrator::new(CalibratorConfig {
        window_pairs: if args.every == 0 { usize::MAX } else { args.window.max(1) },
        min_interval_ns: interval_ns,
        every_pairs: if args.every == 0 { usize::MAX } else { args.every },
        ..CalibratorConfig::default()
    });
    let show = |est: &lingo_capture::calibrate::CalibrationEstimate| -> anyhow::Result<()> {
        if args.json {
            println!("{}", serde_json::to_string(est)?);
        } else {
            let t = est.stage_to_vicon_translation_m;
            let o = est.body_in_headset_translation_m;
            println!(
                "  at {:.2} s: stage->vicon t [{:.4}, {:.4}, {:.4}] m q {:?}; body in headset \
                 t [{:.4}, {:.4}, {:.4}] m; rms {:.2} mm {:.3} deg; {}/{} inliers",
                est.host_ns as f64 * 1e-9,
                t[0],
                t[1],
                t[2],
                est.stage_to_vicon_rotation_xyzw.map(|c| (c * 1e4).round() / 1e4),
                o[0],
                o[1],
                o[2],
                est.rms_position_m * 1e3,
                est.rms_angle_deg,
                est.inliers,
                est.pairs
            );
        }
        Ok(())
    };
    for pair in pairs {
        if let Some(result) = cal.push(pair) {
            match result {
                Ok(est) => show(&est)?,
                Err(e) => eprintln!("  estimate skipped: {e}"),
            }
        }
    }
    let last =
        cal.estimate().with_context(|| format!("calibrating take {}", args.take.display()))?;
    if !args.json {
        println!("final:");
    }
    show(&last)?;
    if args.write {
        write_calibration(args, reader.manifest(), &last)?;
    }
    Ok(())
}

/// `--write`: the estimate into the take's manifest, refused for a take with no stop time
/// unless forced.
fn write_calibration(
    args: &CalibrateArgs,
    manifest: &lingo_schemas::TakeManifest,
    estimate: &lingo_capture::calibrate::CalibrationEstimate,
) -> anyhow::Result<()> {
    if manifest.stop_unix_ns.is_none() && !args.force {
        anyhow::bail!(
            "take {} has no stop time: it is still being recorded (its recorder would overwrite \
             take.json at the stop) or it crashed; pass --force to write it anyway",
            args.take.display()
        );
    }
    let now = lingo_capture::session::unix_now_ns();
    let written = lingo_capture::calibrate::write_calibration(&args.take, estimate, now)
        .with_context(|| format!("writing the calibration into {}", args.take.display()))?;
    eprintln!(
        "wrote the calibration (rms {:.2} mm) into {}/take.json",
        written.rms_residual_m * 1e3,
        args.take.display()
    );
    Ok(())
}

fn serve_config(args: ServeArgs) -> anyhow::Result<DaemonConfig> {
    let mut cfg = match &args.config {
        Some(path) => DaemonConfig::load(path)?,
        None => DaemonConfig::default(),
    };
    if let Some(v) = args.bind {
        cfg.bind = v;
    }
    if let Some(v) = args.takes {
        cfg.takes_dir = v;
    }
    if let Some(v) = args.token_dir {
        cfg.token_dir = Some(v);
    }
    if let Some(v) = args.markers {
        cfg.markers = v;
    }
    if let Some(v) = args.synthetic_markers {
        cfg.synthetic_markers = v;
    }
    if let Some(v) = args.synthetic_seconds {
        cfg.synthetic_seconds = Some(v);
    }
    if let Some(v) = args.headset {
        cfg.headset = v;
    }
    if let Some(v) = args.replay_speed {
        cfg.replay_speed = v;
    }
    if let Some(v) = args.scene {
        cfg.scene_id = v;
    }
    if let Some(v) = args.plan {
        cfg.planner = Some(v);
    }
    if let Some(v) = args.take {
        cfg.auto_take = Some(v);
    }
    if let Some(v) = args.flush_ms {
        cfg.recorder.flush_interval_ms = v;
    }
    cfg.exit_when_sources_end |= args.exit_when_sources_end;
    Ok(cfg)
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        () = term => {}
    }
}

fn run_config(cfg: DaemonConfig) -> anyhow::Result<DaemonReport> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let report = rt.block_on(run_daemon(cfg, shutdown_signal()))?;
    // stdout may be a pipe whose reader has gone (`serve | head -2`): the takes are safe on
    // disk whatever happens to this line, so a failed write is not an error
    let mut out = std::io::stdout().lock();
    for t in &report.takes {
        let _ = writeln!(out, "recorded {} {}", t.take_id, t.dir.display());
    }
    Ok(report)
}

fn serve(args: ServeArgs) -> anyhow::Result<()> {
    run_config(serve_config(args)?).map(|_| ())
}

fn repair(take: &Path, json: bool) -> anyhow::Result<()> {
    let report = repair_take(take)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    for s in &report.segments {
        match &s.reason {
            Some(reason) => println!(
                "{}: cut {} bytes and {} damaged batches ({} rows), kept {} whole batches ({} bytes): {reason}; cut bytes in {}",
                s.file,
                s.bytes_cut,
                s.batches_cut,
                s.rows_cut,
                s.batches_kept,
                s.bytes_kept,
                s.cut_file.as_deref().unwrap_or("-"),
            ),
            None => {
                println!("{}: whole ({} batches, {} bytes)", s.file, s.batches_kept, s.bytes_kept)
            }
        }
    }
    if report.was_clean() {
        println!("{}: nothing to repair", report.dir);
    } else {
        println!("{}: cut {} bytes in all", report.dir, report.bytes_cut());
        match &report.manifest_note {
            Some(note) => println!("  {note}"),
            None => println!("  take.json updated: row counts and the cuts (`repairs`)"),
        }
    }
    Ok(())
}

fn validate(take: &Path, json: bool) -> anyhow::Result<()> {
    let report = validate_take(take)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("take {} (stopped cleanly: {})", report.take_id, report.stopped_cleanly);
        for s in &report.streams {
            println!(
                "  {:?}: {} rows in {} segments{}",
                s.stream,
                s.rows,
                s.segments,
                s.schema_error.as_ref().map(|e| format!(", schema error: {e}")).unwrap_or_default()
            );
        }
        if let Some((a, b)) = report.frame_range {
            println!("  frames {a}..={b}");
        }
        for g in &report.frame_gaps {
            println!(
                "  gap in {}: frames {}..={} ({} missing, explained by a gap event: {})",
                g.source, g.first_missing, g.last_missing, g.count, g.explained
            );
        }
        if !report.events_out_of_order.is_empty() {
            println!("  events out of order at rows {:?}", report.events_out_of_order);
        }
        for (file, manifest, found) in &report.manifest_mismatches {
            println!("  {file}: manifest says {manifest} rows, file holds {found}");
        }
        for file in &report.missing_segments {
            println!("  {file}: listed in take.json but missing from the take directory");
        }
        if report.frame_range.is_some() && report.visible_markers == 0 {
            println!("  no visible marker: every marker of every frame is occluded");
        }
        println!("  checksums: {}", report.checksums);
        for d in &report.damaged_batches {
            let what = d.batch.map_or("the schema message".to_string(), |k| format!("batch {k}"));
            println!(
                "  {}: {what} (bytes {}..{}, {} rows) is DAMAGED: its bytes differ from their checksum",
                d.file, d.start, d.end, d.rows
            );
        }
        for (file, k) in &report.unchecked_batches {
            println!("  {file}: batch {k} has no checksum (a crash before its log line)");
        }
        if let Some(f) = &report.recorder_failure {
            println!(
                "  RECORDER FAILED at host {} ns: {}; durable only up to host {} ns",
                f.failed_host_ns, f.error, f.last_durable_host_ns
            );
        }
        for r in &report.repairs {
            println!(
                "  repaired {}: cut {} bytes from byte {} ({} batches, {} rows): {}",
                r.file, r.bytes, r.offset, r.batches_cut, r.rows_cut, r.reason
            );
        }
        println!("{}", if report.ok { "ok" } else { "NOT ok" });
    }
    if !report.ok {
        anyhow::bail!("take {} failed validation", take.display());
    }
    Ok(())
}

fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    parse_speed(&args.speed)?;
    let reader = TakeReader::open(&args.take)?;
    let original = reader.manifest().take_id.clone();
    let has_headset = !reader.headset_samples()?.is_empty();
    let take = args.take.display().to_string();
    // In a private (0700) directory of its own, not at a path others can predict.
    let token_dir = tempfile::Builder::new()
        .prefix("lingo-replay-")
        .tempdir()
        .context("creating a private directory for the replay's tokens")?;
    let tokens = token_dir.path().join("tokens");
    let out = match args.out {
        Some(o) => o,
        None => args
            .take
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let cfg = DaemonConfig {
        bind: args.bind,
        // Beside, not over, the tokens of a daemon serving the same takes directory.
        token_dir: Some(tokens),
        takes_dir: out,
        markers: format!("replay:{take}"),
        headset: if has_headset { format!("replay:{take}") } else { "none".into() },
        replay_speed: args.speed,
        scene_id: reader.manifest().scene_id.clone(),
        actor_id: reader.manifest().actor.id.clone(),
        marker_layout: reader.manifest().marker_layout.clone(),
        auto_take: Some(format!("replay-{original}")),
        exit_when_sources_end: true,
        ..DaemonConfig::default()
    };
    drop(reader);
    let result = run_config(cfg);
    drop(token_dir);
    result.map(|_| ())
}
