//! The autoregressive rollout: each window takes the last two frames as history, is put in
//! its canonical frame with the stage's goal and the voxels around the character, and adds
//! 14 new frames; a stage ends when the scheduler passes its threshold (walking: within 1 m of
//! the target) or at the time limit.

use lingo_model::burn::tensor::{Device, Tensor, TensorData};
use lingo_model::canonical::{Canonical, clamp_xz};
use lingo_model::diffusion::{Sampler, Sampling, sample};
use lingo_model::text::{TextCache, TextEncoder};
use lingo_model::{Conditions, Normalisation, Run, Schedule};
use lingo_planner::decompose::StageCategory;
use lingo_planner::rng::SplitMix64;
use lingo_scene::grid::OccupancyGrid;
use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::voxel::{VoxelStage, dual_voxels};
use lingo_scene::walkable::WalkableMap;
use serde::Serialize;

use crate::error::SynthError;
use crate::guidance::Guidance;
use crate::start::Frame;

/// Walking ends within this distance of its target (metres, horizontal).
pub const WALK_DONE_M: f32 = 1.0;
/// The pelvis sub-goal is at most this far along the path (metres).
pub const SUBGOAL_M: f32 = 0.8;

/// One stage to perform.
#[derive(Debug, Clone)]
pub struct StageGoal {
    /// Its number, from 1.
    pub step_id: u32,
    /// The text the model is conditioned on.
    pub text: String,
    /// Walk, grasp, interaction or release.
    pub category: StageCategory,
    /// World target: walk target or pelvis anchor (walk, interaction), index-finger target
    /// (grasp, release); none for hand-held interactions.
    pub goal: Option<[f32; 3]>,
}

/// How a stage ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The scheduler said so.
    Scheduler,
    /// Walking came within [`WALK_DONE_M`] of its target.
    Reached,
    /// The time limit ran out (a warning in the report).
    Limit,
}

/// What one stage produced.
#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    /// Stage number.
    pub step_id: u32,
    /// Its text.
    pub text: String,
    /// Frames of the whole motion this stage wrote, `start..end` at 10 fps.
    pub frames: (usize, usize),
    /// How it ended.
    pub ending: Ending,
    /// Windows sampled.
    pub windows: usize,
    /// Mean wall time per window, seconds.
    pub seconds_per_window: f64,
    /// Distance at the stage's last frame from its goal to the pelvis (horizontal, for walks;
    /// 3D for scene interactions) or to the left/right index finger, whichever is nearer
    /// (grasp, release); none without a goal.
    pub goal_error_m: Option<f32>,
}

/// The scene as the rollout sees it.
pub struct SceneView<'a> {
    /// Scene id, for messages.
    pub id: &'a str,
    /// Occupancy of the static scene.
    pub grid: &'a OccupancyGrid,
    /// Walkable floor.
    pub walkable: &'a WalkableMap,
}

/// A trained (or freshly initialised) model ready to roll out.
pub struct Synthesizer {
    run: Run,
    device: Device,
    texts: TextCache,
    schedule: Schedule,
    /// DDPM or DDIM.
    pub sampler: Sampler,
    /// Longest stage, seconds of motion.
    pub stage_limit_s: f32,
    /// Penetration guidance, when on.
    pub guidance: Option<Guidance>,
}

impl Synthesizer {
    /// Wraps a loaded run; its text encoder is the one its config names.
    pub fn new(run: Run, device: Device, sampler: Sampler) -> Result<Synthesizer, SynthError> {
        let encoder = TextEncoder::for_kind(run.config.text.encoder, &device)?;
        let schedule = Schedule::new(&run.config.diffusion);
        Ok(Synthesizer {
            run,
            device,
            texts: TextCache::new(encoder),
            schedule,
            sampler,
            stage_limit_s: 20.0,
            guidance: None,
        })
    }

    /// The run in use.
    pub fn run(&self) -> &Run {
        &self.run
    }

    /// Performs `stage` after `motion` (at least two frames, 10 fps), appending its frames.
    pub fn stage(
        &mut self,
        scene: &SceneView,
        motion: &mut Vec<Frame>,
        stage: &StageGoal,
        rng: &mut SplitMix64,
    ) -> Result<StageReport, SynthError> {
        let cfg = self.run.config.clone();
        let new = cfg.motion.window - cfg.motion.history;
        let start = motion.len();
        let max_frames = (self.stage_limit_s * 10.0).ceil() as usize;
        let (mut windows, started) = (0, std::time::Instant::now());
        let ending = loop {
            if stage.category == StageCategory::Locomotion && near(motion, stage.goal) {
                break Ending::Reached;
            }
            if motion.len() - start >= max_frames {
                break Ending::Limit;
            }
            let (frames, prob) =
                self.window(scene, motion, stage, (motion.len() - start) as f32, rng)?;
            motion.extend_from_slice(&frames[cfg.motion.history..cfg.motion.history + new]);
            windows += 1;
            if stage.category != StageCategory::Locomotion
                && prob.is_some_and(|p| p > cfg.scheduler.threshold)
            {
                break Ending::Scheduler;
            }
        };
        Ok(StageReport {
            step_id: stage.step_id,
            text: stage.text.clone(),
            frames: (start, motion.len()),
            ending,
            windows,
            seconds_per_window: started.elapsed().as_secs_f64() / windows.max(1) as f64,
            goal_error_m: goal_error(motion, stage),
        })
    }

    /// Samples one window after `motion`; returns its W world frames and the scheduler's
    /// probability that the stage ends in it.
    fn window(
        &mut self,
        scene: &SceneView,
        motion: &[Frame],
        stage: &StageGoal,
        since: f32,
        rng: &mut SplitMix64,
    ) -> Result<(Vec<Frame>, Option<f32>), SynthError> {
        let cfg = self.run.config.clone();
        let cfg = &cfg;
        let h = cfg.motion.history;
        let hist = &motion[motion.len() - h..];
        let canon = Canonical::of_frame(&hist[0]);
        let pelvis = hist[0][0];
        let (goal_world, vstage) = self.goal_for(scene, pelvis, stage)?;
        let cond = self.conditions(scene, &canon, pelvis, stage, goal_world, vstage, since)?;
        let mut x: Vec<f32> =
            hist.iter().flat_map(|f| f.iter().flat_map(|p| canon.to_local(*p))).collect();
        self.run.norm.normalise(&mut x);
        let f = cfg.features();
        let history = Tensor::<3>::from_data(TensorData::new(x, [1, h, f]), &self.device);
        let total = self.denoising_steps();
        let (norm, guidance) = (&self.run.norm, self.guidance.as_ref());
        let mut calls = 0usize;
        let mut guide = |_t: usize, x0: Tensor<3>| -> Tensor<3> {
            calls += 1;
            match guidance {
                Some(g) if calls + g.config.last_steps > total && g.config.weight > 0.0 => {
                    guide_window(g, norm, &canon, h, x0)
                }
                _ => x0,
            }
        };
        let how = Sampling { sampler: self.sampler, rng, guide: Some(&mut guide) };
        let out = sample(&self.run.denoiser, cfg, &self.schedule, &cond, history, how);
        let prob = self
            .run
            .scheduler
            .as_ref()
            .map(|s| s.probability(out.clone(), &cond).into_scalar::<f32>());
        let frames = to_world(norm, &canon, out);
        Ok((frames, prob))
    }

    /// Denoising steps of one sample with the sampler in use.
    fn denoising_steps(&self) -> usize {
        let steps = self.schedule.steps();
        match self.sampler {
            Sampler::Ddpm => steps,
            Sampler::Ddim(n) => n.clamp(1, steps),
        }
    }

    /// The world goal of this window and where the predictive voxels go.
    fn goal_for(
        &self,
        scene: &SceneView,
        pelvis: [f32; 3],
        stage: &StageGoal,
    ) -> Result<(Option<[f32; 3]>, VoxelStage), SynthError> {
        let bad = |m: &str| SynthError::Stage {
            step_id: stage.step_id,
            text: stage.text.clone(),
            message: m.into(),
        };
        Ok(match (stage.category, stage.goal) {
            (StageCategory::Locomotion, Some(target)) => {
                // reachability from the start is checked before the rollout; a character
                // that has since left the walkable floor (an untrained model's can) is given
                // the target itself
                let sub = subgoal(scene.walkable, pelvis, target).unwrap_or(target);
                (Some(sub), VoxelStage::Locomotion { goal: sub })
            }
            (StageCategory::Locomotion, None) => return Err(bad("a walk needs a target")),
            (StageCategory::Interaction, Some(g)) => {
                (Some(g), VoxelStage::SceneInteraction { object_center: g })
            }
            (StageCategory::Grasp | StageCategory::Release, Some(g)) => {
                (Some(g), VoxelStage::HandHeld)
            }
            (StageCategory::Grasp | StageCategory::Release, None) => {
                return Err(bad("a grasp or release needs a hand target"));
            }
            (StageCategory::Interaction, None) => (None, VoxelStage::HandHeld),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn conditions(
        &mut self,
        scene: &SceneView,
        canon: &Canonical,
        pelvis: [f32; 3],
        stage: &StageGoal,
        goal: Option<[f32; 3]>,
        vstage: VoxelStage,
        since: f32,
    ) -> Result<Conditions, SynthError> {
        let text = self.texts.get(&stage.text)?.to_vec();
        let cfg = &self.run.config;
        let d = &self.device;
        let vox = dual_voxels(scene.grid, pelvis, canon.heading_deg, vstage);
        let mut img: Vec<f32> = vox.current.data.iter().map(|&v| v as f32).collect();
        if cfg.scene.dual {
            img.extend(vox.predictive.data.iter().map(|&v| v as f32));
        }
        let (g, c) = (cfg.scene.grid, cfg.voxel_channels());
        let local = goal.map(|g| canon.to_local(g));
        let (hand, pel) = match stage.category {
            StageCategory::Grasp | StageCategory::Release => (local, None),
            _ => (None, local.map(|l| clamp_xz(l, cfg.motion.pelvis_goal_clamp))),
        };
        let t2 = |v: Vec<f32>, n: usize| Tensor::<2>::from_data(TensorData::new(v, [1, n]), d);
        let scene_on = !(stage.category == StageCategory::Interaction && goal.is_none());
        Ok(Conditions {
            voxels: Tensor::from_data(TensorData::new(img, [1, c, g, g]), d),
            scene_mask: t2(vec![scene_on as u8 as f32], 1),
            text: t2(text, 384),
            frames: vec![if stage.category == StageCategory::Locomotion { 0.0 } else { since }],
            hand_goal: t2(hand.unwrap_or([0.0; 3]).to_vec(), 3),
            hand_mask: t2(vec![hand.is_some() as u8 as f32], 1),
            pelvis_goal: t2(pel.unwrap_or([0.0; 2]).to_vec(), 2),
            pelvis_mask: t2(vec![pel.is_some() as u8 as f32], 1),
        })
    }
}

/// World frames of a window of normalised features `[1, W, F]` in the canonical frame.
fn to_world(norm: &Normalisation, canon: &Canonical, x: Tensor<3>) -> Vec<Frame> {
    let f = x.dims()[2];
    let mut v: Vec<f32> = x.into_data().try_to_vec::<f32>().unwrap_or_default();
    norm.denormalise(&mut v);
    v.chunks(f)
        .map(|fr| {
            let mut out = [[0f32; 3]; 28];
            for (j, p) in fr.chunks(3).take(28).enumerate() {
                out[j] = canon.to_world([p[0], p[1], p[2]]);
            }
            out
        })
        .collect()
}

/// The guidance step on the predicted clean window `x0` (its frames after the `h` history
/// frames), back in normalised features.
fn guide_window(
    g: &Guidance,
    norm: &Normalisation,
    canon: &Canonical,
    h: usize,
    x0: Tensor<3>,
) -> Tensor<3> {
    let [b, w, f] = x0.dims();
    let device = x0.device();
    let mut frames = to_world(norm, canon, x0);
    for (i, fr) in frames.iter_mut().enumerate() {
        if i % w >= h {
            g.step(fr);
        }
    }
    let mut v: Vec<f32> =
        frames.iter().flat_map(|fr| fr.iter().flat_map(|p| canon.to_local(*p))).collect();
    norm.normalise(&mut v);
    Tensor::from_data(TensorData::new(v, [b, w, f]), &device)
}

/// How far the last frame is from the stage's goal (see [`StageReport::goal_error_m`]).
fn goal_error(motion: &[Frame], stage: &StageGoal) -> Option<f32> {
    let (g, last) = (stage.goal?, motion.last()?);
    let d = |p: [f32; 3], flat: bool| {
        let dy = if flat { 0.0 } else { p[1] - g[1] };
        ((p[0] - g[0]).powi(2) + dy * dy + (p[2] - g[2]).powi(2)).sqrt()
    };
    Some(match stage.category {
        StageCategory::Locomotion => d(last[0], true),
        StageCategory::Interaction => d(last[0], false),
        // the first index joints of the left and right hands among the 28
        StageCategory::Grasp | StageCategory::Release => d(last[24], false).min(d(last[26], false)),
    })
}

/// Whether the last frame's pelvis is within [`WALK_DONE_M`] of `goal` (horizontally).
fn near(motion: &[Frame], goal: Option<[f32; 3]>) -> bool {
    let (Some(g), Some(last)) = (goal, motion.last()) else { return false };
    let p = last[0];
    ((p[0] - g[0]).powi(2) + (p[2] - g[2]).powi(2)).sqrt() <= WALK_DONE_M
}

/// The point [`SUBGOAL_M`] along the A* path from `from` towards `target` (the target itself
/// when nearer); `None` when no path connects them.
pub fn subgoal(map: &WalkableMap, from: [f32; 3], target: [f32; 3]) -> Option<[f32; 3]> {
    let start = map.nearest_walkable(from[0], from[2], 0.5).map(|p| [p[0], from[1], p[1]])?;
    let goal = map.nearest_walkable(target[0], target[2], 1.0).map(|p| [p[0], target[1], p[1]])?;
    let path = find_path(map, start, goal, PathOptions { simplify: true })?;
    let mut left = SUBGOAL_M;
    for seg in path.waypoints.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
        if len >= left && len > 0.0 {
            let k = left / len;
            return Some([a[0] + k * (b[0] - a[0]), from[1], a[2] + k * (b[2] - a[2])]);
        }
        left -= len;
    }
    path.waypoints.last().copied()
}
