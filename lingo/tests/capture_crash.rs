//! Acceptance 2 (crash): `lingo capture serve` runs as a child process, records a take with the
//! synthetic 240 Hz marker source, and is killed with SIGKILL. After `lingo capture repair` the
//! take opens, its frames are consecutive, and the frames lost (the source's last frame as the
//! last status reported it, minus the last frame recorded) are at most one flush interval's
//! worth, plus a few frames of slack for the status's transit.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap; helpers outside #[test] fns need this

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use lingo_capture::control::Tokens;
use lingo_capture::take::TakeReader;
use lingo_schemas::{ClientBody, ClientMessage, ServerMessage};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

const RATE_HZ: f64 = 240.0;
const FLUSH_MS: u64 = 50;

/// Slack for what the test cannot see: the status it read last was made a few ms before the
/// kill (its transit), and the final fsync may still be running. 3 frames = 12.5 ms at 240 Hz.
const SLACK_FRAMES: u64 = 3;

/// Frames the kill may lose: one flush interval's worth (written at most every `FLUSH_MS`,
/// so the frames since the last fsync), plus [`SLACK_FRAMES`].
fn loss_bound() -> u64 {
    (RATE_HZ * FLUSH_MS as f64 / 1000.0).ceil() as u64 + SLACK_FRAMES
}

struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn capture_crash_sigkill_then_repair_loses_at_most_the_flush_window() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let mut child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_lingo"))
            .args(["capture", "serve", "--takes"])
            .arg(&takes)
            .args(["--markers", "synthetic:240", "--headset", "none", "--flush-ms"])
            .arg(FLUSH_MS.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let stdout = child.0.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let (mut addr, mut token_file) = (None, None);
    while addr.is_none() || token_file.is_none() {
        let line = rx.recv_timeout(Duration::from_secs(60)).expect("daemon printed no address");
        if let Some(a) = line.strip_prefix("listening ") {
            addr = Some(a.to_string());
        } else if let Some(t) = line.strip_prefix("tokens ") {
            token_file = Some(std::path::PathBuf::from(t));
        }
    }
    let (addr, token_file) = (addr.unwrap(), token_file.unwrap());
    assert!(addr.starts_with("ws://127.0.0.1:"), "{addr}");
    let tokens = Tokens::read_dir(&token_file).unwrap();

    let mut req = addr.as_str().into_client_request().unwrap();
    req.headers_mut().insert(
        "Authorization",
        HeaderValue::from_str(&format!("Bearer {}", tokens.controller)).unwrap(),
    );
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    let start = ClientMessage::new(1, "crash-test", ClientBody::StartTake { name: "crash".into() });
    ws.send(Message::text(serde_json::to_string(&start).unwrap())).await.unwrap();

    let mut take_id = None;
    let mut statuses_in_take = 0;
    let mut reported_last = None;
    // About 1.5 s of recording: 15 status reports at 10 Hz after the take started.
    for _ in 0..100_000 {
        let msg = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("daemon silent")
            .unwrap()
            .unwrap();
        let Message::Text(text) = msg else { continue };
        match serde_json::from_str::<ServerMessage>(text.as_str()).unwrap() {
            ServerMessage::Ack { id: 1, take_id: t, .. } => take_id = t,
            ServerMessage::Error { message, .. } => panic!("daemon refused: {message}"),
            ServerMessage::Status(s) if s.take.is_some() => {
                let written = s.recorder.as_ref().map_or(0, |r| r.frames_written);
                reported_last = s.sources.iter().find_map(|src| src.last_frame);
                statuses_in_take += 1;
                if statuses_in_take >= 15 && written > 0 {
                    break;
                }
            }
            _ => {}
        }
    }
    // SIGKILL right after the status was read.
    child.0.kill().unwrap();
    child.0.wait().unwrap();
    let take_id = take_id.expect("start_take was not acknowledged");
    let reported_last = reported_last.expect("status never named the last frame");

    let take_dir = takes.join(&take_id);
    let out = Command::new(env!("CARGO_BIN_EXE_lingo"))
        .args(["capture", "repair"])
        .arg(&take_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "repair failed: {}", String::from_utf8_lossy(&out.stderr));

    let reader = TakeReader::open(&take_dir).unwrap();
    let frames = reader.vicon_frames().unwrap();
    assert!(!frames.is_empty());
    for w in frames.windows(2) {
        assert_eq!(w[1].frame_number, w[0].frame_number + 1, "recorded frames not consecutive");
    }
    let recorded_last = u64::from(frames[frames.len() - 1].frame_number);
    let lost = reported_last.saturating_sub(recorded_last);
    eprintln!("crash test: source at {reported_last}, take ends at {recorded_last}, lost {lost}");
    assert!(
        lost <= loss_bound(),
        "lost {lost} frames (source reported {reported_last}, take ends at {recorded_last}); \
         bound {} = {RATE_HZ} Hz x {FLUSH_MS} ms flush + {SLACK_FRAMES} frames of slack",
        loss_bound()
    );
    // A second repair finds nothing to cut.
    let again = Command::new(env!("CARGO_BIN_EXE_lingo"))
        .args(["capture", "repair", "--json"])
        .arg(&take_dir)
        .output()
        .unwrap();
    assert!(again.status.success());
    let report: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    for seg in report["segments"].as_array().unwrap() {
        assert_eq!(seg["bytes_cut"], 0, "{seg}");
    }
}
