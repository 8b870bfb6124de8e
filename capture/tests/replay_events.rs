//! A replayed take keeps the original's instructions at the frames they were given at, and two
//! replays of a take at one speed differ only by their start: the daemon records a simulated
//! session with instruction advances, then replays it twice.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use lingo_capture::daemon::{Daemon, DaemonConfig};
use lingo_capture::take::TakeReader;
use lingo_schemas::EventKind;

async fn record(cfg: DaemonConfig) -> PathBuf {
    let daemon = Daemon::start(cfg).await.unwrap();
    let report = daemon.run(std::future::pending::<()>()).await.unwrap();
    report.takes.last().unwrap().dir.clone()
}

/// `(frame index, text)` of each instruction advance: the frame whose capture time it carries.
fn advances(take: &Path) -> Vec<(usize, String)> {
    let r = TakeReader::open(take).unwrap();
    let capture: Vec<i64> = r.vicon_frames().unwrap().iter().map(|f| f.est_capture_ns).collect();
    r.events()
        .unwrap()
        .into_iter()
        .filter_map(|e| match e.kind {
            EventKind::InstructionAdvanced(i) => {
                Some((capture.partition_point(|&c| c < e.host_ns), i.text))
            }
            _ => None,
        })
        .collect()
}

/// Every marker and headset host stamp of a take.
fn stamps(take: &Path) -> Vec<i64> {
    let r = TakeReader::open(take).unwrap();
    let mut v: Vec<i64> = r.vicon_frames().unwrap().iter().map(|f| f.host_receive_ns).collect();
    v.extend(r.headset_samples().unwrap().iter().map(|s| s.host_receive_ns));
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_keeps_the_instructions_and_two_replays_differ_by_their_start() {
    let dir = tempfile::tempdir().unwrap();
    let original = record(DaemonConfig {
        takes_dir: dir.path().join("takes"),
        markers: "sim:living_room".into(),
        headset: "sim".into(),
        synthetic_seconds: Some(6.0),
        replay_speed: "max".into(),
        sim_seed: 7,
        auto_take: Some("sim".into()),
        exit_when_sources_end: true,
        sim_auto_advance: true,
        ..DaemonConfig::default()
    })
    .await;
    let want = advances(&original);
    assert!(want.len() >= 2, "the simulated session advanced {} instructions", want.len());

    let mut replays = Vec::new();
    for k in 0..2 {
        let spec = format!("replay:{}", original.display());
        replays.push(
            record(DaemonConfig {
                takes_dir: dir.path().join(format!("replays-{k}")),
                markers: spec.clone(),
                headset: spec,
                replay_speed: "1".into(),
                auto_take: Some("replay".into()),
                exit_when_sources_end: true,
                ..DaemonConfig::default()
            })
            .await,
        );
    }
    for take in &replays {
        assert_eq!(advances(take), want, "{}: the instructions at their frames", take.display());
        let v = lingo_capture::validate::validate_take(take).unwrap();
        assert!(v.ok, "{v:?}");
    }
    let (a, b) = (stamps(&replays[0]), stamps(&replays[1]));
    assert_eq!(a.len(), b.len());
    let shift = b[0] - a[0];
    let off = a.iter().zip(&b).filter(|(x, y)| *y - *x != shift).count();
    assert_eq!(off, 0, "{off} of {} stamps are not shifted by the start", a.len());
}
