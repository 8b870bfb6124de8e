//! Segmentation into clips: a clip runs from one instruction advance to the next (the last
//! to the end of the take). Each clip gets its stage and goal from the motion type:
//! locomotion and scene interactions constrain the pelvis (its position at the clip's last
//! frame), grasp and put-down the index finger of the acting hand (at the hand-contact
//! frame), hand-held interactions nothing.

use lingo_planner::catalogue::{MotionCategory, motion};
use lingo_schemas::{ClipRow, GoalKind, Hand, Instruction, Stage};

use crate::frames::PosedJoints;
use crate::objects::{Binding, hand_joints};

/// Stage and goal kind of a motion type (from the planner's catalogue); unknown types are
/// scene interactions with a pelvis goal, and say so.
pub fn classify(motion_type: &str) -> (Stage, GoalKind, bool) {
    let Some(m) = motion(motion_type) else { return (Stage::Interaction, GoalKind::Pelvis, false) };
    let (stage, goal) = match m.category {
        MotionCategory::Locomotion | MotionCategory::Turning => {
            (Stage::Locomotion, GoalKind::Pelvis)
        }
        MotionCategory::Grasp if motion_type == "put_down" => (Stage::Release, GoalKind::Hand),
        MotionCategory::Grasp => (Stage::Grasp, GoalKind::Hand),
        MotionCategory::HandHeldInteraction => (Stage::Interaction, GoalKind::None),
        MotionCategory::StandingUp
        | MotionCategory::Stationary
        | MotionCategory::InPlace
        | MotionCategory::StaticObjectInteraction => (Stage::Interaction, GoalKind::Pelvis),
    };
    (stage, goal, true)
}

/// An instruction advance placed on the store's frame grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Advance {
    /// Store frame of the advance.
    pub frame: usize,
    /// The instruction advanced to.
    pub instruction: Instruction,
}

/// A grasp or release placed on the frame grid, with its hand-contact frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// The binding.
    pub binding: Binding,
    /// Frame where the index finger was closest to the object (grasp).
    pub contact_frame: Option<usize>,
}

/// Cuts clips for one take. `bodies` are the posed bodies of every store frame.
pub fn cut_clips(
    scene_id: &str,
    take_id: &str,
    advances: &[Advance],
    contacts: &[Contact],
    bodies: &[PosedJoints],
) -> (Vec<ClipRow>, Vec<String>) {
    let n = bodies.len();
    let mut clips = Vec::new();
    let mut warnings = Vec::new();
    for (k, a) in advances.iter().enumerate() {
        let start = a.frame.min(n);
        let end = advances.get(k + 1).map_or(n, |b| b.frame.min(n));
        let ins = &a.instruction;
        if end <= start {
            warnings.push(format!(
                "instruction {} ('{}') has no frames (advanced again at the same frame {start}); no clip",
                ins.index, ins.text
            ));
            continue;
        }
        let (stage, goal_kind, known) = classify(&ins.motion_type);
        if !known {
            warnings.push(format!(
                "motion type '{}' is not in the catalogue; clip {k} treated as a scene interaction",
                ins.motion_type
            ));
        }
        let span = Span { k, start, end };
        let used = hand_use(stage, goal_kind, contacts, span, ins, &mut warnings);
        let goal = clip_goal(goal_kind, &used, bodies, span, ins, &mut warnings);
        let goal_kind = if goal.is_none() { GoalKind::None } else { goal_kind };
        let HandUse { hand, contact, object } = used;
        clips.push(ClipRow {
            clip_id: format!("{take_id}-{:03}", clips.len()),
            scene_id: scene_id.to_string(),
            take_id: take_id.to_string(),
            start_frame: start as u32,
            end_frame: end as u32,
            motion_type: ins.motion_type.clone(),
            stage,
            text: ins.text.clone(),
            text_variants: vec![],
            goal: goal.map(|g| g.map(|v| v as f32)),
            goal_kind,
            object_id: object,
            hand,
            hand_contact_frame: contact.filter(|_| hand.is_some()),
            mirrored: false,
            source_clip_id: None,
        });
    }
    (clips, warnings)
}

/// Clip `k`'s store frames, `start..end`.
#[derive(Debug, Clone, Copy)]
struct Span {
    k: usize,
    start: usize,
    end: usize,
}

impl Span {
    /// Whether frame `f` lies in the clip.
    fn within(&self, f: usize) -> bool {
        (self.start..self.end).contains(&f)
    }
}

/// The acting hand of a clip, its hand-contact frame, and the object it acts on.
struct HandUse {
    hand: Option<Hand>,
    contact: Option<u32>,
    object: Option<String>,
}

/// Finds the clip's acting hand from the contacts: the grasp or release inside the clip,
/// or for a hand-held interaction the object held at the clip's start.
fn hand_use(
    stage: Stage,
    goal_kind: GoalKind,
    contacts: &[Contact],
    span: Span,
    ins: &Instruction,
    warnings: &mut Vec<String>,
) -> HandUse {
    let Span { k, start, end } = span;
    let within = |f: usize| span.within(f);
    let mut used = HandUse { hand: None, contact: None, object: ins.target_object.clone() };
    match stage {
        Stage::Grasp => {
            if let Some(c) = contacts.iter().find(|c| within(c.binding.grasp_frame)) {
                used.hand = Some(c.binding.hand);
                used.object = Some(c.binding.object_id.clone());
                // the closest approach may fall before the clip (an early reach): the
                // contact frame is then the clip's nearest frame
                if let Some(f) = c.contact_frame {
                    if !within(f) {
                        warnings.push(format!(
                            "clip {k}: closest approach at frame {f} lies outside the clip [{start}, {end}); clamped"
                        ));
                    }
                    used.contact = Some(f.clamp(start, end - 1) as u32);
                }
            }
        }
        Stage::Release => {
            if let Some(c) = contacts.iter().find(|c| c.binding.release_frame.is_some_and(within)) {
                used.hand = Some(c.binding.hand);
                used.object = Some(c.binding.object_id.clone());
                used.contact = c.binding.release_frame.map(|f| f as u32);
            }
        }
        _ => {
            // a hand-held interaction uses the object held at the clip's start
            if let Some(c) = contacts.iter().find(|c| {
                c.contact_frame.is_some_and(|f| f <= start)
                    && c.binding.release_frame.is_none_or(|r| r > start)
            }) && goal_kind == GoalKind::None
            {
                used.hand = Some(c.binding.hand);
                used.object = Some(c.binding.object_id.clone());
            }
        }
    }
    used
}

/// The clip's goal: the pelvis at its last frame, or the acting (else the right) index
/// finger at the contact (else the last) frame; `None` where the body lacks it.
fn clip_goal(
    goal_kind: GoalKind,
    used: &HandUse,
    bodies: &[PosedJoints],
    span: Span,
    ins: &Instruction,
    warnings: &mut Vec<String>,
) -> Option<[f64; 3]> {
    let (k, end) = (span.k, span.end);
    match goal_kind {
        GoalKind::None => None,
        GoalKind::Pelvis => bodies.get(end - 1).and_then(|b| b.joints.first().copied()),
        GoalKind::Hand => {
            let h = used.hand.unwrap_or(Hand::Right);
            if used.hand.is_none() {
                warnings.push(format!(
                    "clip {k} ('{}') has no grasp/release mark; goal is the right index finger at its last frame",
                    ins.text
                ));
            }
            let f = used.contact.map_or(end - 1, |c| c as usize);
            let (_, index) = hand_joints(h);
            bodies.get(f).and_then(|b| b.joints.get(index).copied())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn ins(index: u32, motion: &str) -> Instruction {
        Instruction {
            index,
            text: format!("do {motion}"),
            motion_type: motion.into(),
            target_object: None,
            goal: None,
        }
    }

    fn bodies(n: usize) -> Vec<PosedJoints> {
        (0..n)
            .map(|f| {
                let mut joints = vec![[0.0; 3]; 55];
                joints[0] = [f as f64, 0.9, 0.0];
                joints[40] = [f as f64, 1.0, 0.5];
                PosedJoints { joints, rotations: vec![Matrix3::identity(); 55] }
            })
            .collect()
    }

    #[test]
    fn clips_run_advance_to_advance_with_goals_by_stage() {
        let b = bodies(100);
        let adv = vec![
            Advance { frame: 0, instruction: ins(0, "walk_forward") },
            Advance { frame: 30, instruction: ins(1, "pick_up") },
            Advance { frame: 30, instruction: ins(2, "pick_up") },
            Advance { frame: 50, instruction: ins(3, "drink") },
            Advance { frame: 80, instruction: ins(4, "sit") },
        ];
        let contacts = vec![Contact {
            binding: Binding {
                hand: Hand::Right,
                object_id: "cup".into(),
                grasp_frame: 40,
                release_frame: None,
            },
            contact_frame: Some(38),
        }];
        let (clips, warnings) = cut_clips("s", "t", &adv, &contacts, &b);
        assert_eq!(clips.len(), 4, "{warnings:?}");
        assert!(warnings.iter().any(|w| w.contains("no frames")));
        let ranges: Vec<(u32, u32)> = clips.iter().map(|c| (c.start_frame, c.end_frame)).collect();
        assert_eq!(ranges, vec![(0, 30), (30, 50), (50, 80), (80, 100)]);
        assert_eq!(
            (clips[0].stage, clips[0].goal_kind, clips[0].goal),
            (Stage::Locomotion, GoalKind::Pelvis, Some([29.0, 0.9, 0.0]))
        );
        assert_eq!(
            (clips[1].stage, clips[1].hand, clips[1].hand_contact_frame),
            (Stage::Grasp, Some(Hand::Right), Some(38))
        );
        assert_eq!(clips[1].goal, Some([38.0, 1.0, 0.5]));
        assert_eq!(
            (clips[2].goal_kind, clips[2].object_id.as_deref(), clips[2].hand),
            (GoalKind::None, Some("cup"), Some(Hand::Right))
        );
        ClipRow::validate_rows(&clips);
    }

    trait ValidateRows {
        fn validate_rows(rows: &[ClipRow]);
    }
    impl ValidateRows for ClipRow {
        fn validate_rows(rows: &[ClipRow]) {
            use lingo_schemas::Record;
            assert!(<ClipRow as Record>::validate(rows).is_ok());
        }
    }
}
