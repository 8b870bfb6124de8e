//! The hub: a subscriber that never reads does not block the producer, and the recorder
//! receives every item in order.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::sync::{Arc, Mutex};

use lingo_capture::hub::{Hub, RecordSink};
use lingo_capture::source::runner::SourceOutput;
use lingo_schemas::EventKind;
use tokio::sync::broadcast::error::TryRecvError;

#[derive(Default)]
struct Collect(Mutex<Vec<SourceOutput>>);

impl RecordSink for Collect {
    fn offer(&self, item: SourceOutput) -> bool {
        self.0.lock().unwrap().push(item);
        true
    }
}

/// Refuses every other item, like a full queue.
#[derive(Default)]
struct HalfFull(Mutex<u64>);

impl RecordSink for HalfFull {
    fn offer(&self, _item: SourceOutput) -> bool {
        let mut n = self.0.lock().unwrap();
        *n += 1;
        n.is_multiple_of(2)
    }
}

fn note(i: u64) -> SourceOutput {
    SourceOutput::Status(EventKind::SourceUp { source: format!("s{i}") })
}

#[test]
fn a_reader_that_never_reads_does_not_block_and_the_recorder_gets_all() {
    let hub = Hub::new(16);
    let collect = Arc::new(Collect::default());
    hub.set_recorder(collect.clone());
    let mut idle = hub.subscribe();
    let mut sink = hub.sink();
    // Far more items than the channel holds, from a producer thread that must finish.
    let producer = std::thread::spawn(move || {
        for i in 0..10_000 {
            sink(note(i));
        }
    });
    producer.join().unwrap();
    let got = collect.0.lock().unwrap();
    assert_eq!(got.len(), 10_000);
    for (i, item) in got.iter().enumerate() {
        assert_eq!(item, &note(i as u64));
    }
    // The idle reader lost the old items and sees the newest 16.
    match idle.try_recv() {
        Err(TryRecvError::Lagged(n)) => assert_eq!(n, 10_000 - 16),
        other => panic!("expected Lagged, got {other:?}"),
    }
    let rest: Vec<_> = std::iter::from_fn(|| idle.try_recv().ok()).collect();
    assert_eq!(rest.len(), 16);
    assert_eq!(*rest[15], note(9_999));
    let s = hub.stats();
    assert_eq!((s.published, s.recorded, s.refused, s.unrecorded), (10_000, 10_000, 0, 0));
}

#[test]
fn refusals_and_detached_recorder_are_counted() {
    let hub = Hub::new(4);
    for i in 0..3 {
        hub.publish(note(i));
    }
    hub.set_recorder(Arc::new(HalfFull::default()));
    for i in 0..10 {
        hub.publish(note(i));
    }
    assert!(hub.clear_recorder().is_some());
    hub.publish(note(99));
    let s = hub.stats();
    assert_eq!((s.published, s.recorded, s.refused, s.unrecorded), (14, 5, 5, 4));
}

#[test]
fn live_readers_see_items_in_order() {
    let hub = Hub::new(64);
    let mut a = hub.subscribe();
    let mut b = hub.subscribe();
    for i in 0..10 {
        hub.publish(note(i));
    }
    for i in 0..10 {
        assert_eq!(*a.try_recv().unwrap(), note(i));
        assert_eq!(*b.try_recv().unwrap(), note(i));
    }
    assert!(matches!(a.try_recv(), Err(TryRecvError::Empty)));
}
