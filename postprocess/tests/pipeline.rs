//! The pipeline end to end on takes made from known body motion: what the store holds (frames
//! against forward kinematics of the known motion, clips against the advances, mirrored
//! copies), that a rerun is a no-op, that a changed take alone is redone, that a corrupted take
//! is reported while the others are processed, that a batch whose bytes differ from the take's
//! checksum log fails its take by segment and batch, and that real clients (pyarrow, DuckDB) read
//! the store as documented (`scripts/check-store.py`; without those clients a note, under CI a
//! failure).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;

use common::{
    CHECKSUM_FILE, Oracle, RATE, TakeSpec, batch_span, snapshot, to_vicon_mm, truth, truth_markers,
    write_take, write_take_at,
};
use lingo_body::{BodyModel, BodyParams, MarkerLayout, select_motion_joints};
use lingo_postprocess::mirror::{marker_mirror_map, mirror_clip, mirror_frame};
use lingo_postprocess::pipeline::{MarkerFitter, Pipeline, Settings, Shard, TakeStatus};
use lingo_postprocess::reader::Store;
use lingo_schemas::{GoalKind, Hand, Stage};

fn run(
    takes: &Path,
    store: &Path,
    oracle: &Oracle,
    jobs: usize,
) -> lingo_postprocess::pipeline::RunReport {
    let p = Pipeline::new(store, Settings::default(), oracle, MarkerLayout::builtin().clone());
    p.run(takes, Shard::ALL, jobs, false).unwrap()
}

#[test]
fn store_holds_the_known_motion_clips_and_mirrors_and_a_rerun_is_a_noop() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let specs = [TakeSpec::standard("t-a", 0.0), TakeSpec::standard("t-b", 1.3)];
    for s in &specs {
        write_take(&takes, s);
    }
    let oracle = Oracle::new(&specs);
    let report = run(&takes, &store, &oracle, 2);
    assert_eq!((report.processed, report.skipped, report.failed), (2, 0, 0), "{}", report.table());
    let t = &report.takes[0];
    // 480 source frames at 120 Hz span 3.99 s: 120 store frames
    assert_eq!((t.source_frames, t.frames, t.clips), (480, 120, 4));
    assert_eq!(t.cleanup.spikes, 1, "{:?}", t.cleanup);
    assert!(
        t.cleanup.gaps_filled >= 2
            && t.cleanup.spline_samples >= 6
            && t.cleanup.rigid_samples >= 120,
        "{:?}",
        t.cleanup
    );

    // The markers the solver saw are the known markers in the canonical world.
    for (take, errs) in oracle.errors.lock().unwrap().iter() {
        let mut e = errs.clone();
        e.sort_by(f64::total_cmp);
        let median = e[e.len() / 2];
        let max = e[e.len() - 1];
        assert!(median < 1e-6 && max < 0.03, "{take}: marker error median {median} m, max {max} m");
    }

    let s = Store::open(&store).unwrap();
    assert_eq!(s.manifest().stats.takes, 2);
    assert_eq!(s.manifest().stats.frame_rows, 2 * 2 * 120);
    let clips = s.clips().unwrap();
    assert_eq!(clips.len(), 2 * 2 * 4);

    // Frames against forward kinematics of the known motion.
    let model = BodyModel::builtin();
    let mut ws = model.workspace();
    let frames = s.take_frames("t-b", false).unwrap();
    assert_eq!(frames.len(), 120);
    for f in frames.iter() {
        let t = f64::from(f.frame_index) / 30.0;
        assert!((f.time_s - t).abs() < 1e-12);
        let (pose, trans) = truth(t, 1.3);
        model
            .pose_joints_into(&BodyParams { betas: &[0.0; 10], pose: &pose, trans }, &mut ws)
            .unwrap();
        let expected = select_motion_joints(ws.joints()).unwrap();
        for (j, (a, b)) in f.joints.iter().zip(expected).enumerate() {
            let d = ((f64::from(a[0]) - b[0]).powi(2)
                + (f64::from(a[1]) - b[1]).powi(2)
                + (f64::from(a[2]) - b[2]).powi(2))
            .sqrt();
            assert!(d < 1e-5, "frame {} joint {j}: {d} m", f.frame_index);
        }
        assert_eq!(f.marker_flags.len(), 43);
        assert_eq!(f.objects.len(), frames[0].objects.len());
    }
    let cup = frames[0].objects.iter().position(|o| o.object_id == "cup_0").expect("cup_0 stored");
    // Marker flags of the spline gap (source frames 100..106 = store frames 25..27).
    assert!(frames[26].marker_flags[5] & lingo_postprocess::cleanup::FLAG_SPLINE != 0);
    assert!(frames[60].marker_flags[10] & lingo_postprocess::cleanup::FLAG_RIGID != 0);
    assert_eq!(frames[100].marker_flags[10], 0);

    // Clips: advance to advance, stage and goal by motion type, text variants, the grasp.
    let originals: Vec<_> = clips.iter().filter(|c| c.take_id == "t-b" && !c.mirrored).collect();
    let ranges: Vec<(u32, u32)> = originals.iter().map(|c| (c.start_frame, c.end_frame)).collect();
    assert_eq!(ranges, vec![(0, 36), (36, 60), (60, 90), (90, 120)]);
    let stages: Vec<(Stage, GoalKind)> = originals.iter().map(|c| (c.stage, c.goal_kind)).collect();
    assert_eq!(
        stages,
        vec![
            (Stage::Locomotion, GoalKind::Pelvis),
            (Stage::Grasp, GoalKind::Hand),
            (Stage::Interaction, GoalKind::None),
            (Stage::Release, GoalKind::Hand),
        ]
    );
    // walk goal: the pelvis at the clip's last frame
    let last = &frames[35];
    let g = originals[0].goal.unwrap();
    assert!(
        (0..3).all(|c| (g[c] - last.joints[0][c]).abs() < 1e-6),
        "{g:?} vs {:?}",
        last.joints[0]
    );
    let grasp = originals[1];
    assert_eq!((grasp.hand, grasp.object_id.as_deref()), (Some(Hand::Right), Some("cup_0")));
    // independently: the frame within 0.5 s (15 frames) of the grasp mark (frame 45) where the
    // right index finger (joint 40) of the known motion is closest to the cup's rest position
    let rest = frames[0].objects[cup].translation.map(f64::from);
    let mut dist = |k: usize| {
        let (pose, trans) = truth(k as f64 / 30.0, 1.3);
        model
            .pose_joints_into(&BodyParams { betas: &[0.0; 10], pose: &pose, trans }, &mut ws)
            .unwrap();
        let p = ws.joints()[40];
        (0..3).map(|c| (p[c] - rest[c]).powi(2)).sum::<f64>()
    };
    let d: Vec<f64> = (30..=60).map(&mut dist).collect();
    let closest = 30 + (0..d.len()).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap();
    assert_eq!(grasp.hand_contact_frame, Some(closest.clamp(36, 59) as u32));
    let contact = closest as u32;
    assert_eq!(originals[2].hand, Some(Hand::Right), "drinking holds the cup");
    assert!(originals.iter().all(|c| !c.text_variants.is_empty()));
    // the cup follows the right hand while held and rests before and after
    assert!(
        !frames[contact as usize - 1].contact_right && frames[contact as usize].contact_right,
        "held from the closest frame {contact}"
    );
    assert!(
        frames[104].contact_right && !frames[105].contact_right,
        "released at 3.5 s = frame 105"
    );
    assert_eq!(
        frames[0].objects[cup].translation,
        frames[contact as usize - 1].objects[cup].translation
    );
    assert_eq!(frames[110].objects[cup].translation, frames[119].objects[cup].translation);
    assert_ne!(frames[60].objects[cup].translation, frames[0].objects[cup].translation);
    let others: Vec<usize> = (0..frames[0].objects.len()).filter(|&o| o != cup).collect();
    for o in others {
        assert_eq!(frames[0].objects[o], frames[119].objects[o], "objects not grasped stay put");
    }

    // Mirrored copies are the mirror of the originals, and mirroring twice is the identity.
    let mirrored = s.take_frames("t-b", true).unwrap();
    let map = marker_mirror_map(
        &MarkerLayout::builtin().names().iter().map(|n| n.to_string()).collect::<Vec<_>>(),
    );
    let betas: Vec<f64> = frames[0].betas.iter().map(|&b| f64::from(b)).collect();
    let j0 = BodyModel::builtin().shaped_joints(&betas).unwrap()[0];
    for (o, m) in frames.iter().zip(mirrored.iter()) {
        assert_eq!(&mirror_frame(o, &map, j0), m);
        assert_eq!(&mirror_frame(m, &map, j0), o);
    }
    for c in clips.iter().filter(|c| !c.mirrored) {
        let m = clips.iter().find(|m| m.source_clip_id.as_deref() == Some(&c.clip_id)).unwrap();
        assert_eq!(&mirror_clip(c), m);
        assert_eq!(&mirror_clip(m), c);
        assert!(m.text.contains("left") == c.text.contains("right"));
    }
    // A clip's frames and windows come from its take copy.
    let w = s.clip_windows(originals[2], 10, 5).unwrap();
    assert_eq!(w.len(), (30 - 10) / 5 + 1);
    assert_eq!(w[1][0].frame_index, 65);

    // A rerun is a no-op: every take skipped, no file touched.
    let before = snapshot(&store);
    let again = run(&takes, &store, &oracle, 1);
    assert_eq!((again.processed, again.skipped, again.failed), (0, 2, 0));
    assert_eq!(snapshot(&store), before, "a rerun changed the store");

    // Changing one take redoes that take only.
    let mut changed = TakeSpec::standard("t-a", 0.0);
    changed.advances.pop();
    write_take(&takes, &changed);
    let third = run(&takes, &store, &oracle, 2);
    let status: Vec<(String, TakeStatus)> =
        third.takes.iter().map(|t| (t.take_id.clone(), t.status)).collect();
    assert_eq!(
        status,
        vec![("t-a".into(), TakeStatus::Processed), ("t-b".into(), TakeStatus::Skipped)]
    );
    assert_eq!(
        Store::open(&store).unwrap().clips().unwrap().iter().filter(|c| c.take_id == "t-a").count(),
        6
    );

    check_with_python(&store);
    if let Ok(keep) = std::env::var("LINGO_KEEP_STORE") {
        copy_dir(&store, Path::new(&keep));
        println!("store kept in {keep}");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &target);
        } else {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

/// Runs `scripts/check-store.py` when python3 with pyarrow and duckdb is present (missing:
/// a note, or a failure under CI).
fn check_with_python(store: &Path) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check-store.py");
    let probe =
        std::process::Command::new("python3").args(["-c", "import pyarrow, duckdb"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        lingo_testdata::missing(
            "python3 with pyarrow and duckdb (for scripts/check-store.py)",
            "python3 -m pip install pyarrow duckdb",
        );
        return;
    }
    let out = std::process::Command::new("python3").arg(&script).arg(store).output().unwrap();
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "check-store.py failed:\n{text}");
    println!("{text}");
}

#[test]
fn a_corrupted_take_is_reported_and_the_others_are_processed() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let specs = [
        TakeSpec::standard("c-1", 0.0),
        TakeSpec::standard("c-2", 0.5),
        TakeSpec::standard("c-3", 1.0),
    ];
    for s in &specs {
        write_take(&takes, s);
    }
    // c-2: markers segment cut in the middle of a batch; c-3: manifest is not JSON
    let seg = takes.join("c-2").join("markers-000.arrows");
    let len = std::fs::metadata(&seg).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&seg).unwrap();
    f.set_len(len / 2).unwrap();
    std::fs::write(takes.join("c-3").join("take.json"), "{ not json").unwrap();
    let oracle = Oracle::new(&specs);
    let report = run(&takes, &store, &oracle, 2);
    assert_eq!((report.processed, report.failed), (1, 2), "{}", report.table());
    let e2 = report.takes[1].error.as_deref().unwrap();
    assert!(e2.contains("markers-000.arrows"), "{e2}");
    let e3 = report.takes[2].error.as_deref().unwrap();
    assert!(e3.contains("take.json"), "{e3}");
    assert!(report.table().contains("FAILED"));
    let s = Store::open(&store).unwrap();
    assert_eq!(
        s.manifest().takes.iter().map(|t| t.take_id.as_str()).collect::<Vec<_>>(),
        vec!["c-1"]
    );
    // the failed takes are tried again on the next run (nothing recorded for them)
    let again = run(&takes, &store, &oracle, 1);
    assert_eq!((again.skipped, again.failed), (1, 2));
}

/// Flips the lowest bit of 100 bytes of batch 2 of `take`'s markers segment, starting at the
/// first marker's x of the batch's middle frame (batches hold 120 frames): every value stays
/// finite, so no schema check can notice (issue 15 item 3's repro).
fn flip_batch_2(take: &Path, phase: f64) {
    let seg = take.join("markers-000.arrows");
    let mut bytes = std::fs::read(&seg).unwrap();
    let (start, end) = batch_span(take, "markers-000.arrows", 2);
    let mid = 300; // frames 240..360
    let x = to_vicon_mm(truth_markers(mid as f64 / RATE, phase)[0])[0].to_le_bytes();
    let at = start + bytes[start..end].windows(8).position(|w| w == x).unwrap();
    assert!(at + 100 <= end);
    for b in &mut bytes[at..at + 100] {
        *b ^= 0x01;
    }
    std::fs::write(&seg, &bytes).unwrap();
}

#[test]
fn a_batch_damaged_after_recording_fails_its_take_by_segment_and_batch() {
    // Before the take reader checked `checksums.crc32c`, this take was processed into the
    // store with 13 wrong marker coordinates.
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let specs = [TakeSpec::standard("d-1", 0.0), TakeSpec::standard("d-2", 0.5)];
    for s in &specs {
        write_take(&takes, s);
    }
    flip_batch_2(&takes.join("d-2"), 0.5);
    let oracle = Oracle::new(&specs);
    let report = run(&takes, &store, &oracle, 1);
    assert_eq!((report.processed, report.failed), (1, 1), "{}", report.table());
    let failed = &report.takes[1];
    assert_eq!((failed.take_id.as_str(), failed.status), ("d-2", TakeStatus::Failed));
    let e = failed.error.as_deref().unwrap();
    assert!(
        e.contains("markers-000.arrows") && e.contains("batch 2 ") && e.contains("damaged"),
        "{e}"
    );
    let table = report.table();
    assert!(table.lines().any(|l| l.starts_with("d-2") && l.contains("FAILED")), "{table}");
    assert!(table.contains("batch 2 "), "{table}");
    let s = Store::open(&store).unwrap();
    let ids: Vec<&str> = s.manifest().takes.iter().map(|t| t.take_id.as_str()).collect();
    assert_eq!(ids, vec!["d-1"]);
}

#[test]
fn a_take_without_a_checksum_log_reads_unchecked_and_a_damaged_log_line_is_named() {
    // Takes of schema 1.0 have no checksum log: they still read (and the same flipped bytes
    // then go unnoticed, as they did for every take before).
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let spec = TakeSpec::standard("old", 0.0);
    let take = write_take(&takes, &spec);
    let log = take.join(CHECKSUM_FILE);
    let logged = lingo_postprocess::takes::RawTake::read(&take).unwrap();
    let lines = std::fs::read(&log).unwrap();
    std::fs::remove_file(&log).unwrap();
    let unlogged = lingo_postprocess::takes::RawTake::read(&take).unwrap();
    assert_eq!(unlogged.frames, logged.frames);
    assert_eq!(unlogged.events, logged.events);
    std::fs::write(&log, lines).unwrap(); // to find batch 2
    flip_batch_2(&take, 0.0);
    std::fs::remove_file(&log).unwrap();
    let flipped = lingo_postprocess::takes::RawTake::read(&take).unwrap();
    assert_ne!(flipped.frames, logged.frames);
    // A log that is not in its format fails the take naming the log and the line.
    std::fs::write(take.join(CHECKSUM_FILE), "markers-000.arrows 0 x 00\n").unwrap();
    let e = lingo_postprocess::takes::RawTake::read(&take).unwrap_err().to_string();
    assert!(e.contains(CHECKSUM_FILE) && e.contains("line 1"), "{e}");
}

#[test]
fn shards_split_the_takes() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let specs: Vec<TakeSpec> = (0..3)
        .map(|k| {
            let mut s = TakeSpec::standard(&format!("s-{k}"), k as f64);
            s.frames = 120;
            s.advances.truncate(1);
            s.marks.clear();
            s
        })
        .collect();
    for s in &specs {
        write_take(&takes, s);
    }
    let oracle = Oracle::new(&specs);
    let mut seen = Vec::new();
    for i in 0..2 {
        let store = dir.path().join(format!("store-{i}"));
        let p =
            Pipeline::new(&store, Settings::default(), &oracle, MarkerLayout::builtin().clone());
        let r = p.run(&takes, Shard::parse(&format!("{i}/2")).unwrap(), 1, false).unwrap();
        seen.extend(r.takes.iter().map(|t| t.take_id.clone()));
    }
    seen.sort();
    assert_eq!(seen, vec!["s-0", "s-1", "s-2"]);
    assert!(
        Shard::parse("2/2").is_err() && Shard::parse("1").is_err() && Shard::parse("0/0").is_err()
    );
}

/// The real fitter end to end.
#[test]
fn real_fitter_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let spec = TakeSpec::standard("fit-1", 0.4);
    write_take(&takes, &spec);
    let fitter =
        MarkerFitter::new(None, MarkerLayout::builtin().clone(), Default::default()).unwrap();
    let p = Pipeline::new(&store, Settings::default(), &fitter, MarkerLayout::builtin().clone());
    let report = p.run(&takes, Shard::ALL, 1, false).unwrap();
    let t = &report.takes[0];
    assert_eq!(t.status, TakeStatus::Processed, "{}", report.table());
    let rms = t.fit_rms_mm_mean.unwrap();
    assert!(rms < 10.0, "mean marker RMS {rms} mm");
    let s = Store::open(&store).unwrap();
    let frames = s.take_frames("fit-1", false).unwrap();
    let model = BodyModel::builtin();
    let mut ws = model.workspace();
    let mut err = Vec::new();
    for f in frames.iter() {
        let (pose, trans) = truth(f64::from(f.frame_index) / 30.0, 0.4);
        model.pose_joints_into(&BodyParams { betas: &[], pose: &pose, trans }, &mut ws).unwrap();
        let expected = select_motion_joints(ws.joints()).unwrap();
        for (a, b) in f.joints.iter().zip(expected).take(22) {
            err.push(
                ((f64::from(a[0]) - b[0]).powi(2)
                    + (f64::from(a[1]) - b[1]).powi(2)
                    + (f64::from(a[2]) - b[2]).powi(2))
                .sqrt(),
            );
        }
    }
    let mean = err.iter().sum::<f64>() / err.len() as f64;
    println!("real fitter: marker RMS {rms:.2} mm, mean body-joint error {:.1} mm", mean * 1000.0);
    assert!(mean < 0.03, "mean joint error {mean} m");
}

#[test]
fn a_body_model_file_is_loaded_and_part_of_the_settings() {
    use lingo_postprocess::pipeline::BodySolver;
    let dir = tempfile::tempdir().unwrap();
    let npz = dir.path().join("body.npz");
    BodyModel::builtin().write_npz(&npz).unwrap();
    let layout = MarkerLayout::builtin().clone();
    let builtin = MarkerFitter::new(None, layout.clone(), Default::default()).unwrap();
    let file = MarkerFitter::new(Some(&npz), layout.clone(), Default::default()).unwrap();
    assert_eq!(file.model().num_vertices(), builtin.model().num_vertices());
    assert_ne!(file.id(), builtin.id(), "the model file is part of the settings hash");
    let bad = dir.path().join("bad.npz");
    std::fs::write(&bad, b"not a zip").unwrap();
    let e = MarkerFitter::new(Some(&bad), layout, Default::default()).unwrap_err();
    assert!(matches!(e, lingo_postprocess::pipeline::PipelineError::Body(_)), "{e:?}");
    assert!(e.to_string().contains("bad.npz"), "{e}");
}

#[test]
fn two_takes_with_one_id_are_refused_naming_both_folders() {
    // issue 15 item 17: the store is keyed by take id, so the second copy overwrote the first
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let specs = [TakeSpec::standard("t-dup", 0.0)];
    write_take(&takes, &specs[0]);
    let first = takes.join("t-dup");
    let copy = takes.join("t-dup-from-machine-2");
    std::fs::create_dir_all(&copy).unwrap();
    for e in std::fs::read_dir(&first).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
    }
    let oracle = Oracle::new(&specs);
    let report = run(&takes, &store, &oracle, 1);
    assert_eq!(report.failed, 2, "{}", report.table());
    for t in &report.takes {
        let err = t.error.clone().unwrap_or_default();
        assert!(err.contains("t-dup-from-machine-2") && err.contains("same take id"), "{err}");
    }
}

fn small_takes(takes: &Path, prefix: &str, n: usize) -> Vec<TakeSpec> {
    let specs: Vec<TakeSpec> = (0..n)
        .map(|k| {
            let mut s = TakeSpec::standard(&format!("{prefix}-{k}"), k as f64);
            s.frames = 120;
            s.advances.truncate(1);
            s.marks.clear();
            s
        })
        .collect();
    for s in &specs {
        write_take(takes, s);
    }
    specs
}

fn manifest_take_ids(store: &Path) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(store.join("manifest.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    Some(
        v["takes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["take_id"].as_str().unwrap().to_string())
            .collect(),
    )
}

// issue 15 item 19: a first run killed after some takes left their Parquet files with no
// manifest.json; a take that finishes is in the manifest before the next one starts
#[test]
fn a_finished_take_is_in_the_manifest_before_the_run_ends() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let specs = small_takes(&takes, "k", 2);
    let oracle = Oracle::new(&specs);
    let p = Pipeline::new(&store, Settings::default(), &oracle, MarkerLayout::builtin().clone());
    // What a run killed right after its first take leaves behind.
    let r = p.take(&takes.join("k-0"));
    assert_eq!(r.status, TakeStatus::Processed, "{:?}", r.error);
    assert_eq!(
        manifest_take_ids(&store).expect("no manifest.json beside the finished take"),
        vec!["k-0"]
    );
    let report = p.run(&takes, Shard::ALL, 1, false).unwrap();
    assert_eq!((report.processed, report.skipped), (1, 1), "{}", report.table());
    assert_eq!(manifest_take_ids(&store).unwrap(), vec!["k-0", "k-1"]);
}

/// A process id that is not running now: a child that has exited and been reaped.
fn dead_pid() -> u32 {
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    assert!(!Path::new(&format!("/proc/{pid}")).exists());
    pid
}

// issue 15 item 19: `_staging/<take>.<pid>/` of a killed run stayed forever; the next run
// removes those of pids that no longer run, says so, and leaves a live one alone
#[test]
fn a_rerun_removes_the_staging_of_dead_runs_and_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let specs = small_takes(&takes, "d", 1);
    let oracle = Oracle::new(&specs);
    let staging = store.join("_staging");
    let stale = staging.join(format!("d-0.{}", dead_pid()));
    std::fs::create_dir_all(stale.join("frames")).unwrap();
    std::fs::write(stale.join("frames").join("part-0.parquet"), b"half written").unwrap();
    // pid 1 always runs: another process's write in progress is not touched
    let live = staging.join("other.1");
    std::fs::create_dir_all(&live).unwrap();
    let p = Pipeline::new(&store, Settings::default(), &oracle, MarkerLayout::builtin().clone());
    let report = p.run(&takes, Shard::ALL, 1, false).unwrap();
    assert_eq!(report.processed, 1, "{}", report.table());
    assert!(!stale.exists(), "the dead run's staging folder is still there");
    assert!(live.exists(), "a live process's staging folder was removed");
    assert_eq!(report.stale_staging_removed, vec![stale.clone()]);
    assert!(report.table().contains(&stale.display().to_string()), "{}", report.table());
}

// issue 12 item 1: the same seeded simulation recorded twice arrives at other host times;
// the store keyed takes by their bytes, so it was never the same store twice
#[test]
fn a_take_recorded_again_at_other_host_times_is_unchanged_but_a_moved_advance_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let store = dir.path().join("store");
    let spec = TakeSpec::standard("h-1", 0.0);
    write_take(&takes, &spec);
    let oracle = Oracle::new(std::slice::from_ref(&spec));
    assert_eq!(run(&takes, &store, &oracle, 1).processed, 1);
    let before = snapshot(&store);
    // Every host and wall time 7.3 s later: the same performance, other bytes.
    write_take_at(&takes, &spec, 7_300_000_000);
    let again = run(&takes, &store, &oracle, 1);
    assert_eq!((again.processed, again.skipped), (0, 1), "{}", again.table());
    assert_eq!(snapshot(&store), before, "a re-recording changed the store");
    // An advance 0.1 s later on the take's timeline is a change.
    let mut moved = spec.clone();
    moved.advances[2].0 += 0.1;
    write_take_at(&takes, &moved, 7_300_000_000);
    let third = run(&takes, &store, &oracle, 1);
    assert_eq!((third.processed, third.skipped), (1, 0), "{}", third.table());
}
