//! The session events of a replayed take: a replay plays the original's instructions, hand
//! marks, hints, notes and corrections into the new take, each re-stamped at the point of the
//! replayed marker stream where it happened, so that post-processing cuts the same clips from
//! a replay as from the original. Events the replaying daemon makes itself (take start and
//! stop, source status, late frames, disk stalls, live calibration notes) are not copied.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use lingo_schemas::{EventKind, SessionEvent};
use tokio::sync::broadcast;

use crate::session::TakeRoute;
use crate::source::SourceError;
use crate::source::replay::{marker_capture_times, read_stream};
use crate::source::runner::SourceOutput;

/// Origin of the live calibration notes, which a replay makes anew.
const CALIBRATION_ORIGIN: &str = "calibration";

/// Whether an original event is copied into the replay.
fn replayed(e: &SessionEvent) -> bool {
    match &e.kind {
        EventKind::InstructionShown(_)
        | EventKind::InstructionAdvanced(_)
        | EventKind::Grasp { .. }
        | EventKind::Release { .. }
        | EventKind::LocomotionHint { .. }
        | EventKind::Correction { .. } => true,
        EventKind::Note { .. } => e.origin != CALIBRATION_ORIGIN,
        _ => false,
    }
}

/// One event due in the replay: its new stamp, origin and kind (corrections still name the
/// original id; [`EventReplay::remap`] turns it into the replayed one).
#[derive(Debug, Clone, PartialEq)]
pub struct DueEvent {
    /// Original id.
    pub original_id: u64,
    /// Original stamp, ns.
    pub original_host_ns: i64,
    /// Stamp on the replaying clock, ns.
    pub host_ns: i64,
    /// Origin, as recorded.
    pub origin: String,
    /// Kind, as recorded.
    pub kind: EventKind,
}

/// Maps a take's events onto its replayed marker stream.
#[derive(Debug, Clone)]
pub struct EventReplay {
    /// The events to copy, in recorded order.
    events: Vec<SessionEvent>,
    next: usize,
    /// Original `est_capture_ns` by frame number.
    capture: HashMap<u32, i64>,
    /// The last frame number of the original.
    last_frame: Option<u32>,
    /// No stamp goes below this (the replay's take start) or below the previous one.
    floor_ns: i64,
    /// Original event id -> replayed event id.
    ids: HashMap<u64, u64>,
    /// Whether a frame has been seen.
    started: bool,
}

impl EventReplay {
    /// The events of `take_dir` to replay, and its frames' capture times.
    pub fn open(take_dir: &Path, floor_ns: i64) -> Result<EventReplay, SourceError> {
        let events: Vec<SessionEvent> =
            read_stream::<SessionEvent>(take_dir, "events")?.into_iter().filter(replayed).collect();
        let times = marker_capture_times(take_dir)?;
        Ok(Self::new(events, &times, floor_ns))
    }

    /// From the events (already filtered) and `(frame_number, est_capture_ns)` of the frames.
    pub fn new(events: Vec<SessionEvent>, times: &[(u32, i64)], floor_ns: i64) -> EventReplay {
        EventReplay {
            events,
            next: 0,
            capture: times.iter().copied().collect(),
            last_frame: times.last().map(|t| t.0),
            floor_ns,
            ids: HashMap::new(),
            started: false,
        }
    }

    /// Whether every event has been handed out.
    pub fn done(&self) -> bool {
        self.next >= self.events.len()
    }

    /// The events due once the replayed frame `frame_number` has been recorded with capture
    /// time `replayed_capture_ns`: those at or before its original capture time (all that
    /// remain, at the last frame), each keeping its distance to that frame.
    pub fn on_frame(&mut self, frame_number: u32, replayed_capture_ns: i64) -> Vec<DueEvent> {
        let Some(&original) = self.capture.get(&frame_number) else { return Vec::new() };
        if !self.started {
            // Events before the first frame land on it (not on the daemon's take start, whose
            // distance to the replayed frames varies from run to run).
            self.started = true;
            self.floor_ns = self.floor_ns.max(replayed_capture_ns);
        }
        let last = self.last_frame == Some(frame_number);
        let mut due = Vec::new();
        while let Some(e) = self.events.get(self.next) {
            if !last && e.host_ns > original {
                break;
            }
            let stamp = (replayed_capture_ns + (e.host_ns - original)).max(self.floor_ns);
            self.floor_ns = stamp;
            due.push(DueEvent {
                original_id: e.id,
                original_host_ns: e.host_ns,
                host_ns: stamp,
                origin: e.origin.clone(),
                kind: e.kind.clone(),
            });
            self.next += 1;
        }
        due
    }

    /// Points a correction at the replayed id of the event it amends (unchanged when that one
    /// was not replayed), and moves a retime by the correction's own shift onto the replay.
    pub fn remap(&self, due: &mut DueEvent) {
        let shift = due.host_ns - due.original_host_ns;
        if let EventKind::Correction { corrects, action } = &mut due.kind {
            if let Some(&id) = self.ids.get(corrects) {
                *corrects = id;
            }
            if let lingo_schemas::CorrectionAction::Retime { host_ns } = action {
                *host_ns = host_ns.saturating_add(shift);
            }
        }
    }

    /// Records that `original` was replayed as `replayed`.
    pub fn recorded(&mut self, original: u64, replayed: u64) {
        self.ids.insert(original, replayed);
    }
}

/// Plays `replay`'s events into the running take as the replayed frames arrive on `frames`;
/// ends when every event is recorded or the stream closes.
pub fn spawn_event_replay(
    mut replay: EventReplay,
    mut frames: broadcast::Receiver<Arc<SourceOutput>>,
    route: TakeRoute,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        while !replay.done() {
            match frames.recv().await {
                Ok(item) => {
                    let SourceOutput::Vicon(f) = item.as_ref() else { continue };
                    for mut due in replay.on_frame(f.frame_number, f.est_capture_ns) {
                        replay.remap(&mut due);
                        let kind = due.kind.clone();
                        if let Some(e) = route.record_event_at(due.host_ns, &due.origin, kind) {
                            replay.recorded(due.original_id, e.id);
                        }
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::warn!(skipped = n, "the event replay fell behind the stream");
                }
                Err(broadcast::error::RecvError::Closed) => break,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lingo_schemas::Instruction;

    fn event(id: u64, host_ns: i64, origin: &str, kind: EventKind) -> SessionEvent {
        SessionEvent { id, host_ns, origin: origin.into(), kind }
    }

    fn advance(id: u64, host_ns: i64) -> SessionEvent {
        let i = Instruction {
            index: id as u32,
            text: format!("instruction {id}"),
            motion_type: "walk".into(),
            target_object: None,
            goal: None,
        };
        event(id, host_ns, "sim-controller", EventKind::InstructionAdvanced(i))
    }

    #[test]
    fn events_land_on_the_replayed_frames_they_happened_at() {
        // Original frames 1..=4 captured at 100, 200, 300, 400; events at 200, 250 and 900
        // (after the last frame). The replay captures frame k at 10_000 + 50 * k.
        let times = [(1, 100), (2, 200), (3, 300), (4, 400)];
        let events = vec![advance(1, 200), advance(2, 250), advance(3, 900)];
        let mut r = EventReplay::new(events, &times, 0);
        assert!(r.on_frame(1, 10_050).is_empty());
        let at2: Vec<i64> = r.on_frame(2, 10_100).iter().map(|d| d.host_ns).collect();
        assert_eq!(at2, [10_100]);
        let at3: Vec<i64> = r.on_frame(3, 10_150).iter().map(|d| d.host_ns).collect();
        assert_eq!(at3, [10_150 - 50], "keeps its distance to the next frame");
        let at4: Vec<i64> = r.on_frame(4, 10_200).iter().map(|d| d.host_ns).collect();
        assert_eq!(at4, [10_200 + 500], "the rest comes with the last frame");
        assert!(r.done());
    }

    #[test]
    fn stamps_never_go_below_the_take_start_or_back_in_time() {
        let times = [(7, 1_000), (8, 2_000)];
        let events = vec![advance(1, 10), advance(2, 20)];
        let mut r = EventReplay::new(events.clone(), &times, 5_000);
        let stamps: Vec<i64> = r.on_frame(7, 4_000).iter().map(|d| d.host_ns).collect();
        assert_eq!(stamps, [5_000, 5_000]);
        // Before the first replayed frame: on it.
        let mut r = EventReplay::new(events, &times, 0);
        let stamps: Vec<i64> = r.on_frame(7, 4_000).iter().map(|d| d.host_ns).collect();
        assert_eq!(stamps, [4_000, 4_000]);
    }

    #[test]
    fn daemon_events_are_left_out_and_corrections_follow_their_event() {
        let all = vec![
            event(1, 10, "daemon", EventKind::TakeStart { take_id: "t".into(), name: "n".into() }),
            event(2, 20, CALIBRATION_ORIGIN, EventKind::Note { text: "calibration {}".into() }),
            event(3, 30, "assistant", EventKind::Note { text: "spilled".into() }),
            event(
                4,
                40,
                "assistant",
                EventKind::Grasp { hand: lingo_schemas::Hand::Left, object_id: "cup_0".into() },
            ),
            event(
                5,
                50,
                "assistant",
                EventKind::Correction {
                    corrects: 4,
                    action: lingo_schemas::CorrectionAction::Undo,
                },
            ),
        ];
        let kept: Vec<SessionEvent> = all.into_iter().filter(replayed).collect();
        assert_eq!(kept.iter().map(|e| e.id).collect::<Vec<_>>(), [3, 4, 5]);
        let mut r = EventReplay::new(kept, &[(1, 100)], 0);
        let due = r.on_frame(1, 1_000);
        assert_eq!(due.len(), 3);
        r.recorded(4, 44);
        let mut correction = due[2].clone();
        r.remap(&mut correction);
        assert!(matches!(correction.kind, EventKind::Correction { corrects: 44, .. }));
    }
}
