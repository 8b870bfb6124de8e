//! What a console knows of the session, built only from server messages: the connection, the
//! latest status, the instructions, the recorded events and, for the assistant, what each hand
//! holds. The views draw from it; tests and the screenshot command feed it directly.

use std::collections::VecDeque;

use lingo_schemas::control::{LiveView, StatusReport};
use lingo_schemas::{
    CorrectionAction, ErrorCode, EventKind, Hand, Instruction, LocomotionDirection, Role,
    ServerMessage, SessionEvent,
};

use crate::client::Connection;

/// Recorded events a console keeps (older ones scroll away).
pub const EVENT_LOG: usize = 200;

/// Refusals a console keeps for display.
pub const ERROR_LOG: usize = 8;

/// One line of the per-hand log of the assistant.
#[derive(Debug, Clone, PartialEq)]
pub struct BindingEntry {
    /// The recorded event's id.
    pub event_id: u64,
    /// Host time of the event, ns.
    pub host_ns: i64,
    /// What happened, in words (`grasp cup_0`, `undo of #12`).
    pub text: String,
}

/// The console's picture of the session.
#[derive(Debug, Clone)]
pub struct ConsoleModel {
    /// The console's own role.
    pub role: Role,
    /// Connection state as the client reports it.
    pub connection: Connection,
    /// The newest status report.
    pub status: Option<StatusReport>,
    /// The instruction on display.
    pub current: Option<Instruction>,
    /// What follows it.
    pub upcoming: Vec<Instruction>,
    /// Recorded events, newest last.
    pub events: VecDeque<SessionEvent>,
    /// Refusals of this console's messages (code and text), newest last.
    pub errors: VecDeque<(ErrorCode, String)>,
    /// The newest locomotion hint and the host time it was given.
    pub hint: Option<(LocomotionDirection, i64)>,
    /// What each hand holds now: `[left, right]`.
    pub held: [Option<String>; 2],
    /// Per-hand log: `[left, right]`, newest last.
    pub hand_log: [Vec<BindingEntry>; 2],
    /// Number of server messages applied (tests wait on it).
    pub applied: u64,
}

/// Index of a hand in the `[left, right]` arrays.
pub fn hand_index(hand: Hand) -> usize {
    match hand {
        Hand::Left => 0,
        Hand::Right => 1,
    }
}

impl ConsoleModel {
    /// An empty model of a console of `role`, not connected yet.
    pub fn new(role: Role) -> ConsoleModel {
        ConsoleModel {
            role,
            connection: Connection::Connecting { attempt: 1 },
            status: None,
            current: None,
            upcoming: Vec::new(),
            events: VecDeque::new(),
            errors: VecDeque::new(),
            hint: None,
            held: [None, None],
            hand_log: [Vec::new(), Vec::new()],
            applied: 0,
        }
    }

    /// The running take's id, from the newest status.
    pub fn take_id(&self) -> Option<&str> {
        self.status.as_ref()?.take.as_ref().map(|t| t.take_id.as_str())
    }

    /// The recorder's failure, if the running take's recorder failed (from the status) or
    /// a `recorder_failed` event came after the newest take start: the take records nothing
    /// more, which every console shows in red.
    pub fn recorder_failure(&self) -> Option<String> {
        let from_status = self.status.as_ref().and_then(|s| s.recorder.as_ref()?.failure.clone());
        if from_status.is_some() {
            return from_status;
        }
        for e in self.events.iter().rev() {
            match &e.kind {
                EventKind::TakeStart { .. } => return None,
                EventKind::RecorderFailed { reason, .. } => return Some(reason.clone()),
                _ => {}
            }
        }
        None
    }

    /// The newest live view (markers and headset pose).
    pub fn live(&self) -> Option<&LiveView> {
        self.status.as_ref()?.live.as_deref()
    }

    /// Progress as (n, N): n counts from 1 for the instruction on display; N when known.
    pub fn progress(&self) -> Option<(u32, Option<u32>)> {
        let n = self.current.as_ref()?.index.saturating_add(1);
        let total = self.status.as_ref().and_then(|s| s.instructions_total);
        Some((n, total.map(|t| t.max(n))))
    }

    /// Applies one server message.
    pub fn apply(&mut self, msg: ServerMessage) {
        self.applied += 1;
        match msg {
            ServerMessage::Welcome { .. } | ServerMessage::Ack { .. } => {}
            ServerMessage::Error { code, message, .. } => {
                self.errors.push_back((code, message));
                while self.errors.len() > ERROR_LOG {
                    self.errors.pop_front();
                }
            }
            ServerMessage::Status(s) => {
                // The status carries the instruction too; the `instruction` message is the
                // prompt one, the status only fills in a console that connected late.
                if self.current.is_none() && s.instruction.is_some() {
                    self.current = s.instruction.clone();
                }
                self.status = Some(s);
            }
            ServerMessage::Instruction { current, upcoming } => {
                self.current = current;
                self.upcoming = upcoming;
            }
            ServerMessage::Event { event } => self.on_event(event),
        }
    }

    fn on_event(&mut self, event: SessionEvent) {
        match &event.kind {
            EventKind::LocomotionHint { direction } => {
                self.hint = Some((*direction, event.host_ns))
            }
            EventKind::InstructionShown(_) | EventKind::InstructionAdvanced(_) => self.hint = None,
            EventKind::Grasp { hand, object_id } => {
                let h = hand_index(*hand);
                self.held[h] = Some(object_id.clone());
                self.log(h, &event, format!("grasp {object_id}"));
            }
            EventKind::Release { hand, object_id } => {
                let h = hand_index(*hand);
                if self.held[h].as_deref() == Some(object_id.as_str()) {
                    self.held[h] = None;
                }
                self.log(h, &event, format!("release {object_id}"));
            }
            EventKind::Correction { corrects, action } => {
                self.on_correction(&event, *corrects, action)
            }
            _ => {}
        }
        self.events.push_back(event);
        while self.events.len() > EVENT_LOG {
            self.events.pop_front();
        }
    }

    fn on_correction(&mut self, event: &SessionEvent, corrects: u64, action: &CorrectionAction) {
        let Some(target) = self.events.iter().find(|e| e.id == corrects).cloned() else {
            return;
        };
        let (hand, object, grasped) = match &target.kind {
            EventKind::Grasp { hand, object_id } => (*hand, object_id.clone(), true),
            EventKind::Release { hand, object_id } => (*hand, object_id.clone(), false),
            _ => return,
        };
        let h = hand_index(hand);
        if matches!(action, CorrectionAction::Undo) {
            // Undoing a grasp frees the hand; undoing a release gives the object back.
            if grasped {
                if self.held[h].as_deref() == Some(object.as_str()) {
                    self.held[h] = None;
                }
            } else {
                self.held[h] = Some(object.clone());
            }
            let what = if grasped { "grasp" } else { "release" };
            self.log(h, event, format!("undo of #{corrects} ({what} {object})"));
        } else {
            self.log(h, event, format!("correction of #{corrects}"));
        }
    }

    fn log(&mut self, h: usize, event: &SessionEvent, text: String) {
        self.hand_log[h].push(BindingEntry { event_id: event.id, host_ns: event.host_ns, text });
    }

    /// Alerts worth a red banner now: a source down, the recorder dropping or lagging, a disk
    /// stall, the connection lost.
    pub fn alerts(&self) -> Vec<String> {
        let mut out = Vec::new();
        match &self.connection {
            Connection::Connected => {}
            Connection::Connecting { attempt } if *attempt <= 1 => {}
            Connection::Connecting { attempt } => {
                out.push(format!("not connected (attempt {attempt})"));
            }
            Connection::Lost { reason } => out.push(format!("connection lost: {reason}")),
            Connection::Refused { reason } => out.push(format!("refused: {reason}")),
        }
        if let Some(f) = self.recorder_failure() {
            out.push(format!("RECORDER FAILED, nothing more is recorded: {f}"));
        }
        if let Some(s) = &self.status {
            for src in &s.sources {
                if !src.up {
                    out.push(format!("source {} is down", src.name));
                }
            }
            if let Some(r) = &s.recorder {
                if r.frames_dropped > 0 {
                    out.push(format!("recorder dropped {} records", r.frames_dropped));
                }
                if r.lag_ms > 500.0 {
                    out.push(format!("recorder {:.0} ms behind", r.lag_ms));
                }
            }
        }
        for e in self.events.iter().rev().take(20) {
            if let EventKind::DiskStall { stall_ns, path } = &e.kind {
                out.push(format!(
                    "disk stall {:.0} ms{}",
                    *stall_ns as f64 / 1e6,
                    path.as_ref().map(|p| format!(" on {p}")).unwrap_or_default()
                ));
                break;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(id: u64, kind: EventKind) -> ServerMessage {
        ServerMessage::Event {
            event: SessionEvent { id, host_ns: id as i64 * 10, origin: "assistant".into(), kind },
        }
    }

    #[test]
    fn a_recorder_failed_event_is_an_alert_until_the_next_take_starts() {
        let mut m = ConsoleModel::new(Role::Actor);
        assert!(m.recorder_failure().is_none());
        let kind = EventKind::RecorderFailed { reason: "disk full".into(), since_durable_ns: 5 };
        m.apply(ev(1, kind));
        assert_eq!(m.recorder_failure().as_deref(), Some("disk full"));
        assert!(
            m.alerts().iter().any(|a| a.contains("RECORDER FAILED") && a.contains("disk full"))
        );
        m.apply(ev(2, EventKind::TakeStart { take_id: "t2".into(), name: "next".into() }));
        assert!(m.recorder_failure().is_none());
    }

    #[test]
    fn grasp_release_and_undo_keep_each_hand_right() {
        let mut m = ConsoleModel::new(Role::Assistant);
        m.apply(ev(1, EventKind::Grasp { hand: Hand::Left, object_id: "cup".into() }));
        assert_eq!(m.held, [Some("cup".into()), None]);
        m.apply(ev(2, EventKind::Grasp { hand: Hand::Right, object_id: "phone".into() }));
        m.apply(ev(3, EventKind::Release { hand: Hand::Left, object_id: "cup".into() }));
        assert_eq!(m.held, [None, Some("phone".into())]);
        // Undo of the release gives the cup back to the left hand.
        m.apply(ev(4, EventKind::Correction { corrects: 3, action: CorrectionAction::Undo }));
        assert_eq!(m.held[0].as_deref(), Some("cup"));
        // Undo of the right grasp empties the right hand.
        m.apply(ev(5, EventKind::Correction { corrects: 2, action: CorrectionAction::Undo }));
        assert_eq!(m.held[1], None);
        assert_eq!(m.hand_log[0].len(), 3);
        assert!(m.hand_log[0][2].text.contains("undo of #3"));
        assert_eq!(m.hand_log[1].len(), 2);
        // The undone events stay in the log: corrections never delete.
        assert_eq!(m.events.len(), 5);
    }

    #[test]
    fn progress_counts_from_one_and_takes_the_total_from_status() {
        let mut m = ConsoleModel::new(Role::Actor);
        assert_eq!(m.progress(), None);
        let instr = Instruction {
            index: 2,
            text: "sit".into(),
            motion_type: "sit".into(),
            target_object: None,
            goal: None,
        };
        m.apply(ServerMessage::Instruction { current: Some(instr), upcoming: vec![] });
        assert_eq!(m.progress(), Some((3, None)));
        m.apply(ServerMessage::Status(StatusReport {
            instructions_total: Some(7),
            ..Default::default()
        }));
        assert_eq!(m.progress(), Some((3, Some(7))));
    }
}
