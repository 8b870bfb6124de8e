//! The paper's interaction protocol: every held-out clip's text performed in its scene from
//! the clip's own first two frames, and the motions compared with the held-out clips by the
//! distribution metrics on the evaluator's features; beside them the same figures of the
//! held-out clips themselves (what a perfect model scores) and of a retrieval baseline (for
//! each held-out text, the training clip whose text embedding is closest; the evaluator
//! canonicalises every motion at its first frame, so placing that clip at the held-out
//! clip's start leaves its features as they are).

use lingo_model::burn::tensor::Device;
use lingo_model::config::TextEncoderKind;
use lingo_model::text::{TextCache, TextEncoder};
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_schemas::Stage;
use lingo_synth::{Frame, SceneView, StageGoal, Synthesizer};
use serde::Serialize;

use crate::distribution::{diversity, fid, precision_recall, r_precision};
use crate::error::EvalError;
use crate::store_clips::StoreClip;

/// Random pairs of the diversity figures.
pub const DIVERSITY_PAIRS: usize = 300;
/// Texts each motion is ranked among for R-precision (fewer when the set is smaller).
pub const R_PRECISION_POOL: usize = 32;
/// Neighbours of the precision/recall balls.
pub const PR_K: usize = 3;

/// One replication's distribution figures of a set of motions against the held-out clips;
/// a figure the set is too small for is `None`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DistFigures {
    /// FID against the held-out clips' features.
    pub fid: Option<f64>,
    /// Mean distance of random pairs of the set.
    pub diversity: Option<f64>,
    /// R-precision at ranks 1, 2 and 3 against the held-out texts.
    pub r_precision: Option<[f64; 3]>,
    /// k-NN precision, recall and F1 (k = 3) against the held-out clips.
    pub precision_recall_f1: Option<[f64; 3]>,
}

/// The figures of `generated` (row i made from held-out text i) against the held-out clips'
/// features `real` and text features `texts`.
pub fn dist_figures(
    real: &[Vec<f64>],
    generated: &[Vec<f64>],
    texts: &[Vec<f64>],
    rng: &mut SplitMix64,
) -> DistFigures {
    let r = r_precision(generated, texts, R_PRECISION_POOL, 3, rng).ok();
    DistFigures {
        fid: fid(real, generated).ok(),
        diversity: diversity(generated, DIVERSITY_PAIRS, rng).ok(),
        r_precision: r.map(|v| [v[0], v[1], v[2]]),
        precision_recall_f1: precision_recall(real, generated, PR_K)
            .ok()
            .map(|(p, r, f)| [p, r, f]),
    }
}

/// The planner's stage category of a store clip's stage.
pub fn category(stage: Stage) -> StageCategory {
    match stage {
        Stage::Locomotion => StageCategory::Locomotion,
        Stage::Grasp => StageCategory::Grasp,
        Stage::Interaction => StageCategory::Interaction,
        Stage::Release => StageCategory::Release,
    }
}

/// Performs a held-out clip's text in its scene from the clip's first two 10 fps frames
/// towards the clip's goal; the whole motion (those two frames first), 10 fps.
pub fn synthesize_clip(
    synth: &mut Synthesizer,
    view: &SceneView,
    clip: &StoreClip,
    seed: u64,
) -> Result<Vec<Frame>, EvalError> {
    if clip.motion.len() < 2 {
        return Err(EvalError::Empty { what: format!("held-out clip {}", clip.row.clip_id) });
    }
    let mut joints = clip.motion[..2].to_vec();
    let goal = StageGoal {
        step_id: 1,
        text: clip.row.text.clone(),
        category: category(clip.row.stage),
        goal: clip.row.goal,
    };
    let mut rng = SplitMix64(seed);
    synth.stage(view, &mut joints, &goal, &mut rng).map_err(|e| {
        EvalError::Protocol(format!("synthesizing held-out clip {}: {e}", clip.row.clip_id))
    })?;
    Ok(joints)
}

/// Sentence embeddings of `texts` by `kind`'s encoder.
pub fn embed_texts(
    kind: TextEncoderKind,
    texts: &[String],
    device: &Device,
) -> Result<Vec<Vec<f32>>, EvalError> {
    let err = |e: lingo_model::ModelError| EvalError::Protocol(format!("text encoder: {e}"));
    let mut cache = TextCache::new(TextEncoder::for_kind(kind, device).map_err(err)?);
    cache.warm(texts).map_err(err)?;
    texts.iter().map(|t| cache.get(t).map(<[f32]>::to_vec).map_err(err)).collect()
}

/// For each query embedding, the index of the candidate with the largest cosine similarity
/// (the retrieval baseline); `None` without candidates.
pub fn nearest_text(queries: &[Vec<f32>], candidates: &[Vec<f32>]) -> Option<Vec<usize>> {
    if candidates.is_empty() {
        return None;
    }
    let cos = |a: &[f32], b: &[f32]| {
        let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        let n = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
        dot / (n(a) * n(b))
    };
    Some(
        queries
            .iter()
            .map(|q| {
                (0..candidates.len())
                    .max_by(|&i, &j| cos(q, &candidates[i]).total_cmp(&cos(q, &candidates[j])))
                    .unwrap_or(0)
            })
            .collect(),
    )
}
