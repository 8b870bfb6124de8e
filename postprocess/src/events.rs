//! Session events as post-processing uses them: corrections applied (an undone event is
//! dropped, a retimed one moved, a grasp's hand or object replaced), then the instruction
//! advances and the grasp/release marks in time order.

use std::collections::HashMap;

use lingo_schemas::{CorrectionAction, EventKind, Hand, Instruction, SessionEvent};

/// A grasp or release mark.
#[derive(Debug, Clone, PartialEq)]
pub struct HandMark {
    /// Host clock, ns.
    pub host_ns: i64,
    /// Grasp (`true`) or release.
    pub grasp: bool,
    /// The hand.
    pub hand: Hand,
    /// The object.
    pub object_id: String,
}

/// What clips and objects need from a take's events.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TakeEvents {
    /// Instruction advances `(host_ns, instruction)` in time order.
    pub advances: Vec<(i64, Instruction)>,
    /// Grasp and release marks in time order.
    pub marks: Vec<HandMark>,
    /// Notes on corrections that could not be applied.
    pub warnings: Vec<String>,
}

/// Applies corrections and extracts advances and hand marks.
pub fn take_events(events: &[SessionEvent]) -> TakeEvents {
    let mut out = TakeEvents::default();
    let mut by_id: HashMap<u64, SessionEvent> = HashMap::new();
    let mut order: Vec<u64> = Vec::new();
    for e in events {
        if !matches!(e.kind, EventKind::Correction { .. }) {
            if by_id.insert(e.id, e.clone()).is_none() {
                order.push(e.id);
            } else {
                out.warnings
                    .push(format!("event id {} appears twice; the later one is kept", e.id));
            }
        }
    }
    for e in events {
        let EventKind::Correction { corrects, action } = &e.kind else { continue };
        let Some(target) = by_id.get_mut(corrects) else {
            out.warnings.push(format!("correction {} amends unknown event {corrects}", e.id));
            continue;
        };
        match action {
            CorrectionAction::Undo => {
                by_id.remove(corrects);
            }
            CorrectionAction::Retime { host_ns } => target.host_ns = *host_ns,
            CorrectionAction::SetHand { hand: h } => match &mut target.kind {
                EventKind::Grasp { hand, .. } | EventKind::Release { hand, .. } => *hand = *h,
                _ => out.warnings.push(format!(
                    "correction {} sets the hand of event {corrects}, which has none",
                    e.id
                )),
            },
            CorrectionAction::SetObject { object_id: o } => match &mut target.kind {
                EventKind::Grasp { object_id, .. } | EventKind::Release { object_id, .. } => {
                    *object_id = o.clone()
                }
                _ => out.warnings.push(format!(
                    "correction {} sets the object of event {corrects}, which has none",
                    e.id
                )),
            },
        }
    }
    for id in order {
        let Some(e) = by_id.get(&id) else { continue };
        match &e.kind {
            EventKind::InstructionAdvanced(i) => out.advances.push((e.host_ns, i.clone())),
            EventKind::Grasp { hand, object_id } => out.marks.push(HandMark {
                host_ns: e.host_ns,
                grasp: true,
                hand: *hand,
                object_id: object_id.clone(),
            }),
            EventKind::Release { hand, object_id } => out.marks.push(HandMark {
                host_ns: e.host_ns,
                grasp: false,
                hand: *hand,
                object_id: object_id.clone(),
            }),
            _ => {}
        }
    }
    out.advances.sort_by_key(|a| a.0);
    out.marks.sort_by_key(|m| m.host_ns);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(id: u64, host_ns: i64, kind: EventKind) -> SessionEvent {
        SessionEvent { id, host_ns, origin: "assistant".into(), kind }
    }

    fn grasp(hand: Hand, object: &str) -> EventKind {
        EventKind::Grasp { hand, object_id: object.into() }
    }

    #[test]
    fn corrections_undo_retime_and_reassign_marks() {
        let fix = |corrects, action| EventKind::Correction { corrects, action };
        let events = vec![
            ev(1, 100, grasp(Hand::Left, "cup")),
            ev(2, 200, grasp(Hand::Left, "phone")),
            ev(3, 300, EventKind::Release { hand: Hand::Left, object_id: "cup".into() }),
            ev(4, 400, fix(2, CorrectionAction::Undo)),
            ev(5, 500, fix(1, CorrectionAction::SetHand { hand: Hand::Right })),
            ev(6, 600, fix(3, CorrectionAction::Retime { host_ns: 50 })),
            ev(7, 700, fix(3, CorrectionAction::SetHand { hand: Hand::Right })),
            ev(8, 800, fix(1, CorrectionAction::SetObject { object_id: "mug".into() })),
            ev(9, 900, fix(42, CorrectionAction::Undo)),
        ];
        let t = take_events(&events);
        let marks: Vec<(i64, bool, Hand, &str)> =
            t.marks.iter().map(|m| (m.host_ns, m.grasp, m.hand, m.object_id.as_str())).collect();
        // the release was retimed before the grasp: time order follows the corrected stamps
        assert_eq!(marks, vec![(50, false, Hand::Right, "cup"), (100, true, Hand::Right, "mug")]);
        assert_eq!(t.warnings.len(), 1, "{:?}", t.warnings);
        assert!(t.warnings[0].contains("unknown event 42"));
    }
}
