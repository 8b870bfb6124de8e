//! `lingo vicon-emu`: a VICON DataStream server emulator (ours, in Rust) that the real SDK
//! connects to, serving a take, a CSM or C3D file or the synthetic stream, with injected
//! occlusions, drops, latency, receive jitter and a disconnect, and optionally timecode.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use lingo_capture::clock::HostClock;
use lingo_capture::emulator::{
    Emulator, EmulatorConfig, Faults, FrameRange, Occlusion, TimecodeConfig,
};
use lingo_capture::source::MarkerSource;
use lingo_capture::source::c3d::C3dMarkerSource;
use lingo_capture::source::csm::CsmMarkerSource;
use lingo_capture::source::replay::{ReplayMarkerSource, ReplaySpeed};
use lingo_capture::source::synthetic::{SyntheticConfig, SyntheticMarkerSource};

/// Arguments of `lingo vicon-emu`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    lingo vicon-emu --from csm:/usr/share/assimp/models/CSM/ThomasFechten.csm --port 8010\n  \
    lingo vicon-emu --from synthetic:53 --rate 2000 --occlude LFHD:100-200 --latency-ms 5\n  \
    lingo vicon-emu --rate 100 --jitter-ms 6 --jitter-seed 7 --timecode pal@10:00:00:00\n  \
    lingo capture serve --markers vicon:localhost:8010   (a build with --features vicon)")]
pub struct ViconEmuArgs {
    /// Frames to serve: take:DIR (a recorded take's markers) | csm:FILE | c3d:FILE |
    /// synthetic[:MARKERS] (53 markers, 2 segments, 3 unlabeled).
    #[arg(long, value_name = "SOURCE", default_value = "synthetic")]
    from: String,
    /// TCP port; 801 is the DataStream default (ports under 1024 need root).
    #[arg(long, default_value_t = 801)]
    port: u16,
    /// Address to listen on: loopback by default, like the daemon; 0.0.0.0 serves the network.
    #[arg(long, default_value = "127.0.0.1")]
    bind: String,
    /// Stream rate, Hz [default: the file's or take's rate; 240 for synthetic].
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Report MARKER (or * for every marker) occluded over SDK frame numbers FIRST-LAST;
    /// repeatable. Example: --occlude LFHD:100-120
    #[arg(long, value_name = "MARKER:FIRST-LAST")]
    occlude: Vec<Occlusion>,
    /// Never send frames FIRST-LAST (clients see the frame numbers jump); repeatable.
    #[arg(long, value_name = "FIRST-LAST")]
    drop: Vec<FrameRange>,
    /// Send every frame this much after its capture time and report it in LatencyInfo, ms.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    latency_ms: f64,
    /// Delay each frame by a further random 0..MS before sending it (seeded, per frame
    /// number; not reported in LatencyInfo): receive jitter for the client's clock fit, ms.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    jitter_ms: f64,
    /// Seed of the --jitter-ms draws.
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    jitter_seed: u64,
    /// Send the first N frames of each connection without subjects or reconstructions, as a
    /// server does before the client's request for them arrives (a client must not record them).
    #[arg(long, value_name = "N", default_value_t = 0)]
    late_request_frames: u32,
    /// Send timecode: STANDARD[@HH:MM:SS:FF] at the first frame, STANDARD one of pal, ntsc,
    /// film, ntsc_film, atsc; each timecode frame holds round(rate / timecode fps) subframes.
    #[arg(long, value_name = "STANDARD[@HH:MM:SS:FF]")]
    timecode: Option<TimecodeConfig>,
    /// Close every client connection once, after N frames (clients reconnect; numbering goes on).
    #[arg(long, value_name = "N")]
    disconnect_after: Option<u64>,
    /// Exit after serving N frames [default: run until interrupted].
    #[arg(long, value_name = "N")]
    frames: Option<u64>,
    /// Play a file or take once instead of looping it.
    #[arg(long)]
    no_loop: bool,
}

fn provider(from: &str, rate: Option<f64>) -> Result<Box<dyn MarkerSource>> {
    let (kind, arg) = from.split_once(':').map_or((from, None), |(k, a)| (k, Some(a)));
    Ok(match (kind, arg) {
        ("take", Some(dir)) if !dir.is_empty() => Box::new(
            ReplayMarkerSource::open(&PathBuf::from(dir), ReplaySpeed::Max)
                .with_context(|| format!("opening take {dir}"))?,
        ),
        ("csm", Some(f)) if !f.is_empty() => Box::new(
            CsmMarkerSource::open_with(&PathBuf::from(f), false)
                .with_context(|| format!("reading {f}"))?,
        ),
        ("c3d", Some(f)) if !f.is_empty() => Box::new(
            C3dMarkerSource::open_with(&PathBuf::from(f), false)
                .with_context(|| format!("reading {f}"))?,
        ),
        ("synthetic", n) => {
            let markers = match n {
                None => 53,
                Some(n) => {
                    n.parse().with_context(|| format!("synthetic:{n}: expected a marker count"))?
                }
            };
            Box::new(SyntheticMarkerSource::new(SyntheticConfig {
                rate_hz: rate.unwrap_or(240.0),
                markers,
                pace: false,
                ..SyntheticConfig::default()
            }))
        }
        _ => bail!("--from {from}: expected take:DIR | csm:FILE | c3d:FILE | synthetic[:MARKERS]"),
    })
}

/// Runs `lingo vicon-emu`.
pub fn run(args: &ViconEmuArgs) -> Result<()> {
    if !(args.latency_ms.is_finite() && args.latency_ms >= 0.0) {
        bail!("--latency-ms {}: expected a non-negative number of milliseconds", args.latency_ms);
    }
    if !(args.jitter_ms.is_finite() && args.jitter_ms >= 0.0) {
        bail!("--jitter-ms {}: expected a non-negative number of milliseconds", args.jitter_ms);
    }
    if let Some(r) = args.rate
        && !(r.is_finite() && r > 0.0)
    {
        bail!("--rate {r}: expected a positive rate in Hz");
    }
    let source = provider(&args.from, args.rate)?;
    let cfg = EmulatorConfig {
        rate_hz: args.rate,
        faults: Faults {
            occlude: args.occlude.clone(),
            drop: args.drop.clone(),
            latency_s: args.latency_ms / 1000.0,
            disconnect_after: args.disconnect_after,
            jitter_s: args.jitter_ms / 1000.0,
            jitter_seed: args.jitter_seed,
            late_request_frames: args.late_request_frames,
        },
        timecode: args.timecode.clone(),
        loop_playback: !args.no_loop,
        max_frames: args.frames,
        ..EmulatorConfig::default()
    };
    let bind = format!("{}:{}", args.bind, args.port);
    let emu = Emulator::start(&bind, source, cfg, HostClock::new())?;
    eprintln!(
        "vicon-emu: DataStream on {} at {} Hz from {} (the stream starts when a client asks for frames)",
        emu.local_addr(),
        emu.rate_hz(),
        args.from
    );
    let started = Instant::now();
    let mut last = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(200));
        let s = emu.stats();
        if last.elapsed() >= Duration::from_secs(5) {
            eprintln!(
                "vicon-emu: {:.0} s, {} frames produced, {} published, {} connections, {} disconnects injected",
                started.elapsed().as_secs_f64(),
                s.produced,
                s.published,
                s.connections,
                s.disconnects
            );
            last = Instant::now();
        }
        if args.frames.is_some_and(|n| s.produced >= n) {
            // Let the last frames drain to the clients.
            std::thread::sleep(Duration::from_millis(200));
            eprintln!("vicon-emu: served {} frames, exiting", s.produced);
            break;
        }
    }
    emu.stop();
    Ok(())
}
