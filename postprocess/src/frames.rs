//! From raw VICON frames to the store's frames: marker trajectories in layout order on a
//! regular grid at the source rate, converted from VICON's world (Z up, millimetres) to the
//! canonical world (Y up, metres) with the take's calibration; resampling to the store rate
//! (30 fps); and the 28 feature joints of a fitted body.

use std::collections::HashMap;

use lingo_body::{BodyModel, BodyParams, MarkerLayout, SkinWorkspace, select_motion_joints};
use lingo_schemas::{Calibration, ViconFrame};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::fit::MarkerObs;

/// The key a capture label is matched by against a layout's marker names: without a
/// `Subject:` prefix (Vicon Nexus writes `Ann:LASI`), in upper case (other systems write
/// `lasi`), blanks trimmed.
pub fn label_key(label: &str) -> String {
    let bare = label.rsplit_once(':').map_or(label, |(_, marker)| marker);
    bare.trim().to_ascii_uppercase()
}

/// The store's frame rate, frames per second.
pub const STORE_FPS: f64 = 30.0;

/// Why marker trajectories could not be extracted; names the frame or field.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// The frame rate is not a positive finite number.
    #[error("frame {frame_number}: frame_rate_hz is {rate}, expected a positive rate")]
    BadRate {
        /// The VICON frame number.
        frame_number: u32,
        /// The value found.
        rate: f64,
    },
    /// No subject carries any marker of the layout.
    #[error("no subject has any marker of layout '{layout}' (subjects seen: {subjects:?})")]
    NoSubject {
        /// The layout name.
        layout: String,
        /// Subject names in the data.
        subjects: Vec<String>,
    },
    /// Frame numbers span far more frames than the take holds (or than a take may hold).
    #[error(
        "frame numbers span {span} frames, more than {max} (4 x the frames recorded + 1,200, \
         at most 10,000,000): the frame numbering is broken"
    )]
    TooLong {
        /// Span found.
        span: u64,
        /// The limit.
        max: u64,
    },
}

/// The most source frames one take may span (about 11.6 hours at 240 Hz).
pub const MAX_GRID_FRAMES: u64 = 10_000_000;

/// Maps VICON world points (mm, Z up) to the canonical world (m, Y up).
///
/// With a calibration (`p_vicon = R p_stage + t`, metres) the canonical world is the stage
/// space and `p = Rᵀ (p_vicon / 1000 − t)`. Without one, VICON's axes are turned so that
/// Z up becomes Y up (`x, y, z → x, z, −y`), the fixed convention of the simulated sources.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldTransform {
    rot_t: Matrix3<f64>,
    trans_m: Vector3<f64>,
}

impl WorldTransform {
    /// The transform for a take's calibration (or the fixed axis turn without one).
    pub fn new(calibration: Option<&Calibration>) -> WorldTransform {
        match calibration {
            Some(c) => {
                let [x, y, z, w] = c.rotation_xyzw;
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                WorldTransform {
                    rot_t: q.to_rotation_matrix().matrix().transpose(),
                    trans_m: Vector3::from(c.translation_m),
                }
            }
            None => WorldTransform {
                // rows: x' = x, y' = z, z' = -y
                rot_t: Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
                trans_m: Vector3::zeros(),
            },
        }
    }

    /// A VICON point (mm) in the canonical world (m).
    pub fn apply(&self, p_mm: [f64; 3]) -> [f64; 3] {
        let v = self.rot_t * (Vector3::from(p_mm) / 1000.0 - self.trans_m);
        [v.x, v.y, v.z]
    }
}

/// Marker trajectories of one take on a regular grid at the source rate.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerTrack {
    /// Source rate, Hz.
    pub rate_hz: f64,
    /// VICON frame number of grid frame 0.
    pub first_frame_number: u32,
    /// Per grid frame, the markers in layout order (canonical world, metres); `None` where
    /// occluded, unlabeled or where the whole frame was dropped.
    pub frames: Vec<MarkerObs>,
    /// Per grid frame, the estimated capture time (host clock, ns) if the frame exists.
    pub capture_ns: Vec<Option<i64>>,
    /// Marker names in layout order.
    pub names: Vec<String>,
    /// Notes on what was odd (layout markers never seen, duplicate frames, ...).
    pub warnings: Vec<String>,
}

impl MarkerTrack {
    /// Extracts the layout's markers from raw frames. The subject is the one that carries the
    /// most markers of the layout; markers are matched by name. Occluded markers (and the
    /// SDK's all-zero positions) become `None`.
    pub fn from_frames(
        frames: &[ViconFrame],
        layout: &MarkerLayout,
        world: &WorldTransform,
    ) -> Result<MarkerTrack, FramesError> {
        let names: Vec<String> = layout.markers.iter().map(|m| m.name.clone()).collect();
        // Keyed by `label_key`; the first of two layout names with one key wins.
        let mut index = HashMap::new();
        for (i, n) in names.iter().enumerate() {
            index.entry(label_key(n)).or_insert(i);
        }
        let mut warnings = Vec::new();
        let Some(first) = frames.first() else {
            return Ok(MarkerTrack {
                rate_hz: STORE_FPS,
                first_frame_number: 0,
                frames: vec![],
                capture_ns: vec![],
                names,
                warnings,
            });
        };
        let rate = first.frame_rate_hz;
        if !(rate.is_finite() && rate > 0.0) {
            return Err(FramesError::BadRate { frame_number: first.frame_number, rate });
        }
        let (subject, subjects) = pick_subject(frames, &index, layout)?;
        if subjects > 1 {
            warnings.push(format!(
                "{subjects} subjects in the take; using '{subject}' (most layout markers)"
            ));
        }
        let base = first.frame_number;
        let last = frames.iter().map(|f| f.frame_number).max().unwrap_or(base);
        let span = u64::from(last.saturating_sub(base)) + 1;
        // a grid mostly made of missing frames means broken frame numbers, not a long take
        let max = MAX_GRID_FRAMES.min(4 * frames.len() as u64 + 1200);
        if span > max {
            return Err(FramesError::TooLong { span, max });
        }
        let mut fill = GridFill::new(span as usize, names.len());
        for f in frames {
            fill.add_frame(f, first, &subject, &index, world);
        }
        fill.warn(&names, &mut warnings);
        Ok(MarkerTrack {
            rate_hz: rate,
            first_frame_number: base,
            frames: fill.grid,
            capture_ns: fill.capture_ns,
            names,
            warnings,
        })
    }

    /// Duration from the first to the last grid frame, seconds.
    pub fn duration_s(&self) -> f64 {
        self.frames.len().saturating_sub(1) as f64 / self.rate_hz
    }

    /// Take time (seconds from grid frame 0) of a host-clock instant, by interpolating the
    /// frames' estimated capture times; clamped to the take.
    pub fn time_of_host_ns(&self, host_ns: i64) -> f64 {
        let stamps: Vec<(f64, i64)> = self
            .capture_ns
            .iter()
            .enumerate()
            .filter_map(|(k, c)| c.map(|c| (k as f64 / self.rate_hz, c)))
            .collect();
        let (Some(first), Some(last)) = (stamps.first(), stamps.last()) else { return 0.0 };
        if host_ns <= first.1 {
            return first.0;
        }
        if host_ns >= last.1 {
            return last.0;
        }
        let i = stamps.partition_point(|s| s.1 <= host_ns);
        let (a, b) = (stamps[i - 1], stamps[i]);
        if b.1 == a.1 {
            return a.0;
        }
        let w = (host_ns - a.1) as f64 / (b.1 - a.1) as f64;
        a.0 + w * (b.0 - a.0)
    }
}

/// The subject with the most layout markers over the first frames that have any, and how
/// many subjects those frames name; fails where none carries a layout marker.
fn pick_subject(
    frames: &[ViconFrame],
    index: &HashMap<String, usize>,
    layout: &MarkerLayout,
) -> Result<(String, usize), FramesError> {
    let mut best: Option<(usize, String)> = None;
    let mut subjects_seen: Vec<String> = Vec::new();
    for f in frames.iter().take(600) {
        for s in &f.subjects {
            if !subjects_seen.contains(&s.name) {
                subjects_seen.push(s.name.clone());
            }
            let n = s.markers.iter().filter(|m| index.contains_key(&label_key(&m.name))).count();
            if n > 0 && best.as_ref().is_none_or(|(b, _)| n > *b) {
                best = Some((n, s.name.clone()));
            }
        }
    }
    let Some((_, subject)) = best else {
        return Err(FramesError::NoSubject {
            layout: layout.name.clone(),
            subjects: subjects_seen,
        });
    };
    Ok((subject, subjects_seen.len()))
}

/// The marker grid of [`MarkerTrack::from_frames`] as frames are added, with counts of the
/// frames it ignored or doubted.
struct GridFill {
    /// Per grid frame, the markers in layout order.
    grid: Vec<MarkerObs>,
    /// Per grid frame, the capture time of the frame placed there.
    capture_ns: Vec<Option<i64>>,
    /// Per layout marker, whether any frame saw it.
    seen: Vec<bool>,
    duplicates: usize,
    backwards: usize,
    rate_changes: usize,
}

impl GridFill {
    /// An empty grid of `n` frames of `markers` markers.
    fn new(n: usize, markers: usize) -> Self {
        GridFill {
            grid: vec![vec![None; markers]; n],
            capture_ns: vec![None; n],
            seen: vec![false; markers],
            duplicates: 0,
            backwards: 0,
            rate_changes: 0,
        }
    }

    /// Places frame `f` at its number relative to `first`, keeping the first of duplicates
    /// and the subject's visible, finite, non-zero layout markers in canonical world.
    fn add_frame(
        &mut self,
        f: &ViconFrame,
        first: &ViconFrame,
        subject: &str,
        index: &HashMap<String, usize>,
        world: &WorldTransform,
    ) {
        if f.frame_number < first.frame_number {
            self.backwards += 1;
            return;
        }
        if f.frame_rate_hz != first.frame_rate_hz {
            self.rate_changes += 1;
        }
        let k = (f.frame_number - first.frame_number) as usize;
        if self.capture_ns[k].is_some() {
            self.duplicates += 1;
            return;
        }
        self.capture_ns[k] = Some(f.est_capture_ns);
        let Some(s) = f.subjects.iter().find(|s| s.name == subject) else { return };
        for m in &s.markers {
            let Some(&i) = index.get(&label_key(&m.name)) else { continue };
            let zero = m.xyz == [0.0; 3];
            if m.occluded || zero || !m.xyz.iter().all(|v| v.is_finite()) {
                continue;
            }
            self.grid[k][i] = Some(world.apply(m.xyz));
            self.seen[i] = true;
        }
    }

    /// Appends the warnings on markers never seen, missing frames and ignored frames.
    fn warn(&self, names: &[String], warnings: &mut Vec<String>) {
        let never: Vec<&str> =
            names.iter().zip(&self.seen).filter(|(_, s)| !**s).map(|(n, _)| n.as_str()).collect();
        if !never.is_empty() {
            warnings.push(format!("layout markers never seen: {}", never.join(", ")));
        }
        let dropped = self.capture_ns.iter().filter(|c| c.is_none()).count();
        if dropped > 0 {
            warnings.push(format!("{dropped} source frames missing from the frame numbering"));
        }
        for (count, what) in [
            (self.duplicates, "duplicate frame numbers ignored"),
            (self.backwards, "frames numbered before the first frame ignored"),
            (self.rate_changes, "frames report another frame rate than the first (first kept)"),
        ] {
            if count > 0 {
                warnings.push(format!("{count} {what}"));
            }
        }
    }
}

/// Number of store frames for a take of `duration_s` (frames at `k / fps`, k = 0..).
pub fn store_frame_count(duration_s: f64, fps: f64) -> usize {
    if duration_s < 0.0 || !duration_s.is_finite() {
        return 0;
    }
    (duration_s * fps + 1e-9).floor() as usize + 1
}

/// Store frame index of a take time (nearest frame, clamped to `0..count`).
pub fn store_frame_of(time_s: f64, fps: f64, count: usize) -> usize {
    let k = (time_s * fps).round();
    if k <= 0.0 || !k.is_finite() { 0 } else { (k as usize).min(count.saturating_sub(1)) }
}

/// Resamples marker frames (and their per-marker flags) from `rate_hz` to `fps`: linear
/// interpolation between the two neighbouring source frames where both see the marker, the
/// nearer one where only it does; flags are OR-ed over both neighbours.
pub fn resample_markers(
    frames: &[MarkerObs],
    flags: &[Vec<u8>],
    rate_hz: f64,
    fps: f64,
) -> (Vec<MarkerObs>, Vec<Vec<u8>>) {
    if frames.is_empty() {
        return (vec![], vec![]);
    }
    let duration = (frames.len() - 1) as f64 / rate_hz;
    let count = store_frame_count(duration, fps);
    let markers = frames[0].len();
    let mut out = Vec::with_capacity(count);
    let mut out_flags = Vec::with_capacity(count);
    for k in 0..count {
        let s = k as f64 / fps * rate_hz;
        let i = (s.floor() as usize).min(frames.len() - 1);
        let j = (i + 1).min(frames.len() - 1);
        let w = (s - i as f64).clamp(0.0, 1.0);
        let mut obs = Vec::with_capacity(markers);
        let mut fl = Vec::with_capacity(markers);
        for (m, (&a, &b)) in frames[i].iter().zip(&frames[j]).enumerate() {
            let near_b = w > 0.5;
            obs.push(match (a, b) {
                (Some(a), Some(b)) if w > 0.0 => Some(lerp3(a, b, w)),
                (Some(a), _) if !near_b => Some(a),
                (_, Some(b)) if near_b => Some(b),
                (Some(a), None) => Some(a),
                (None, Some(b)) if w > 0.0 => Some(b),
                _ => None,
            });
            let fa = flags.get(i).and_then(|f| f.get(m)).copied().unwrap_or(0);
            let fb =
                if w > 0.0 { flags.get(j).and_then(|f| f.get(m)).copied().unwrap_or(0) } else { 0 };
            fl.push(fa | fb);
        }
        out.push(obs);
        out_flags.push(fl);
    }
    (out, out_flags)
}

fn lerp3(a: [f64; 3], b: [f64; 3], w: f64) -> [f64; 3] {
    [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2])]
}

/// A posed body's joints: all 55 and the world transforms of each joint.
#[derive(Debug, Clone)]
pub struct PosedJoints {
    /// 55 SMPL-X joints, world frame.
    pub joints: Vec<[f64; 3]>,
    /// Per joint, its world rotation.
    pub rotations: Vec<Matrix3<f64>>,
}

impl PosedJoints {
    /// The 28 feature joints as stored (f32).
    pub fn motion_joints(&self) -> [[f32; 3]; lingo_schemas::store::JOINT_COUNT] {
        let sel = select_motion_joints(&self.joints).unwrap_or([[0.0; 3]; 28]);
        sel.map(|p| p.map(|v| v as f32))
    }
}

/// Forward kinematics of the body for one frame (no skinning: joints only).
pub fn pose_joints(
    model: &BodyModel,
    ws: &mut SkinWorkspace,
    betas: &[f64],
    pose: &[f64],
    trans: [f64; 3],
) -> Result<PosedJoints, lingo_body::BodyError> {
    model.pose_joints_into(&BodyParams { betas, pose, trans }, ws)?;
    Ok(PosedJoints {
        joints: ws.joints().to_vec(),
        rotations: ws.joint_transforms().iter().map(|t| t.rot).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calibration(q: [f64; 4], t: [f64; 3]) -> Calibration {
        Calibration {
            rotation_xyzw: q,
            translation_m: t,
            scale: 1.0,
            rms_residual_m: 0.0,
            calibrated_unix_ns: 0,
        }
    }

    #[test]
    fn calibration_inverts_stage_to_vicon_and_the_default_is_the_axis_turn() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // +90° about x maps stage (Y up) to VICON (Z up): (x, y, z) -> (x, -z, y)
        let turn = [h, 0.0, 0.0, h];
        let t = [0.1, -0.2, 0.3];
        let w = WorldTransform::new(Some(&calibration(turn, t)));
        let p = [0.4, 1.5, -2.0];
        let vicon_mm = [(p[0] + t[0]) * 1000.0, (-p[2] + t[1]) * 1000.0, (p[1] + t[2]) * 1000.0];
        let back = w.apply(vicon_mm);
        assert!((0..3).all(|c| (back[c] - p[c]).abs() < 1e-12), "{back:?}");
        let fixed = WorldTransform::new(None).apply([p[0] * 1000.0, -p[2] * 1000.0, p[1] * 1000.0]);
        assert!((0..3).all(|c| (fixed[c] - p[c]).abs() < 1e-12), "{fixed:?}");
    }

    #[test]
    fn labels_match_without_case_or_subject_prefix() {
        assert_eq!(label_key("Ann:LASI"), "LASI");
        assert_eq!(label_key(" lasi "), "LASI");
        assert_eq!(label_key("Ann:Bob:rasi"), "RASI");
        let layout = MarkerLayout {
            name: "two".into(),
            model: String::new(),
            description: String::new(),
            markers: ["LASI", "RASI"]
                .map(|n| lingo_body::MarkerSpec::on_vertex(n, 0, 0.0))
                .to_vec(),
        };
        let marker = |name: &str, x: f64| lingo_schemas::LabeledMarker {
            name: name.into(),
            xyz: [x, 0.0, 1000.0],
            occluded: false,
        };
        let subject = |name: &str, markers| lingo_schemas::SubjectFrame {
            name: name.into(),
            markers,
            segments: vec![],
        };
        // Bob carries one layout marker, Ann (prefixed, lower case) both: Ann is fitted.
        let frames: Vec<ViconFrame> = (0..3)
            .map(|k| ViconFrame {
                frame_number: k + 1,
                hardware_frame_number: None,
                frame_rate_hz: 100.0,
                timecode: None,
                host_receive_ns: i64::from(k) * 10_000_000,
                est_capture_ns: i64::from(k) * 10_000_000,
                latency_s: 0.0,
                subjects: vec![
                    subject("Bob", vec![marker("Bob:LASI", 5000.0)]),
                    subject("Ann", vec![marker("Ann:lasi", 100.0), marker("Ann:Rasi", 200.0)]),
                ],
                unlabeled_markers: vec![],
            })
            .collect();
        let track = MarkerTrack::from_frames(&frames, &layout, &WorldTransform::new(None)).unwrap();
        let xs: Vec<f64> = track.frames[0].iter().map(|p| p.unwrap()[0]).collect();
        assert!(
            (xs[0] - 0.1).abs() < 1e-12 && (xs[1] - 0.2).abs() < 1e-12,
            "Ann's, in order: {xs:?}"
        );
    }

    #[test]
    fn resampling_interpolates_and_event_times_follow_capture_stamps() {
        // one marker moving 1 m/s along x at 120 Hz, missing at frame 6
        let mut frames: Vec<MarkerObs> =
            (0..13).map(|k| vec![Some([k as f64 / 120.0, 0.0, 0.0])]).collect();
        frames[6][0] = None;
        let flags = vec![vec![0u8]; 13];
        let (out, _) = resample_markers(&frames, &flags, 120.0, 30.0);
        assert_eq!(out.len(), 4); // 0.1 s -> frames at 0, 1/30, 2/30, 3/30
        for (k, o) in out.iter().enumerate() {
            if k != 2 {
                let x = o[0].expect("seen")[0];
                assert!((x - k as f64 / 30.0).abs() < 1e-12);
            }
        }
        let track = MarkerTrack {
            rate_hz: 120.0,
            first_frame_number: 0,
            frames: frames.clone(),
            capture_ns: (0..13).map(|k| Some(1_000 + k * 1_000_000)).collect(),
            names: vec!["A".into()],
            warnings: vec![],
        };
        assert!((track.time_of_host_ns(1_000 + 6_500_000) - 6.5 / 120.0).abs() < 1e-12);
        assert_eq!(track.time_of_host_ns(0), 0.0);
        assert_eq!(track.time_of_host_ns(i64::MAX), 12.0 / 120.0);
        assert_eq!(store_frame_of(0.049, 30.0, 4), 1);
        assert_eq!(store_frame_of(f64::NAN, 30.0, 4), 0);
        assert_eq!(store_frame_of(99.0, 30.0, 4), 3);
    }
}
