//! The canonical frame of a window: the pelvis of its first frame at x = z = 0 and its
//! heading along +Z (turned about +Y); heights stay above the floor. Goals and voxels are
//! expressed in it.

/// Index of the pelvis in the 28 feature joints.
pub const PELVIS: usize = 0;
/// Left and right hips, shoulders (SMPL-X joints 1, 2, 16, 17).
const HIPS: (usize, usize) = (1, 2);
const SHOULDERS: (usize, usize) = (16, 17);
/// Feature joints of the left and right index fingers (SMPL-X 25 and 40).
pub const LEFT_INDEX: usize = 24;
/// See [`LEFT_INDEX`].
pub const RIGHT_INDEX: usize = 26;

/// A horizontal origin and a heading (degrees about +Y; 0 faces +Z, 90 faces +X).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Canonical {
    /// World (x, z) of the origin.
    pub origin: [f32; 2],
    /// Heading, degrees.
    pub heading_deg: f32,
}

/// The body's heading from one frame of the 28 joints: perpendicular to the mean of the
/// hip and shoulder left-to-right vectors, in degrees about +Y.
pub fn heading_deg(joints: &[[f32; 3]]) -> f32 {
    let across =
        |(l, r): (usize, usize)| [joints[l][0] - joints[r][0], joints[l][2] - joints[r][2]];
    let (a, b) = (across(HIPS), across(SHOULDERS));
    let (ax, az) = (a[0] + b[0], a[1] + b[1]);
    // left is +X when facing +Z: forward = (-across.z, across.x)
    let (fx, fz) = (-az, ax);
    if fx == 0.0 && fz == 0.0 { 0.0 } else { fx.atan2(fz).to_degrees() }
}

impl Canonical {
    /// The canonical frame of a window whose first frame has these joints.
    pub fn of_frame(joints: &[[f32; 3]]) -> Canonical {
        Canonical {
            origin: [joints[PELVIS][0], joints[PELVIS][2]],
            heading_deg: heading_deg(joints),
        }
    }

    fn sin_cos(&self) -> (f32, f32) {
        self.heading_deg.to_radians().sin_cos()
    }

    /// World point to the canonical frame.
    pub fn to_local(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.sin_cos();
        let (dx, dz) = (p[0] - self.origin[0], p[2] - self.origin[1]);
        [c * dx - s * dz, p[1], s * dx + c * dz]
    }

    /// Canonical point back to the world.
    pub fn to_world(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.sin_cos();
        [self.origin[0] + c * p[0] + s * p[2], p[1], self.origin[1] - s * p[0] + c * p[2]]
    }

    /// A world heading (degrees) relative to this frame.
    pub fn local_heading(&self, world_deg: f32) -> f32 {
        wrap_deg(world_deg - self.heading_deg)
    }
}

/// An angle in degrees wrapped to (-180, 180].
pub fn wrap_deg(a: f32) -> f32 {
    let mut a = a % 360.0;
    if a > 180.0 {
        a -= 360.0;
    } else if a <= -180.0 {
        a += 360.0;
    }
    a
}

/// The pelvis goal (x, z) in the canonical frame, shortened to at most `clamp` metres.
pub fn clamp_xz(p: [f32; 3], clamp: f32) -> [f32; 2] {
    let n = (p[0] * p[0] + p[2] * p[2]).sqrt();
    if n > clamp && n > 0.0 { [p[0] * clamp / n, p[2] * clamp / n] } else { [p[0], p[2]] }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(heading: f32, at: [f32; 2]) -> Vec<[f32; 3]> {
        // hips and shoulders 0.2 m apart along the body's left, which is
        // (cos h, -sin h) for heading h
        let (s, c) = heading.to_radians().sin_cos();
        let mut j = vec![[at[0], 0.9, at[1]]; 28];
        let left = [c, -s];
        for (l, r, y) in [(1, 2, 0.85), (16, 17, 1.4)] {
            j[l] = [at[0] + 0.1 * left[0], y, at[1] + 0.1 * left[1]];
            j[r] = [at[0] - 0.1 * left[0], y, at[1] - 0.1 * left[1]];
        }
        j
    }

    #[test]
    fn heading_of_a_body_facing_each_way() {
        for h in [0.0f32, 30.0, 90.0, -120.0, 179.0] {
            let got = heading_deg(&body(h, [1.0, -2.0]));
            assert!(wrap_deg(got - h).abs() < 1e-3, "{h}: {got}");
        }
    }

    #[test]
    fn canonical_round_trip_and_forward_is_plus_z() {
        let c = Canonical::of_frame(&body(90.0, [1.0, 2.0]));
        // facing +X: a point 1 m ahead in the world is (0, y, 1) locally
        let ahead = c.to_local([2.0, 0.5, 2.0]);
        assert!((ahead[0]).abs() < 1e-6 && (ahead[2] - 1.0).abs() < 1e-6, "{ahead:?}");
        // its left (world -Z at heading 90) is local +X
        let left = c.to_local([1.0, 0.0, 1.0]);
        assert!((left[0] - 1.0).abs() < 1e-6 && left[2].abs() < 1e-6, "{left:?}");
        let p = [0.3, 1.1, -4.0];
        let back = c.to_world(c.to_local(p));
        assert!(p.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-5));
        let c = clamp_xz([3.0, 9.0, 4.0], 0.8);
        assert!((c[0] - 0.48).abs() < 1e-6 && (c[1] - 0.64).abs() < 1e-6, "{c:?}");
        assert_eq!(clamp_xz([0.3, 0.0, 0.4], 0.8), [0.3, 0.4]);
    }
}
