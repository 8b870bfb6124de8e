//! Training windows from the store: every clip at the model's rate (store frames at the
//! config's stride, each phase of the stride), cut into windows of W frames, each put in its
//! canonical frame with its goals, texts, frame index and stage-end label.

use std::collections::BTreeMap;

use lingo_model::ModelConfig;
use lingo_model::canonical::{Canonical, PELVIS, clamp_xz};
use lingo_postprocess::reader::Store;
use lingo_scene::voxel::VoxelStage;
use lingo_schemas::{ClipRow, GoalKind, Stage};

use crate::error::TrainError;

/// One training window.
#[derive(Debug, Clone)]
pub struct Window {
    /// Clip it was cut from.
    pub clip_id: String,
    /// Take and scene of the clip.
    pub take_id: String,
    /// Scene id.
    pub scene_id: String,
    /// The clip is a mirrored copy.
    pub mirrored: bool,
    /// Key of the validation split: the original clip, so mirrors follow their source.
    pub split_key: String,
    /// Canonical joints, `W × F` values (metres, not normalised).
    pub motion: Vec<f32>,
    /// The window's canonical frame in the world.
    pub canonical: Canonical,
    /// Pelvis of the first frame in the world.
    pub pelvis: [f32; 3],
    /// Frame index (model rate) of the first frame since the clip began; 0 for locomotion.
    pub frame: u32,
    /// Indices into [`WindowSet::texts`] of the clip's text and its variants.
    pub texts: Vec<usize>,
    /// Hand goal in the canonical frame.
    pub hand_goal: Option<[f32; 3]>,
    /// Pelvis goal (x, z) in the canonical frame, clamped.
    pub pelvis_goal: Option<[f32; 2]>,
    /// The scene token applies (false for hand-held interactions, as in the paper).
    pub use_scene: bool,
    /// Where the predictive voxel grid goes (world frame; a scene interaction's centre is
    /// replaced by its object's when the scene spec names it).
    pub voxel_stage: VoxelStage,
    /// The clip's object, if any.
    pub object_id: Option<String>,
    /// The clip's last frame falls inside the window's predicted frames.
    pub stage_ends: bool,
}

/// All windows of a store, and what was skipped.
#[derive(Debug, Default)]
pub struct WindowSet {
    /// The windows.
    pub windows: Vec<Window>,
    /// Distinct strings the windows refer to.
    pub texts: Vec<String>,
    /// Clips shorter than one window at the model's rate.
    pub short_clips: usize,
    /// Clips with non-finite joints.
    pub bad_clips: Vec<String>,
    /// Clips read.
    pub clips: usize,
}

/// Reads every clip of `store` and cuts it into windows (window stride 1 at the model rate,
/// all phases of the store-to-model stride).
pub fn build(store: &Store, cfg: &ModelConfig) -> Result<WindowSet, TrainError> {
    let clips = store.clips().map_err(TrainError::Store)?;
    let mut set = WindowSet::default();
    let mut text_ids: BTreeMap<String, usize> = BTreeMap::new();
    for clip in &clips {
        set.clips += 1;
        let frames = store.clip_frames(clip).map_err(TrainError::Store)?;
        let joints: Vec<&[[f32; 3]]> = frames.iter().map(|f| f.joints.as_slice()).collect();
        if joints.iter().any(|j| j.iter().flatten().any(|v| !v.is_finite())) {
            set.bad_clips.push(clip.clip_id.clone());
            continue;
        }
        let texts = clip_texts(clip, &mut text_ids, &mut set.texts);
        let made = clip_windows(clip, &joints, cfg, &texts, &mut set.windows);
        if made == 0 {
            set.short_clips += 1;
        }
    }
    Ok(set)
}

fn clip_texts(
    clip: &ClipRow,
    ids: &mut BTreeMap<String, usize>,
    all: &mut Vec<String>,
) -> Vec<usize> {
    let mut out = Vec::new();
    for t in std::iter::once(&clip.text).chain(&clip.text_variants) {
        let t = t.trim();
        if t.is_empty() {
            continue;
        }
        let id = *ids.entry(t.to_string()).or_insert_with(|| {
            all.push(t.to_string());
            all.len() - 1
        });
        if !out.contains(&id) {
            out.push(id);
        }
    }
    out
}

/// Cuts one clip's frames; returns how many windows it gave.
fn clip_windows(
    clip: &ClipRow,
    joints: &[&[[f32; 3]]],
    cfg: &ModelConfig,
    texts: &[usize],
    out: &mut Vec<Window>,
) -> usize {
    let (w, h, stride) = (cfg.motion.window, cfg.motion.history, cfg.motion.stride);
    let mut made = 0;
    for phase in 0..stride {
        let seq: Vec<&[[f32; 3]]> = joints.iter().skip(phase).step_by(stride).copied().collect();
        if seq.len() < w {
            continue;
        }
        let last = seq.len() - 1;
        for start in 0..=(seq.len() - w) {
            let ends = (start + h..start + w).contains(&last);
            out.push(window(clip, &seq[start..start + w], start as u32, ends, cfg, texts));
            made += 1;
        }
    }
    made
}

fn window(
    clip: &ClipRow,
    frames: &[&[[f32; 3]]],
    start: u32,
    stage_ends: bool,
    cfg: &ModelConfig,
    texts: &[usize],
) -> Window {
    let canonical = Canonical::of_frame(frames[0]);
    let motion: Vec<f32> =
        frames.iter().flat_map(|j| j.iter().flat_map(|p| canonical.to_local(*p))).collect();
    let pelvis = frames[0][PELVIS];
    let locomotion = clip.stage == Stage::Locomotion;
    let (hand_goal, pelvis_goal) = match (clip.goal_kind, clip.goal) {
        (GoalKind::Hand, Some(g)) => (Some(canonical.to_local(g)), None),
        (GoalKind::Pelvis, Some(g)) => {
            (None, Some(clamp_xz(canonical.to_local(g), cfg.motion.pelvis_goal_clamp)))
        }
        _ => (None, None),
    };
    let hand_held = clip.goal_kind == GoalKind::None || clip.goal_kind == GoalKind::Hand;
    let voxel_stage = match (clip.stage, clip.goal) {
        (Stage::Locomotion, Some(goal)) => VoxelStage::Locomotion { goal },
        (Stage::Interaction, Some(object_center)) if !hand_held => {
            VoxelStage::SceneInteraction { object_center }
        }
        _ => VoxelStage::HandHeld,
    };
    Window {
        clip_id: clip.clip_id.clone(),
        take_id: clip.take_id.clone(),
        scene_id: clip.scene_id.clone(),
        mirrored: clip.mirrored,
        split_key: clip.source_clip_id.clone().unwrap_or_else(|| clip.clip_id.clone()),
        motion,
        canonical,
        pelvis,
        frame: if locomotion { 0 } else { start },
        texts: texts.to_vec(),
        hand_goal,
        pelvis_goal,
        // hand-held interactions and motion without a scene get no scene token
        use_scene: !(clip.stage == Stage::Interaction && clip.goal_kind == GoalKind::None)
            && clip.scene_id != lingo_postprocess::store::NO_SCENE,
        voxel_stage,
        object_id: clip.object_id.clone(),
        stage_ends,
    }
}
