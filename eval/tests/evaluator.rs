//! The contrastive text-motion evaluator on a demo-like set (eight kinds of motion, each
//! with two texts, from random places and headings with noise): its loss falls; once trained
//! it ranks a motion's own text above the others far more often than chance; FID of its
//! features is 0 for a set against itself and small between two disjoint halves of the same
//! clips next to the FID between different kinds of motion; it saves and loads back to the
//! same features; and a config of another joint layout is refused.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::sync::OnceLock;

use lingo_eval::distribution::{fid, r_precision};
use lingo_eval::evaluator::{EvaluatorRun, Training, files};
use lingo_eval::evaluator_train::{
    EvalClip, EvaluatorOptions, Trained, loss_ends, train_evaluator,
};
use lingo_model::burn::tensor::Device;
use lingo_model::config::TextEncoderKind;
use lingo_model::text::{TextEncoder, minilm_dir};
use lingo_planner::rng::SplitMix64;
use lingo_synth::{Frame, standing};

/// The kinds of motion and their two texts each.
const KINDS: [(&str, &str); 8] = [
    ("walk forward", "go straight ahead"),
    ("sit down on the chair", "take a seat"),
    ("raise the right hand", "lift your right arm"),
    ("raise the left hand", "lift your left arm"),
    ("turn around", "face the other way"),
    ("walk backwards", "step back a few metres"),
    ("crouch down low", "squat to the floor"),
    ("stand still", "wait without moving"),
];

const RIGHT_ARM: [usize; 4] = [19, 21, 26, 27];
const LEFT_ARM: [usize; 4] = [18, 20, 24, 25];

/// Frame `t` of `n` of kind `k`, in the body's own frame (facing +Z from the origin).
fn pose(k: usize, t: f32, rest: &Frame) -> Frame {
    let mut f = *rest;
    let shift = |f: &mut Frame, d: [f32; 3]| {
        for j in f.iter_mut() {
            for c in 0..3 {
                j[c] += d[c];
            }
        }
    };
    match k {
        0 => shift(&mut f, [0.0, 0.0, 2.5 * t]),
        1 => shift(&mut f, [0.0, -0.45 * t, -0.2 * t]),
        2 | 3 => {
            let arm = if k == 2 { RIGHT_ARM } else { LEFT_ARM };
            for j in arm {
                f[j][1] += 0.6 * t;
                f[j][2] += 0.2 * t;
            }
        }
        4 => {
            let (s, c) = (std::f32::consts::PI * t).sin_cos();
            for j in f.iter_mut() {
                let (x, z) = (j[0], j[2]);
                j[0] = c * x + s * z;
                j[2] = -s * x + c * z;
            }
        }
        5 => shift(&mut f, [0.0, 0.0, -1.2 * t]),
        6 => {
            for j in f.iter_mut() {
                j[1] *= 1.0 - 0.45 * t;
            }
        }
        _ => {}
    }
    f
}

/// A clip of kind `k` placed at a random spot and heading, with a little noise per joint.
fn clip(k: usize, rng: &mut SplitMix64) -> Vec<Frame> {
    let rest = standing(0.0, 0.0, 0.0, 0.0);
    let n = 20 + rng.below(20);
    let (x0, z0) = (rng.uniform(-3.0, 3.0) as f32, rng.uniform(-3.0, 3.0) as f32);
    let h = (rng.uniform(-180.0, 180.0) as f32).to_radians();
    let (s, c) = h.sin_cos();
    (0..n)
        .map(|i| {
            let local = pose(k, i as f32 / (n - 1) as f32, &rest);
            local.map(|p| {
                let mut noise = || rng.uniform(-0.01, 0.01) as f32;
                [
                    x0 + c * p[0] + s * p[2] + noise(),
                    p[1] + noise(),
                    z0 - s * p[0] + c * p[2] + noise(),
                ]
            })
        })
        .collect()
}

/// Six clips of every kind, clip `i` of kind `k` at index `6k + i`.
fn demo_like() -> (Vec<EvalClip>, Vec<String>, Vec<usize>) {
    let mut rng = SplitMix64(11);
    let texts: Vec<String> =
        KINDS.iter().flat_map(|(a, b)| [a.to_string(), b.to_string()]).collect();
    let (mut clips, mut kinds) = (Vec::new(), Vec::new());
    for k in 0..KINDS.len() {
        for i in 0..6 {
            let motion = clip(k, &mut rng);
            clips.push(EvalClip { id: format!("k{k}-{i}"), motion, texts: vec![2 * k, 2 * k + 1] });
            kinds.push(k);
        }
    }
    (clips, texts, kinds)
}

struct Fixture {
    clips: Vec<EvalClip>,
    text_vecs: Vec<Vec<f32>>,
    kinds: Vec<usize>,
    trained: Trained,
}

/// The set, its MiniLM embeddings and an evaluator trained on it, once for every test; `None`
/// (skipped, or failing under CI) without MiniLM.
fn fixture() -> Option<&'static Fixture> {
    static F: OnceLock<Option<Fixture>> = OnceLock::new();
    F.get_or_init(|| {
        if minilm_dir().is_none() {
            lingo_testdata::missing("all-MiniLM-L6-v2", lingo_testdata::FETCH_TEST_DATA);
            return None;
        }
        let (clips, texts, kinds) = demo_like();
        let enc = TextEncoder::for_kind(TextEncoderKind::Minilm, &Device::flex()).unwrap();
        let refs: Vec<&str> = texts.iter().map(String::as_str).collect();
        let text_vecs = enc.embed(&refs).unwrap();
        let opts = EvaluatorOptions { steps: 300, batch: 16, ..Default::default() };
        let trained =
            train_evaluator(&clips, &text_vecs, TextEncoderKind::Minilm, &opts, |_, _| ()).unwrap();
        Some(Fixture { clips, text_vecs, kinds, trained })
    })
    .as_ref()
}

fn run_of(f: &Fixture) -> EvaluatorRun {
    EvaluatorRun {
        dir: "unsaved".into(),
        config: f.trained.config.clone(),
        training: Training {
            store: "demo-like".into(),
            split_config: "none".into(),
            clips: f.clips.iter().map(|c| c.id.clone()).collect(),
            held_out: vec![],
            steps: f.trained.losses.len(),
            batch: 16,
            seed: 0,
            loss_first: 0.0,
            loss_last: 0.0,
            notes: vec![],
        },
        model: f.trained.model.clone(),
        device: Device::flex(),
    }
}

fn features(run: &EvaluatorRun, clips: &[EvalClip]) -> Vec<Vec<f64>> {
    let m: Vec<&[Frame]> = clips.iter().map(|c| c.motion.as_slice()).collect();
    run.motion_features(&m).unwrap()
}

#[test]
fn the_contrastive_loss_falls_on_a_demo_like_set() {
    let Some(f) = fixture() else { return };
    let (first, last) = loss_ends(&f.trained.losses);
    let start = f.trained.losses[0];
    println!(
        "InfoNCE step 1 {start:.3}, first tenth {first:.3} -> last tenth {last:.3} over {} steps",
        f.trained.losses.len()
    );
    // 16 distinct texts a batch: an untrained evaluator is at chance, ln 16 = 2.77 (the first
    // tenth's mean already includes learning); a kind's two paraphrases share one motion, so
    // the floor is about ln 2 = 0.69
    assert!(start > 2.0, "{start}");
    assert!(last < first && last < 0.3 * start, "{start} ({first}) -> {last}");
}

#[test]
fn a_trained_evaluator_ranks_the_matching_text_above_the_mismatched() {
    let Some(f) = fixture() else { return };
    let run = run_of(f);
    let m = features(&run, &f.clips);
    // one text per clip: its first, among the other clips' texts of other kinds only
    let t = run.text_features(
        &f.clips.iter().map(|c| f.text_vecs[c.texts[0]].clone()).collect::<Vec<_>>(),
    );
    // R-precision over one clip per kind, so every other text is a mismatch; pool 8, chance 1/8
    let mut tops = Vec::new();
    for rep in 0..6 {
        let idx: Vec<usize> = (0..KINDS.len()).map(|k| 6 * k + rep).collect();
        assert!(idx.iter().enumerate().all(|(k, &i)| f.kinds[i] == k));
        let mm: Vec<Vec<f64>> = idx.iter().map(|&i| m[i].clone()).collect();
        let tt: Vec<Vec<f64>> = idx.iter().map(|&i| t[i].clone()).collect();
        tops.push(r_precision(&mm, &tt, 8, 3, &mut SplitMix64(rep as u64)).unwrap());
    }
    let top1 = tops.iter().map(|v| v[0]).sum::<f64>() / tops.len() as f64;
    let top3 = tops.iter().map(|v| v[2]).sum::<f64>() / tops.len() as f64;
    println!("R-precision top 1 {top1:.3}, top 3 {top3:.3} (chance 0.125, 0.375)");
    assert!(top1 > 0.6, "top 1 {top1}");
    assert!(top3 >= top1 && top3 > 0.8, "top 3 {top3}");
}

#[test]
fn fid_is_zero_against_itself_and_small_between_disjoint_halves() {
    let Some(f) = fixture() else { return };
    let run = run_of(f);
    let m = features(&run, &f.clips);
    let same = fid(&m, &m).unwrap();
    assert!(same.abs() < 1e-9, "FID of a set against itself {same}");
    let (even, odd): (Vec<_>, Vec<_>) =
        m.iter().cloned().enumerate().partition(|(i, _)| i % 2 == 0);
    let strip = |v: Vec<(usize, Vec<f64>)>| v.into_iter().map(|p| p.1).collect::<Vec<_>>();
    let halves = fid(&strip(even), &strip(odd)).unwrap();
    // the same number of clips, but walks and turns against sitting, crouching and arms
    let pick = |ks: &[usize]| -> Vec<Vec<f64>> {
        m.iter().zip(&f.kinds).filter(|(_, k)| ks.contains(k)).map(|(v, _)| v.clone()).collect()
    };
    let other = fid(&pick(&[0, 4, 5, 7]), &pick(&[1, 2, 3, 6])).unwrap();
    println!("FID: halves {halves:.4}, different kinds {other:.4}");
    assert!(halves < 0.25 * other, "halves {halves} vs different kinds {other}");
}

#[test]
fn an_evaluator_saves_and_loads_to_the_same_features_and_other_layouts_are_refused() {
    let Some(f) = fixture() else { return };
    let run = run_of(f);
    let dir = tempfile::tempdir().unwrap();
    run.save(dir.path()).unwrap();
    let back = EvaluatorRun::load(dir.path(), &Device::flex()).unwrap();
    let (a, b) = (features(&run, &f.clips[..5]), features(&back, &f.clips[..5]));
    let worst =
        a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}");
    let cpath = dir.path().join(files::CONFIG);
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cpath).unwrap()).unwrap();
    cfg["joints"] = 22.into();
    std::fs::write(&cpath, cfg.to_string()).unwrap();
    let err = EvaluatorRun::load(dir.path(), &Device::flex()).err().unwrap().to_string();
    assert!(err.contains("22 joints") && err.contains("config.json"), "{err}");
    let err = EvaluatorRun::load(&dir.path().join("nothing"), &Device::flex()).err().unwrap();
    assert!(err.to_string().contains("not an evaluator directory"), "{err}");
}
