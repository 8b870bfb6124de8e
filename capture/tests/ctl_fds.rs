//! Issue 15 item 1: half-open connections must not exhaust the daemon's descriptors or stop
//! its recording. The daemon runs in a child process (this test binary again, running only
//! [`daemon_child`]) under `prlimit --nofile=64`, so the low limit touches no other test, recording a take whose segments rotate every 0.25 s,
//! while 80 loopback sockets connect and stay silent for 2.5 s and then close. The take must
//! keep recording through every rotation during and after the flood: consecutive frames up to
//! the stop, and many segments. (The backoff that keeps accept errors from flooding the log
//! is checked in `control::limits`.)
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap; helpers outside #[test] fns need this

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use lingo_capture::daemon::{DaemonConfig, run_daemon};
use lingo_capture::take::{Stream, TakeReader};

/// Set in the child's environment: the config file of the daemon it runs.
const CHILD_CONFIG: &str = "LINGO_FD_TEST_CONFIG";

/// In the child only: runs the daemon until SIGTERM, printing what `lingo capture serve`
/// prints. In the parent's own run it returns at once.
#[test]
fn daemon_child() {
    let Some(cfg) = std::env::var_os(CHILD_CONFIG) else { return };
    let cfg = DaemonConfig::load(std::path::Path::new(&cfg)).unwrap();
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let report = rt
        .block_on(run_daemon(cfg, async {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).unwrap();
            term.recv().await;
        }))
        .unwrap();
    for t in &report.takes {
        println!("recorded {} {}", t.take_id, t.dir.display());
    }
}

const SOCKETS: usize = 80;
const FD_LIMIT: u32 = 64;

struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn prlimit_available() -> bool {
    Command::new("prlimit").arg("--version").output().is_ok_and(|o| o.status.success())
}

#[test]
fn half_open_sockets_under_a_low_descriptor_limit_do_not_stop_the_recording() {
    if !prlimit_available() {
        lingo_testdata::missing("prlimit", "apt-get install util-linux");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let cfg = dir.path().join("serve.toml");
    let text = format!(
        "takes_dir = {:?}\nmarkers = \"synthetic:240\"\nheadset = \"none\"\n\
         auto_take = \"fds\"\n[recorder]\nflush_interval_ms = 20\nsegment_max_age_s = 0.25\n\
         [server]\nhandshake_timeout_ms = 1000\n",
        takes.display().to_string()
    );
    std::fs::write(&cfg, text).unwrap();
    let stderr_path = dir.path().join("stderr.txt");
    let mut child = KillOnDrop(
        Command::new("prlimit")
            .arg(format!("--nofile={FD_LIMIT}:{FD_LIMIT}"))
            .arg("--")
            .arg(std::env::current_exe().unwrap())
            .args(["--exact", "daemon_child", "--nocapture", "--test-threads=1"])
            .env(CHILD_CONFIG, &cfg)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr_path).unwrap())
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
    let addr = loop {
        let line = rx.recv_timeout(Duration::from_secs(60)).expect("daemon printed no address");
        // The test harness prints "test daemon_child ... " before it on the same line.
        if let Some((_, a)) = line.split_once("listening ws://") {
            break a.trim().parse::<std::net::SocketAddr>().unwrap();
        }
    };
    // Let the take record a few rotations, then flood.
    std::thread::sleep(Duration::from_millis(500));
    let flood_start = Instant::now();
    let mut sockets = Vec::new();
    for _ in 0..SOCKETS {
        // Connects complete in the kernel's backlog whether or not the daemon accepts them.
        if let Ok(s) = TcpStream::connect_timeout(&addr, Duration::from_secs(2)) {
            sockets.push(s);
        }
    }
    assert!(sockets.len() >= SOCKETS / 2, "only {} sockets connected", sockets.len());
    std::thread::sleep(Duration::from_millis(2_500));
    drop(sockets);
    let flood = flood_start.elapsed();
    // Recording after the flood, through more rotations.
    std::thread::sleep(Duration::from_millis(1_500));
    let stop_at = Instant::now();
    let pid = child.0.id().to_string();
    // prlimit execs the daemon: the child's pid is the daemon's. SIGTERM stops it cleanly.
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let mut recorded = None;
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(30)) {
        if let Some(rest) = line.strip_prefix("recorded ") {
            recorded = rest.split_once(' ').map(|(_, d)| std::path::PathBuf::from(d));
        }
    }
    let status = child.0.wait().unwrap();
    let stderr = std::fs::read_to_string(&stderr_path).unwrap();
    assert!(status.success(), "daemon exited {status}: {stderr}");
    let take = recorded.unwrap_or_else(|| panic!("no `recorded` line: {stderr}"));

    let reader = TakeReader::open(&take).unwrap();
    assert!(reader.manifest().stop_unix_ns.is_some());
    let frames = reader.vicon_frames().unwrap();
    let numbers: Vec<u32> = frames.iter().map(|f| f.frame_number).collect();
    assert!(numbers.windows(2).all(|w| w[1] == w[0] + 1), "frames are consecutive");
    let span_s = (frames.last().unwrap().host_receive_ns - frames[0].host_receive_ns) as f64 * 1e-9;
    let expected_s = 0.5 + flood.as_secs_f64() + (stop_at - flood_start - flood).as_secs_f64();
    assert!(
        span_s >= 0.9 * expected_s,
        "frames span {span_s:.2} s of the {expected_s:.2} s recorded: the recording stopped"
    );
    let segments = reader.stream_segments(Stream::Markers).count();
    assert!(segments >= 8, "{segments} marker segments: rotations stopped");
}
