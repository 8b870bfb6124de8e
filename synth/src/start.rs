//! The first two frames of a rollout: the built-in body standing at a start position with a
//! heading, its feet on the floor.

use lingo_body::BodyModel;
use lingo_body::joints::select_motion_joints;
use lingo_model::canonical::Canonical;

/// One frame of the 28 motion joints, world frame, metres.
pub type Frame = [[f32; 3]; 28];

/// Height of the lowest joint (the toes) above the floor when standing, metres.
const TOE_HEIGHT: f32 = 0.05;

/// The built-in body's rest pose standing at world `(x, z)` facing `heading_deg`, lowest
/// joint `TOE_HEIGHT` above `floor_y`.
pub fn standing(x: f32, z: f32, heading_deg: f32, floor_y: f32) -> Frame {
    let model = BodyModel::builtin();
    let rest = select_motion_joints(model.rest_joints()).unwrap_or([[0.0; 3]; 28]);
    let pelvis = rest[0];
    let low = rest.iter().map(|j| j[1]).fold(f64::INFINITY, f64::min);
    let place = Canonical { origin: [x, z], heading_deg };
    rest.map(|j| {
        let local = [
            (j[0] - pelvis[0]) as f32,
            (j[1] - low) as f32 + floor_y + TOE_HEIGHT,
            (j[2] - pelvis[2]) as f32,
        ];
        place.to_world(local)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lingo_model::canonical::heading_deg;

    #[test]
    fn standing_body_faces_its_heading_on_the_floor() {
        let f = standing(1.0, -2.0, 60.0, 0.0);
        assert!((f[0][0] - 1.0).abs() < 1e-5 && (f[0][2] + 2.0).abs() < 1e-5);
        let low = f.iter().map(|j| j[1]).fold(f32::INFINITY, f32::min);
        assert!((low - TOE_HEIGHT).abs() < 1e-5);
        assert!((heading_deg(&f) - 60.0).abs() < 1.0, "{}", heading_deg(&f));
    }
}
