//! `lingo corpus`: a simulated training corpus across many rooms.
//!
//! The rooms are the built-in rooms plus K rooms composed from the Sweet Home 3D catalogue
//! with seeded random furniture (`lingo_planner::rooms`, walkable ones only). In each room
//! the simulated actor performs seeded planner plans, recorded as takes by the capture
//! daemon (the real recorder and control server, unpaced); the takes are then
//! post-processed into `DIR/store`, with the composed rooms' scenes, so that training and
//! `lingo eval` find them. The same seed gives the same store bytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use lingo_planner::rng::SplitMix64;
use lingo_scene::furniture::{Catalog, DEFAULT_LIBRARY};

/// Arguments of `lingo corpus`.
#[derive(Debug, Clone, clap::Args)]
pub struct CorpusArgs {
    /// Output directory: `rooms/` (the composed rooms), `takes/` (the recorded takes) and
    /// `store/` (the post-processed store).
    #[arg(long)]
    pub out: PathBuf,
    /// Composed rooms besides the built-in ones (0: the built-in rooms only).
    #[arg(long, default_value_t = 8)]
    pub rooms: usize,
    /// Minutes of motion in all, split evenly over the rooms.
    #[arg(long, default_value_t = 60.0)]
    pub minutes: f64,
    /// Seed of the rooms, the plans and the simulated streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Parallel post-processing jobs (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Longest take, minutes (a room's share is cut into equal takes no longer than this).
    #[arg(long, default_value_t = 2.0)]
    pub take_minutes: f64,
    /// The Sweet Home 3D furniture library the rooms are composed from.
    #[arg(long, default_value = DEFAULT_LIBRARY)]
    pub catalog: PathBuf,
}

/// Draws per composed room before it gives up on a walkable layout.
const ROOM_TRIES: usize = 60;

/// One room of the corpus: its scene id and what the daemon's `sim:` source is given.
#[derive(Debug, Clone)]
pub struct CorpusRoom {
    /// Scene id (the spec's `scene`).
    pub id: String,
    /// A built-in name or the composed GLB's path.
    pub source: String,
    /// Draws the composed room took (0: built in).
    pub draws: usize,
}

/// One take to record: its room, length, seed and name.
#[derive(Debug, Clone)]
struct TakeJob {
    room: usize,
    seconds: f64,
    seed: u64,
    name: String,
}

/// What a corpus run made, with its timings.
#[derive(Debug, Clone)]
pub struct CorpusReport {
    /// The rooms.
    pub rooms: Vec<CorpusRoom>,
    /// Takes recorded.
    pub takes: usize,
    /// Seconds of motion recorded (the simulated performance).
    pub motion_s: f64,
    /// Wall seconds composing the rooms.
    pub rooms_s: f64,
    /// Wall seconds recording.
    pub record_s: f64,
    /// Wall seconds post-processing.
    pub postprocess_s: f64,
    /// The store.
    pub store: PathBuf,
}

/// Runs `lingo corpus` and prints the summary.
pub fn run(args: &CorpusArgs) -> Result<()> {
    let report = build(args, true)?;
    print!("{}", summary(&report)?);
    Ok(())
}

/// Makes the corpus: rooms, takes, store; `progress` shows bars on a terminal.
pub fn build(args: &CorpusArgs, progress: bool) -> Result<CorpusReport> {
    anyhow::ensure!(
        args.minutes.is_finite() && args.minutes > 0.0,
        "--minutes must be positive, not {}",
        args.minutes
    );
    anyhow::ensure!(
        args.take_minutes.is_finite() && args.take_minutes > 0.0,
        "--take-minutes must be positive, not {}",
        args.take_minutes
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let t = Instant::now();
    let rooms = make_rooms(args)?;
    let rooms_s = t.elapsed().as_secs_f64();
    let jobs = take_jobs(&rooms, args);
    let takes_dir = args.out.join("takes");
    let t = Instant::now();
    record_all(&rooms, &jobs, &takes_dir, progress)?;
    let record_s = t.elapsed().as_secs_f64();
    let store = args.out.join("store");
    let t = Instant::now();
    postprocess(args, &takes_dir, &store, progress)?;
    write_room_scenes(&rooms, &args.out.join("rooms"), &store)?;
    let postprocess_s = t.elapsed().as_secs_f64();
    Ok(CorpusReport {
        rooms,
        takes: jobs.len(),
        motion_s: jobs.iter().map(|j| j.seconds).sum(),
        rooms_s,
        record_s,
        postprocess_s,
        store,
    })
}

/// A seed for item `k` of stream `salt` of the corpus seed (independent streams per room
/// and take).
fn derive_seed(seed: u64, salt: u64, k: u64) -> u64 {
    let mut r = SplitMix64(seed ^ salt.wrapping_mul(0xA24B_AED4_963E_E407));
    for _ in 0..=k % 4 {
        r.next_u64();
    }
    r.next_u64() ^ k.wrapping_mul(0x9FB2_1C65_1E98_DF25)
}

/// The built-in rooms, then `args.rooms` composed ones written under `OUT/rooms/`.
fn make_rooms(args: &CorpusArgs) -> Result<Vec<CorpusRoom>> {
    let mut rooms: Vec<CorpusRoom> = lingo_scene::builtin::names()
        .iter()
        .map(|n| CorpusRoom { id: (*n).to_string(), source: (*n).to_string(), draws: 0 })
        .collect();
    if args.rooms == 0 {
        return Ok(rooms);
    }
    let catalog = open_catalog(&args.catalog)?;
    let dir = args.out.join("rooms");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for k in 0..args.rooms {
        let id = format!("sim_s{}_r{k:02}", args.seed);
        let seed = derive_seed(args.seed, 1, k as u64);
        let room = lingo_planner::rooms::random_room(&catalog, &id, seed, ROOM_TRIES)
            .with_context(|| format!("composing room {} of {}", k + 1, args.rooms))?;
        let glb = dir.join(format!("{id}.glb"));
        lingo_scene::compose::write_room(&glb, &room.meshes, &room.spec)
            .with_context(|| format!("writing {}", glb.display()))?;
        let layout = dir.join(format!("{id}.layout.json"));
        std::fs::write(&layout, serde_json::to_string_pretty(&room.layout)? + "\n")
            .with_context(|| format!("writing {}", layout.display()))?;
        rooms.push(CorpusRoom { id, source: glb.display().to_string(), draws: room.draws });
    }
    Ok(rooms)
}

/// Opens the furniture library, saying which package holds it when it is missing.
fn open_catalog(path: &Path) -> Result<Catalog> {
    if !path.exists() {
        anyhow::bail!(
            "the furniture library {} is missing: the composed rooms need Debian's \
             sweethome3d-furniture (apt-get install sweethome3d-furniture), or pass --catalog \
             FILE.sh3f, or --rooms 0 for the built-in rooms only",
            path.display()
        );
    }
    Catalog::open(path).with_context(|| format!("opening the furniture library {}", path.display()))
}

/// The takes: each room's share of the minutes, cut into equal takes of at most
/// `--take-minutes`, each with its own seed.
fn take_jobs(rooms: &[CorpusRoom], args: &CorpusArgs) -> Vec<TakeJob> {
    let per_room = args.minutes * 60.0 / rooms.len() as f64;
    let count = (per_room / (args.take_minutes * 60.0)).ceil().max(1.0) as usize;
    let seconds = per_room / count as f64;
    let mut jobs = Vec::new();
    for (r, room) in rooms.iter().enumerate() {
        for t in 0..count {
            let k = (r * count + t) as u64;
            jobs.push(TakeJob {
                room: r,
                seconds,
                seed: derive_seed(args.seed, 2, k),
                name: format!("{}-t{t:02}", room.id),
            });
        }
    }
    jobs
}

/// Records every take in turn through the capture daemon, with bars over rooms and takes.
fn record_all(
    rooms: &[CorpusRoom],
    jobs: &[TakeJob],
    takes_dir: &Path,
    progress: bool,
) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let bars = indicatif::MultiProgress::new();
    if !progress {
        bars.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let room_bar = bars.add(bar(rooms.len(), "rooms"));
    let take_bar = bars.add(bar(jobs.len(), "takes"));
    let mut last_room = None;
    for job in jobs {
        if last_room != Some(job.room) {
            if last_room.is_some() {
                room_bar.inc(1);
            }
            last_room = Some(job.room);
            room_bar.set_message(rooms[job.room].id.clone());
        }
        take_bar.set_message(job.name.clone());
        let room = &rooms[job.room];
        runtime
            .block_on(record_take(room, job, takes_dir))
            .with_context(|| format!("recording take {} in room '{}'", job.name, room.id))?;
        take_bar.inc(1);
    }
    room_bar.inc(u64::from(last_room.is_some()));
    room_bar.finish_and_clear();
    take_bar.finish_and_clear();
    Ok(())
}

fn bar(len: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(len as u64);
    let template = format!("{{bar:30}} {{pos}}/{{len}} {what} {{elapsed}} {{msg}}");
    if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
        b.set_style(style);
    }
    b
}

/// Records one take: the daemon on the simulated actor in the room, unpaced, one automatic
/// take that ends with the streams, the actor's own controller advancing the instructions.
async fn record_take(room: &CorpusRoom, job: &TakeJob, takes_dir: &Path) -> Result<PathBuf> {
    let cfg = lingo_capture::daemon::DaemonConfig {
        takes_dir: takes_dir.to_path_buf(),
        markers: format!("sim:{}", room.source),
        headset: "sim".into(),
        synthetic_seconds: Some(job.seconds),
        replay_speed: "max".into(),
        sim_seed: job.seed,
        auto_take: Some(job.name.clone()),
        exit_when_sources_end: true,
        sim_auto_advance: true,
        // Dated 1970-01-01, not today: the same seed names its takes alike on every run.
        take_id_unix_ns: Some(0),
        ..Default::default()
    };
    let daemon = lingo_capture::daemon::Daemon::start(cfg).await?;
    let report = daemon.run(std::future::pending::<()>()).await?;
    report
        .takes
        .last()
        .map(|t| t.dir.clone())
        .context("the capture daemon finished without recording a take")
}

/// Post-processes the takes into the store.
fn postprocess(args: &CorpusArgs, takes: &Path, store: &Path, progress: bool) -> Result<()> {
    let jobs =
        args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pp = crate::postprocess_cmd::PostprocessArgs {
        takes: takes.to_path_buf(),
        out: store.to_path_buf(),
        jobs: jobs.max(1),
        shard: "0/1".into(),
        body_model: None,
        // Beside the store, not in it: the report holds timings, the store only the data.
        report: Some(args.out.join("postprocess-report.json")),
        variants: 4,
        chat: false,
        no_mirror: false,
        layout: None,
        sheets: false,
    };
    let report = crate::postprocess_cmd::process(&pp, progress)?;
    for take in report.takes.iter().filter(|t| t.error.is_some()) {
        eprintln!("postprocess: {}: {}", take.take_id, take.error.as_deref().unwrap_or(""));
    }
    anyhow::ensure!(report.failed == 0, "{} takes failed to post-process", report.failed);
    Ok(())
}

/// Copies each composed room's spec and GLB into the store's `scenes/<id>/` (the built-in
/// rooms are written by post-processing).
fn write_room_scenes(rooms: &[CorpusRoom], rooms_dir: &Path, store: &Path) -> Result<()> {
    let paths = lingo_postprocess::store::StorePaths::new(store);
    for room in rooms.iter().filter(|r| r.draws > 0) {
        let glb_path = rooms_dir.join(format!("{}.glb", room.id));
        let glb =
            std::fs::read(&glb_path).with_context(|| format!("reading {}", glb_path.display()))?;
        let spec_path = lingo_scene::compose::spec_path_for(&glb_path);
        let spec: lingo_scene::InteractionSpec = serde_json::from_str(
            &std::fs::read_to_string(&spec_path)
                .with_context(|| format!("reading {}", spec_path.display()))?,
        )
        .with_context(|| format!("parsing {}", spec_path.display()))?;
        lingo_postprocess::store::write_scene(&paths, &room.id, &spec, &glb)
            .with_context(|| format!("writing scene '{}' into the store", room.id))?;
    }
    Ok(())
}

/// The summary table: minutes per motion type and per room, from the store's clips, and the
/// timings.
pub fn summary(report: &CorpusReport) -> Result<String> {
    use std::fmt::Write as _;
    let store = lingo_postprocess::reader::Store::open(&report.store)
        .with_context(|| format!("opening the store {}", report.store.display()))?;
    let fps = store.manifest().fps.max(1e-9);
    let clips = store.clips().context("reading the store's clips")?;
    let mut by_type: BTreeMap<&str, f64> = BTreeMap::new();
    let mut by_room: BTreeMap<&str, f64> = BTreeMap::new();
    for c in clips.iter().filter(|c| !c.mirrored) {
        let min = f64::from(c.end_frame.saturating_sub(c.start_frame)) / fps / 60.0;
        *by_type.entry(c.motion_type.as_str()).or_default() += min;
        *by_room.entry(c.scene_id.as_str()).or_default() += min;
    }
    let mut s = String::new();
    writeln!(s, "\n{:<28} {:>9}", "motion type", "minutes")?;
    for (t, m) in &by_type {
        writeln!(s, "{t:<28} {m:>9.2}")?;
    }
    writeln!(s, "\n{:<28} {:>9} {:>6}", "room", "minutes", "draws")?;
    for room in &report.rooms {
        let m = by_room.get(room.id.as_str()).copied().unwrap_or(0.0);
        writeln!(s, "{:<28} {m:>9.2} {:>6}", room.id, room.draws)?;
    }
    let stats = &store.manifest().stats;
    writeln!(
        s,
        "\n{} rooms, {} takes, {:.1} min of motion ({} store takes, {:.1} min at {fps} fps) in {}",
        report.rooms.len(),
        report.takes,
        report.motion_s / 60.0,
        stats.takes,
        stats.hours * 60.0,
        report.store.display()
    )?;
    writeln!(
        s,
        "wall time: rooms {:.1} s, recording {:.1} s, post-processing {:.1} s",
        report.rooms_s, report.record_s, report.postprocess_s
    )?;
    Ok(s)
}
