//! What keeps clients from exhausting the daemon: a handshake deadline, caps on connections
//! (handshaking, per role and in total) within a file-descriptor budget that leaves a reserve
//! for the recorder and the sources, and an accept loop that backs off on errors and logs a
//! burst of them once.
//!
//! A half-open socket (connected, silent) holds one descriptor until its handshake deadline;
//! the caps bound how many can be held at once, so the recorder's segment rotations always
//! find descriptors free, whatever clients do.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use lingo_schemas::Role;
use serde::{Deserialize, Serialize};

/// Descriptors the connection budget leaves free for everything else the daemon opens after
/// the server starts: a take's segments (three, plus one being created at a rotation), the
/// manifest's temporary file, directory syncs, source reconnects, with room to spare.
pub const RESERVED_FDS: usize = 24;

/// Connection limits of the control server, as written in a config file (`[server]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerLimits {
    /// A connection that has not completed its WebSocket upgrade within this many ms is closed.
    pub handshake_timeout_ms: u64,
    /// Connections at most, handshaking or connected (further ones are closed at once); also
    /// bounded by the descriptor budget (the soft `RLIMIT_NOFILE` minus the descriptors open
    /// when the server starts minus [`RESERVED_FDS`]).
    pub max_connections: usize,
    /// Connections still in their handshake at most.
    pub max_handshaking: usize,
    /// Connected consoles per role at most (a further upgrade is refused with HTTP 503).
    pub max_per_role: usize,
}

impl Default for ServerLimits {
    fn default() -> Self {
        ServerLimits {
            handshake_timeout_ms: 5_000,
            max_connections: 64,
            max_handshaking: 16,
            max_per_role: 8,
        }
    }
}

impl ServerLimits {
    /// The handshake deadline (at least 1 ms).
    pub fn handshake_timeout(&self) -> Duration {
        Duration::from_millis(self.handshake_timeout_ms.max(1))
    }
}

/// The soft limit on open descriptors of this process, from `/proc/self/limits`
/// (`None` where unreadable or unlimited).
pub fn soft_fd_limit() -> Option<usize> {
    let text = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = text.lines().find(|l| l.starts_with("Max open files"))?;
    line.trim_start_matches("Max open files").split_whitespace().next()?.parse().ok()
}

/// Descriptors this process has open now (entries of `/proc/self/fd`, less the one reading it).
pub fn open_fds() -> Option<usize> {
    let n = std::fs::read_dir("/proc/self/fd").ok()?.count();
    Some(n.saturating_sub(1))
}

/// The most connections the server may hold: `limits.max_connections`, and no more than the
/// descriptors left by `soft_limit - open_now - RESERVED_FDS` (at least 1).
pub fn connection_budget(
    limits: &ServerLimits,
    soft_limit: Option<usize>,
    open_now: Option<usize>,
) -> usize {
    let by_fds = match (soft_limit, open_now) {
        (Some(soft), Some(open)) => soft.saturating_sub(open).saturating_sub(RESERVED_FDS),
        _ => usize::MAX,
    };
    limits.max_connections.min(by_fds).max(1)
}

/// The server's connection counters; each slot is released by dropping its guard.
#[derive(Debug)]
pub struct Slots {
    total_cap: usize,
    handshaking_cap: usize,
    role_cap: usize,
    total: AtomicUsize,
    handshaking: AtomicUsize,
    per_role: [AtomicUsize; 3],
}

fn role_index(role: Role) -> usize {
    match role {
        Role::Actor => 0,
        Role::Controller => 1,
        Role::Assistant => 2,
    }
}

/// Takes one unit of `counter` if it is below `cap`.
fn try_take(counter: &AtomicUsize, cap: usize) -> bool {
    counter
        .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| (n < cap).then_some(n + 1))
        .is_ok()
}

impl Slots {
    /// Counters under `limits`, with at most `budget` connections in all.
    pub fn new(limits: &ServerLimits, budget: usize) -> Arc<Slots> {
        let budget = budget.max(1);
        Arc::new(Slots {
            total_cap: budget,
            handshaking_cap: limits.max_handshaking.min(budget).max(1),
            role_cap: limits.max_per_role.max(1),
            total: AtomicUsize::new(0),
            handshaking: AtomicUsize::new(0),
            per_role: Default::default(),
        })
    }

    /// The cap on connections in all.
    pub fn total_cap(&self) -> usize {
        self.total_cap
    }

    /// A slot for a newly accepted connection in its handshake, or `None` when either cap is
    /// reached (the connection is then closed at once).
    pub fn admit(self: &Arc<Slots>) -> Option<Admitted> {
        if !try_take(&self.total, self.total_cap) {
            return None;
        }
        if !try_take(&self.handshaking, self.handshaking_cap) {
            self.total.fetch_sub(1, Ordering::AcqRel);
            return None;
        }
        Some(Admitted { slots: self.clone(), handshaking: true, role: None })
    }

    /// Connections held now (handshaking or connected).
    pub fn held(&self) -> usize {
        self.total.load(Ordering::Acquire)
    }
}

/// One connection's hold on the server's slots, released on drop.
#[derive(Debug)]
pub struct Admitted {
    slots: Arc<Slots>,
    handshaking: bool,
    role: Option<Role>,
}

impl Admitted {
    /// Claims a place among `role`'s consoles; false when that role's cap is reached.
    pub fn claim_role(&mut self, role: Role) -> bool {
        if self.role.is_some() {
            return self.role == Some(role);
        }
        if !try_take(&self.slots.per_role[role_index(role)], self.slots.role_cap) {
            return false;
        }
        self.role = Some(role);
        true
    }

    /// The cap per role.
    pub fn role_cap(&self) -> usize {
        self.slots.role_cap
    }

    /// The handshake is over: the connection no longer counts as handshaking.
    pub fn handshake_done(&mut self) {
        if std::mem::take(&mut self.handshaking) {
            self.slots.handshaking.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

impl Drop for Admitted {
    fn drop(&mut self) {
        self.handshake_done();
        if let Some(role) = self.role {
            self.slots.per_role[role_index(role)].fetch_sub(1, Ordering::AcqRel);
        }
        self.slots.total.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Waits between failed accepts, doubling from 10 ms to 1 s, and logs a run of failures once
/// at its start and then at most every 10 s with the count, instead of once per failure.
#[derive(Debug)]
pub struct AcceptBackoff {
    delay: Duration,
    failures: u64,
    last_log: Option<Instant>,
}

/// First wait after a failed accept.
pub const ACCEPT_BACKOFF_MIN: Duration = Duration::from_millis(10);
/// Longest wait between failed accepts.
pub const ACCEPT_BACKOFF_MAX: Duration = Duration::from_secs(1);
const ACCEPT_LOG_EVERY: Duration = Duration::from_secs(10);

impl Default for AcceptBackoff {
    fn default() -> Self {
        AcceptBackoff { delay: ACCEPT_BACKOFF_MIN, failures: 0, last_log: None }
    }
}

impl AcceptBackoff {
    /// Notes a failed accept; returns how long to wait before the next and whether to log now.
    pub fn failed(&mut self, now: Instant) -> (Duration, bool) {
        self.failures += 1;
        let wait = self.delay;
        self.delay = (self.delay * 2).min(ACCEPT_BACKOFF_MAX);
        let log = self.last_log.is_none_or(|t| now.duration_since(t) >= ACCEPT_LOG_EVERY);
        if log {
            self.last_log = Some(now);
        }
        (wait, log)
    }

    /// Failures in the current run.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// Notes a successful accept: the next failure starts a new run. Returns the length of the
    /// run that ended (0 if none).
    pub fn succeeded(&mut self) -> u64 {
        self.delay = ACCEPT_BACKOFF_MIN;
        self.last_log = None;
        std::mem::take(&mut self.failures)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_leaves_the_reserve_and_respects_the_cap() {
        let l = ServerLimits::default();
        assert_eq!(connection_budget(&l, Some(1024), Some(20)), 64);
        assert_eq!(connection_budget(&l, Some(64), Some(20)), 64 - 20 - RESERVED_FDS);
        assert_eq!(connection_budget(&l, Some(30), Some(20)), 1);
        assert_eq!(connection_budget(&l, None, Some(20)), 64);
        let limit = soft_fd_limit().unwrap();
        assert!(limit >= 16, "{limit}");
        assert!(open_fds().unwrap() >= 3);
    }

    #[test]
    fn slots_cap_handshakes_roles_and_total() {
        let l = ServerLimits { max_handshaking: 2, max_per_role: 1, ..ServerLimits::default() };
        let slots = Slots::new(&l, 3);
        let mut a = slots.admit().unwrap();
        let mut b = slots.admit().unwrap();
        assert!(slots.admit().is_none(), "third concurrent handshake refused");
        a.handshake_done();
        assert!(a.claim_role(Role::Controller));
        b.handshake_done();
        assert!(!b.claim_role(Role::Controller), "one controller at most");
        assert!(b.claim_role(Role::Actor));
        let c = slots.admit().unwrap();
        assert!(slots.admit().is_none(), "total cap of 3");
        drop(c);
        drop(a);
        assert_eq!(slots.held(), 1);
        let mut d = slots.admit().unwrap();
        assert!(d.claim_role(Role::Controller), "released by the drop");
    }

    #[test]
    fn backoff_doubles_to_the_max_and_logs_a_run_once() {
        let mut b = AcceptBackoff::default();
        let t0 = Instant::now();
        let mut logs = 0;
        let mut waits = Vec::new();
        for k in 0..700u64 {
            let (wait, log) = b.failed(t0 + Duration::from_millis(k));
            waits.push(wait);
            logs += usize::from(log);
        }
        assert_eq!(logs, 1, "700 failures within a second log once");
        assert_eq!(waits[0], ACCEPT_BACKOFF_MIN);
        assert_eq!(waits[1], 2 * ACCEPT_BACKOFF_MIN);
        assert_eq!(*waits.last().unwrap(), ACCEPT_BACKOFF_MAX);
        assert!(b.failed(t0 + Duration::from_secs(11)).1, "logged again after 10 s");
        assert_eq!(b.succeeded(), 701);
        assert_eq!(b.failed(t0 + Duration::from_secs(12)), (ACCEPT_BACKOFF_MIN, true));
    }
}
