//! Batches of windows as tensors: normalised motion, voxel images, text embeddings, frame
//! indices (jittered in training), goals with their masks, and stage-end labels.

use lingo_model::burn::tensor::{Device, Tensor, TensorData};
use lingo_model::{Conditions, ModelConfig, Normalisation};
use lingo_planner::rng::SplitMix64;

use crate::voxels::VoxelCache;
use crate::windows::Window;

/// Everything a batch is drawn from.
pub struct Dataset {
    /// The windows.
    pub windows: Vec<Window>,
    /// Their voxels.
    pub voxels: VoxelCache,
    /// Embedding of each distinct text, by text id.
    pub text_vecs: Vec<Vec<f32>>,
    /// Normalised motion of each window, `W × F`.
    pub motion: Vec<Vec<f32>>,
}

/// One batch on a device.
pub struct Batch {
    /// Clean normalised windows `[B, W, F]`.
    pub x0: Tensor<3>,
    /// Their conditions.
    pub cond: Conditions,
    /// 1 where the stage ends in the window, `[B]`.
    pub ends: Tensor<1>,
}

impl Dataset {
    /// Normalises every window's motion with `norm`.
    pub fn new(
        windows: Vec<Window>,
        voxels: VoxelCache,
        text_vecs: Vec<Vec<f32>>,
        norm: &Normalisation,
    ) -> Dataset {
        let motion = windows
            .iter()
            .map(|w| {
                let mut m = w.motion.clone();
                norm.normalise(&mut m);
                m
            })
            .collect();
        Dataset { windows, voxels, text_vecs, motion }
    }

    /// The batch of windows `idx`; with `rng`, texts are drawn among the variants and frame
    /// indices jittered (training), else the first text and the exact index (validation).
    pub fn batch(
        &self,
        idx: &[usize],
        cfg: &ModelConfig,
        device: &Device,
        mut rng: Option<&mut SplitMix64>,
    ) -> Batch {
        let (b, w, f) = (idx.len(), cfg.motion.window, cfg.features());
        let g = cfg.scene.grid;
        let c = cfg.voxel_channels();
        let mut x0 = Vec::with_capacity(b * w * f);
        let mut vox = Vec::with_capacity(b * c * g * g);
        let mut text = Vec::with_capacity(b * 384);
        let mut frames = Vec::with_capacity(b);
        let (mut hand, mut hand_m, mut pel, mut pel_m, mut scene_m, mut ends) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for &i in idx {
            let win = &self.windows[i];
            x0.extend_from_slice(&self.motion[i]);
            self.voxels.image(i, cfg.scene.dual, &mut vox);
            let pick = match rng.as_deref_mut() {
                Some(r) if win.texts.len() > 1 => win.texts[r.below(win.texts.len())],
                _ => win.texts.first().copied().unwrap_or(usize::MAX),
            };
            match self.text_vecs.get(pick) {
                Some(v) => text.extend_from_slice(v),
                None => text.extend(std::iter::repeat_n(0.0, 384)),
            }
            frames.push(jittered(win.frame, cfg.text.frame_jitter, rng.as_deref_mut()));
            hand.extend(win.hand_goal.unwrap_or([0.0; 3]));
            hand_m.push(win.hand_goal.is_some() as u8 as f32);
            pel.extend(win.pelvis_goal.unwrap_or([0.0; 2]));
            pel_m.push(win.pelvis_goal.is_some() as u8 as f32);
            scene_m.push(win.use_scene as u8 as f32);
            ends.push(win.stage_ends as u8 as f32);
        }
        let t2 = |v: Vec<f32>, n: usize| Tensor::<2>::from_data(TensorData::new(v, [b, n]), device);
        Batch {
            x0: Tensor::from_data(TensorData::new(x0, [b, w, f]), device),
            cond: Conditions {
                voxels: Tensor::from_data(TensorData::new(vox, [b, c, g, g]), device),
                scene_mask: t2(scene_m, 1),
                text: t2(text, 384),
                frames,
                hand_goal: t2(hand, 3),
                hand_mask: t2(hand_m, 1),
                pelvis_goal: t2(pel, 2),
                pelvis_mask: t2(pel_m, 1),
            },
            ends: Tensor::from_data(TensorData::new(ends, [b]), device),
        }
    }
}

/// The frame index, jittered by up to ± `jitter` in training (never below 0; 0 stays 0 for
/// locomotion, whose index is always 0).
fn jittered(frame: u32, jitter: u32, rng: Option<&mut SplitMix64>) -> f32 {
    match rng {
        Some(r) if jitter > 0 && frame > 0 => {
            let j = r.below(2 * jitter as usize + 1) as i64 - jitter as i64;
            (frame as i64 + j).max(0) as f32
        }
        _ => frame as f32,
    }
}
