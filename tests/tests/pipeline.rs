//! The fixture take replayed through every stage of the `lingo` binary, as a user runs them:
//! `capture replay` into two new takes, `capture validate`, `postprocess` into a store, `train
//! --config tiny`, a small `train-evaluator` on the run's training clips, `synth` of two
//! instructions in the take's scene, `eval` of every protocol (locomotion, reaching,
//! interaction). Each stage's hand-over is checked (rows and schema versions, clips with text
//! and goals, a falling loss, files other readers open, a report with every metric), and a
//! second run from the same fixture and seeds gives the same bytes (tests/README.md says which
//! parts differ by design).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use common::{json, lingo_ok, lingo_ok_in};
use lingo_capture::take::{Stream, TakeReader};
use lingo_schemas::SCHEMA_VERSION;

/// Training steps of the tiny model: enough for the loss to fall clearly, small enough that
/// two runs fit CI's budget on 2 cores (see tests/README.md for the timings).
const TRAIN_STEPS: &str = "300";
/// The two instructions synthesized in the take's scene.
const INSTRUCTIONS: [&str; 2] =
    ["walk to the sofa and sit down", "walk to the table and pick up the cup"];
/// The files `lingo synth` writes per instruction.
const SYNTH_FILES: [&str; 6] =
    ["motion.glb", "motion.bvh", "motion.npz", "motion.parquet", "preview.png", "report.json"];
/// The metrics every protocol of `lingo eval` reports.
const METRICS: [&str; 8] = [
    "pene_vertex_pct",
    "pene_frames_pct",
    "pene_mean",
    "pene_max",
    "foot_sliding_m_s",
    "error_m",
    "success_pct",
    "time_s",
];
/// The metrics of the interaction protocol (`lingo eval --evaluator`).
const INTERACTION_METRICS: [&str; 9] = [
    "fid",
    "diversity",
    "multimodality",
    "r_precision_top1",
    "r_precision_top2",
    "r_precision_top3",
    "precision",
    "recall",
    "f1",
];

/// Times the fixture is replayed, each into a take of its own: with two takes `lingo train`
/// holds a whole take out (its usual split), and the held-out take's clips are enough for
/// every interaction metric (precision and recall need more than 3 held-out clips).
const REPLAYS: usize = 2;
/// Trials per scene protocol and held-out clips of the interaction protocol.
const EVAL_TRIALS: &str = "4";

/// Where one run of the pipeline left each stage's output.
struct Run {
    takes: Vec<PathBuf>,
    store: PathBuf,
    run: PathBuf,
    /// `lingo train --json`'s summary.
    train: serde_json::Value,
    evaluator: PathBuf,
    synth: Vec<PathBuf>,
    eval: PathBuf,
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A fresh folder for one run under the target's temp dir (cleared first, so reruns do not
/// pile up and a failed run's files stay there to look at).
fn run_root(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    if root.exists() {
        std::fs::remove_dir_all(&root).unwrap();
    }
    std::fs::create_dir_all(&root).unwrap();
    root
}

/// `capture replay` of the fixture into `root/takes`, [`REPLAYS`] times, each take validated.
fn replay(root: &Path) -> Vec<PathBuf> {
    let fixture = s(&common::fixture_take());
    (0..REPLAYS)
        .map(|_| {
            let out = lingo_ok_in(
                root,
                &["capture", "replay", "--speed", "1", "--out", "takes", &fixture],
            );
            let take = root.join(common::recorded_take(&out));
            lingo_ok(&["capture", "validate", &s(&take)]);
            take
        })
        .collect()
}

/// `lingo train --config tiny` on `root/store` into `root/run`; returns its JSON summary.
fn train(root: &Path) -> serde_json::Value {
    let summary = lingo_ok_in(
        root,
        &[
            "train",
            "--store",
            "store",
            "--config",
            "tiny",
            "--out",
            "run",
            "--steps",
            TRAIN_STEPS,
            "--seed",
            "0",
            "--json",
        ],
    );
    serde_json::from_str(&summary).unwrap()
}

/// `lingo synth` of each of [`INSTRUCTIONS`] in `scene`, into `root/synth-I`.
fn synth(root: &Path, scene: &str) -> Vec<PathBuf> {
    INSTRUCTIONS
        .iter()
        .enumerate()
        .map(|(i, text)| {
            let dir = format!("synth-{i}");
            lingo_ok_in(
                root,
                &[
                    "synth",
                    "--checkpoint",
                    "run",
                    "--scene",
                    scene,
                    "--text",
                    text,
                    "--ddim",
                    "4",
                    "--stage-limit",
                    "3",
                    "--seed",
                    "1",
                    "--out",
                    &dir,
                ],
            );
            root.join(dir)
        })
        .collect()
}

/// Runs every stage on the fixture take under `root`, each command in `root` with relative
/// paths (so that two runs in two folders write the same files): replay and validate,
/// postprocess, train, a small evaluator on the run's training clips (its held-out take
/// unseen), synth, eval of every protocol.
fn pipeline(root: &Path) -> Run {
    let takes = replay(root);
    lingo_ok_in(root, &["postprocess", "--takes", "takes", "--out", "store", "--jobs", "1"]);
    let summary = train(root);
    lingo_ok_in(
        root,
        &[
            "train-evaluator",
            "--store",
            "store",
            "--split",
            "run",
            "--steps",
            "100",
            "--batch",
            "4",
            "--seed",
            "0",
            "--out",
            "evaluator",
        ],
    );
    let scene = TakeReader::open(&takes[0]).unwrap().manifest().scene_id.clone();
    let synth = synth(root, &scene);
    lingo_ok_in(
        root,
        &[
            "eval",
            "--checkpoint",
            "run",
            "--store",
            "store",
            "--protocol",
            "all",
            "--evaluator",
            "evaluator",
            "--n",
            EVAL_TRIALS,
            "--replications",
            "2",
            "--stage-limit",
            "3",
            "--seed",
            "0",
            "--out",
            "eval",
        ],
    );
    Run {
        takes,
        store: root.join("store"),
        run: root.join("run"),
        train: summary,
        evaluator: root.join("evaluator"),
        synth,
        eval: root.join("eval"),
    }
}

/// The first run, shared by the tests of this file.
fn first() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| pipeline(&run_root("pipeline-a")))
}

#[test]
fn the_replayed_takes_hold_the_fixtures_rows() {
    let fixture = TakeReader::open(common::fixture_take()).unwrap();
    let numbers = |r: &TakeReader| -> Vec<u32> {
        r.vicon_frames().unwrap().iter().map(|f| f.frame_number).collect()
    };
    let advances = |r: &TakeReader| {
        r.events()
            .unwrap()
            .into_iter()
            .filter_map(|e| match e.kind {
                lingo_schemas::EventKind::InstructionAdvanced(i) => Some(i.text),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(first().takes.len(), REPLAYS);
    for take in &first().takes {
        let replayed = TakeReader::open(take).unwrap();
        assert_eq!(replayed.manifest().schema_version, SCHEMA_VERSION);
        assert_eq!(replayed.manifest().scene_id, fixture.manifest().scene_id);
        for stream in [Stream::Markers, Stream::Headset] {
            assert_eq!(replayed.row_count(stream), fixture.row_count(stream), "{stream:?} rows");
        }
        assert_eq!(numbers(&replayed), numbers(&fixture));
        assert_eq!(advances(&replayed), advances(&fixture), "the instructions are replayed");
    }
}

#[test]
fn the_store_holds_the_takes_as_clips_with_text_and_goals() {
    let run = first();
    let manifest = json(&run.store.join("manifest.json"));
    assert_eq!(manifest["schema_version"], SCHEMA_VERSION);
    assert_eq!(manifest["stats"]["takes"], REPLAYS);
    // 8 s of markers at 120 Hz resampled to 30 fps, in each take.
    let frames: Vec<u64> = manifest["takes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["frames"].as_u64().unwrap())
        .collect();
    assert!(frames.iter().all(|f| (238..=240).contains(f)), "{frames:?} frames at 30 fps");
    let store = lingo_postprocess::reader::Store::open(&run.store).unwrap();
    assert_eq!(store.manifest().schema_version, SCHEMA_VERSION);
    let clips = store.clips().unwrap();
    let own: Vec<_> = clips.iter().filter(|c| !c.mirrored).collect();
    assert!(own.len() >= 2 * REPLAYS, "{} clips", own.len());
    assert_eq!(clips.len(), 2 * own.len(), "each clip has its mirrored copy");
    for c in &own {
        assert!(!c.text.trim().is_empty(), "{} has no text", c.clip_id);
        assert!(c.end_frame > c.start_frame && c.end_frame as u64 <= frames[0], "{c:?}");
    }
    let goals: Vec<_> =
        own.iter().filter(|c| c.goal_kind != lingo_schemas::GoalKind::None).collect();
    assert!(!goals.is_empty(), "no clip has a goal: {own:?}");
    assert!(goals.iter().all(|c| c.goal.is_some_and(|g| g.iter().all(|x| x.is_finite()))));
}

#[test]
fn training_lowers_the_loss() {
    let run = first();
    let (before, after) =
        (run.train["val_before"].as_f64().unwrap(), run.train["val_after"].as_f64().unwrap());
    assert!(after < 0.8 * before, "validation loss {before} -> {after}");
    let losses: Vec<f64> = std::fs::read_to_string(run.run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["loss"].as_f64())
        .collect();
    assert_eq!(losses.len().to_string(), TRAIN_STEPS, "one loss per step");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (head, tail) = (mean(&losses[..30]), mean(&losses[losses.len() - 30..]));
    assert!(tail < 0.7 * head, "training loss {head} -> {tail} (means of 30 steps)");
    for f in ["model.safetensors", "ema.safetensors", "scheduler.safetensors", "config.json"] {
        assert!(run.run.join(f).is_file(), "the run lacks {f}");
    }
}

#[test]
fn both_instructions_are_synthesized_into_files_that_open() {
    for dir in &first().synth {
        for f in SYNTH_FILES {
            let p = dir.join(f);
            assert!(p.is_file() && std::fs::metadata(&p).unwrap().len() > 100, "{}", p.display());
        }
        let report = json(&dir.join("report.json"));
        assert!(!report["stages"].as_array().unwrap().is_empty(), "{report:#}");
        let rows: Vec<lingo_schemas::FrameRow> =
            lingo_postprocess::store::read_parquet(&dir.join("motion.parquet")).unwrap();
        assert!(rows.len() > 10, "{} frames", rows.len());
        gltf_validates(&dir.join("motion.glb"));
        numpy_reads(&dir.join("motion.npz"), rows.len());
    }
}

/// The Khronos validator finds no error in `glb` (needs LINGO_GLTF_VALIDATOR, as .ci/run sets).
fn gltf_validates(glb: &Path) {
    let Some(dir) = std::env::var_os("LINGO_GLTF_VALIDATOR") else {
        lingo_testdata::missing(
            "LINGO_GLTF_VALIDATOR (scripts/gltf-validator) and LINGO_NODE_DIR",
            "see .ci/run, which installs the validator and exports both",
        );
        return;
    };
    let o = Command::new("node")
        .arg(Path::new(&dir).join("validate.mjs"))
        .arg(glb)
        .output()
        .expect("node runs");
    let out = common::text(&o);
    assert!(o.status.success(), "{}: {out}", glb.display());
    assert!(out.contains(": 0 errors,"), "{out}");
}

/// numpy opens the AMASS npz with one pose per frame.
fn numpy_reads(npz: &Path, frames: usize) {
    if !common::python_has("numpy") {
        return;
    }
    let code = format!(
        "import numpy as np; d = np.load('{}'); print(d['poses'].shape, d['trans'].shape)",
        npz.display()
    );
    let o = Command::new("python3").args(["-c", &code]).output().unwrap();
    let out = common::text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains(&format!("({frames}, 165) ({frames}, 3)")), "{out}");
}

/// The figures of `lingo eval`'s report.json, `[[name, {mean, ci95, n}], ..]`, by name.
fn figure_names(figures: &serde_json::Value) -> Vec<&str> {
    figures.as_array().unwrap().iter().map(|f| f[0].as_str().unwrap()).collect()
}

#[test]
fn the_evaluation_reports_every_metric_of_every_protocol() {
    let report = json(&first().eval.join("report.json"));
    let protocols = report["protocols"].as_array().unwrap();
    assert_eq!(protocols.len(), 2, "locomotion and reaching: {report:#}");
    for p in protocols {
        let names = figure_names(&p["figures"]);
        for m in METRICS {
            assert!(names.contains(&m), "{m} missing from {}: {names:?}", p["protocol"]);
        }
        // time_s is the mean time of the successful trials: none may succeed.
        for f in p["figures"].as_array().unwrap().iter().filter(|f| f[0] != "time_s") {
            assert!(f[1]["mean"].as_f64().is_some_and(f64::is_finite), "{f}");
        }
    }
    let interaction = &report["interaction"];
    assert!(interaction["held_out"].as_u64().unwrap() > 3, "{interaction:#}");
    let rows = interaction["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "the run, the held-out clips and retrieval: {interaction:#}");
    let run_row = &rows[0]["figures"];
    for m in INTERACTION_METRICS {
        assert!(figure_names(run_row).contains(&m), "{m} missing from {run_row}");
    }
    for f in run_row.as_array().unwrap() {
        assert!(f[1]["mean"].as_f64().is_some_and(f64::is_finite), "{f}");
    }
    assert!(first().eval.join("report.md").is_file());
    assert!(first().evaluator.join("evaluator.safetensors").is_file());
}

/// JSON fields that differ between two runs by design, and why (see tests/README.md).
const VARYING: [(&str, &str); 6] = [
    ("input_hash", "the SHA-256 of the replayed take, whose host stamps are the replay's"),
    ("seconds", "the wall time of a take's post-processing (_reports/last-run.json)"),
    ("steps_per_s", "training speed (run/metrics.jsonl)"),
    ("windows_per_s", "training speed (run/metrics.jsonl)"),
    ("seconds_per_window", "synthesis speed (synth report.json)"),
    ("wall_s", "synthesis wall time (synth report.json)"),
];

/// `v` without the [`VARYING`] fields, at any depth.
fn masked(mut v: serde_json::Value) -> serde_json::Value {
    match &mut v {
        serde_json::Value::Object(map) => {
            for (k, _) in VARYING {
                map.remove(k);
            }
            for x in map.values_mut() {
                *x = masked(x.take());
            }
        }
        serde_json::Value::Array(items) => {
            for x in items.iter_mut() {
                *x = masked(x.take());
            }
        }
        _ => {}
    }
    v
}

/// JSON text equal up to [`VARYING`].
fn same_json(a: &[u8], b: &[u8]) -> bool {
    let parse = |x: &[u8]| serde_json::from_slice::<serde_json::Value>(x).ok().map(masked);
    parse(a).is_some() && parse(a) == parse(b)
}

/// burn's record files with their 8-byte parameter ids zeroed: burn draws a random id for each
/// parameter at initialisation, which nothing seeds, and the records name parameters by it.
fn without_param_ids(bytes: &[u8]) -> Vec<u8> {
    const KEY: &[u8] = b"hparam_id\x1b"; // CBOR: the text "param_id", then a u64
    let mut out = bytes.to_vec();
    let mut i = 0;
    while let Some(at) = out[i..].windows(KEY.len()).position(|w| w == KEY) {
        let start = i + at + KEY.len();
        let end = (start + 8).min(out.len());
        out[start..end].fill(0);
        i = end;
    }
    out
}

/// Whether `file` is one of burn's record files (a run's resume state, `*.bpk`).
fn is_record(file: &str) -> bool {
    file.ends_with(".bpk")
}

/// Whether two files of one name hold the same: bytes, or where a part differs by design
/// (tests/README.md), the rest.
fn same<'a>(name: &str, a: &'a [u8], b: &'a [u8]) -> bool {
    let file = name.rsplit('/').next().unwrap_or(name);
    if a == b {
        return true;
    }
    match file {
        // The run's resume state hashes every file, the burn records among them.
        "state.json" => {
            let without_records = |x: &[u8]| {
                let mut v: serde_json::Value = serde_json::from_slice(x).ok()?;
                v["files"].as_array_mut()?.retain(|f| !f[0].as_str().is_some_and(is_record));
                Some(v)
            };
            without_records(a).is_some() && without_records(a) == without_records(b)
        }
        f if f.ends_with(".json") => same_json(a, b),
        f if f.ends_with(".jsonl") => {
            let lines = |x: &'a [u8]| x.split(|&c| c == b'\n').collect::<Vec<_>>();
            let (la, lb) = (lines(a), lines(b));
            la.len() == lb.len() && la.iter().zip(&lb).all(|(x, y)| x == y || same_json(x, y))
        }
        // The cache's key line hashes the store manifest, whose input_hash varies.
        "voxels.cache" => {
            let body = |x: &'a [u8]| x.splitn(2, |&c| c == b'\n').nth(1);
            body(a).is_some() && body(a) == body(b)
        }
        "model.bpk" | "scheduler.bpk" => without_param_ids(a) == without_param_ids(b),
        // Optimizer moments keyed by the random parameter ids, as decimal text, and ordered
        // by them: not compared (the weights they belong to are, above and as safetensors).
        "optimizer.bpk" | "scheduler_optimizer.bpk" => true,
        _ => false,
    }
}

#[test]
fn a_second_run_gives_the_same_bytes() {
    let a = first();
    let b = pipeline(&run_root("pipeline-b"));
    // The two replayed takes differ only by when they started: every marker frame, headset
    // sample and copied instruction is shifted by one constant.
    let stamps = |take: &Path| {
        let r = TakeReader::open(take).unwrap();
        let mut v: Vec<i64> = r.vicon_frames().unwrap().iter().map(|f| f.host_receive_ns).collect();
        v.extend(r.headset_samples().unwrap().iter().map(|h| h.host_receive_ns));
        v.extend(r.events().unwrap().iter().filter_map(|e| match e.kind {
            lingo_schemas::EventKind::InstructionAdvanced(_) => Some(e.host_ns),
            _ => None,
        }));
        v
    };
    for (ta, tb) in a.takes.iter().zip(&b.takes) {
        let (sa, sb) = (stamps(ta), stamps(tb));
        assert_eq!(sa.len(), sb.len());
        let shift = sb[0] - sa[0];
        let off: Vec<usize> = (0..sa.len()).filter(|&i| sb[i] - sa[i] != shift).collect();
        let n = sa.len();
        assert!(off.is_empty(), "{} of {n} stamps of {} are not shifted alike", off.len(), s(tb));
    }
    let mut differ = Vec::new();
    let mut compare = |what: &str, x: &Path, y: &Path| {
        let (fx, fy) = (common::files(x), common::files(y));
        let names = |f: &[(String, Vec<u8>)]| f.iter().map(|e| e.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(&fx), names(&fy), "{what}: the same files");
        for ((name, bx), (_, by)) in fx.iter().zip(&fy) {
            if !same(name, bx, by) {
                differ.push(format!("{what}/{name}"));
            }
        }
    };
    compare("store", &a.store, &b.store);
    compare("run", &a.run, &b.run);
    for (x, y) in a.synth.iter().zip(&b.synth) {
        compare("synth", x, y);
    }
    compare("evaluator", &a.evaluator, &b.evaluator);
    compare("eval", &a.eval, &b.eval);
    assert!(differ.is_empty(), "two runs from the same fixture and seeds differ in {differ:?}");
}
