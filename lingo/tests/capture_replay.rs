//! `lingo capture serve` with an automatic take, stopped by SIGTERM, then `validate`, and
//! `replay --speed max` of that take into a new take that holds the same frames and samples;
//! a truncated segment makes replay fail with the file and byte offset.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use lingo_capture::take::TakeReader;

fn lingo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lingo"))
}

#[test]
fn capture_serve_sigterm_validate_and_replay_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let mut child = lingo()
        .args(["capture", "serve", "--take", "round trip", "--takes"])
        .arg(&takes)
        .args(["--markers", "synthetic:240", "--headset", "synthetic"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut take_dir = None;
    for line in lines.by_ref() {
        let line = line.unwrap();
        if let Some(rest) = line.strip_prefix("take ") {
            let (_, path) = rest.split_once(' ').unwrap();
            take_dir = Some(PathBuf::from(path));
            break;
        }
    }
    let take_dir = take_dir.expect("serve printed no take line");
    // Let some frames reach the disk (bounded wait on the file, not on the clock).
    let markers = take_dir.join("markers-000.arrows");
    for _ in 0..400 {
        if std::fs::metadata(&markers).map(|m| m.len()).unwrap_or(0) > 200_000 {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let term = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(term.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "serve did not exit cleanly on SIGTERM: {status}");
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(rest.iter().any(|l| l.starts_with("recorded ")), "{rest:?}");

    let original = TakeReader::open(&take_dir).unwrap();
    assert!(original.manifest().stop_unix_ns.is_some(), "SIGTERM stops the take cleanly");
    let frames = original.vicon_frames().unwrap();
    let samples = original.headset_samples().unwrap();
    assert!(!frames.is_empty() && !samples.is_empty());

    let out = lingo().args(["capture", "validate", "--json"]).arg(&take_dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["ok"], true);
    assert_eq!(
        report["frame_range"][1].as_u64().unwrap() - report["frame_range"][0].as_u64().unwrap() + 1,
        frames.len() as u64
    );

    let out =
        lingo().args(["capture", "replay", "--speed", "max"]).arg(&take_dir).output().unwrap();
    assert!(out.status.success(), "replay failed: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    let recorded = stdout.lines().find_map(|l| l.strip_prefix("recorded ")).unwrap();
    let (new_id, new_dir) = recorded.split_once(' ').unwrap();
    let original_id = &original.manifest().take_id;
    assert!(new_id.ends_with(&format!("replay-{original_id}")), "{new_id}");
    let replayed = TakeReader::open(new_dir).unwrap();
    let numbers =
        |f: &[lingo_schemas::ViconFrame]| f.iter().map(|x| x.frame_number).collect::<Vec<_>>();
    assert_eq!(numbers(&replayed.vicon_frames().unwrap()), numbers(&frames));
    let xr =
        |s: &[lingo_schemas::HeadsetSample]| s.iter().map(|x| x.xr_time_ns).collect::<Vec<_>>();
    assert_eq!(xr(&replayed.headset_samples().unwrap()), xr(&samples));

    // A truncated segment: replay refuses, naming the file and the byte offset.
    let len = std::fs::metadata(&markers).unwrap().len();
    let file = std::fs::OpenOptions::new().write(true).open(&markers).unwrap();
    file.set_len(len - 100).unwrap();
    drop(file);
    let out =
        lingo().args(["capture", "replay", "--speed", "max"]).arg(&take_dir).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("markers-000.arrows") && err.contains("at byte"), "{err}");
}

#[test]
fn serve_exits_cleanly_when_its_stdout_reader_has_gone() {
    // issue 15 item 14: `lingo capture serve ... | head -2` panicked on exit (status 101)
    let dir = tempfile::tempdir().unwrap();
    let mut child = lingo()
        .args(["capture", "serve", "--take", "pipe", "--takes"])
        .arg(dir.path().join("takes"))
        .args(["--markers", "synthetic:240", "--headset", "none"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        // read two lines, like `head -2`, then close the pipe
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let _ = lines.next();
        let _ = lines.next();
    }
    std::thread::sleep(Duration::from_millis(300));
    let term = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(term.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success(), "status {} with stdout closed: {err}", out.status);
}

/// Runs `lingo capture serve` with `args`, waiting at most 30 s; a daemon still running then
/// is killed and reported as `None`.
fn serve_bounded(args: &[&std::ffi::OsStr]) -> Option<std::process::Output> {
    let mut child = lingo()
        .args(["capture", "serve"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for _ in 0..300 {
        if child.try_wait().unwrap().is_some() {
            return Some(child.wait_with_output().unwrap());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    child.kill().unwrap();
    let _ = child.wait();
    None
}

// issue 15 item 15: a forgotten --markers recorded synthetic markers into the real takes
// directory; the source must be given, and the error names the choices
#[test]
fn capture_serve_refuses_to_start_without_a_marker_source() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let config = dir.path().join("serve.toml");
    std::fs::write(&config, "headset = \"none\"\n").unwrap();
    let flag_runs: [Vec<&std::ffi::OsStr>; 2] = [
        vec!["--take".as_ref(), "oops".as_ref(), "--takes".as_ref(), takes.as_os_str()],
        vec!["--config".as_ref(), config.as_os_str(), "--takes".as_ref(), takes.as_os_str()],
    ];
    for args in &flag_runs {
        let out = serve_bounded(args).expect("serve without --markers kept running");
        assert!(!out.status.success(), "serve without --markers must fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--markers"), "{err}");
        for choice in ["sim", "synthetic:HZ", "csm:F", "c3d:F", "replay:TAKE", "vicon:HOST"] {
            assert!(err.contains(choice), "the error names {choice}: {err}");
        }
        let takes_made = std::fs::read_dir(&takes)
            .map(|d| d.flatten().filter(|e| e.path().is_dir()).count())
            .unwrap_or(0);
        assert_eq!(takes_made, 0, "no take may be recorded");
    }
}
