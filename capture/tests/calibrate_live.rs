//! Live calibration in the daemon: with `--markers sim --headset sim` (whose headset rigid body
//! is the head itself, expressed in VICON's Z-up frame), the daemon re-estimates the
//! calibration during the take and records each estimate as a `calibration {json}` note. The
//! sim's stage→VICON rotation is the +90° turn about x, and the body's rotation in the headset
//! is its inverse; both must come back within 0.2°. The newest estimate is the take's
//! calibration in take.json.
//!
//! The actor walks with the procedural gait (not a captured cycle, whose clips a machine may
//! lack) and looks around (head yaw and nod of ±20°), so the head's motion, and with it the
//! test, is the same whatever test data is installed.

use lingo_capture::calibrate::estimate_of;
use lingo_capture::daemon::{Daemon, DaemonConfig};
use lingo_capture::sim::SimSettings;
use lingo_capture::take::TakeReader;
use lingo_schemas::ServerMessage;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use tokio::sync::broadcast::error::RecvError;

fn q(v: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[0], v[1], v[2]))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_daemon_records_calibration_estimates_during_a_take() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cfg = DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        markers: "sim:living_room".into(),
        headset: "sim".into(),
        // Real time: the live pairing works on the sources' own capture times.
        replay_speed: "1".into(),
        synthetic_seconds: Some(12.0),
        auto_take: Some("calibration".into()),
        exit_when_sources_end: true,
        sim: SimSettings { look_around_deg: 20.0, captured_gait: false, ..SimSettings::default() },
        ..DaemonConfig::default()
    };
    let daemon = Daemon::start(cfg).await.expect("daemon");
    // what the consoles are sent: the status carries the newest calibration
    let mut messages = daemon.subscribe_messages();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let collector = {
        let seen = seen.clone();
        tokio::spawn(async move {
            loop {
                match messages.recv().await {
                    Ok(ServerMessage::Status(s)) => seen.lock().unwrap().extend(s.calibration),
                    Ok(_) | Err(RecvError::Lagged(_)) => {}
                    Err(RecvError::Closed) => return,
                }
            }
        })
    };
    let report = daemon.run(std::future::pending()).await.expect("run");
    let reader = TakeReader::open(&report.takes[0].dir).expect("take");
    let estimates: Vec<_> = reader
        .events()
        .expect("events")
        .into_iter()
        .filter(|e| e.origin == "calibration")
        .filter_map(|e| estimate_of(&e.kind))
        .collect();
    // 12 s at 20 pairs/s, one estimate per 100 new pairs.
    assert!(!estimates.is_empty(), "no calibration events in the take");
    let m = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    for e in &estimates {
        let xa = (q(e.stage_to_vicon_rotation_xyzw).inverse() * m).angle().to_degrees();
        let ya = (q(e.body_in_headset_rotation_xyzw) * m).angle().to_degrees();
        eprintln!("live estimate: X {xa:.4}°, Y {ya:.4}°, rms {:.2} mm", e.rms_position_m * 1e3);
        assert!(xa < 0.2 && ya < 0.2, "{e:?}");
        assert!(e.rms_position_m < 0.005, "{e:?}");
    }
    // the newest estimate is the take's calibration (issue 18 item 7)
    let newest = estimates.last().expect("an estimate");
    let written = reader.manifest().calibration.clone().expect("take.json holds the calibration");
    assert_eq!(written.rotation_xyzw, newest.stage_to_vicon_rotation_xyzw);
    assert_eq!(written.rms_residual_m, newest.rms_position_m);
    // the sender outlives the run (threads hold it), so the collector is stopped, not awaited
    collector.abort();
    let shown = seen.lock().unwrap().clone();
    let residuals: Vec<f64> = estimates.iter().map(|e| e.rms_position_m).collect();
    assert!(!shown.is_empty(), "no status carried the calibration");
    assert!(shown.iter().all(|c| residuals.contains(&c.rms_residual_m)), "{shown:?}");
}
