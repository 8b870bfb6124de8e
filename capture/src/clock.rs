//! The host clock: monotonic nanoseconds shared by every source, the recorder and the server.
//!
//! All host times in a take (`host_receive_ns`, `est_capture_ns`, event `host_ns`) are
//! nanoseconds on this clock. It is `CLOCK_MONOTONIC`-like (never jumps with NTP), counted
//! from the clock's creation (the daemon's start, not a take's); the take manifest records the
//! wall time of that origin as `host_epoch_unix_ns`, so that any host time maps to UTC as
//! `unix_ns = host_epoch_unix_ns + host_ns`.

use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// A monotonic clock in nanoseconds since its origin. Cheap to clone; clones share the origin.
#[derive(Debug, Clone)]
pub struct HostClock {
    inner: Arc<Origin>,
}

#[derive(Debug)]
struct Origin {
    instant: Instant,
    unix_ns: i64,
}

impl HostClock {
    /// A clock whose origin is now.
    pub fn new() -> HostClock {
        let unix_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
            .unwrap_or(0);
        HostClock { inner: Arc::new(Origin { instant: Instant::now(), unix_ns }) }
    }

    /// Nanoseconds since the origin.
    pub fn now_ns(&self) -> i64 {
        i64::try_from(self.inner.instant.elapsed().as_nanos()).unwrap_or(i64::MAX)
    }

    /// Wall-clock time of the origin, Unix nanoseconds (for the manifest).
    pub fn origin_unix_ns(&self) -> i64 {
        self.inner.unix_ns
    }

    /// The `Instant` of a host time, for sleeping until it.
    pub fn instant_at(&self, host_ns: i64) -> Instant {
        self.inner.instant + std::time::Duration::from_nanos(host_ns.max(0) as u64)
    }
}

impl Default for HostClock {
    fn default() -> Self {
        HostClock::new()
    }
}
