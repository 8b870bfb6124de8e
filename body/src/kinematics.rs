//! Forward kinematics: axis-angle rotations composed along the SMPL-X kinematic tree.

use nalgebra::{Matrix3, Vector3};

use crate::joints::NUM_JOINTS;

/// A rigid transform `x -> rot * x + trans`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// Rotation part.
    pub rot: Matrix3<f64>,
    /// Translation part.
    pub trans: Vector3<f64>,
}

impl RigidTransform {
    /// The identity transform.
    pub fn identity() -> Self {
        Self { rot: Matrix3::identity(), trans: Vector3::zeros() }
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rot * Vector3::from(p) + self.trans;
        [q.x, q.y, q.z]
    }
}

/// Rodrigues' formula: the rotation matrix of an axis-angle vector (angle = its norm, radians).
/// A zero vector gives the identity exactly.
pub fn axis_angle_to_matrix(aa: [f64; 3]) -> Matrix3<f64> {
    let [x, y, z] = aa;
    let theta2 = x * x + y * y + z * z;
    if theta2 == 0.0 {
        return Matrix3::identity();
    }
    let k = Matrix3::new(0.0, -z, y, z, 0.0, -x, -y, x, 0.0);
    if theta2 < 1e-16 {
        // first order; the second-order term is below f64 resolution here
        return Matrix3::identity() + k;
    }
    let theta = theta2.sqrt();
    let (s, c) = theta.sin_cos();
    Matrix3::identity() + k * (s / theta) + (k * k) * ((1.0 - c) / theta2)
}

/// Composes the per-joint skinning transforms `A_j = G_j [I | -J_j]` and the world transforms
/// `G_j` from local rotations and rest joints. `rots` are the local rotations `R_j`.
///
/// `A_j` is composed as `A_parent * [R_j | J_j - R_j J_j]`, so an identity pose gives exactly
/// `[I | 0]` and untouched joints stay bit-exact.
pub fn compose(
    parents: &[Option<usize>; NUM_JOINTS],
    rest_joints: &[[f64; 3]],
    rots: &[Matrix3<f64>],
    skinning: &mut [RigidTransform],
    world: &mut [RigidTransform],
) {
    for j in 0..NUM_JOINTS {
        let jj = Vector3::from(rest_joints[j]);
        let r = rots[j];
        let local_t = jj - r * jj;
        let a = match parents[j] {
            // parents precede children (checked at load), so skinning[p] is ready
            Some(p) => {
                let ap = skinning[p];
                RigidTransform { rot: ap.rot * r, trans: ap.rot * local_t + ap.trans }
            }
            None => RigidTransform { rot: r, trans: local_t },
        };
        skinning[j] = a;
        world[j] = RigidTransform { rot: a.rot, trans: a.rot * jj + a.trans };
    }
}
