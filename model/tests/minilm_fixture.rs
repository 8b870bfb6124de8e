//! The burn MiniLM against an independent numpy BERT (scripts/minilm_numpy.py, with its own
//! pure-Python WordPiece): the same token ids, and embeddings to cosine >= 0.9999 on the
//! fixture's sentences.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_model::burn::tensor::Device;
use lingo_model::text::{MiniLm, minilm_dir};

#[derive(serde::Deserialize)]
struct Fixture {
    sentences: Vec<String>,
    token_ids: Vec<Vec<u32>>,
    embeddings: Vec<Vec<f32>>,
}

fn fixture() -> Fixture {
    let text = include_str!("fixtures/minilm.json");
    serde_json::from_str(text).expect("fixture parses")
}

/// The model, or a skip note (a failure under CI=true, where scripts/fetch-test-data ran).
fn model() -> Option<MiniLm> {
    let Some(dir) = minilm_dir() else {
        assert!(
            std::env::var_os("CI").is_none_or(|v| v != "true"),
            "CI=true but all-MiniLM-L6-v2 is missing: run scripts/fetch-test-data"
        );
        eprintln!(
            "skipped: all-MiniLM-L6-v2 not installed (scripts/fetch-test-data or LINGO_MINILM_DIR)"
        );
        return None;
    };
    Some(MiniLm::load(&dir, &Device::flex()).expect("MiniLM loads"))
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum();
    let na: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    dot / (na * nb)
}

#[test]
fn token_ids_equal_the_independent_wordpiece() {
    let Some(m) = model() else { return };
    let f = fixture();
    assert!(f.sentences.len() >= 20);
    for (s, want) in f.sentences.iter().zip(&f.token_ids) {
        assert_eq!(&m.token_ids(s).unwrap(), want, "tokens of {s:?}");
    }
}

#[test]
fn embeddings_equal_the_numpy_bert_to_cosine_0_9999() {
    let Some(m) = model() else { return };
    let f = fixture();
    let refs: Vec<&str> = f.sentences.iter().map(String::as_str).collect();
    // batched (padding to the longest) and one at a time must both match
    let batched = m.embed(&refs).unwrap();
    let mut worst = 1.0f64;
    for (i, (s, want)) in f.sentences.iter().zip(&f.embeddings).enumerate() {
        let single = m.embed(&[s.as_str()]).unwrap().remove(0);
        for got in [&batched[i], &single] {
            let c = cosine(got, want);
            worst = worst.min(c);
            assert!(c >= 0.9999, "{s:?}: cosine {c}");
            let norm: f32 = got.iter().map(|x| x * x).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-4, "{s:?}: norm {norm}");
        }
    }
    eprintln!("worst cosine over {} sentences: {worst:.8}", f.sentences.len());
}
