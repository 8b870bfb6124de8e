//! The hardware path in the chain: the fixture take's motion served by `lingo vicon-emu` to the
//! real Vicon DataStream SDK (feature `vicon`), and its head poses served through the Khronos
//! OpenXR loader by our test runtime (feature `openxr`), each recorded by `lingo capture serve`
//! into a take that validates, holds the fixture's rows, and post-processes into a store.
//!
//! Both drive a `lingo` binary built with the features under test:
//! `cargo build --release --workspace --bin lingo --features lingo/vicon,lingo/openxr`, then
//! `cargo test --release --workspace --test hardware --features
//! lingo-tests/vicon,lingo-tests/openxr` (as .ci/run does).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

#[cfg(any(feature = "vicon", feature = "openxr"))]
use lingo_capture::take::TakeReader;

#[cfg(not(any(feature = "vicon", feature = "openxr")))]
#[test]
fn hardware_path_tests_skipped() {
    println!("skipped: needs --features vicon and/or openxr (and a lingo built with them)");
}

#[cfg(any(feature = "vicon", feature = "openxr"))]
mod hardware {
    use std::io::{BufRead, BufReader};
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    use lingo_capture::take::TakeReader;

    use super::common;

    /// Starts `lingo capture serve` with `args` and returns it with the take it records.
    pub fn serve(args: &[String], env: &[(&str, &Path)]) -> (Child, PathBuf) {
        let mut cmd = Command::new(common::lingo_bin());
        cmd.args(["capture", "serve"]).args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        for line in lines.by_ref() {
            let line = line.unwrap();
            if let Some(rest) = line.strip_prefix("take ") {
                let (_, path) = rest.split_once(' ').unwrap();
                // Keep draining stdout so the daemon never blocks on it.
                std::thread::spawn(move || lines.for_each(drop));
                return (child, PathBuf::from(path));
            }
        }
        let out = child.wait_with_output().unwrap();
        panic!("serve printed no take line: {}", common::text(&out));
    }

    /// Stops `child` with SIGTERM and checks it exits cleanly.
    pub fn stop(mut child: Child) {
        let pid = child.id().to_string();
        assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
        let deadline = Instant::now() + Duration::from_secs(20);
        while child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "serve did not stop on SIGTERM");
            std::thread::sleep(Duration::from_millis(50));
        }
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "serve: {}", common::text(&out));
    }

    /// The take validates and post-processes into a store of one take with frames.
    pub fn validates_and_postprocesses(take: &Path, root: &Path) -> u64 {
        common::lingo_ok(&["capture", "validate", &take.display().to_string()]);
        let store = root.join("store");
        let takes = take.parent().unwrap().display().to_string();
        common::lingo_ok(&[
            "postprocess",
            "--takes",
            &takes,
            "--out",
            &store.display().to_string(),
        ]);
        let manifest = common::json(&store.join("manifest.json"));
        assert_eq!(manifest["stats"]["takes"], 1, "{manifest:#}");
        manifest["takes"][0]["frames"].as_u64().unwrap()
    }

    /// The fixture's reader.
    pub fn fixture() -> TakeReader {
        TakeReader::open(common::fixture_take()).unwrap()
    }
}

#[cfg(feature = "vicon")]
#[test]
fn the_fixture_through_the_vicon_sdk_is_recorded_frame_for_frame() {
    use std::process::{Command, Stdio};

    if std::env::var_os("VICON_DATASTREAM_SDK_DIR").is_none() {
        lingo_testdata::missing(
            "VICON_DATASTREAM_SDK_DIR (the built Vicon DataStream SDK)",
            "eval \"export $(scripts/build-vicon-sdk | tail -n 1)\"; .ci/run does",
        );
        return;
    }
    let fixture = hardware::fixture();
    let original = fixture.vicon_frames().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let from = format!("take:{}", common::fixture_take().display());
    let n = original.len().to_string();
    let mut emu = Command::new(common::lingo_bin())
        .args(["vicon-emu", "--from", &from, "--port", &port.to_string(), "--no-loop"])
        .args(["--frames", &n])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let takes = dir.path().join("takes").display().to_string();
    let args: Vec<String> = [
        "--markers",
        &format!("vicon:127.0.0.1:{port}"),
        "--headset",
        "none",
        "--take",
        "vicon",
        "--takes",
        &takes,
    ]
    .map(String::from)
    .to_vec();
    let (serve, take) = hardware::serve(&args, &[]);
    let status = emu.wait().unwrap();
    assert!(status.success(), "vicon-emu: {status}");
    // The last frames cross the SDK and the recorder.
    std::thread::sleep(std::time::Duration::from_millis(800));
    hardware::stop(serve);

    let recorded = TakeReader::open(&take).unwrap().vicon_frames().unwrap();
    assert_eq!(recorded.len(), original.len(), "every frame crossed the SDK");
    let worst = recorded
        .iter()
        .zip(&original)
        .flat_map(|(r, o)| {
            let (rs, os) = (&r.subjects, &o.subjects);
            assert_eq!(rs.len(), os.len(), "frame {}: subjects", r.frame_number);
            rs.iter().zip(os).flat_map(|(a, b)| {
                assert_eq!(a.markers.len(), b.markers.len(), "{}: markers", a.name);
                a.markers.iter().zip(&b.markers).map(|(x, y)| {
                    assert_eq!((&x.name, x.occluded), (&y.name, y.occluded));
                    (0..3).map(|k| (x.xyz[k] - y.xyz[k]).abs()).fold(0.0, f64::max)
                })
            })
        })
        .fold(0.0f64, f64::max);
    assert!(worst < 1e-6, "a marker moved by {worst} through the SDK");
    let frames = hardware::validates_and_postprocesses(&take, dir.path());
    assert!((238..=240).contains(&frames), "{frames} store frames");
}

#[cfg(feature = "openxr")]
#[test]
fn the_fixtures_head_through_the_openxr_loader_is_recorded() {
    use std::fmt::Write as _;

    let Some(lib) = runtime_lib() else { return };
    let fixture = hardware::fixture();
    let samples = fixture.headset_samples().unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The fixture's head poses as the runtime's pose script (t_s from the first sample).
    let mut script = String::from("t_s,px,py,pz,qx,qy,qz,qw,flags\n");
    let t0 = samples[0].xr_time_ns;
    for s in &samples {
        let (p, q) = (s.position, s.orientation_xyzw);
        let t = (s.xr_time_ns - t0) as f64 * 1e-9;
        let flags = s.flags.bits();
        writeln!(
            script,
            "{t},{},{},{},{},{},{},{},{flags}",
            p[0], p[1], p[2], q[0], q[1], q[2], q[3]
        )
        .unwrap();
    }
    let script_path = dir.path().join("head.csv");
    std::fs::write(&script_path, script).unwrap();
    let manifest = dir.path().join("lingo_xr_runtime.json");
    lingo_xr_runtime::write_manifest(&manifest, &lib.canonicalize().unwrap()).unwrap();

    let takes = dir.path().join("takes").display().to_string();
    let markers = format!("replay:{}", common::fixture_take().display());
    let args: Vec<String> = [
        "--markers",
        &markers,
        "--replay-speed",
        "1",
        "--headset",
        "openxr:90",
        "--take",
        "xr",
        "--takes",
        &takes,
    ]
    .map(String::from)
    .to_vec();
    let env = [("XR_RUNTIME_JSON", manifest.as_path()), ("LINGO_XR_SCRIPT", script_path.as_path())];
    let (serve, take) = hardware::serve(&args, &env);
    // The fixture's markers play in real time; its head poses follow through the loader.
    let duration = (samples.last().unwrap().xr_time_ns - t0) as f64 * 1e-9;
    std::thread::sleep(std::time::Duration::from_secs_f64(duration + 1.0));
    hardware::stop(serve);

    let recorded = TakeReader::open(&take).unwrap().headset_samples().unwrap();
    assert!(
        recorded.len() as f64 >= 0.8 * samples.len() as f64,
        "{} of {} head samples through OpenXR",
        recorded.len(),
        samples.len()
    );
    // Every recorded pose is one the script holds (the runtime interpolates between them, so
    // compare with the nearest script pose in position).
    let nearest = |p: [f32; 3]| {
        samples
            .iter()
            .map(|s| (0..3).map(|k| (s.position[k] - p[k]).abs()).fold(0.0f32, f32::max))
            .fold(f32::INFINITY, f32::min)
    };
    let worst = recorded.iter().map(|r| nearest(r.position)).fold(0.0f32, f32::max);
    assert!(worst < 0.02, "a recorded head pose is {worst} m from every scripted pose");
    let frames = hardware::validates_and_postprocesses(&take, dir.path());
    assert!((238..=240).contains(&frames), "{frames} store frames");
}

/// The OpenXR loader and our runtime's library (built beside the test binary as a
/// dev-dependency), or `None` after the missing-data note.
#[cfg(feature = "openxr")]
fn runtime_lib() -> Option<std::path::PathBuf> {
    let listed = std::process::Command::new("ldconfig")
        .arg("-p")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains("libopenxr_loader.so.1"))
        .unwrap_or(false);
    if !listed {
        lingo_testdata::missing("libopenxr_loader.so.1", "apt-get install libopenxr-loader1");
        return None;
    }
    let exe = std::env::current_exe().ok()?;
    let deps = exe.parent()?;
    let lib = [deps.join(lingo_xr_runtime::LIBRARY_FILE_NAME)]
        .into_iter()
        .chain(deps.parent().map(|p| p.join(lingo_xr_runtime::LIBRARY_FILE_NAME)))
        .find(|p| p.is_file());
    lingo_testdata::existing(
        lib.unwrap_or_else(|| deps.join(lingo_xr_runtime::LIBRARY_FILE_NAME)),
        "cargo build --release -p lingo-xr-runtime",
    )
}
