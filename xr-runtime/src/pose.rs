//! Rigid-pose algebra for locating one space in another (f64 inside, f32 at the API).
//!
//! Composition by an identity pose is exact in floating point (products with 0 and 1, sums
//! with 0), so a VIEW located in an un-offset STAGE space returns the script's numbers bit for
//! bit.

use crate::script::ScriptPose;

/// A rigid pose `p_parent = R q_child + t`, quaternion x y z w.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation, unit quaternion x y z w.
    pub q: [f64; 4],
    /// Translation.
    pub t: [f64; 3],
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose { q: [0.0, 0.0, 0.0, 1.0], t: [0.0; 3] };

    /// From a script pose.
    pub fn from_script(p: &ScriptPose) -> Pose {
        let o = p.orientation_xyzw.map(f64::from);
        Pose { q: o, t: p.position.map(f64::from) }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        let t = rotate(self.q, other.t);
        Pose { q: qmul(self.q, other.q), t: [self.t[0] + t[0], self.t[1] + t[1], self.t[2] + t[2]] }
    }

    /// The inverse pose.
    pub fn inverse(&self) -> Pose {
        let qi = [-self.q[0], -self.q[1], -self.q[2], self.q[3]];
        let t = rotate(qi, self.t);
        Pose { q: qi, t: [-t[0], -t[1], -t[2]] }
    }
}

/// Hamilton product of quaternions x y z w.
pub fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// Rotates `v` by the unit quaternion `q`: `v + 2w(u×v) + 2u×(u×v)`.
pub fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let u = [q[0], q[1], q[2]];
    let w = q[3];
    let c1 = cross(u, v);
    let c2 = cross(u, c1);
    [
        v[0] + 2.0 * (w * c1[0] + c2[0]),
        v[1] + 2.0 * (w * c1[1] + c2[1]),
        v[2] + 2.0 * (w * c1[2] + c2[2]),
    ]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn compose_with_inverse_is_identity_and_rotation_matches_the_matrix() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // 90° about +Y maps +Z to +X.
        let p = Pose { q: [0.0, h, 0.0, h], t: [1.0, 2.0, 3.0] };
        assert!(close(&rotate(p.q, [0.0, 0.0, 1.0]), &[1.0, 0.0, 0.0]));
        let i = p.compose(&p.inverse());
        assert!(close(&i.t, &[0.0; 3]) && close(&i.q, &[0.0, 0.0, 0.0, 1.0]));
        let x = Pose::IDENTITY.compose(&p);
        assert_eq!(x, p);
    }
}
