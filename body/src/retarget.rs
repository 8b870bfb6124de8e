//! Retargeting CMU BVH motion to the SMPL-X body by bone directions.
//!
//! Per frame: forward kinematics of the BVH gives world joint positions; the root orientation
//! is the rotation that carries the body's rest hip/spine frame onto the BVH's; then the
//! SMPL-X tree is walked from the pelvis and each mapped joint gets the minimal (swing-only)
//! local rotation that points its bone where the matching BVH bone points. Unmapped joints
//! (fingers, jaw, eyes) stay at rest. The root translation puts the hip midpoint where the
//! BVH's is, scaled by the ratio of the body's leg length to the BVH's.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

use crate::bvh::{Bvh, BvhError};
use crate::clip::MotionClip;
use crate::joints::{NUM_JOINTS, POSE_LEN};
use crate::model::BodyModel;

/// The far end of a BVH bone: another joint, or the End Site below a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BvhEnd {
    /// The named joint's position.
    Joint(&'static str),
    /// The End Site of the named joint.
    EndSite(&'static str),
}

/// One bone correspondence: SMPL-X `joint` is rotated so that its rest bone
/// `rest_from -> rest_to` (SMPL-X joint indices) points along BVH bone `bvh_from -> bvh_to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoneMatch {
    /// SMPL-X joint whose local rotation is set.
    pub joint: usize,
    /// Start of the rest bone that represents the joint's direction.
    pub rest_from: usize,
    /// End of that rest bone.
    pub rest_to: usize,
    /// BVH joint at the bone's start.
    pub bvh_from: &'static str,
    /// BVH bone end.
    pub bvh_to: BvhEnd,
}

const fn bone(
    joint: usize,
    rest_from: usize,
    rest_to: usize,
    bvh_from: &'static str,
    bvh_to: BvhEnd,
) -> BoneMatch {
    BoneMatch { joint, rest_from, rest_to, bvh_from, bvh_to }
}

/// The CMU (cgspeed) to SMPL-X bone map, in SMPL-X tree order (parents first). Head and feet
/// have no child bone in SMPL-X, so their parent's rest bone stands in for their axis. The
/// pelvis is not listed: its orientation comes from the frame of LeftUpLeg - RightUpLeg
/// (lateral) and Spine1 - hip midpoint (up).
pub const CMU_BONES: [BoneMatch; 21] = {
    use BvhEnd::{EndSite as E, Joint as J};
    [
        bone(1, 1, 4, "LeftUpLeg", J("LeftLeg")),
        bone(2, 2, 5, "RightUpLeg", J("RightLeg")),
        bone(3, 3, 6, "LowerBack", J("Spine")),
        bone(4, 4, 7, "LeftLeg", J("LeftFoot")),
        bone(5, 5, 8, "RightLeg", J("RightFoot")),
        bone(6, 6, 9, "Spine", J("Spine1")),
        bone(7, 7, 10, "LeftFoot", J("LeftToeBase")),
        bone(8, 8, 11, "RightFoot", J("RightToeBase")),
        bone(9, 9, 12, "Spine1", J("Neck1")),
        bone(10, 7, 10, "LeftToeBase", E("LeftToeBase")),
        bone(11, 8, 11, "RightToeBase", E("RightToeBase")),
        bone(12, 12, 15, "Neck1", J("Head")),
        bone(13, 13, 16, "LeftShoulder", J("LeftArm")),
        bone(14, 14, 17, "RightShoulder", J("RightArm")),
        bone(15, 12, 15, "Head", E("Head")),
        bone(16, 16, 18, "LeftArm", J("LeftForeArm")),
        bone(17, 17, 19, "RightArm", J("RightForeArm")),
        bone(18, 18, 20, "LeftForeArm", J("LeftHand")),
        bone(19, 19, 21, "RightForeArm", J("RightHand")),
        bone(20, 20, 28, "LeftHand", J("LFingers")),
        bone(21, 21, 43, "RightHand", J("RFingers")),
    ]
};

/// Retargets a CMU BVH clip to `model` at zero betas; see [`retarget_bvh_shaped`].
pub fn retarget_bvh(bvh: &Bvh, model: &BodyModel) -> Result<MotionClip, BvhError> {
    retarget_bvh_shaped(bvh, model, &[])
}

/// Joint positions of a skeleton per frame, under the CMU (cgspeed) joint names of
/// [`CMU_BONES`] (an End Site is named `<joint>_end`), so that any source skeleton (BVH,
/// DeepMimic) goes through one bone-direction retargeting.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedMotion {
    /// Source name (file path or stem), used in errors and as the clip name.
    pub name: String,
    /// Frames per second.
    pub fps: f64,
    /// Joint names, indexing each frame's positions.
    pub names: Vec<String>,
    /// World positions (Y up, metres or the source's units) per frame, per name.
    pub frames: Vec<Vec<[f64; 3]>>,
    /// Mean leg length (hip to knee to ankle) of the source skeleton, same units.
    pub leg_length: f64,
}

impl NamedMotion {
    /// The joint positions of every frame of a BVH file, with End Sites as `<joint>_end`.
    pub fn from_bvh(bvh: &Bvh) -> Result<Self, BvhError> {
        let fail = |reason: String| BvhError::Retarget { file: bvh.name.clone(), reason };
        let mut names: Vec<String> = bvh.joints.iter().map(|j| j.name.clone()).collect();
        let ends: Vec<usize> =
            (0..bvh.joints.len()).filter(|&i| bvh.joints[i].end_site.is_some()).collect();
        names.extend(ends.iter().map(|&i| format!("{}_end", bvh.joints[i].name)));
        let off = |n: &str| {
            bvh.joint_index(n)
                .map(|i| Vector3::from(bvh.joints[i].offset).norm())
                .ok_or_else(|| fail(format!("no joint named {n}")))
        };
        let leg_length =
            0.5 * (off("LeftLeg")? + off("LeftFoot")? + off("RightLeg")? + off("RightFoot")?);
        let mut frames = Vec::with_capacity(bvh.frames.len());
        for f in 0..bvh.frames.len() {
            // `f` is in range, so FK succeeds
            let Some(p) = bvh.pose(f) else { break };
            let mut row = p.positions.clone();
            row.extend(ends.iter().map(|&i| p.end_sites[i].unwrap_or(p.positions[i])));
            frames.push(row);
        }
        Ok(NamedMotion { name: bvh.name.clone(), fps: bvh.fps(), names, frames, leg_length })
    }
}

/// Retargets a CMU BVH clip to `model` with shape `betas`: one SMPL-X pose and `trans` per
/// BVH frame, at the BVH's frame rate. Fails (naming the joint) if the file lacks a joint
/// of [`CMU_BONES`], has no frames, or has a zero-length bone.
pub fn retarget_bvh_shaped(
    bvh: &Bvh,
    model: &BodyModel,
    betas: &[f64],
) -> Result<MotionClip, BvhError> {
    if bvh.frames.is_empty() {
        return Err(BvhError::Retarget {
            file: bvh.name.clone(),
            reason: "the MOTION block has no frames".into(),
        });
    }
    retarget_named(&NamedMotion::from_bvh(bvh)?, model, betas)
}

/// Retargets named joint positions (see [`NamedMotion`]) to `model` with shape `betas`, by
/// bone directions: one SMPL-X pose and `trans` per frame. Fails (naming the joint) if a
/// joint of [`CMU_BONES`] is missing, there are no frames, or a bone has zero length.
pub fn retarget_named(
    motion: &NamedMotion,
    model: &BodyModel,
    betas: &[f64],
) -> Result<MotionClip, BvhError> {
    let file = motion.name.clone();
    let fail = |reason: String| BvhError::Retarget { file: file.clone(), reason };
    if motion.frames.is_empty() {
        return Err(fail("the motion has no frames".into()));
    }
    let rest = model
        .shaped_joints(betas)
        .map_err(|e| BvhError::Body { file: file.clone(), source: Box::new(e) })?;
    let rig = Rig::new(motion, &rest, model.parents(), &fail)?;

    let mut poses = Vec::with_capacity(motion.frames.len());
    let mut trans = Vec::with_capacity(motion.frames.len());
    for (f, row) in motion.frames.iter().enumerate() {
        if row.len() != motion.names.len() {
            return Err(fail(format!(
                "frame {f} has {} positions for {} joints",
                row.len(),
                motion.names.len()
            )));
        }
        let (pose, t) = rig.frame_pose(row, f, &fail)?;
        poses.push(pose);
        trans.push(t);
    }
    Ok(MotionClip { name: clip_name(&motion.name), fps: motion.fps, poses, trans })
}

/// One retargeted bone: the SMPL-X joint it turns, the body's rest direction of the bone,
/// and the source joints (indices into the motion's names) it runs between.
type RigBone = (usize, Unit<Vector3<f64>>, usize, usize);

/// What [`retarget_named`] resolves once for all frames: the bones, the source's hip and
/// chest joints, the body's rest skeleton and the source-to-body scale.
struct Rig<'a> {
    /// The bones in SMPL-X joint order.
    bones: Vec<RigBone>,
    /// Source joints for the left hip, right hip and chest.
    lhip: usize,
    rhip: usize,
    chest: usize,
    /// The body's rest joints.
    rest: &'a [[f64; 3]],
    /// The body's parents.
    parents: &'a [Option<usize>; NUM_JOINTS],
    /// Body leg length over source leg length.
    scale: f64,
    /// The body's rest mid-hip point and hips/spine frame.
    rest_mid: Vector3<f64>,
    rest_frame: Matrix3<f64>,
}

impl<'a> Rig<'a> {
    /// Resolves the bones and hips by name and the scale from leg lengths; fails naming a
    /// missing joint, a zero-length bone or a degenerate rest frame.
    fn new(
        motion: &NamedMotion,
        rest: &'a [[f64; 3]],
        parents: &'a [Option<usize>; NUM_JOINTS],
        fail: &dyn Fn(String) -> BvhError,
    ) -> Result<Self, BvhError> {
        let rv = |i: usize| Vector3::from(rest[i]);
        let find = |n: &str| {
            motion
                .names
                .iter()
                .position(|m| m == n)
                .ok_or_else(|| fail(format!("no joint named {n}")))
        };
        let bones = resolve_bones(motion, &rv, fail)?;
        let (lhip, rhip, chest) = (find("LeftUpLeg")?, find("RightUpLeg")?, find("Spine1")?);

        // leg-length scale from the source's legs and the body's rest joints
        let body_leg = 0.5
            * ((rv(4) - rv(1)).norm()
                + (rv(7) - rv(4)).norm()
                + (rv(5) - rv(2)).norm()
                + (rv(8) - rv(5)).norm());
        if !motion.leg_length.is_finite() || motion.leg_length <= 1e-9 {
            return Err(fail(format!("the legs have no length ({})", motion.leg_length)));
        }
        let scale = body_leg / motion.leg_length;
        let rest_mid = 0.5 * (rv(1) + rv(2));
        let rest_frame = frame(rv(1) - rv(2), rv(9) - rest_mid)
            .ok_or_else(|| fail("body rest hips/spine frame is degenerate".into()))?;
        Ok(Rig { bones, lhip, rhip, chest, rest, parents, scale, rest_mid, rest_frame })
    }

    /// The pose and `trans` of frame `f` whose joint positions are `row`.
    fn frame_pose(
        &self,
        row: &[[f64; 3]],
        f: usize,
        fail: &dyn Fn(String) -> BvhError,
    ) -> Result<(Vec<f64>, [f64; 3]), BvhError> {
        let rv = |i: usize| Vector3::from(self.rest[i]);
        let pv = |i: usize| Vector3::from(row[i]);
        let mid = 0.5 * (pv(self.lhip) + pv(self.rhip));
        let root = frame(pv(self.lhip) - pv(self.rhip), pv(self.chest) - mid)
            .map(|fb| fb * self.rest_frame.transpose())
            .ok_or_else(|| fail(format!("frame {f}: hips/spine frame is degenerate")))?;
        let local = self.local_rotations(row, root);
        let mut pose = vec![0.0; POSE_LEN];
        for j in 0..NUM_JOINTS {
            let q =
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(local[j]));
            let v = q.scaled_axis();
            pose[3 * j..3 * j + 3].copy_from_slice(&[v.x, v.y, v.z]);
        }
        let t = mid * self.scale - rv(0) - root * (self.rest_mid - rv(0));
        Ok((pose, [t.x, t.y, t.z]))
    }

    /// Each joint's local rotation: the root's is `root`, a bone's joint swings its rest
    /// direction onto the source bone's, and the rest stay unrotated.
    fn local_rotations(&self, row: &[[f64; 3]], root: Matrix3<f64>) -> [Matrix3<f64>; NUM_JOINTS] {
        let pv = |i: usize| Vector3::from(row[i]);
        let bones = &self.bones;
        let mut world = [Matrix3::identity(); NUM_JOINTS];
        let mut local = [Matrix3::identity(); NUM_JOINTS];
        local[0] = root;
        world[0] = root;
        let mut next = 0;
        for j in 1..NUM_JOINTS {
            // parents precede children in the SMPL-X tree, so world[parent] is final
            let gp = self.parents[j].map_or(Matrix3::identity(), |pi| world[pi]);
            let mut r = Matrix3::identity();
            while next < bones.len() && bones[next].0 < j {
                next += 1;
            }
            if let Some(&(_, d0, from, to)) = bones.get(next).filter(|b| b.0 == j) {
                let t = pv(to) - pv(from);
                if let Some(t) = Unit::try_new(gp.transpose() * t, 1e-12) {
                    r = swing(&d0, &t);
                }
            }
            local[j] = r;
            world[j] = gp * r;
        }
        local
    }
}

/// Finds each bone of [`CMU_BONES`] in the motion by name (an end site by its `_end` name)
/// with the body's rest direction for it.
fn resolve_bones(
    motion: &NamedMotion,
    rv: &dyn Fn(usize) -> Vector3<f64>,
    fail: &dyn Fn(String) -> BvhError,
) -> Result<Vec<RigBone>, BvhError> {
    let find = |n: &str| {
        motion.names.iter().position(|m| m == n).ok_or_else(|| fail(format!("no joint named {n}")))
    };
    let mut bones = Vec::with_capacity(CMU_BONES.len());
    for b in &CMU_BONES {
        let from = find(b.bvh_from)?;
        let to = match b.bvh_to {
            BvhEnd::Joint(n) => find(n)?,
            BvhEnd::EndSite(n) => motion
                .names
                .iter()
                .position(|m| m.strip_suffix("_end") == Some(n))
                .ok_or_else(|| fail(format!("joint {n} has no End Site")))?,
        };
        let d0 = rv(b.rest_to) - rv(b.rest_from);
        let d0 = Unit::try_new(d0, 1e-9).ok_or_else(|| {
            fail(format!("body rest bone {}->{} has zero length", b.rest_from, b.rest_to))
        })?;
        bones.push((b.joint, d0, from, to));
    }
    Ok(bones)
}

/// Orthonormal frame (columns x, y, z) with x along `lateral` and y along `up` made orthogonal.
fn frame(lateral: Vector3<f64>, up: Vector3<f64>) -> Option<Matrix3<f64>> {
    let x = lateral.try_normalize(1e-12)?;
    let y = (up - x * up.dot(&x)).try_normalize(1e-12)?;
    let z = x.cross(&y);
    Some(Matrix3::from_columns(&[x, y, z]))
}

/// The minimal rotation taking unit `a` to unit `b` (a half turn about a perpendicular axis
/// when they are opposite).
fn swing(a: &Unit<Vector3<f64>>, b: &Unit<Vector3<f64>>) -> Matrix3<f64> {
    if let Some(r) = Rotation3::rotation_between(a.as_ref(), b.as_ref()) {
        return r.into_inner();
    }
    let helper = if a.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let axis = Unit::new_normalize(a.cross(&helper));
    Rotation3::from_axis_angle(&axis, std::f64::consts::PI).into_inner()
}

fn clip_name(name: &str) -> String {
    std::path::Path::new(name)
        .file_stem()
        .map_or_else(|| name.to_string(), |s| s.to_string_lossy().into_owned())
}

/// The CMU clip and time span (seconds) that holds steady walking: the first two seconds of
/// subject 01, trial 03.
pub const CMU_WALK: (&str, f64, f64) = ("01_03.bvh", 0.0, 2.0);

/// A looping in-place walk for a body, and how fast to move it so that the feet do not slide.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkCycle {
    /// One gait cycle (last frame equal to the first: [`MotionClip::close_loop`]), facing +Z, pelvis over the
    /// origin, lowest vertex over the cycle on y = 0. Sample it at `t mod duration_s()`.
    pub clip: MotionClip,
    /// Mean forward speed of the source motion over the cycle, m/s.
    pub speed_m_s: f64,
    /// Loop-closure cost before closing: summed joint angle between the chosen first and last
    /// frames, radians (what [`MotionClip::close_loop`] spread over the cycle).
    pub loop_cost: f64,
}

impl MotionClip {
    /// Shifts the clip vertically so that its lowest skinned vertex over all frames touches
    /// y = 0; returns the shift applied (metres). Skins every `stride`-th frame (at least 1).
    pub fn ground(
        &mut self,
        model: &BodyModel,
        betas: &[f64],
        stride: usize,
    ) -> Result<f64, BvhError> {
        let mut ws = model.workspace();
        let mut lowest = f64::INFINITY;
        for f in (0..self.len()).step_by(stride.max(1)) {
            let params = crate::BodyParams { betas, pose: &self.poses[f], trans: self.trans[f] };
            model
                .skin_into(&params, &mut ws)
                .map_err(|e| BvhError::Body { file: self.name.clone(), source: Box::new(e) })?;
            lowest = ws.vertices().iter().map(|v| v[1]).fold(lowest, f64::min);
        }
        if !lowest.is_finite() {
            return Ok(0.0);
        }
        for t in &mut self.trans {
            t[1] -= lowest;
        }
        Ok(-lowest)
    }
}

/// Builds the walk cycle for `model` with `betas` from the CMU clip [`CMU_WALK`] found in
/// `dir` (normally [`crate::bvh::CMU_BVH_DIR`]): retarget, remove the travel
/// ([`MotionClip::in_place`], ±0.25 s window), pick the best-closing loop of 0.8-1.4 s, close
/// it exactly, ground it.
pub fn cmu_walk_cycle(
    dir: impl AsRef<std::path::Path>,
    model: &BodyModel,
    betas: &[f64],
) -> Result<WalkCycle, BvhError> {
    let (file, start, end) = CMU_WALK;
    let bvh = Bvh::load(dir.as_ref().join(file))?;
    let clip = retarget_bvh_shaped(&bvh, model, betas)?;
    walk_cycle(&clip, start, end, model, betas)
}

/// The DeepMimic clip that holds steady walking, and its span (seconds).
pub const DEEPMIMIC_WALK: (&str, f64, f64) = ("humanoid3d_walk.txt", 0.0, 1.2);

/// The looping walk of the DeepMimic walk clip in `dir` (the `pybullet` wheel's
/// `pybullet_data/data/motions`), retargeted to `model`; see [`cmu_walk_cycle`].
pub fn deepmimic_walk_cycle(
    dir: impl AsRef<std::path::Path>,
    model: &BodyModel,
    betas: &[f64],
) -> Result<WalkCycle, BvhError> {
    let (file, start, end) = DEEPMIMIC_WALK;
    let dm = crate::deepmimic::DeepMimicClip::load(dir.as_ref().join(file))?;
    let clip = retarget_named(&dm.named_motion(), model, betas)?;
    walk_cycle(&clip, start, end, model, betas)
}

/// Cuts the best-closing gait cycle (0.8–1.4 s) out of `start..end` of a retarget walk,
/// in place (facing +Z over the origin), closed and grounded, with the speed that keeps the
/// feet from sliding.
pub fn walk_cycle(
    clip: &MotionClip,
    start: f64,
    end: f64,
    model: &BodyModel,
    betas: &[f64],
) -> Result<WalkCycle, BvhError> {
    let span = clip.subclip(start, end + 0.5);
    let moved = span.in_place(0.25);
    let (a, b, loop_cost) =
        moved.clip.best_loop(0.25, end - start, 0.8, 1.4).ok_or_else(|| BvhError::Retarget {
            file: clip.name.clone(),
            reason: format!("no walk loop in {start}-{end} s"),
        })?;
    let mut cycle = moved.clip.subclip(a, b);
    cycle.name = format!("{} walk cycle", clip.name);
    let (fa, fb) = ((a * clip.fps).round() as usize, (b * clip.fps).round() as usize);
    let speeds = &moved.speeds[fa.min(moved.speeds.len())..(fb + 1).min(moved.speeds.len())];
    let speed_m_s =
        if speeds.is_empty() { 0.0 } else { speeds.iter().sum::<f64>() / speeds.len() as f64 };
    cycle.close_loop();
    cycle.ground(model, betas, 4)?;
    Ok(WalkCycle { clip: cycle, speed_m_s, loop_cost })
}

/// CMU clip and span (seconds) of standing still: subject 01, trial 01, before the first jump.
pub const CMU_STAND: (&str, f64, f64) = ("01_01.bvh", 0.0, 1.2);
/// CMU clip and span (seconds) of a half turn to the left on the spot (01_01; heading
/// increases: +Z turns towards +X, the body's left).
pub const CMU_TURN_LEFT: (&str, f64, f64) = ("01_01.bvh", 16.2, 18.0);

/// The simulated actor's motion library, retargeted from the CMU clips to one body.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionLibrary {
    /// Looping in-place walk ([`cmu_walk_cycle`]).
    pub walk: WalkCycle,
    /// Standing still (canonical: starts facing +Z over the origin; grounded).
    pub stand: MotionClip,
    /// Half turn to the left (heading increases by about pi), canonical and grounded.
    pub turn_left: MotionClip,
    /// The mirror image of `turn_left`: a half turn to the right.
    pub turn_right: MotionClip,
    /// The DeepMimic clips (walk, run, jump, get-ups, kick, punch, ...), canonical and
    /// grounded, named by their file stem without `humanoid3d_`; empty until
    /// [`MotionLibrary::add_deepmimic`].
    pub deepmimic: Vec<MotionClip>,
}

impl MotionLibrary {
    /// Loads and retargets the library from the CMU BVH files in `dir` (normally
    /// [`crate::bvh::CMU_BVH_DIR`], Debian's `assimp-testmodels`).
    pub fn load_cmu(
        dir: impl AsRef<std::path::Path>,
        model: &BodyModel,
        betas: &[f64],
    ) -> Result<Self, BvhError> {
        let dir = dir.as_ref();
        let walk = cmu_walk_cycle(dir, model, betas)?;
        let rest = model
            .shaped_joints(betas)
            .map_err(|e| BvhError::Body { file: dir.display().to_string(), source: Box::new(e) })?;
        let cut = |(file, a, b): (&str, f64, f64), name: &str| -> Result<MotionClip, BvhError> {
            let full = retarget_bvh_shaped(&Bvh::load(dir.join(file))?, model, betas)?;
            let mut c = full.subclip(a, b).canonical(rest[0]);
            c.name = format!("{} {name}", full.name);
            c.ground(model, betas, 4)?;
            Ok(c)
        };
        let stand = cut(CMU_STAND, "stand")?;
        let turn_left = cut(CMU_TURN_LEFT, "turn left")?;
        let mut turn_right = turn_left
            .mirrored(rest[0])
            .map_err(|e| BvhError::Body { file: turn_left.name.clone(), source: Box::new(e) })?;
        turn_right.name = turn_left.name.replace("turn left", "turn right");
        Ok(Self { walk, stand, turn_right, turn_left, deepmimic: Vec::new() })
    }

    /// Adds the 15 DeepMimic clips of `dir` ([`crate::deepmimic::CLIPS`]), retargeted to
    /// `model`, canonical (facing +Z over the origin at their first frame) and grounded.
    pub fn add_deepmimic(
        &mut self,
        dir: impl AsRef<std::path::Path>,
        model: &BodyModel,
        betas: &[f64],
    ) -> Result<(), BvhError> {
        let dir = dir.as_ref();
        let rest = model
            .shaped_joints(betas)
            .map_err(|e| BvhError::Body { file: dir.display().to_string(), source: Box::new(e) })?;
        let mut clips = Vec::with_capacity(crate::deepmimic::CLIPS.len());
        for stem in crate::deepmimic::CLIPS {
            let dm = crate::deepmimic::DeepMimicClip::load(dir.join(format!("{stem}.txt")))?;
            let mut c = retarget_named(&dm.named_motion(), model, betas)?.canonical(rest[0]);
            c.name = stem.trim_start_matches("humanoid3d_").to_string();
            c.ground(model, betas, 4)?;
            clips.push(c);
        }
        self.deepmimic = clips;
        Ok(())
    }

    /// A DeepMimic clip of the library by name (`walk`, `getup_faceup`, ...).
    pub fn deepmimic_clip(&self, name: &str) -> Option<&MotionClip> {
        self.deepmimic.iter().find(|c| c.name == name)
    }
}
