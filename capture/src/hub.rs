//! The fan-out between the source runners and their consumers.
//!
//! Every item a runner produces goes, without blocking, to the recorder (through a
//! [`RecordSink`], whose own bounded queue counts what it cannot take) and to live consumers
//! (the control server's status, the actor console) over a `tokio::sync::broadcast` channel:
//! a consumer that falls behind loses its oldest items (it sees `RecvError::Lagged`), and never
//! stalls a source. The recorder can be attached and detached while the sources run (takes
//! start and stop during a session).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use lingo_schemas::SessionEvent;
use tokio::sync::broadcast;

use crate::clock::HostClock;
use crate::recorder::RecorderHandle;
use crate::source::runner::SourceOutput;

/// Where the hub hands items to be recorded; must never block (a full queue refuses).
pub trait RecordSink: Send + Sync {
    /// Offers one item; `false` when it was refused (the sink counts and reports its drops).
    fn offer(&self, item: SourceOutput) -> bool;
}

/// Counters of a [`Hub`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HubStats {
    /// Items published.
    pub published: u64,
    /// Items handed to a recorder that accepted them.
    pub recorded: u64,
    /// Items a recorder refused.
    pub refused: u64,
    /// Items published while no recorder was attached.
    pub unrecorded: u64,
}

#[derive(Debug, Default)]
struct Counters {
    published: AtomicU64,
    recorded: AtomicU64,
    refused: AtomicU64,
    unrecorded: AtomicU64,
}

type Slot = Arc<RwLock<Option<Arc<dyn RecordSink>>>>;

/// Fan-out from the runners to the recorder and the live consumers. Cheap to clone; clones
/// share the channel, the recorder slot and the counters.
#[derive(Clone)]
pub struct Hub {
    tx: broadcast::Sender<Arc<SourceOutput>>,
    recorder: Slot,
    counters: Arc<Counters>,
}

impl std::fmt::Debug for Hub {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hub").field("stats", &self.stats()).finish()
    }
}

impl Hub {
    /// A hub whose live consumers each buffer up to `capacity` items before losing old ones.
    pub fn new(capacity: usize) -> Hub {
        let (tx, _) = broadcast::channel(capacity.max(1));
        Hub { tx, recorder: Arc::new(RwLock::new(None)), counters: Arc::new(Counters::default()) }
    }

    /// A new live consumer; it receives items published from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<SourceOutput>> {
        self.tx.subscribe()
    }

    /// Attaches the recorder (replacing any other), e.g. at take start.
    pub fn set_recorder(&self, sink: Arc<dyn RecordSink>) {
        *self.recorder.write().unwrap_or_else(|e| e.into_inner()) = Some(sink);
    }

    /// Detaches the recorder, e.g. at take stop; returns it.
    pub fn clear_recorder(&self) -> Option<Arc<dyn RecordSink>> {
        self.recorder.write().unwrap_or_else(|e| e.into_inner()).take()
    }

    /// Publishes one item to the recorder and the live consumers; never blocks.
    pub fn publish(&self, item: SourceOutput) {
        self.counters.published.fetch_add(1, Ordering::Relaxed);
        let recorder = self.recorder.read().unwrap_or_else(|e| e.into_inner()).clone();
        let live = self.tx.receiver_count() > 0;
        match recorder {
            Some(sink) => {
                let accepted = if live {
                    let copy = item.clone();
                    let _ = self.tx.send(Arc::new(item));
                    sink.offer(copy)
                } else {
                    sink.offer(item)
                };
                let counter =
                    if accepted { &self.counters.recorded } else { &self.counters.refused };
                counter.fetch_add(1, Ordering::Relaxed);
            }
            None => {
                self.counters.unrecorded.fetch_add(1, Ordering::Relaxed);
                if live {
                    // An error only means every consumer left meanwhile.
                    let _ = self.tx.send(Arc::new(item));
                }
            }
        }
    }

    /// A sink closure for [`crate::source::runner::spawn_marker_source`] and friends.
    pub fn sink(&self) -> impl FnMut(SourceOutput) + Send + 'static {
        let hub = self.clone();
        move |item| hub.publish(item)
    }

    /// The counters so far.
    pub fn stats(&self) -> HubStats {
        let c = &self.counters;
        HubStats {
            published: c.published.load(Ordering::Relaxed),
            recorded: c.recorded.load(Ordering::Relaxed),
            refused: c.refused.load(Ordering::Relaxed),
            unrecorded: c.unrecorded.load(Ordering::Relaxed),
        }
    }
}

/// The recorder as a [`RecordSink`]: frames and samples go to its queues as they are; status
/// events become [`SessionEvent`]s stamped on the host clock when offered, with ids drawn from
/// a counter the caller shares with whatever else writes events to the take (ids are unique
/// within a take) and `origin` set to the source name.
#[derive(Debug, Clone)]
pub struct RecorderSink {
    handle: RecorderHandle,
    clock: HostClock,
    ids: Arc<AtomicU64>,
}

impl RecorderSink {
    /// Wraps a recorder handle; `ids` hands out event ids (`fetch_add(1)`).
    pub fn new(handle: RecorderHandle, clock: HostClock, ids: Arc<AtomicU64>) -> RecorderSink {
        RecorderSink { handle, clock, ids }
    }
}

/// A source status item as a session event: a fresh id from `ids`, stamped now on `clock`,
/// with the source's name as its origin (shared by every sink that records status items).
pub fn status_event(
    kind: lingo_schemas::EventKind,
    ids: &AtomicU64,
    clock: &HostClock,
) -> SessionEvent {
    use lingo_schemas::EventKind as K;
    let origin = match &kind {
        K::SourceUp { source }
        | K::SourceDown { source, .. }
        | K::SourceGap { source, .. }
        | K::LateFrame { source, .. } => source.clone(),
        _ => "source".into(),
    };
    SessionEvent { id: ids.fetch_add(1, Ordering::Relaxed), host_ns: clock.now_ns(), origin, kind }
}

impl RecordSink for RecorderSink {
    fn offer(&self, item: SourceOutput) -> bool {
        match item {
            SourceOutput::Vicon(f) => self.handle.record_vicon(f).is_ok(),
            SourceOutput::Headset(s) => self.handle.record_headset(s).is_ok(),
            SourceOutput::Status(kind) => {
                self.handle.record_event(status_event(kind, &self.ids, &self.clock)).is_ok()
            }
        }
    }
}
