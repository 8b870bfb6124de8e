//! The table of answered console messages, so that a resent message (a console that lost the
//! ack and sends again) is acknowledged as a duplicate instead of acting twice.
//!
//! Entries are keyed by the sender's authenticated role, its client id and the message id,
//! and looked up only after the role check, so one role cannot make another role's message
//! look answered. The table is bounded by count and by age, client ids by length, and pings
//! (which do nothing) are never stored. Every event a console message records carries the
//! key in its origin (`ROLE/CLIENT/ID`, see [`console_origin`]), so a restarted daemon
//! refills the table from the last take's event log ([`recover_answered`]): a crash between
//! recording a mark and acknowledging it does not record the mark twice.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use lingo_schemas::{EventKind, Record, Role, SessionEvent};

use crate::take::{Stream, TakeDir, for_each_batch, scan_segment_file};

/// Longest client id accepted, bytes.
pub const MAX_CLIENT_ID_BYTES: usize = 128;
/// Answered messages kept at most (the oldest go first).
pub const ANSWERED_CAPACITY: usize = 4096;
/// How long an answered message is kept.
pub const ANSWERED_MAX_AGE: Duration = Duration::from_secs(6 * 3600);

/// What a message's acknowledgement said, replayed to a resend.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Answered {
    /// The event the message recorded.
    pub event_id: Option<u64>,
    /// The take it started or stopped.
    pub take_id: Option<String>,
}

type Key = (Role, String, u64);

/// Answered messages per (role, client, message id), bounded by count and age.
#[derive(Debug)]
pub struct AnsweredTable {
    map: HashMap<Key, Answered>,
    order: VecDeque<(Key, Instant)>,
    capacity: usize,
    max_age: Duration,
}

impl Default for AnsweredTable {
    fn default() -> Self {
        AnsweredTable::new(ANSWERED_CAPACITY, ANSWERED_MAX_AGE)
    }
}

impl AnsweredTable {
    /// An empty table keeping at most `capacity` entries for at most `max_age`.
    pub fn new(capacity: usize, max_age: Duration) -> AnsweredTable {
        AnsweredTable {
            map: HashMap::new(),
            order: VecDeque::new(),
            capacity: capacity.max(1),
            max_age,
        }
    }

    /// Entries held now.
    pub fn len(&self) -> usize {
        self.map.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    fn expire(&mut self, now: Instant) {
        while let Some((key, at)) = self.order.front() {
            let old = now.saturating_duration_since(*at) > self.max_age;
            if !(old || self.order.len() > self.capacity) {
                break;
            }
            self.map.remove(key);
            self.order.pop_front();
        }
    }

    /// The answer to `role`'s client `client`, message `id`, if it was answered.
    pub fn get(&mut self, role: Role, client: &str, id: u64, now: Instant) -> Option<&Answered> {
        self.expire(now);
        self.map.get(&(role, client.to_string(), id))
    }

    /// Remembers an answer (a key already present keeps its first answer).
    pub fn insert(&mut self, role: Role, client: &str, id: u64, answered: Answered, now: Instant) {
        let key = (role, client.to_string(), id);
        if self.map.contains_key(&key) {
            return;
        }
        self.map.insert(key.clone(), answered);
        self.order.push_back((key, now));
        self.expire(now);
    }
}

/// Why a client id is refused, if it is.
pub fn check_client_id(client: &str) -> Result<(), String> {
    if client.len() > MAX_CLIENT_ID_BYTES {
        return Err(format!("client id of {} bytes, at most {MAX_CLIENT_ID_BYTES}", client.len()));
    }
    if client.chars().any(char::is_control) {
        return Err("client id holds control characters".into());
    }
    Ok(())
}

/// The origin of an event recorded for a console message: `ROLE/CLIENT/ID`.
pub fn console_origin(role: Role, client: &str, id: u64) -> String {
    format!("{}/{client}/{id}", role.as_str())
}

/// The role, client id and message id of a [`console_origin`] (`None` for other origins).
pub fn parse_console_origin(origin: &str) -> Option<(Role, &str, u64)> {
    let (role, rest) = origin.split_once('/')?;
    let (client, id) = rest.rsplit_once('/')?;
    let role = Role::ALL.into_iter().find(|r| r.as_str() == role)?;
    Some((role, client, id.parse().ok()?))
}

/// The role part of an event's origin (the whole origin when it names no console message).
pub fn origin_role(origin: &str) -> &str {
    match parse_console_origin(origin) {
        Some(_) => origin.split_once('/').map_or(origin, |(r, _)| r),
        None => origin,
    }
}

/// The answer a recorded console event stands for, if it came from a console message.
fn answer_of(event: &SessionEvent) -> Option<(Role, &str, u64, Answered)> {
    let (role, client, id) = parse_console_origin(&event.origin)?;
    let answered = match &event.kind {
        EventKind::TakeStart { take_id, .. } | EventKind::TakeStop { take_id, .. } => {
            Answered { event_id: None, take_id: Some(take_id.clone()) }
        }
        _ => Answered { event_id: Some(event.id), take_id: None },
    };
    Some((role, client, id, answered))
}

/// The newest take directory under `takes_dir` (take ids sort by date and sequence).
fn newest_take(takes_dir: &Path) -> Option<PathBuf> {
    let entries = std::fs::read_dir(takes_dir).ok()?;
    entries
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .filter(|e| {
            e.file_name().to_str().is_some_and(|n| n.starts_with(|c: char| c.is_ascii_digit()))
        })
        .map(|e| e.path())
        .max()
}

/// The events in the whole batches of a take's event segments: a torn or damaged tail (a
/// crashed daemon's) ends the reading of that segment, never fails it.
fn readable_events(take: &Path) -> Vec<SessionEvent> {
    let dir = TakeDir::new(take);
    let mut out = Vec::new();
    for path in dir.segments(Stream::Events).unwrap_or_default() {
        let Ok(scan) = scan_segment_file(&path) else { continue };
        let read = for_each_batch(&path, &scan, None, |_, _, batch| {
            if let Ok(rows) = SessionEvent::from_record_batch(&batch) {
                out.extend(rows);
            }
            Ok(())
        });
        if let Err(e) = read {
            tracing::warn!(file = %path.display(), "events after a damaged batch not recovered: {e}");
        }
    }
    out
}

/// Refills `table` from the event log of the newest take under `takes_dir` (the one a crashed
/// daemon was recording); returns how many answers it recovered.
pub fn recover_answered(takes_dir: &Path, table: &mut AnsweredTable, now: Instant) -> usize {
    let Some(take) = newest_take(takes_dir) else { return 0 };
    let events = readable_events(&take);
    let mut n = 0;
    for event in &events {
        if let Some((role, client, id, answered)) = answer_of(event) {
            table.insert(role, client, id, answered, now);
            n += 1;
        }
    }
    if n > 0 {
        tracing::info!(take = %take.display(), answers = n, "answered messages recovered");
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_round_trip_and_other_origins_are_not_console_messages() {
        let o = console_origin(Role::Assistant, "assistant-1f/x", 42);
        assert_eq!(o, "assistant/assistant-1f/x/42");
        assert_eq!(parse_console_origin(&o), Some((Role::Assistant, "assistant-1f/x", 42)));
        assert_eq!(origin_role(&o), "assistant");
        assert_eq!(parse_console_origin("daemon"), None);
        assert_eq!(parse_console_origin("recorder/x/y"), None);
        assert_eq!(origin_role("synthetic-vicon"), "synthetic-vicon");
    }

    #[test]
    fn table_is_keyed_by_role_and_bounded_by_count_and_age() {
        let t0 = Instant::now();
        let mut t = AnsweredTable::new(3, Duration::from_secs(10));
        let a = Answered { event_id: Some(7), take_id: None };
        t.insert(Role::Controller, "c", 1, a.clone(), t0);
        assert_eq!(t.get(Role::Controller, "c", 1, t0), Some(&a));
        assert_eq!(t.get(Role::Assistant, "c", 1, t0), None, "another role's key");
        for id in 2..=4 {
            t.insert(Role::Controller, "c", id, a.clone(), t0);
        }
        assert_eq!(t.len(), 3);
        assert_eq!(t.get(Role::Controller, "c", 1, t0), None, "the oldest went first");
        assert!(t.get(Role::Controller, "c", 4, t0 + Duration::from_secs(11)).is_none());
        assert!(t.is_empty(), "expired by age");
    }

    #[test]
    fn client_ids_are_bounded() {
        assert!(check_client_id("controller-0a1b").is_ok());
        assert!(check_client_id(&"x".repeat(MAX_CLIENT_ID_BYTES)).is_ok());
        assert!(check_client_id(&"x".repeat(MAX_CLIENT_ID_BYTES + 1)).is_err());
        assert!(check_client_id("a\nb").is_err());
    }
}
