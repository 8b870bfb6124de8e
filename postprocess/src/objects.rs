//! Object binding: between a grasp and a release the object follows the hand rigidly; the
//! offset is taken at the frame where the hand's index finger comes closest to the object
//! within a window around the marked grasp. Outside those intervals an object stays where it
//! was left (at its scene pose before the first grasp).

use lingo_schemas::{Hand, ObjectPose};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::frames::PosedJoints;

/// SMPL-X joint of the left wrist.
pub const LEFT_WRIST: usize = 20;
/// SMPL-X joint of the right wrist.
pub const RIGHT_WRIST: usize = 21;
/// SMPL-X joint of the left index finger's first joint.
pub const LEFT_INDEX: usize = 25;
/// SMPL-X joint of the right index finger's first joint.
pub const RIGHT_INDEX: usize = 40;

/// The wrist and index-finger joints of a hand.
pub fn hand_joints(hand: Hand) -> (usize, usize) {
    match hand {
        Hand::Left => (LEFT_WRIST, LEFT_INDEX),
        Hand::Right => (RIGHT_WRIST, RIGHT_INDEX),
    }
}

/// A rigid pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation.
    pub rotation: UnitQuaternion<f64>,
    /// Translation, metres.
    pub translation: Vector3<f64>,
}

impl Pose {
    fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }
    fn inverse(&self) -> Pose {
        let r = self.rotation.inverse();
        Pose { rotation: r, translation: -(r * self.translation) }
    }
    fn to_store(self, id: &str) -> ObjectPose {
        let q = self.rotation.coords; // (x, y, z, w)
        let t = self.translation;
        ObjectPose {
            object_id: id.to_string(),
            translation: [t.x as f32, t.y as f32, t.z as f32],
            rotation_xyzw: [q.x as f32, q.y as f32, q.z as f32, q.w as f32],
        }
    }
}

/// A movable object and where it rests at the start of the take.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectInit {
    /// Object id.
    pub id: String,
    /// Pose at the start.
    pub pose: Pose,
}

/// One grasp of an object, in store frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Binding {
    /// Grasping hand.
    pub hand: Hand,
    /// Object.
    pub object_id: String,
    /// Frame of the marked grasp.
    pub grasp_frame: usize,
    /// Frame of the marked release (`None`: held to the end).
    pub release_frame: Option<usize>,
}

/// The result of binding: per frame, every object's pose and the hands' contact flags.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTracks {
    /// Per frame, the objects' poses (same order in every frame).
    pub poses: Vec<Vec<ObjectPose>>,
    /// Per frame, left and right hand hold an object.
    pub contact: Vec<[bool; 2]>,
    /// Per binding (input order), the frame where the index finger was closest: the hand
    /// contact frame.
    pub contact_frames: Vec<Option<usize>>,
    /// Notes (unknown objects, ...).
    pub warnings: Vec<String>,
}

fn wrist_pose(body: &PosedJoints, hand: Hand) -> Pose {
    let (w, _) = hand_joints(hand);
    let rot = Rotation3::from_matrix_unchecked(
        body.rotations.get(w).copied().unwrap_or_else(Matrix3::identity),
    );
    Pose {
        rotation: UnitQuaternion::from_rotation_matrix(&rot),
        translation: Vector3::from(body.joints.get(w).copied().unwrap_or([0.0; 3])),
    }
}

/// Binds objects to hands over a sequence of posed bodies. `window` is how many frames on
/// either side of a marked grasp are searched for the closest approach.
pub fn bind_objects(
    objects: &[ObjectInit],
    bindings: &[Binding],
    bodies: &[PosedJoints],
    window: usize,
) -> ObjectTracks {
    let n = bodies.len();
    let mut warnings = Vec::new();
    let mut current: Vec<Pose> = objects.iter().map(|o| o.pose).collect();
    // Holding intervals per binding: object index, hand, search start, end (exclusive).
    struct Hold {
        object: usize,
        hand: Hand,
        start: usize,
        end: usize,
    }
    let mut holds: Vec<Option<Hold>> = Vec::new();
    let mut contact_frames = Vec::new();
    for b in bindings {
        let Some(object) = objects.iter().position(|o| o.id == b.object_id) else {
            warnings.push(format!("grasp of unknown object '{}' ignored", b.object_id));
            holds.push(None);
            contact_frames.push(None);
            continue;
        };
        if n == 0 {
            holds.push(None);
            contact_frames.push(None);
            continue;
        }
        let g = b.grasp_frame.min(n - 1);
        let end = b.release_frame.unwrap_or(n).min(n);
        let lo = g.saturating_sub(window);
        // the closest frame is settled during the sweep (the object's pose there depends on
        // earlier holds)
        holds.push(Some(Hold { object, hand: b.hand, start: lo, end: end.max(lo + 1) }));
        contact_frames.push(Some(g));
    }
    // Sweep frames in order; a hold becomes active at its closest-approach frame.
    let mut active: Vec<Option<(usize, Hand, Pose, usize)>> = vec![None; objects.len()];
    let mut resolved: Vec<bool> = vec![false; holds.len()];
    let mut poses = Vec::with_capacity(n);
    let mut contact = Vec::with_capacity(n);
    for f in 0..n {
        // Resolve holds whose search window starts here: find the closest frame in the window
        // against the object's pose as it rests now.
        for (k, h) in holds.iter().enumerate() {
            let Some(h) = h else { continue };
            if resolved[k] || h.start != f {
                continue;
            }
            resolved[k] = true;
            let (_, index) = hand_joints(h.hand);
            let target = current[h.object].translation;
            let g = bindings[k].grasp_frame.min(n - 1);
            let hi = (g + window).min(h.end.saturating_sub(1)).min(n - 1);
            let mut best = (f64::INFINITY, g);
            for (c, body) in bodies.iter().enumerate().take(hi + 1).skip(h.start) {
                let p = Vector3::from(body.joints.get(index).copied().unwrap_or([0.0; 3]));
                let d = (p - target).norm();
                if d < best.0 {
                    best = (d, c);
                }
            }
            contact_frames[k] = Some(best.1);
        }
        // Start holds whose contact frame is now.
        for (k, h) in holds.iter().enumerate() {
            let Some(h) = h else { continue };
            if contact_frames[k] == Some(f) && f < h.end {
                let offset = wrist_pose(&bodies[f], h.hand).inverse().compose(&current[h.object]);
                if active[h.object].is_some() {
                    warnings.push(format!(
                        "object '{}' grasped again at frame {f} while held; the new grasp wins",
                        objects[h.object].id
                    ));
                }
                active[h.object] = Some((k, h.hand, offset, h.end));
            }
        }
        let mut hands = [false; 2];
        for (o, a) in active.iter_mut().enumerate() {
            if let Some((_, hand, offset, end)) = *a {
                if f >= end {
                    *a = None;
                    continue;
                }
                current[o] = wrist_pose(&bodies[f], hand).compose(&offset);
                hands[usize::from(hand == Hand::Right)] = true;
            }
        }
        poses.push(objects.iter().zip(&current).map(|(o, p)| p.to_store(&o.id)).collect());
        contact.push(hands);
    }
    ObjectTracks { poses, contact, contact_frames, warnings }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bodies whose right wrist moves along +x with a fixed rotation about y, index finger
    /// 0.1 m ahead of the wrist in the wrist frame.
    fn bodies(n: usize) -> Vec<PosedJoints> {
        (0..n)
            .map(|f| {
                let mut joints = vec![[0.0; 3]; 55];
                let mut rotations = vec![Matrix3::identity(); 55];
                let angle = 0.02 * f as f64;
                let r = Rotation3::from_axis_angle(&Vector3::y_axis(), angle);
                let w = Vector3::new(0.02 * f as f64, 1.0, 0.0);
                let idx = w + r * Vector3::new(0.1, 0.0, 0.0);
                joints[RIGHT_WRIST] = [w.x, w.y, w.z];
                joints[RIGHT_INDEX] = [idx.x, idx.y, idx.z];
                rotations[RIGHT_WRIST] = *r.matrix();
                PosedJoints { joints, rotations }
            })
            .collect()
    }

    #[test]
    fn object_rests_then_follows_the_hand_rigidly_then_stays() {
        let b = bodies(100);
        // the cup sits where the index finger passes at frame 30
        let at30 = Vector3::from(b[30].joints[RIGHT_INDEX]);
        let cup = ObjectInit {
            id: "cup".into(),
            pose: Pose {
                rotation: UnitQuaternion::identity(),
                translation: at30 + Vector3::new(0.0, 0.01, 0.0),
            },
        };
        let bind = Binding {
            hand: Hand::Right,
            object_id: "cup".into(),
            grasp_frame: 34,
            release_frame: Some(70),
        };
        let t = bind_objects(std::slice::from_ref(&cup), &[bind], &b, 10);
        assert_eq!(t.contact_frames, vec![Some(30)]);
        let pos = |f: usize| Vector3::from(t.poses[f][0].translation.map(f64::from));
        // before contact: at rest
        assert!((pos(10) - cup.pose.translation).norm() < 1e-6);
        // while held: constant offset in the wrist frame
        for f in [30, 50, 69] {
            let wp = wrist_pose(&b[f], Hand::Right);
            let local = wp.rotation.inverse() * (pos(f) - wp.translation);
            let expected = Vector3::new(0.1, 0.01, 0.0);
            assert!((local - expected).norm() < 1e-5, "frame {f}: {local:?}");
        }
        // after release: stays where frame 69 left it
        assert!((pos(90) - pos(69)).norm() < 1e-6);
        assert!(t.contact[50][1] && !t.contact[50][0] && !t.contact[75][1] && !t.contact[20][1]);
    }
}
