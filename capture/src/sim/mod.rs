//! The simulated actor: performs a seeded Markov plan in a scene, as a person in the VICON
//! volume would, so that the daemon records sessions without hardware.
//!
//! The actor plans its steps up front ([`lingo_planner::MarkovPlanner`], seeded) and lays them
//! on a timeline. [`SimActor::pose_at`] gives the AMASS pose (165) and root translation at any
//! time:
//! * **locomotion** follows the A* path (`lingo_scene::path::find_path`) on the planner's
//!   walkable map at a fixed walking speed, heading along the path; the gait is a
//!   **procedural stand-in** (hips, knees and shoulders swinging with the stride phase), to be
//!   replaced by retargeted clips;
//! * **turning** blends the heading; **posture changes** blend analytic poses (sit: hips −90°
//!   about x, knees +90°; lie: root turned onto the back; kneel, squat, bend) per joint by
//!   quaternion slerp, with the pelvis moving to the seat's pelvis anchor, raised by the depth
//!   the seated pose would sink into the furniture;
//! * **reaching** is two-bone IK: the elbow bends so that the shoulder–wrist distance
//!   matches the distance to the hand target (law of cosines), and the shoulder swings that
//!   line onto the target (minimal rotation), blended in and out over the step;
//! * **looking around** (off by default, [`SimConfig::look_around_deg`]): the head turns and
//!   nods on top of all of that, as for the VR-to-VICON calibration.
//!
//! The streams ([`source`]) pose the mesh, place the markers of the layout, convert to VICON
//! (Z up, mm) and add noise, occlusions, label swaps and dropouts; the headset stream is the
//! head joint with a fixed offset. Everything depends only on the seed.

pub mod source;

use std::sync::Arc;

use lingo_body::{BodyModel, BodyParams, BoundMarkers, MarkerLayout, POSE_LEN, SkinWorkspace};
use lingo_planner::catalogue::Posture;
use lingo_planner::context::PlanContext;
use lingo_planner::state::Location;
use lingo_planner::{Instruction, MarkovPlanner, PlanConfig, PlanStep};
use lingo_scene::Scene;
use lingo_scene::path::{PathOptions, find_path};
use lingo_scene::query::SceneQuery;
use lingo_schemas::Hand;
use nalgebra::{UnitQuaternion, Vector3};

pub use source::{SimHeadsetSource, SimMarkerSource, SimPlanner};

/// Joint indices of the SMPL-X tree used here.
mod joint {
    pub const PELVIS: usize = 0;
    pub const L_HIP: usize = 1;
    pub const R_HIP: usize = 2;
    pub const SPINE1: usize = 3;
    pub const L_KNEE: usize = 4;
    pub const R_KNEE: usize = 5;
    pub const SPINE2: usize = 6;
    pub const L_COLLAR: usize = 13;
    pub const R_COLLAR: usize = 14;
    pub const HEAD: usize = 15;
    pub const L_SHOULDER: usize = 16;
    pub const R_SHOULDER: usize = 17;
    pub const L_ELBOW: usize = 18;
    pub const R_ELBOW: usize = 19;
    pub const L_WRIST: usize = 20;
    pub const R_WRIST: usize = 21;
}

/// Why the simulated actor could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene could not be prepared for planning or queries.
    #[error("simulated actor: scene '{scene}': {message}")]
    Scene {
        /// Scene id.
        scene: String,
        /// What failed.
        message: String,
    },
    /// The body model or marker layout failed (boxed: the body error is large).
    #[error("simulated actor: body: {0}")]
    Body(Box<lingo_body::BodyError>),
}

impl From<lingo_body::BodyError> for SimError {
    fn from(e: lingo_body::BodyError) -> SimError {
        SimError::Body(Box::new(e))
    }
}

/// Settings of the simulated actor and its streams.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Seed of the plan and of the noise.
    pub seed: u64,
    /// Length of the performance, s (the plan is extended until it covers it).
    pub duration_s: f64,
    /// Marker frame rate, Hz.
    pub marker_rate_hz: f64,
    /// Headset sample rate, Hz.
    pub headset_rate_hz: f64,
    /// Gaussian noise on every marker coordinate, mm (σ).
    pub noise_mm: f64,
    /// Probability that a marker is occluded in a frame.
    pub occlusion_prob: f64,
    /// Probability per frame that two markers swap labels.
    pub swap_prob: f64,
    /// Probability that a whole frame is dropped (a frame-number gap).
    pub dropout_prob: f64,
    /// Headset position relative to the head joint, in the head's frame, m.
    pub headset_offset: [f64; 3],
    /// Pace the streams on the host clock (false: as fast as pulled).
    pub pace: bool,
    /// Walking speed of the procedural gait, m/s (the captured cycle walks at its own speed).
    pub walk_speed_mps: f64,
    /// VICON subject name.
    pub subject: String,
    /// Directory of the CMU BVH clips the walk cycle is retargeted from (`None`, or clips
    /// missing: the procedural gait).
    pub motion_dir: Option<std::path::PathBuf>,
    /// Directory of the DeepMimic clips (`humanoid3d_walk.txt`, ...), whose walk stands in
    /// when the CMU clips are missing (`None`, or missing too: the procedural gait).
    pub deepmimic_dir: Option<std::path::PathBuf>,
    /// Amplitude of a head look-around over the whole performance, degrees (0: none): the
    /// head turns (yaw) and nods (pitch) through ± this angle with periods of 3.1 s and
    /// 2.3 s, as an actor does for the VR-to-VICON calibration, whose estimator needs head
    /// rotations about more than one axis.
    pub look_around_deg: f64,
    /// Tilt of the VICON world about its x axis, degrees, on top of the axis turn (0: VICON's
    /// floor is the stage's): a lab whose VICON origin was set on a slope, or in a Y-up
    /// convention (90°). The live calibration has to find it; the fixed turn cannot.
    pub vicon_tilt_deg: f64,
}

/// Where `scripts/fetch-test-data` unpacks the DeepMimic clips: `LINGO_DEEPMIMIC_DIR`, else
/// `~/.cache/lingo/data/deepmimic` when it exists.
pub fn default_deepmimic_dir() -> Option<std::path::PathBuf> {
    if let Some(d) = std::env::var_os("LINGO_DEEPMIMIC_DIR") {
        return Some(d.into());
    }
    let d = std::path::PathBuf::from(std::env::var_os("HOME")?).join(".cache/lingo/data/deepmimic");
    d.is_dir().then_some(d)
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 0,
            duration_s: 60.0,
            marker_rate_hz: 120.0,
            headset_rate_hz: 90.0,
            noise_mm: 0.5,
            occlusion_prob: 0.01,
            swap_prob: 0.001,
            dropout_prob: 0.0,
            headset_offset: [0.0, 0.08, 0.10],
            pace: true,
            walk_speed_mps: 1.0,
            subject: "actor".into(),
            motion_dir: Some(lingo_body::bvh::CMU_BVH_DIR.into()),
            deepmimic_dir: default_deepmimic_dir(),
            look_around_deg: 0.0,
            vicon_tilt_deg: 0.0,
        }
    }
}

/// The stream settings of the simulated actor as a daemon config file writes them
/// (`[sim]` table); absent keys keep the [`SimConfig`] defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// Marker frame rate, Hz.
    pub marker_rate_hz: f64,
    /// Headset sample rate, Hz.
    pub headset_rate_hz: f64,
    /// Marker noise σ, mm.
    pub noise_mm: f64,
    /// Per-marker, per-frame occlusion probability.
    pub occlusion_prob: f64,
    /// Per-frame label-swap probability.
    pub swap_prob: f64,
    /// Per-frame dropout probability.
    pub dropout_prob: f64,
    /// Head look-around amplitude, degrees (see [`SimConfig::look_around_deg`]).
    pub look_around_deg: f64,
    /// Walk with a captured cycle when its clips are installed (CMU, else DeepMimic); false:
    /// always the procedural gait, so the performance is the same on every machine.
    pub captured_gait: bool,
    /// Tilt of the VICON world, degrees (see [`SimConfig::vicon_tilt_deg`]).
    pub vicon_tilt_deg: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        let d = SimConfig::default();
        SimSettings {
            marker_rate_hz: d.marker_rate_hz,
            headset_rate_hz: d.headset_rate_hz,
            noise_mm: d.noise_mm,
            occlusion_prob: d.occlusion_prob,
            swap_prob: d.swap_prob,
            dropout_prob: d.dropout_prob,
            look_around_deg: d.look_around_deg,
            captured_gait: true,
            vicon_tilt_deg: d.vicon_tilt_deg,
        }
    }
}

impl SimSettings {
    /// These settings over `base` (rates must be positive, probabilities in [0, 1], noise
    /// non-negative, the look-around in [0°, 90°], the tilt in [-180°, 180°]; out-of-range
    /// values keep the base's).
    /// Without `captured_gait` the base's clip directories are dropped.
    pub fn apply(&self, base: SimConfig) -> SimConfig {
        let rate = |v: f64, d: f64| if v.is_finite() && v > 0.0 { v } else { d };
        let prob = |v: f64, d: f64| if (0.0..=1.0).contains(&v) { v } else { d };
        SimConfig {
            marker_rate_hz: rate(self.marker_rate_hz, base.marker_rate_hz),
            headset_rate_hz: rate(self.headset_rate_hz, base.headset_rate_hz),
            noise_mm: if self.noise_mm.is_finite() && self.noise_mm >= 0.0 {
                self.noise_mm
            } else {
                base.noise_mm
            },
            occlusion_prob: prob(self.occlusion_prob, base.occlusion_prob),
            swap_prob: prob(self.swap_prob, base.swap_prob),
            dropout_prob: prob(self.dropout_prob, base.dropout_prob),
            look_around_deg: if (0.0..=90.0).contains(&self.look_around_deg) {
                self.look_around_deg
            } else {
                base.look_around_deg
            },
            vicon_tilt_deg: if (-180.0..=180.0).contains(&self.vicon_tilt_deg) {
                self.vicon_tilt_deg
            } else {
                base.vicon_tilt_deg
            },
            motion_dir: if self.captured_gait { base.motion_dir.clone() } else { None },
            deepmimic_dir: if self.captured_gait { base.deepmimic_dir.clone() } else { None },
            ..base
        }
    }
}

/// One step of the plan placed on the timeline.
#[derive(Debug, Clone)]
struct Performed {
    start: f64,
    end: f64,
    step: PlanStep,
    /// Walk polyline (x, z) with cumulative lengths; empty when not walking.
    path: Vec<[f64; 2]>,
    cum: Vec<f64>,
    /// Time spent walking, s (from `start`).
    walk_s: f64,
    /// Pelvis raise of the before / after posture (furniture clearance), m.
    lift: [f64; 2],
    /// Horizontal shift (x, z) of the root at the start / end of the step that keeps the
    /// body out of nearby furniture and walls (see [`SimActor::clear_furniture`]), m.
    shift: [[f64; 2]; 2],
    /// In-step clearance: root offset (x, lift, z) at evenly spaced knots over an in-place
    /// step, zero at both ends, linear between (see [`SimActor::clear_transition`]), m.
    bump: [[f64; 3]; BUMP_KNOTS],
}

/// The most the body is raised to climb out of a seat or bed it sank into, m.
const MAX_SEAT_CLIMB_M: f64 = 0.8;

/// Knots of the in-step clearance track (both end knots stay zero).
const BUMP_KNOTS: usize = 13;

/// The in-step clearance offset at fraction `x` of the step.
fn bump_at(bump: &[[f64; 3]; BUMP_KNOTS], x: f64) -> [f64; 3] {
    let f = x.clamp(0.0, 1.0) * (BUMP_KNOTS - 1) as f64;
    let i = (f.floor() as usize).min(BUMP_KNOTS - 2);
    let w = f - i as f64;
    let (a, b) = (bump[i], bump[i + 1]);
    [a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w]
}

/// The simulated actor: a seeded plan laid on a timeline, posable at any time.
pub struct SimActor {
    cfg: SimConfig,
    scene_id: String,
    model: &'static BodyModel,
    layout: BoundMarkers,
    marker_names: Vec<String>,
    steps: Vec<Performed>,
    object_ids: Vec<String>,
    /// The captured walk cycle (CMU clip retargeted to the body), if it could be loaded.
    walk: Option<lingo_body::retarget::WalkCycle>,
    /// Walking speed along paths, m/s (the walk cycle's own speed when there is one).
    walk_speed: f64,
    /// Leg vertices (every third below the rest pelvis) that rest on the floor.
    floor_vertices: Vec<u32>,
    query: SceneQuery,
}

impl std::fmt::Debug for SimActor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimActor")
            .field("scene", &self.scene_id)
            .field("steps", &self.steps.len())
            .finish()
    }
}

fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut a = a % t;
    if a > std::f64::consts::PI {
        a -= t;
    } else if a < -std::f64::consts::PI {
        a += t;
    }
    a
}

fn lerp_angle(a: f64, b: f64, w: f64) -> f64 {
    a + wrap_angle(b - a) * w
}

fn set(pose: &mut [f64], j: usize, aa: [f64; 3]) {
    pose[3 * j..3 * j + 3].copy_from_slice(&aa);
}

/// The analytic pose of a posture (root orientation excluded), AMASS layout.
fn posture_pose(p: Posture) -> Vec<f64> {
    use joint::*;
    let mut pose = vec![0.0; POSE_LEN];
    let h = std::f64::consts::FRAC_PI_2;
    // Arms down at the sides (the model rests in a T pose).
    set(&mut pose, L_SHOULDER, [0.0, 0.0, -1.45]);
    set(&mut pose, R_SHOULDER, [0.0, 0.0, 1.45]);
    match p {
        Posture::Standing | Posture::Lying => {}
        Posture::Sitting => {
            set(&mut pose, L_HIP, [-h, 0.0, 0.0]);
            set(&mut pose, R_HIP, [-h, 0.0, 0.0]);
            set(&mut pose, L_KNEE, [h, 0.0, 0.0]);
            set(&mut pose, R_KNEE, [h, 0.0, 0.0]);
        }
        Posture::Kneeling => {
            set(&mut pose, L_KNEE, [h, 0.0, 0.0]);
            set(&mut pose, R_KNEE, [h, 0.0, 0.0]);
        }
        Posture::Squatting => {
            set(&mut pose, L_HIP, [-1.9, 0.0, 0.0]);
            set(&mut pose, R_HIP, [-1.9, 0.0, 0.0]);
            set(&mut pose, L_KNEE, [2.1, 0.0, 0.0]);
            set(&mut pose, R_KNEE, [2.1, 0.0, 0.0]);
            set(&mut pose, SPINE1, [0.4, 0.0, 0.0]);
        }
        Posture::Bending => {
            set(&mut pose, SPINE1, [0.5, 0.0, 0.0]);
            set(&mut pose, SPINE2, [0.4, 0.0, 0.0]);
            set(&mut pose, L_HIP, [-0.3, 0.0, 0.0]);
            set(&mut pose, R_HIP, [-0.3, 0.0, 0.0]);
        }
    }
    pose
}

fn quat(aa: &[f64]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(aa[0], aa[1], aa[2]))
}

/// Per-joint slerp of two poses.
fn blend_pose(a: &[f64], b: &[f64], w: f64, out: &mut [f64]) {
    for j in 0..POSE_LEN / 3 {
        let (qa, qb) = (quat(&a[3 * j..3 * j + 3]), quat(&b[3 * j..3 * j + 3]));
        let q = qa.try_slerp(&qb, w, 1e-9).unwrap_or(if w < 0.5 { qa } else { qb });
        let s = q.scaled_axis();
        out[3 * j..3 * j + 3].copy_from_slice(&[s.x, s.y, s.z]);
    }
}

/// Root orientation of a posture at a heading (radians about +Y, 0 = facing +Z).
fn root_orientation(p: Posture, heading: f64) -> UnitQuaternion<f64> {
    let yaw = |h: f64| UnitQuaternion::from_axis_angle(&Vector3::y_axis(), h);
    match p {
        // On the back, face up, head towards the heading (a lie anchor's heading points to
        // the head end of the bed): the body's up goes to -Z, its front to +Y, and the yaw
        // by heading + 180° turns -Z onto the heading.
        Posture::Lying => {
            yaw(heading + std::f64::consts::PI)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
        }
        _ => yaw(heading),
    }
}

/// The captured walk cycle retargeted onto `model`: CMU's when `cfg.motion_dir` has it, else
/// DeepMimic's; `None` (the procedural gait) when neither loads or the cycle does not move.
fn captured_walk_cycle(
    cfg: &SimConfig,
    model: &'static BodyModel,
) -> Option<lingo_body::retarget::WalkCycle> {
    let usable = |w: lingo_body::retarget::WalkCycle| {
        (w.speed_m_s > 0.2 && w.clip.duration_s() > 0.0).then_some(w)
    };
    let cmu = cfg.motion_dir.as_ref().and_then(|dir| {
        match lingo_body::retarget::cmu_walk_cycle(dir, model, &[]) {
            Ok(w) => usable(w),
            Err(e) => {
                tracing::warn!(error = %e, "no CMU walk cycle; trying the DeepMimic walk");
                None
            }
        }
    });
    cmu.or_else(|| {
        let dir = cfg.deepmimic_dir.as_ref()?;
        match lingo_body::retarget::deepmimic_walk_cycle(dir, model, &[]) {
            Ok(w) => usable(w),
            Err(e) => {
                tracing::warn!(error = %e, "no captured walk cycle; using the procedural gait");
                None
            }
        }
    })
}

/// Every third template vertex below the rest pelvis: the leg vertices that keep the body
/// on the floor.
fn floor_vertices(model: &BodyModel) -> Vec<u32> {
    let pelvis_y = model.rest_joints()[joint::PELVIS][1];
    (0..model.num_vertices())
        .filter(|&v| v % 3 == 0 && model.v_template()[v][1] < pelvis_y)
        .map(|v| v as u32)
        .collect()
}

/// A root position (x, z) and heading, with the distance walked and whether backwards while
/// walking.
type Stride = ([f64; 2], f64, Option<(f64, bool)>);

/// Root position (x, z) and heading `u` s into in-place step `p`. Onto a seat the pelvis
/// moves over it first and then sinks (the height follows the slower posture blend); off a
/// seat it rises first and then moves away.
fn root_in_place(p: &Performed, u: f64, span: f64) -> Stride {
    let (b, a) = (&p.step.before, &p.step.after);
    let h0 = f64::from(b.heading_deg).to_radians();
    let h1 = f64::from(a.heading_deg).to_radians();
    let onto = matches!(a.location, Location::Seat { .. });
    let off = matches!(b.location, Location::Seat { .. });
    let x = u / span;
    let w = match (onto, off) {
        (true, false) => smooth(1.6 * x),
        (false, true) => smooth(1.6 * x - 0.6),
        _ => smooth(x),
    };
    let x = f64::from(b.pos[0]) + (f64::from(a.pos[0]) - f64::from(b.pos[0])) * w;
    let z = f64::from(b.pos[1]) + (f64::from(a.pos[1]) - f64::from(b.pos[1])) * w;
    ([x, z], lerp_angle(h0, h1, w), None)
}

impl SimActor {
    /// Plans `cfg.duration_s` of performance in `scene` with the built-in body and marker
    /// layout (see the module docs).
    pub fn new(scene: &Scene, cfg: SimConfig) -> Result<SimActor, SimError> {
        let scene_id = scene.spec.scene.clone();
        let fail = |message: String| SimError::Scene { scene: scene_id.clone(), message };
        let ctx = Arc::new(PlanContext::new(scene).map_err(|e| fail(e.to_string()))?);
        let query = scene.query().map_err(|e| fail(e.to_string()))?;
        let model = BodyModel::builtin();
        let layout = MarkerLayout::builtin();
        let bound = layout.bind(model)?;
        let marker_names = layout.names().iter().map(|s| s.to_string()).collect();
        let mut planner = MarkovPlanner::new(ctx.clone(), &PlanConfig::with_seed(cfg.seed))
            .map_err(|e| fail(e.to_string()))?;
        let walk = captured_walk_cycle(&cfg, model);
        let walk_speed = walk.as_ref().map_or(cfg.walk_speed_mps.max(0.1), |w| w.speed_m_s);
        let mut actor = SimActor {
            walk,
            walk_speed,
            cfg,
            scene_id,
            model,
            layout: bound,
            marker_names,
            steps: Vec::new(),
            object_ids: ctx.spec.objects.iter().map(|o| o.id.clone()).collect(),
            floor_vertices: floor_vertices(model),
            query,
        };
        actor.perform_plan(&ctx, &mut planner)?;
        Ok(actor)
    }

    /// Takes the planner's steps until `cfg.duration_s` is filled, timing each (walk, turn,
    /// posture change) and clearing it of furniture.
    fn perform_plan(
        &mut self,
        ctx: &PlanContext,
        planner: &mut MarkovPlanner,
    ) -> Result<(), SimError> {
        let mut ws = self.model.workspace();
        let mut t = 0.0;
        let mut prev_lift = 0.0;
        let mut prev_shift = [0.0; 2];
        // A bound on the steps, in case the chain ever stalls on zero-length steps.
        let max_steps = (self.cfg.duration_s.max(0.0) * 4.0) as usize + 16;
        while t < self.cfg.duration_s && self.steps.len() < max_steps {
            let Some(step) = planner.step() else { break };
            let (mut path, mut cum) = walk_path(ctx, &step);
            if let Some(first) = path.first_mut() {
                // Walk off from where the last step's clearance shift left the body.
                first[0] += prev_shift[0];
                first[1] += prev_shift[1];
                cum = cumulative(&path);
            }
            let length = cum.last().copied().unwrap_or(0.0);
            let walk_s = length / self.walk_speed;
            let turn_s = 0.6;
            let is_walk = path_is_walk(&path);
            let dur = f64::from(step.duration_s).max(0.5).max(if path.is_empty() {
                0.0
            } else {
                walk_s + turn_s
            });
            let mut p = Performed {
                start: t,
                end: t + dur,
                step,
                path,
                cum,
                walk_s,
                lift: [prev_lift, 0.0],
                shift: if is_walk { [[0.0; 2]; 2] } else { [prev_shift; 2] },
                bump: [[0.0; 3]; BUMP_KNOTS],
            };
            p.lift[1] = self.seat_lift(&p, &mut ws)?;
            prev_lift = p.lift[1];
            t += dur;
            self.steps.push(p);
            if !is_walk {
                self.clear_furniture(&mut ws)?;
            }
            self.clear_transition(&mut ws)?;
            prev_shift = self.steps.last().map_or([0.0; 2], |p| p.shift[1]);
        }
        Ok(())
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The scene id.
    pub fn scene_id(&self) -> &str {
        &self.scene_id
    }

    /// Whether walking uses the captured (retargeted CMU) walk cycle rather than the
    /// procedural stand-in.
    pub fn uses_captured_gait(&self) -> bool {
        self.walk.is_some()
    }

    /// The body model the actor is made of.
    pub fn model(&self) -> &'static BodyModel {
        self.model
    }

    /// Marker names of the layout, in the order of [`SimActor::markers_at`].
    pub fn marker_names(&self) -> &[String] {
        &self.marker_names
    }

    /// The instructions the actor performs, in order.
    pub fn instructions(&self) -> Vec<Instruction> {
        self.steps.iter().map(|p| p.step.instruction.clone()).collect()
    }

    /// Start and end time of each performed instruction, s.
    pub fn schedule(&self) -> Vec<(f64, f64)> {
        self.steps.iter().map(|p| (p.start, p.end)).collect()
    }

    /// End of the performance, s.
    pub fn end_s(&self) -> f64 {
        self.steps.last().map_or(0.0, |p| p.end)
    }

    fn performed_at(&self, t: f64) -> Option<&Performed> {
        let i = self.steps.partition_point(|p| p.end <= t);
        self.steps.get(i.min(self.steps.len().saturating_sub(1)))
    }

    /// Index of the instruction being performed at `t`.
    pub fn instruction_at(&self, t: f64) -> Option<u32> {
        self.performed_at(t).map(|p| p.step.instruction.index)
    }

    /// The object id in each hand (left, right) at `t`: held from the middle of the grasp
    /// step to the middle of the release step.
    pub fn held_at(&self, t: f64) -> [Option<String>; 2] {
        let Some(p) = self.performed_at(t) else { return [None, None] };
        let state = if t < 0.5 * (p.start + p.end) { &p.step.before } else { &p.step.after };
        state.hands.map(|h| h.and_then(|i| self.object_ids.get(i).cloned()))
    }

    /// The body at `t`: AMASS pose (165) and root translation (Y up, m).
    pub fn pose_at(&self, t: f64, ws: &mut SkinWorkspace) -> (Vec<f64>, [f64; 3]) {
        let (mut pose, trans) = self.performance_at(t, ws);
        if self.cfg.look_around_deg > 0.0 {
            let a = self.cfg.look_around_deg.to_radians();
            let tau = std::f64::consts::TAU;
            let yaw =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a * (tau * t / 3.1).sin());
            let nod =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a * (tau * t / 2.3).sin());
            let h = joint::HEAD;
            let q = (yaw * nod * quat(&pose[3 * h..3 * h + 3])).scaled_axis();
            set(&mut pose, h, [q.x, q.y, q.z]);
        }
        (pose, trans)
    }

    /// The performed body at `t`, without the look-around.
    fn performance_at(&self, t: f64, ws: &mut SkinWorkspace) -> (Vec<f64>, [f64; 3]) {
        let mut pose = vec![0.0; POSE_LEN];
        let rest = self.model.rest_joints()[joint::PELVIS];
        let Some(p) = self.performed_at(t) else {
            let pose = posture_pose(Posture::Standing);
            let y = self.floor_pelvis_height(&pose, ws);
            return (pose, [-rest[0], y - rest[1], -rest[2]]);
        };
        let (b, a) = (&p.step.before, &p.step.after);
        let span = (p.end - p.start).max(1e-9);
        let u = (t - p.start).clamp(0.0, span);

        // Root position over the floor and heading.
        let (xz, heading, stride) =
            if p.path.is_empty() { root_in_place(p, u, span) } else { self.root_on_path(p, u) };

        // Clearance shift: blended over a step in place (walks start from the shifted spot).
        let ws_ = smooth(u / span);
        let xz = [
            xz[0] + p.shift[0][0] + (p.shift[1][0] - p.shift[0][0]) * ws_,
            xz[1] + p.shift[0][1] + (p.shift[1][1] - p.shift[0][1]) * ws_,
        ];

        // Posture blend.
        let w = if p.path.is_empty() { smooth(u / span) } else { 1.0 };
        blend_pose(&posture_pose(b.posture), &posture_pose(a.posture), w, &mut pose);
        let q0 = root_orientation(b.posture, heading);
        let q1 = root_orientation(a.posture, heading);
        let qr = q0.try_slerp(&q1, w, 1e-9).unwrap_or(q1);
        let s = qr.scaled_axis();
        set(&mut pose, joint::PELVIS, [s.x, s.y, s.z]);

        if let Some((dist, backwards)) = stride {
            self.add_gait(p, dist, backwards, &mut pose);
        }

        // Pelvis height: on the floor, the height that keeps this very pose's lowest leg
        // vertex just above the floor; on a seat, the pelvis anchor (raised by the lift).
        let floor_y = self.floor_pelvis_height(&pose, ws);
        let y0 = self.pelvis_height(b, p.lift[0]).unwrap_or(floor_y);
        let y1 = self.pelvis_height(a, p.lift[1]).unwrap_or(floor_y);
        // Never below the floor: sitting down, the feet stay on it while the pelvis sinks.
        let y = (y0 + (y1 - y0) * w).max(floor_y);
        // In-step clearance (zero on walks and at both ends of every step).
        let bump = bump_at(&p.bump, u / span);
        // Root translation: the pelvis joint sits at `trans + rest pelvis`.
        let trans = [xz[0] + bump[0] - rest[0], y + bump[1] - rest[1], xz[1] + bump[2] - rest[2]];

        // Reaching: point the arm at the hand target, in and out over the step.
        if let (Some(hand), Some(goal)) = (p.step.hand, p.step.instruction.goal)
            && p.path.is_empty()
            && b.posture == a.posture
        {
            let r = (std::f64::consts::PI * u / span).sin().powi(2);
            reach(self.model, &mut pose, trans, hand, goal, r, ws);
        }
        (pose, trans)
    }

    /// Root position (x, z) and heading `u` s into walking step `p`, with the distance walked
    /// and whether backwards while still walking (`None` once arrived and turning).
    fn root_on_path(&self, p: &Performed, u: f64) -> Stride {
        let (b, a) = (&p.step.before, &p.step.after);
        let span = (p.end - p.start).max(1e-9);
        let walking = u < p.walk_s;
        let h0 = f64::from(b.heading_deg).to_radians();
        let h1 = f64::from(a.heading_deg).to_radians();
        let s = (u * self.walk_speed).min(*p.cum.last().unwrap_or(&0.0));
        let here = along(&p.path, &p.cum, s);
        let total = *p.cum.last().unwrap_or(&0.0);
        let ahead = along(&p.path, &p.cum, (s + 0.3).min(total));
        let back = along(&p.path, &p.cum, (s - 0.3).max(0.0));
        let d = [ahead[0] - back[0], ahead[1] - back[1]];
        let mut path_heading = d[0].atan2(d[1]);
        // Walk backwards (facing away from the path) when the path leads behind the actor,
        // as "walk back" asks, instead of spinning round on the spot.
        let start_dir = {
            let d = [p.path[1][0] - p.path[0][0], p.path[1][1] - p.path[0][1]];
            d[0].atan2(d[1])
        };
        let backwards = wrap_angle(start_dir - h0).abs() > 2.0 * std::f64::consts::FRAC_PI_3;
        if backwards {
            path_heading = wrap_angle(path_heading + std::f64::consts::PI);
        }
        let turn_s = 0.3 + 0.35 * wrap_angle(path_heading - h0).abs();
        let heading = if walking {
            lerp_angle(h0, path_heading, smooth(u / turn_s))
        } else {
            let end_heading = {
                let n = p.path.len();
                let d = [p.path[n - 1][0] - p.path[n - 2][0], p.path[n - 1][1] - p.path[n - 2][1]];
                let h = d[0].atan2(d[1]);
                if backwards { wrap_angle(h + std::f64::consts::PI) } else { h }
            };
            lerp_angle(end_heading, h1, smooth((u - p.walk_s) / (span - p.walk_s).max(1e-9)))
        };
        (here, heading, walking.then_some((s, backwards)))
    }

    /// Gait: the captured walk cycle sampled by distance walked (so the feet keep pace), or,
    /// without clips, a procedural stand-in (hips, knees and arms swinging with the stride
    /// phase); either blends in and out over the first and last 0.3 m of the walk.
    fn add_gait(&self, p: &Performed, dist: f64, backwards: bool, pose: &mut [f64]) {
        let total = *p.cum.last().unwrap_or(&0.0);
        let amp = smooth(dist / 0.3).min(smooth((total - dist) / 0.3));
        let Some(walk) = &self.walk else {
            let phase = std::f64::consts::TAU * dist / 1.3;
            let sw = if backwards { -phase.sin() } else { phase.sin() } * amp;
            let add = |pose: &mut [f64], j: usize, ax: usize, v: f64| pose[3 * j + ax] += v;
            add(pose, joint::L_HIP, 0, -0.35 * sw);
            add(pose, joint::R_HIP, 0, 0.35 * sw);
            add(pose, joint::L_KNEE, 0, 0.5 * (phase.cos().max(0.0)) * amp);
            add(pose, joint::R_KNEE, 0, 0.5 * ((-phase.cos()).max(0.0)) * amp);
            add(pose, joint::L_SHOULDER, 1, 0.3 * sw);
            add(pose, joint::R_SHOULDER, 1, 0.3 * sw);
            return;
        };
        let cycle = walk.clip.duration_s();
        let phase = (dist / walk.speed_m_s) % cycle;
        // Walking backwards plays the cycle in reverse.
        let phase = if backwards { cycle - phase } else { phase };
        let (mut gait, _) = walk.clip.sample(phase);
        // The cycle faces +Z; keep its root tilt and sway under the path heading.
        let root = quat(&pose[0..3]) * quat(&gait[0..3]);
        let r = root.scaled_axis();
        gait[0..3].copy_from_slice(&[r.x, r.y, r.z]);
        // Arms stay at the sides (the clip's swing reaches past the body radius the
        // walkable map keeps from walls and furniture).
        for j in [
            joint::L_COLLAR,
            joint::R_COLLAR,
            joint::L_SHOULDER,
            joint::R_SHOULDER,
            joint::L_ELBOW,
            joint::R_ELBOW,
            joint::L_WRIST,
            joint::R_WRIST,
        ] {
            gait[3 * j..3 * j + 3].copy_from_slice(&pose[3 * j..3 * j + 3]);
        }
        let base = pose.to_vec();
        blend_pose(&base, &gait, amp, pose);
    }

    /// Pelvis height on a seat or bed (the anchor plus `lift`); `None` on the floor.
    fn pelvis_height(&self, s: &lingo_planner::state::ActorState, lift: f64) -> Option<f64> {
        match s.location {
            Location::Seat { anchor, .. }
                if matches!(s.posture, Posture::Sitting | Posture::Lying) =>
            {
                Some(f64::from(anchor[1]) + lift)
            }
            _ => None,
        }
    }

    /// Pelvis height that puts the lowest leg vertex of `pose` 5 mm above the floor.
    fn floor_pelvis_height(&self, pose: &[f64], ws: &mut SkinWorkspace) -> f64 {
        let rest = self.model.rest_joints()[joint::PELVIS];
        let params = BodyParams { betas: &[], pose, trans: [0.0, -rest[1], 0.0] };
        let mut out = Vec::with_capacity(self.floor_vertices.len());
        if self.model.skin_vertices_into(&params, ws, &self.floor_vertices, &mut out).is_err() {
            return rest[1];
        }
        let min_y = out.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min);
        if min_y.is_finite() { 0.005 - min_y } else { rest[1] }
    }

    /// Moves the end of the last step horizontally until its mid and final poses keep out of
    /// the furniture: each round pushes the body along the horizontal direction from its
    /// deepest vertex to that vertex's closest scene surface, by the depth plus 1 cm.
    fn clear_furniture(&mut self, ws: &mut SkinWorkspace) -> Result<(), SimError> {
        for _ in 0..4 {
            let Some(p) = self.steps.last() else { return Ok(()) };
            let (start, end) = (p.start, p.end);
            let last_location = p.step.after.location;
            let back_heading = f64::from(p.step.after.heading_deg).to_radians();
            let mut worst = (0.0f64, [0.0f64; 2]);
            for frac in [0.5, 1.0] {
                let t = start + (end - start) * frac - 1e-6;
                let (pose, trans) = self.pose_at(t, ws);
                self.model.skin_into(&BodyParams { betas: &[], pose: &pose, trans }, ws)?;
                let Some((depth, v, c)) = self.deepest(ws.vertices(), 4) else { continue };
                if depth <= worst.0 {
                    continue;
                }
                let d = [c[0] - v[0], c[2] - v[2]];
                let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
                if n > 0.3 * depth && n > 1e-6 {
                    worst = (depth, [d[0] / n, d[1] / n]);
                } else if !matches!(last_location, Location::Seat { .. }) {
                    // Into a surface from above or below (bending over a table): step
                    // back, against the facing direction.
                    worst = (depth, [-back_heading.sin(), -back_heading.cos()]);
                }
            }
            if worst.0 <= 0.01 {
                return Ok(());
            }
            if let Some(p) = self.steps.last_mut() {
                let k = worst.0 + 0.01;
                p.shift[1] = [p.shift[1][0] + worst.1[0] * k, p.shift[1][1] + worst.1[1] * k];
            }
        }
        // Wedged between two pieces of furniture, the pushes undo each other: look for the
        // nearest free spot around instead, as an actor would step aside.
        if self.end_depth(ws)? > 0.02 {
            let Some(base) = self.steps.last().map(|p| p.shift[1]) else { return Ok(()) };
            for r in [0.1, 0.2, 0.3, 0.45, 0.6] {
                for k in 0..16 {
                    let a = std::f64::consts::TAU * f64::from(k) / 16.0;
                    let cand = [base[0] + r * a.cos(), base[1] + r * a.sin()];
                    if let Some(p) = self.steps.last_mut() {
                        p.shift[1] = cand;
                    }
                    if self.end_depth(ws)? <= 0.01 {
                        return Ok(());
                    }
                }
            }
            // Nowhere free within reach: keep the greedy result.
            if let Some(p) = self.steps.last_mut() {
                p.shift[1] = base;
            }
        }
        Ok(())
    }

    /// The deepest penetration (every 4th vertex) at the middle and the end of the last step.
    fn end_depth(&self, ws: &mut SkinWorkspace) -> Result<f64, SimError> {
        let Some(p) = self.steps.last() else { return Ok(0.0) };
        let mut worst: f64 = 0.0;
        for frac in [0.5, 1.0] {
            let t = p.start + (p.end - p.start) * frac - 1e-6;
            let (pose, trans) = self.pose_at(t, ws);
            self.model.skin_into(&BodyParams { betas: &[], pose: &pose, trans }, ws)?;
            worst = worst.max(self.deepest(ws.vertices(), 4).map_or(0.0, |d| d.0));
        }
        Ok(worst)
    }

    /// Keeps the body out of the furniture *during* the last step (a posture change passes
    /// through poses its end points do not: legs swinging onto a bed, a bend over a table):
    /// at each interior knot the deepest vertex pushes the root out, up when the surface is
    /// above it (sinking into a seat), sideways along the surface, or back against the facing
    /// direction when bending onto a surface below; a few rounds, then the track stays.
    fn clear_transition(&mut self, ws: &mut SkinWorkspace) -> Result<(), SimError> {
        for _ in 0..4 {
            let Some(p) = self.steps.last() else { return Ok(()) };
            let (start, end) = (p.start, p.end);
            let back_heading = f64::from(p.step.after.heading_deg).to_radians();
            let on_seat = p.path.is_empty()
                && (matches!(p.step.before.location, Location::Seat { .. })
                    || matches!(p.step.after.location, Location::Seat { .. }));
            let mut pushes = [[0.0f64; 3]; BUMP_KNOTS];
            let mut any = false;
            for (k, push) in pushes.iter_mut().enumerate().take(BUMP_KNOTS - 1).skip(1) {
                let t = start + (end - start) * k as f64 / (BUMP_KNOTS - 1) as f64;
                let (pose, trans) = self.pose_at(t, ws);
                self.model.skin_into(&BodyParams { betas: &[], pose: &pose, trans }, ws)?;
                let Some((depth, v, c)) = self.deepest(ws.vertices(), 4) else { continue };
                if depth <= 0.01 {
                    continue;
                }
                let k_ = depth + 0.01;
                let d = [c[0] - v[0], c[1] - v[1], c[2] - v[2]];
                let n = (d[0] * d[0] + d[2] * d[2]).sqrt();
                let climb = if on_seat { self.sink_depth(ws.vertices(), 4) } else { 0.0 };
                *push = if climb > 0.0 {
                    // Getting onto or off a seat or bed: climb over it (its top surface, not
                    // the nearest one, which for a thick mattress may be its underside).
                    [0.0, climb + 0.01, 0.0]
                } else if n > 0.3 * depth && n > 1e-6 {
                    [d[0] / n * k_, 0.0, d[2] / n * k_]
                } else if !p.path.is_empty() {
                    // A walk does not leave the floor.
                    continue;
                } else {
                    [-back_heading.sin() * k_, 0.0, -back_heading.cos() * k_]
                };
                any = true;
            }
            if !any {
                break;
            }
            if let Some(p) = self.steps.last_mut() {
                for (b, d) in p.bump.iter_mut().zip(pushes) {
                    for c in 0..3 {
                        b[c] += d[c];
                    }
                }
            }
        }
        // A climb onto a bed starts between knots, where the interpolated lift is still low:
        // hold each interior knot's lift at the most of it and its neighbours.
        if let Some(p) = self.steps.last_mut() {
            let lift: Vec<f64> = p.bump.iter().map(|b| b[1]).collect();
            for k in 1..BUMP_KNOTS - 1 {
                p.bump[k][1] = lift[k - 1].max(lift[k]).max(lift[k + 1]);
            }
        }
        Ok(())
    }

    /// The deepest of every `stride`-th vertex inside the scene's occupied set: its depth
    /// (m), the vertex and the closest free-space boundary point (a mesh surface, or the
    /// scene bounds). Cheap in free space: only vertices inside a solid get a distance.
    fn deepest(&self, vertices: &[[f64; 3]], stride: usize) -> Option<(f64, [f64; 3], [f64; 3])> {
        let bounds = self.query.bounds();
        let mut best: Option<(f64, [f64; 3], [f64; 3])> = None;
        for v in vertices.iter().step_by(stride.max(1)) {
            let q = [v[0] as f32, v[1] as f32, v[2] as f32];
            let (depth, c) = if !bounds.contains(q) {
                // Outside the bounds: the way back in is the clamp onto the box.
                let c: [f64; 3] = std::array::from_fn(|i| {
                    v[i].clamp(f64::from(bounds.min[i]), f64::from(bounds.max[i]))
                });
                let d =
                    ((c[0] - v[0]).powi(2) + (c[1] - v[1]).powi(2) + (c[2] - v[2]).powi(2)).sqrt();
                (d, c)
            } else if self.query.inside_meshes(q) {
                let Some(c) = self.query.closest_point(q) else { continue };
                // The floor is the floor clamp's business.
                if c.point[1] < 0.02 {
                    continue;
                }
                (f64::from(c.distance), c.point.map(f64::from))
            } else {
                continue;
            };
            if best.is_none_or(|b| depth > b.0) {
                best = Some((depth, *v, c));
            }
        }
        best
    }

    /// Raise of the pelvis above the seat anchor so the step's final seated or lying pose
    /// does not sink into the furniture (its penetration depth plus 1 cm; 0 off seats).
    fn seat_lift(&self, p: &Performed, ws: &mut SkinWorkspace) -> Result<f64, SimError> {
        let a = &p.step.after;
        if !matches!(a.location, Location::Seat { .. })
            || !matches!(a.posture, Posture::Sitting | Posture::Lying)
        {
            return Ok(0.0);
        }
        let mut pose = posture_pose(a.posture);
        let s = root_orientation(a.posture, f64::from(a.heading_deg).to_radians()).scaled_axis();
        set(&mut pose, joint::PELVIS, [s.x, s.y, s.z]);
        let rest = self.model.rest_joints()[joint::PELVIS];
        let y = self.pelvis_height(a, 0.0).unwrap_or(rest[1]);
        let trans = [f64::from(a.pos[0]) - rest[0], y - rest[1], f64::from(a.pos[1]) - rest[2]];
        let params = BodyParams { betas: &[], pose: &pose, trans };
        self.model.skin_into(&params, ws)?;
        let depth = self.sink_depth(ws.vertices(), 4);
        Ok(if depth > 0.0 { depth + 0.01 } else { 0.0 })
    }

    /// How far the body must rise for every `stride`-th vertex inside a solid to come out
    /// of its top surface (m, ≥ 0): the upward ray's exit, not the nearest surface, which for
    /// a thick mattress may be its underside.
    fn sink_depth(&self, vertices: &[[f64; 3]], stride: usize) -> f64 {
        let mut worst: f64 = 0.0;
        for v in vertices.iter().step_by(stride.max(1)) {
            let q = [v[0] as f32, v[1] as f32, v[2] as f32];
            if q[1] < 0.02 || !self.query.inside_meshes(q) {
                continue;
            }
            // Up through stacked solids (a mattress on a frame) to the first free point.
            let mut p = q;
            for _ in 0..8 {
                let Some((t, _)) = self.query.cast_ray(p, [0.0, 1.0, 0.0], 2.0) else { break };
                p[1] += t + 0.002;
                if !self.query.inside_meshes(p) {
                    break;
                }
            }
            // A climb past a seat's height is no seat (a wall unit, a stack to the ceiling):
            // leave that vertex to the horizontal clearance.
            let climb = f64::from(p[1] - q[1]);
            if climb <= MAX_SEAT_CLIMB_M {
                worst = worst.max(climb);
            }
        }
        worst
    }

    /// Deepest penetration (m, ≥ 0) of every `stride`-th vertex into the scene's occupied set,
    /// by the scene's signed distance.
    pub fn max_penetration(&self, vertices: &[[f64; 3]], stride: usize) -> f64 {
        vertices
            .iter()
            .step_by(stride.max(1))
            .map(|v| {
                -f64::from(self.query.signed_distance([v[0] as f32, v[1] as f32, v[2] as f32]))
            })
            .fold(0.0, f64::max)
    }

    /// Penetration depth of the body into the scene at `t` (m, every `stride`-th vertex).
    pub fn penetration_at(
        &self,
        t: f64,
        stride: usize,
        ws: &mut SkinWorkspace,
    ) -> Result<f64, SimError> {
        let (pose, trans) = self.pose_at(t, ws);
        self.model.skin_into(&BodyParams { betas: &[], pose: &pose, trans }, ws)?;
        Ok(self.max_penetration(ws.vertices(), stride))
    }

    /// Noiseless marker positions at `t`, stage frame (Y up, m), in layout order.
    pub fn markers_at(
        &self,
        t: f64,
        ws: &mut SkinWorkspace,
        out: &mut Vec<[f64; 3]>,
    ) -> Result<(), SimError> {
        let (pose, trans) = self.pose_at(t, ws);
        let params = BodyParams { betas: &[], pose: &pose, trans };
        self.layout.pose_into(self.model, &params, ws, out)?;
        Ok(())
    }

    /// Headset pose at `t`, stage frame (Y up, m): the head joint plus the configured offset
    /// in the head's frame, and the head's orientation (x y z w).
    pub fn headset_at(
        &self,
        t: f64,
        ws: &mut SkinWorkspace,
    ) -> Result<([f64; 3], [f64; 4]), SimError> {
        let (pose, trans) = self.pose_at(t, ws);
        self.model.pose_joints_into(&BodyParams { betas: &[], pose: &pose, trans }, ws)?;
        let head = ws.joints()[joint::HEAD];
        let r = ws.joint_transforms()[joint::HEAD].rot;
        let o = self.cfg.headset_offset;
        let off = r * Vector3::new(o[0], o[1], o[2]);
        let q = UnitQuaternion::from_matrix(&r);
        let c = q.coords;
        Ok(([head[0] + off.x, head[1] + off.y, head[2] + off.z], [c.x, c.y, c.z, c.w]))
    }
}

/// Two-bone IK of the arm of `hand` towards `goal` (the wrist), blended by weight `r`.
fn reach(
    model: &BodyModel,
    pose: &mut [f64],
    trans: [f64; 3],
    hand: Hand,
    goal: [f64; 3],
    r: f64,
    ws: &mut SkinWorkspace,
) {
    let (collar, shoulder, elbow, wrist, side) = match hand {
        Hand::Left => (joint::L_COLLAR, joint::L_SHOULDER, joint::L_ELBOW, joint::L_WRIST, -1.0),
        Hand::Right => (joint::R_COLLAR, joint::R_SHOULDER, joint::R_ELBOW, joint::R_WRIST, 1.0),
    };
    let params = BodyParams { betas: &[], pose, trans };
    if model.pose_joints_into(&params, ws).is_err() {
        return;
    }
    let sp = ws.joints()[shoulder];
    let d = Vector3::new(goal[0] - sp[0], goal[1] - sp[1], goal[2] - sp[2]);
    let rest = model.rest_joints();
    let v = |a: usize, b: usize| {
        Vector3::new(rest[b][0] - rest[a][0], rest[b][1] - rest[a][1], rest[b][2] - rest[a][2])
    };
    let (upper, lower) = (v(shoulder, elbow), v(elbow, wrist));
    let (l1, l2) = (upper.norm(), lower.norm());
    // Two-bone IK: the elbow bend (forearm folding forwards) that makes the shoulder–wrist
    // distance equal the shoulder–goal distance, clamped to what the arm can span. The law
    // of cosines would do for a straight rest arm; bisection also covers a bent one.
    let span = |t: f64| {
        (upper + UnitQuaternion::from_axis_angle(&Vector3::y_axis(), side * t) * lower).norm()
    };
    let want = d.norm().clamp((l1 - l2).abs() + 1e-3, l1 + l2);
    let (mut lo, mut hi) = (0.0, 0.95 * std::f64::consts::PI);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if span(mid) > want {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let bend = 0.5 * (lo + hi);
    let q_elbow = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), side * bend);
    // ...then the shoulder swing that points the bent arm's shoulder–wrist line at the goal.
    let a = upper + q_elbow * lower;
    let rc = ws.joint_transforms()[collar].rot;
    let local = rc.transpose() * d;
    let Some(target) = UnitQuaternion::rotation_between(&a, &local) else { return };
    let cur = quat(&pose[3 * shoulder..3 * shoulder + 3]);
    let q = cur.try_slerp(&target, r, 1e-9).unwrap_or(target);
    let s = q.scaled_axis();
    set(pose, shoulder, [s.x, s.y, s.z]);
    let cur = quat(&pose[3 * elbow..3 * elbow + 3]);
    let q = cur.try_slerp(&q_elbow, r, 1e-9).unwrap_or(q_elbow);
    let s = q.scaled_axis();
    set(pose, elbow, [s.x, s.y, s.z]);
}

/// Cumulative lengths along a polyline, from 0.
fn cumulative(pts: &[[f64; 2]]) -> Vec<f64> {
    let mut cum = vec![0.0];
    for w in pts.windows(2) {
        let l = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        cum.push(cum.last().copied().unwrap_or(0.0) + l);
    }
    cum
}

/// Whether a walk polyline is a real walk (two or more points).
fn path_is_walk(path: &[[f64; 2]]) -> bool {
    path.len() >= 2
}

/// Point at arc length `s` along a polyline.
fn along(path: &[[f64; 2]], cum: &[f64], s: f64) -> [f64; 2] {
    let i = cum.partition_point(|&c| c < s).clamp(1, path.len().saturating_sub(1).max(1));
    if path.len() < 2 {
        return path.first().copied().unwrap_or([0.0, 0.0]);
    }
    let (c0, c1) = (cum[i - 1], cum[i]);
    let w = if c1 > c0 { ((s - c0) / (c1 - c0)).clamp(0.0, 1.0) } else { 1.0 };
    [
        path[i - 1][0] + (path[i][0] - path[i - 1][0]) * w,
        path[i - 1][1] + (path[i][1] - path[i - 1][1]) * w,
    ]
}

/// The A* path of a step that moves the actor over the floor (more than 5 cm, standing
/// before and after), with cumulative lengths; empty otherwise.
fn walk_path(ctx: &PlanContext, step: &PlanStep) -> (Vec<[f64; 2]>, Vec<f64>) {
    let (b, a) = (&step.before, &step.after);
    let dx = f64::from(a.pos[0] - b.pos[0]);
    let dz = f64::from(a.pos[1] - b.pos[1]);
    let moving = (dx * dx + dz * dz).sqrt() > 0.05
        && b.posture == a.posture
        && !matches!(a.location, Location::Seat { .. })
        && !matches!(b.location, Location::Seat { .. });
    if !moving {
        return (Vec::new(), Vec::new());
    }
    let from = [b.pos[0], 0.0, b.pos[1]];
    let to = [a.pos[0], 0.0, a.pos[1]];
    let pts: Vec<[f64; 2]> = match find_path(&ctx.map, from, to, PathOptions { simplify: true }) {
        Some(p) => p.waypoints.iter().map(|w| [f64::from(w[0]), f64::from(w[2])]).collect(),
        // The planner only emits reachable goals; a straight line is the fallback.
        None => {
            vec![[f64::from(from[0]), f64::from(from[2])], [f64::from(to[0]), f64::from(to[2])]]
        }
    };
    let cum = cumulative(&pts);
    if pts.len() < 2 || cum.last().copied().unwrap_or(0.0) < 1e-6 {
        return (Vec::new(), Vec::new());
    }
    (pts, cum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_bone_ik_puts_the_wrist_on_a_reachable_target() {
        let model = BodyModel::builtin();
        let mut ws = model.workspace();
        let base = posture_pose(Posture::Standing);
        let rest = model.rest_joints();
        for (hand, s, w) in [
            (Hand::Left, joint::L_SHOULDER, joint::L_WRIST),
            (Hand::Right, joint::R_SHOULDER, joint::R_WRIST),
        ] {
            let sp = rest[s];
            // Forward, down and inwards: closer than the arm's span, so the elbow must bend.
            let goal = [sp[0] * 0.5, sp[1] - 0.2, sp[2] + 0.3];
            let mut pose = base.clone();
            reach(model, &mut pose, [0.0; 3], hand, goal, 1.0, &mut ws);
            let params = BodyParams { betas: &[], pose: &pose, trans: [0.0; 3] };
            model.pose_joints_into(&params, &mut ws).unwrap();
            let j = ws.joints()[w];
            let d = (0..3).map(|k| (j[k] - goal[k]).powi(2)).sum::<f64>().sqrt();
            assert!(d < 0.005, "{hand:?}: wrist {d} m from the target");
            // Half weight stays short of it.
            let mut half = base.clone();
            reach(model, &mut half, [0.0; 3], hand, goal, 0.5, &mut ws);
            let params = BodyParams { betas: &[], pose: &half, trans: [0.0; 3] };
            model.pose_joints_into(&params, &mut ws).unwrap();
            let j = ws.joints()[w];
            let d = (0..3).map(|k| (j[k] - goal[k]).powi(2)).sum::<f64>().sqrt();
            assert!(d > 0.02, "{hand:?}: half-blended reach already on the target");
        }
    }
}
