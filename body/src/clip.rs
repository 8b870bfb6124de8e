//! Motion clips in the body's own pose layout (AMASS SMPL-X axis-angle, 165 values a frame)
//! with root translation, sampled at any time by per-joint slerp. The simulated actor plays
//! these (retargeted from CMU BVH by [`crate::retarget`]).

use nalgebra::{UnitQuaternion, Vector3};

use crate::joints::{NUM_JOINTS, POSE_LEN};

/// A clip of SMPL-X poses at a fixed frame rate.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionClip {
    /// Where the clip came from (file stem or a description).
    pub name: String,
    /// Frames per second.
    pub fps: f64,
    /// One AMASS pose (55 x 3 axis-angle, [`POSE_LEN`] values) per frame.
    pub poses: Vec<Vec<f64>>,
    /// SMPL-X `trans` per frame: metres, Y up (the pelvis sits at `trans + J_pelvis`).
    pub trans: Vec<[f64; 3]>,
}

impl MotionClip {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.poses.len().min(self.trans.len())
    }

    /// Whether the clip has no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Seconds from the first to the last frame (0 for one frame or none).
    pub fn duration_s(&self) -> f64 {
        if self.len() < 2 || self.fps <= 0.0 {
            return 0.0;
        }
        (self.len() - 1) as f64 / self.fps
    }

    /// The pose and translation at time `t` seconds, clamped to the clip: joint rotations are
    /// slerped between the two neighbouring frames, translation interpolated linearly.
    /// An empty clip gives the zero pose at the origin; short pose rows are zero-filled.
    pub fn sample(&self, t: f64) -> (Vec<f64>, [f64; 3]) {
        let n = self.len();
        if n == 0 {
            return (vec![0.0; POSE_LEN], [0.0; 3]);
        }
        let x = if self.fps > 0.0 && t.is_finite() { (t * self.fps).max(0.0) } else { 0.0 };
        let i0 = (x.floor() as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        let w = if i1 == i0 { 0.0 } else { (x - i0 as f64).clamp(0.0, 1.0) };
        let pose = slerp_pose(&self.poses[i0], &self.poses[i1], w);
        let (a, b) = (self.trans[i0], self.trans[i1]);
        let trans = [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * w);
        (pose, trans)
    }

    /// The frames between `start_s` and `end_s` (clamped) as a new clip named
    /// `name[start-end]`; e.g. one walk cycle cut out of a longer take.
    pub fn subclip(&self, start_s: f64, end_s: f64) -> MotionClip {
        let n = self.len();
        let to_frame = |t: f64| ((t * self.fps).round().max(0.0) as usize).min(n.saturating_sub(1));
        let (a, b) = (to_frame(start_s), to_frame(end_s.max(start_s)));
        let range = if n == 0 { 0..0 } else { a..b + 1 };
        MotionClip {
            name: format!("{}[{start_s:.2}-{end_s:.2}]", self.name),
            fps: self.fps,
            poses: self.poses[range.clone()].to_vec(),
            trans: self.trans[range].to_vec(),
        }
    }
}

/// Per-joint slerp between two AMASS poses (`w` = 0 gives `a`, 1 gives `b`); the shorter
/// path is taken. Missing values count as zero rotation.
pub fn slerp_pose(a: &[f64], b: &[f64], w: f64) -> Vec<f64> {
    let mut out = vec![0.0; POSE_LEN];
    for j in 0..NUM_JOINTS {
        let get = |p: &[f64], k: usize| p.get(3 * j + k).copied().unwrap_or(0.0);
        let qa = UnitQuaternion::from_scaled_axis(Vector3::new(get(a, 0), get(a, 1), get(a, 2)));
        let qb = UnitQuaternion::from_scaled_axis(Vector3::new(get(b, 0), get(b, 1), get(b, 2)));
        // `try_slerp` fails only for antipodal quaternions; flipping `qb` (same rotation)
        // makes the pair take the short way.
        let qb = if qa.coords.dot(&qb.coords) < 0.0 {
            UnitQuaternion::new_unchecked(-qb.into_inner())
        } else {
            qb
        };
        let q = qa.try_slerp(&qb, w, 1e-12).unwrap_or(if w < 0.5 { qa } else { qb });
        let v = q.scaled_axis();
        out[3 * j..3 * j + 3].copy_from_slice(&[v.x, v.y, v.z]);
    }
    out
}

/// A clip with its travel removed (see [`MotionClip::in_place`]).
#[derive(Debug, Clone, PartialEq)]
pub struct InPlaceClip {
    /// Frames facing +Z with the pelvis over the origin; only sway about the smoothed path,
    /// the height, and the body's own rotation about its heading remain.
    pub clip: MotionClip,
    /// Heading removed from each frame, radians about +Y (0 = facing +Z, the rest facing).
    pub headings: Vec<f64>,
    /// Horizontal speed of the smoothed path at each frame, m/s.
    pub speeds: Vec<f64>,
}

impl InPlaceClip {
    /// Mean of [`InPlaceClip::speeds`] (0 for an empty clip): the speed at which the clip
    /// should be moved along a path so that the feet do not slide.
    pub fn mean_speed(&self) -> f64 {
        if self.speeds.is_empty() {
            return 0.0;
        }
        self.speeds.iter().sum::<f64>() / self.speeds.len() as f64
    }
}

/// Yaw (about +Y) of the direction `(x, z)`, 0 along +Z.
fn yaw_of(x: f64, z: f64) -> f64 {
    x.atan2(z)
}

impl MotionClip {
    /// Removes the travel from the clip so that a controller can move it along its own path:
    /// the path is the root translation smoothed over `±window_s`; each frame's heading is the
    /// path's direction (or the pelvis's forward axis where the path moves slower than
    /// 0.1 m/s); the root is turned by minus that heading, and the horizontal translation
    /// becomes the offset from the smoothed path in the heading frame.
    pub fn in_place(&self, window_s: f64) -> InPlaceClip {
        let n = self.len();
        let w = ((window_s.max(0.0) * self.fps).round() as usize).max(1);
        let mut out = self.clone();
        out.name = format!("{} in place", self.name);
        let mut headings = Vec::with_capacity(n);
        let mut speeds = Vec::with_capacity(n);
        for f in 0..n {
            let (a, b) = (f.saturating_sub(w), (f + w).min(n - 1));
            let span = if b > a && self.fps > 0.0 { (b - a) as f64 / self.fps } else { 0.0 };
            let (ta, tb) = (self.trans[a], self.trans[b]);
            let (dx, dz) = (tb[0] - ta[0], tb[2] - ta[2]);
            let speed = if span > 0.0 { dx.hypot(dz) / span } else { 0.0 };
            let p = &self.poses[f];
            let get = |k: usize| p.get(k).copied().unwrap_or(0.0);
            let root = UnitQuaternion::from_scaled_axis(Vector3::new(get(0), get(1), get(2)));
            let heading = if speed >= 0.1 {
                yaw_of(dx, dz)
            } else {
                let fwd = root * Vector3::z();
                if fwd.x.hypot(fwd.z) > 1e-6 { yaw_of(fwd.x, fwd.z) } else { 0.0 }
            };
            let unturn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -heading);
            let r = (unturn * root).scaled_axis();
            if let Some(row) = out.poses.get_mut(f) {
                row.resize(POSE_LEN.max(row.len()), 0.0);
                row[0..3].copy_from_slice(&[r.x, r.y, r.z]);
            }
            let cnt = (b - a + 1) as f64;
            let (cx, cz) = (a..=b).fold((0.0, 0.0), |(x, z), i| {
                (x + self.trans[i][0] / cnt, z + self.trans[i][2] / cnt)
            });
            let t = self.trans[f];
            let local = unturn * Vector3::new(t[0] - cx, 0.0, t[2] - cz);
            out.trans[f] = [local.x, t[1], local.z];
            headings.push(heading);
            speeds.push(speed);
        }
        InPlaceClip { clip: out, headings, speeds }
    }

    /// The loop inside `[start_s, end_s]` whose length lies in `[min_len_s, max_len_s]` and
    /// whose first and last frames are closest (sum over the body joints 0..22 of the
    /// rotation angle between them, radians). Returns `(loop start s, loop end s, cost)`, or
    /// `None` when no such pair of frames exists. Meant for in-place clips (e.g. a walk cycle).
    pub fn best_loop(
        &self,
        start_s: f64,
        end_s: f64,
        min_len_s: f64,
        max_len_s: f64,
    ) -> Option<(f64, f64, f64)> {
        let n = self.len();
        if n == 0 || self.fps <= 0.0 {
            return None;
        }
        let frame = |t: f64| ((t.max(0.0) * self.fps).round() as usize).min(n - 1);
        let (s, e) = (frame(start_s), frame(end_s));
        let (lo, hi) = (
            (min_len_s * self.fps).ceil().max(1.0) as usize,
            (max_len_s * self.fps).floor() as usize,
        );
        let quats: Vec<Vec<UnitQuaternion<f64>>> = self.poses[s..=e.max(s)]
            .iter()
            .map(|p| {
                (0..22)
                    .map(|j| {
                        let g = |k: usize| p.get(3 * j + k).copied().unwrap_or(0.0);
                        UnitQuaternion::from_scaled_axis(Vector3::new(g(0), g(1), g(2)))
                    })
                    .collect()
            })
            .collect();
        let mut best: Option<(usize, usize, f64)> = None;
        for a in 0..quats.len() {
            for len in lo..=hi {
                let b = a + len;
                if b >= quats.len() {
                    break;
                }
                let cost: f64 = quats[a].iter().zip(&quats[b]).map(|(x, y)| x.angle_to(y)).sum();
                if best.is_none_or(|(_, _, c)| cost < c) {
                    best = Some((a, b, cost));
                }
            }
        }
        best.map(|(a, b, c)| ((s + a) as f64 / self.fps, (s + b) as f64 / self.fps, c))
    }
}

impl MotionClip {
    /// Heading (yaw about +Y, 0 = facing +Z) of frame `f`'s pelvis: its forward axis projected
    /// on the floor; 0 when the frame is missing or the pelvis faces straight up or down.
    pub fn heading(&self, f: usize) -> f64 {
        let Some(p) = self.poses.get(f) else { return 0.0 };
        let get = |k: usize| p.get(k).copied().unwrap_or(0.0);
        let fwd =
            UnitQuaternion::from_scaled_axis(Vector3::new(get(0), get(1), get(2))) * Vector3::z();
        if fwd.x.hypot(fwd.z) > 1e-6 { yaw_of(fwd.x, fwd.z) } else { 0.0 }
    }

    /// The clip moved rigidly so that frame 0 faces +Z with its pelvis over the origin;
    /// turns and travel inside the clip are kept. `rest_pelvis` is the body's rest pelvis
    /// joint (the pelvis sits at `rest_pelvis + trans`).
    pub fn canonical(&self, rest_pelvis: [f64; 3]) -> MotionClip {
        let mut out = self.clone();
        out.name = format!("{} canonical", self.name);
        let Some(t0) = self.trans.first() else { return out };
        let u = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -self.heading(0));
        let j0 = Vector3::from(rest_pelvis);
        let c = Vector3::new(j0.x + t0[0], 0.0, j0.z + t0[2]);
        for (row, t) in out.poses.iter_mut().zip(out.trans.iter_mut()) {
            row.resize(POSE_LEN.max(row.len()), 0.0);
            let r = (u * UnitQuaternion::from_scaled_axis(Vector3::new(row[0], row[1], row[2])))
                .scaled_axis();
            row[0..3].copy_from_slice(&[r.x, r.y, r.z]);
            let p = u * (j0 + Vector3::from(*t) - c) - j0;
            *t = [p.x, p.y, p.z];
        }
        out
    }

    /// The left/right mirror image of the clip (x negated, left and right joints swapped), e.g.
    /// a left turn from a right one. `rest_pelvis` is the body's rest pelvis joint (as for
    /// [`MotionClip::canonical`]); see [`crate::mirror_trans`].
    pub fn mirrored(&self, rest_pelvis: [f64; 3]) -> crate::Result<MotionClip> {
        let poses =
            self.poses.iter().map(|p| crate::mirror_pose(p)).collect::<crate::Result<Vec<_>>>()?;
        Ok(MotionClip {
            name: format!("{} mirrored", self.name),
            fps: self.fps,
            poses,
            trans: self.trans.iter().map(|t| crate::mirror_trans(*t, rest_pelvis)).collect(),
        })
    }
}

impl MotionClip {
    /// Makes the clip loop seamlessly: the mismatch between the last and the first frame
    /// (per joint rotation, and translation) is spread linearly over the clip, so frame 0 is
    /// unchanged and the last frame becomes equal to the first.
    pub fn close_loop(&mut self) {
        let n = self.len();
        if n < 2 {
            return;
        }
        let quat = |p: &[f64], j: usize| {
            let g = |k: usize| p.get(3 * j + k).copied().unwrap_or(0.0);
            UnitQuaternion::from_scaled_axis(Vector3::new(g(0), g(1), g(2)))
        };
        let deltas: Vec<UnitQuaternion<f64>> = (0..NUM_JOINTS)
            .map(|j| quat(&self.poses[0], j) * quat(&self.poses[n - 1], j).inverse())
            .collect();
        let (t0, tn) = (self.trans[0], self.trans[n - 1]);
        for f in 1..n {
            let s = f as f64 / (n - 1) as f64;
            let row = &mut self.poses[f];
            row.resize(POSE_LEN.max(row.len()), 0.0);
            for (j, d) in deltas.iter().enumerate() {
                // `powf` scales the rotation angle: the fraction `s` of the correction
                let q = d.powf(s) * quat(row, j);
                let v = q.scaled_axis();
                row[3 * j..3 * j + 3].copy_from_slice(&[v.x, v.y, v.z]);
            }
            for k in 0..3 {
                self.trans[f][k] += s * (t0[k] - tn[k]);
            }
        }
    }
}
