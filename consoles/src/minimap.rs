//! The top-down view of the scene (X to the right, +Z down the screen, as seen from above):
//! the scene's objects from its interaction spec, the goal, the markers and the headset pose
//! with its heading. Also the geometry both views need: marker frames to the scene frame,
//! hand positions from the wrist and finger markers, and objects ordered by distance.

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2, pos2, vec2};
use lingo_scene::InteractionSpec;
use lingo_scene::spec::Mobility;
use lingo_schemas::Hand;
use lingo_schemas::control::LiveView;

use crate::theme;

/// A marker position in the scene frame (Y up, metres), from the frame its source names.
///
/// `vicon_z_up_mm` is mapped by the stage-to-VICON convention of the simulated actor
/// (`x_v = x`, `y_v = −z`, `z_v = y`, millimetres), i.e. the identity calibration; frames
/// already in Y-up metres pass through. Other frames give `None` (not drawn).
pub fn marker_to_scene(frame: &str, xyz: [f32; 3]) -> Option<[f32; 3]> {
    match frame {
        "vicon_z_up_mm" => Some([xyz[0] / 1000.0, xyz[2] / 1000.0, -xyz[1] / 1000.0]),
        f if f.contains("y_up_m") || f == "stage" || f == "scene" => Some(xyz),
        _ => None,
    }
}

/// Marker labels whose mean is taken as a hand's position (Plug-in Gait wrist and finger).
pub fn hand_marker_names(hand: Hand) -> [&'static str; 3] {
    match hand {
        Hand::Left => ["LWRA", "LWRB", "LFIN"],
        Hand::Right => ["RWRA", "RWRB", "RFIN"],
    }
}

/// A hand's position in the scene frame: the mean of its visible wrist and finger markers.
pub fn hand_position(live: &LiveView, hand: Hand) -> Option<[f32; 3]> {
    let names = hand_marker_names(hand);
    let mut sum = [0.0f32; 3];
    let mut n = 0u32;
    for m in live.markers.iter().filter(|m| names.contains(&m.name.as_str())) {
        if let Some(p) = marker_to_scene(&live.marker_frame, m.xyz) {
            for k in 0..3 {
                sum[k] += p[k];
            }
            n += 1;
        }
    }
    (n > 0).then(|| sum.map(|c| c / n as f32))
}

/// Distance from `p` to an axis-aligned box (0 inside).
pub fn box_distance(min: [f32; 3], max: [f32; 3], p: [f32; 3]) -> f32 {
    let mut d2 = 0.0f32;
    for k in 0..3 {
        let d = (min[k] - p[k]).max(0.0).max(p[k] - max[k]);
        d2 += d * d;
    }
    d2.sqrt()
}

/// The scene's objects, nearest to `p` first (hand-held before static at equal distance);
/// in spec order when `p` is unknown.
pub fn objects_by_distance(spec: &InteractionSpec, p: Option<[f32; 3]>) -> Vec<(String, f32)> {
    let mut out: Vec<(String, f32, bool)> = spec
        .objects
        .iter()
        .map(|o| {
            let d = p.map_or(f32::NAN, |p| box_distance(o.aabb.min, o.aabb.max, p));
            (o.id.clone(), d, o.mobility == Mobility::Static)
        })
        .collect();
    if p.is_some() {
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
    }
    out.into_iter().map(|(id, d, _)| (id, d)).collect()
}

/// The heading of a headset orientation on the floor, as a unit (x, z) vector: where the
/// view direction (−Z of the head) points, seen from above.
pub fn heading_xz(q: [f32; 4]) -> Option<[f32; 2]> {
    let [x, y, z, w] = q;
    // Rotate v = (0, 0, -1) by q: the third column of the rotation matrix, negated.
    let fx = -(2.0 * (x * z + w * y));
    let fz = -(1.0 - 2.0 * (x * x + y * y));
    let n = (fx * fx + fz * fz).sqrt();
    (n > 1e-6 && n.is_finite()).then(|| [fx / n, fz / n])
}

/// What the map draws.
#[derive(Debug, Clone, Copy, Default)]
pub struct MapContent<'a> {
    /// The scene's objects and bounds.
    pub spec: Option<&'a InteractionSpec>,
    /// Markers and headset pose.
    pub live: Option<&'a LiveView>,
    /// The goal of the instruction on display (scene frame).
    pub goal: Option<[f64; 3]>,
    /// The object the instruction names, highlighted.
    pub target: Option<&'a str>,
    /// Draw every marker (controller) or only the actor and hands (actor).
    pub markers: bool,
}

/// Maps scene (x, z) into a screen rectangle, keeping the aspect ratio.
#[derive(Debug, Clone, Copy)]
pub struct MapTransform {
    origin: Pos2,
    min: [f32; 2],
    scale: f32,
}

impl MapTransform {
    /// The transform that fits the world box `min..max` (x, z) into `rect` with a margin.
    pub fn fit(rect: Rect, min: [f32; 2], max: [f32; 2]) -> MapTransform {
        let w = (max[0] - min[0]).max(0.1);
        let h = (max[1] - min[1]).max(0.1);
        let inner = rect.shrink(12.0);
        let scale = (inner.width() / w).min(inner.height() / h).max(1e-3);
        let used = vec2(w * scale, h * scale);
        let origin = inner.center() - used / 2.0;
        MapTransform { origin, min, scale }
    }

    /// Screen point of scene (x, z).
    pub fn point(&self, x: f32, z: f32) -> Pos2 {
        pos2(
            self.origin.x + (x - self.min[0]) * self.scale,
            self.origin.y + (z - self.min[1]) * self.scale,
        )
    }

    /// Screen length of `metres`.
    pub fn length(&self, metres: f32) -> f32 {
        metres * self.scale
    }
}

fn world_box(content: &MapContent<'_>) -> ([f32; 2], [f32; 2]) {
    if let Some(spec) = content.spec
        && !spec.bounds.is_empty()
    {
        return (
            [spec.bounds.min[0], spec.bounds.min[2]],
            [spec.bounds.max[0], spec.bounds.max[2]],
        );
    }
    ([-3.0, -3.0], [3.0, 3.0])
}

/// Draws the map into a `size` area of `ui`.
pub fn show(ui: &mut egui::Ui, size: Vec2, content: &MapContent<'_>) -> egui::Response {
    let (resp, painter) = ui.allocate_painter(size, Sense::hover());
    let rect = resp.rect;
    painter.rect_filled(rect, 6.0, Color32::BLACK);
    let (min, max) = world_box(content);
    let t = MapTransform::fit(rect, min, max);
    let font = egui::FontId::proportional(theme::scaled(ui, 0.018, 11.0, 20.0));
    painter.rect_stroke(
        Rect::from_two_pos(t.point(min[0], min[1]), t.point(max[0], max[1])),
        0.0,
        Stroke::new(2.0, theme::MUTED),
        egui::StrokeKind::Middle,
    );
    if let Some(spec) = content.spec {
        for o in &spec.objects {
            let r = Rect::from_two_pos(
                t.point(o.aabb.min[0], o.aabb.min[2]),
                t.point(o.aabb.max[0], o.aabb.max[2]),
            );
            let targeted = content.target == Some(o.id.as_str());
            let fill = match (targeted, o.mobility) {
                (true, _) => Color32::from_rgb(120, 95, 0),
                (false, Mobility::Static) => Color32::from_rgb(40, 46, 62),
                (false, Mobility::HandHeld) => Color32::from_rgb(30, 80, 70),
            };
            painter.rect_filled(r, 2.0, fill);
            let stroke = if targeted { theme::ACCENT } else { theme::MUTED };
            painter.rect_stroke(r, 2.0, Stroke::new(1.5, stroke), egui::StrokeKind::Middle);
            painter.text(
                r.center(),
                egui::Align2::CENTER_CENTER,
                &o.category,
                font.clone(),
                theme::TEXT,
            );
        }
    }
    if let Some(g) = content.goal {
        let c = t.point(g[0] as f32, g[2] as f32);
        let r = t.length(0.25).max(8.0);
        painter.circle_stroke(c, r, Stroke::new(3.0, theme::ACCENT));
        painter.circle_filled(c, 4.0, theme::ACCENT);
        painter.text(
            c + vec2(r + 4.0, 0.0),
            egui::Align2::LEFT_CENTER,
            "goal",
            font.clone(),
            theme::ACCENT,
        );
    }
    if let Some(live) = content.live {
        if content.markers {
            for m in &live.markers {
                if let Some(p) = marker_to_scene(&live.marker_frame, m.xyz) {
                    painter.circle_filled(t.point(p[0], p[2]), 2.5, theme::OK);
                }
            }
        }
        for (hand, colour) in [(Hand::Left, theme::LEFT_HAND), (Hand::Right, theme::RIGHT_HAND)] {
            if let Some(p) = hand_position(live, hand) {
                painter.circle_filled(t.point(p[0], p[2]), 5.0, colour);
            }
        }
        if let Some(h) = &live.headset {
            let c = t.point(h.position[0], h.position[2]);
            let colour = if h.tracked { theme::TEXT } else { theme::WARN };
            painter.circle_filled(c, 9.0, colour);
            if let Some([dx, dz]) = heading_xz(h.orientation_xyzw) {
                let tip = c + vec2(dx, dz) * t.length(0.6).max(20.0);
                painter.arrow(c, tip - c, Stroke::new(3.0, colour));
            }
            painter.text(c + vec2(12.0, -12.0), egui::Align2::LEFT_BOTTOM, "actor", font, colour);
        }
    }
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vicon_markers_map_back_to_the_scene_frame() {
        // Scene point (1, 2, 3) m is VICON (1000, -3000, 2000) mm under the sim convention.
        let p = marker_to_scene("vicon_z_up_mm", [1000.0, -3000.0, 2000.0]).unwrap();
        assert_eq!(p, [1.0, 2.0, 3.0]);
        assert_eq!(marker_to_scene("stage_y_up_m", [1.0, 2.0, 3.0]), Some([1.0, 2.0, 3.0]));
        assert_eq!(marker_to_scene("unknown", [1.0, 2.0, 3.0]), None);
    }

    #[test]
    fn heading_of_identity_looks_down_minus_z_and_turns_with_yaw() {
        let [x, z] = heading_xz([0.0, 0.0, 0.0, 1.0]).unwrap();
        assert!((x - 0.0).abs() < 1e-6 && (z + 1.0).abs() < 1e-6);
        // 90° about +Y turns -Z into -X.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let [x, z] = heading_xz([0.0, s, 0.0, s]).unwrap();
        assert!((x + 1.0).abs() < 1e-5 && z.abs() < 1e-5, "{x} {z}");
    }

    #[test]
    fn box_distance_is_zero_inside_and_euclidean_outside() {
        let (min, max) = ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
        assert_eq!(box_distance(min, max, [0.5, 0.5, 0.5]), 0.0);
        assert!((box_distance(min, max, [4.0, 0.5, 5.0]) - 5.0).abs() < 1e-6);
    }

    #[test]
    fn transform_keeps_aspect_and_fits() {
        let rect = Rect::from_min_size(pos2(0.0, 0.0), vec2(224.0, 124.0));
        let t = MapTransform::fit(rect, [0.0, 0.0], [10.0, 5.0]);
        let a = t.point(0.0, 0.0);
        let b = t.point(10.0, 5.0);
        assert!((b.x - a.x - 200.0).abs() < 1e-3 && (b.y - a.y - 100.0).abs() < 1e-3);
        assert!(rect.contains(a) && rect.contains(b));
    }
}
