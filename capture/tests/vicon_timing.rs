//! VICON capture times from frame numbers ([`FrameClock`]): on a synthetic stream whose host
//! clock drifts 50 ppm against the camera clock, with a reported latency, up to 6 ms of
//! receive jitter, late outliers and dropped frames, the fitted capture times are within
//! 0.5 ms of the analytic truth while receive minus latency (the old timing) is not; a
//! frame-number reset and a rate change restart the fit and are reported.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use lingo_capture::frame_clock::{FrameClock, FrameClockEvent};
use lingo_schemas::ViconFrame;

/// SplitMix64, written here so the test does not share the emulator's jitter code.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

const RATE_HZ: f64 = 200.0;
const DRIFT: f64 = 50e-6;
const LATENCY_S: f64 = 0.003;
const BOUND_NS: i64 = 500_000;

/// A stream: frame `n` is captured at `offset + (1 + DRIFT) * (n - 1) / RATE` on the host
/// clock and received `LATENCY + jitter` later.
struct Stream {
    rng: Rng,
    offset_ns: f64,
}

/// One frame as the source sees it, with its true capture time.
struct Received {
    number: u32,
    receive_ns: i64,
    truth_ns: i64,
}

impl Stream {
    fn frame(&mut self, number: u32) -> Received {
        let truth = self.offset_ns + (1.0 + DRIFT) * f64::from(number - 1) * 1e9 / RATE_HZ;
        let u = self.rng.next();
        let jitter = if u < 0.03 { 10e6 + 40e6 * self.rng.next() } else { 6e6 * self.rng.next() };
        Received {
            number,
            receive_ns: (truth + LATENCY_S * 1e9 + jitter).round() as i64,
            truth_ns: truth.round() as i64,
        }
    }
}

/// Stamps `numbers` in order and returns (frame, fitted, old timing) for each.
fn run(clock: &mut FrameClock, stream: &mut Stream, numbers: &[u32]) -> Vec<(Received, i64, i64)> {
    numbers
        .iter()
        .map(|&n| {
            let r = stream.frame(n);
            let fitted = clock.stamp(n, RATE_HZ, r.receive_ns, LATENCY_S);
            let old = ViconFrame::estimate_capture_ns(r.receive_ns, LATENCY_S);
            (r, fitted, old)
        })
        .collect()
}

fn worst(rows: &[(Received, i64, i64)], pick: impl Fn(&(Received, i64, i64)) -> i64) -> i64 {
    rows.iter().map(|r| (pick(r) - r.0.truth_ns).abs()).max().unwrap()
}

/// The real SDK's `GetLatencyTotal` adds a client-side share that grows on a loaded host, so a
/// few frames report more latency than they had and receive minus latency lands before the
/// capture instant (CI saw one such frame 0.66 ms early). Those frames must neither set the
/// floor of the fit nor be stamped early themselves.
#[test]
fn a_few_overstated_latencies_do_not_pull_the_capture_times_early() {
    const OVERSTATED_NS: f64 = 700_000.0;
    let mut stream = Stream { rng: Rng(11), offset_ns: 1_000_000_000.0 };
    let mut clock = FrameClock::default();
    let rows: Vec<(Received, i64)> = (1..=1400u32)
        .map(|n| {
            let mut r = stream.frame(n);
            // Five frames whose receive came with the least jitter report 0.7 ms too much.
            let over = [260, 480, 700, 905, 1210].contains(&n);
            if over {
                r.receive_ns = r.truth_ns + (LATENCY_S * 1e9) as i64 + 30_000;
            }
            let latency = LATENCY_S + if over { OVERSTATED_NS / 1e9 } else { 0.0 };
            let fitted = clock.stamp(n, RATE_HZ, r.receive_ns, latency);
            (r, fitted)
        })
        .collect();
    let settled = &rows[200..];
    let (worst_frame, err) = settled
        .iter()
        .map(|(r, fitted)| (r.number, fitted - r.truth_ns))
        .max_by_key(|(_, e)| e.abs())
        .unwrap();
    println!("fitted: worst {:.3} ms at frame {worst_frame}", err as f64 / 1e6);
    assert!(err.abs() <= BOUND_NS, "frame {worst_frame}: fitted capture time off by {err} ns");
    assert!(rows.iter().all(|(r, fitted)| *fitted <= r.receive_ns), "never after its receive");
}

/// The SDK's own share of the latency, its "Network Transmission" estimate, runs high on a
/// loaded host: here one frame in ten reports 0.4 to 1 ms of transit for 50 us of real transit.
/// Stamped with the SDK's total those frames pull the fit early; split into the server's
/// pipeline and the least transit estimate seen, every frame stays within the bound.
#[test]
fn an_inflated_network_estimate_does_not_stamp_frames_early() {
    const TRANSIT_NS: f64 = 50_000.0;
    let mut stream = Stream { rng: Rng(23), offset_ns: 2_000_000_000.0 };
    let mut noise = Rng(5);
    let (mut split, mut total) = (FrameClock::default(), FrameClock::default());
    let mut worst = (0i64, 0i64);
    for n in 1..=2000u32 {
        let r = stream.frame(n);
        let receive_ns = r.receive_ns + TRANSIT_NS as i64;
        let network_s = if noise.next() < 0.1 {
            (400e3 + 600e3 * noise.next()) / 1e9
        } else {
            (TRANSIT_NS + 20e3 * noise.next()) / 1e9
        };
        let a = split.stamp_split(n, RATE_HZ, receive_ns, LATENCY_S, network_s);
        let b = total.stamp(n, RATE_HZ, receive_ns, LATENCY_S + network_s);
        assert!(a <= receive_ns && b <= receive_ns, "frame {n}: after its receive");
        if n > 200 {
            worst.0 = worst.0.max((a - r.truth_ns).abs());
            worst.1 = worst.1.max((b - r.truth_ns).abs());
        }
    }
    println!(
        "split: worst {:.3} ms; total: worst {:.3} ms",
        worst.0 as f64 / 1e6,
        worst.1 as f64 / 1e6
    );
    assert!(worst.0 <= BOUND_NS, "split latency: off by up to {} ns", worst.0);
    assert!(worst.1 > BOUND_NS, "the SDK's total pulls frames early: worst {} ns", worst.1);
}

#[test]
fn fitted_capture_times_are_within_half_a_millisecond_under_drift_jitter_and_drops() {
    let mut stream = Stream { rng: Rng(7), offset_ns: 3_000_000_000.0 };
    let mut clock = FrameClock::default();
    // 30 s at 200 Hz with two runs of dropped frames after the warm-up.
    let numbers: Vec<u32> =
        (1..=6000).filter(|n| !(1500..1600).contains(n) && !(4000..4007).contains(n)).collect();
    let rows = run(&mut clock, &mut stream, &numbers);
    // Never after the receive. Receive minus latency is no bound: a source may overstate its
    // latency (see the test above), so a fitted stamp may pass it by what the floor leaves.
    for (r, fitted, _) in &rows {
        assert!(*fitted <= r.receive_ns, "frame {}: later than its receive", r.number);
    }
    // The first second is the warm-up (the prior, then fits on few frames).
    let settled = &rows[200..];
    let fit_err = worst(settled, |r| r.1);
    let old_err = worst(settled, |r| r.2);
    let old_over = settled.iter().filter(|r| (r.2 - r.0.truth_ns).abs() > BOUND_NS).count();
    println!(
        "fitted: worst {:.3} ms; receive - latency: worst {:.3} ms, {old_over} of {} frames past 0.5 ms",
        fit_err as f64 / 1e6,
        old_err as f64 / 1e6,
        settled.len()
    );
    assert!(fit_err <= BOUND_NS, "fitted capture times off by up to {fit_err} ns");
    assert!(old_err > 5_000_000, "the old timing carries the jitter: worst {old_err} ns");
    assert!(old_over > settled.len() / 2, "the old timing fails the bound on most frames");
    // Right after each drop the fit goes on (no new warm-up).
    for first_after in [1600, 4007] {
        let (r, fitted, _) = rows.iter().find(|r| r.0.number == first_after).unwrap();
        assert!((fitted - r.truth_ns).abs() <= BOUND_NS, "frame {first_after} after a drop");
    }
    let fit = clock.fit().expect("a fit");
    assert!((fit.drift_ppm() - 50.0).abs() < 15.0, "drift {} ppm, truth 50", fit.drift_ppm());
    assert!(clock.take_events().is_empty(), "drops are not resets");
}

#[test]
fn a_frame_number_reset_restarts_the_fit_and_is_reported() {
    let mut stream = Stream { rng: Rng(11), offset_ns: 1_000_000_000.0 };
    let mut clock = FrameClock::default();
    let before: Vec<u32> = (1..=2000).collect();
    let rows = run(&mut clock, &mut stream, &before);
    assert!(worst(&rows[200..], |r| r.1) <= BOUND_NS);
    assert!(clock.take_events().is_empty());
    // The server restarts 4 s after its frame 2000 and counts from 1 again.
    stream.offset_ns += 2000.0 * 1e9 / RATE_HZ + 4e9;
    let after: Vec<u32> = (1..=2000).collect();
    let rows = run(&mut clock, &mut stream, &after);
    let events = clock.take_events();
    assert_eq!(events, [FrameClockEvent::Reset { from: 2000, to: 1 }]);
    assert!(events[0].describe("vicon:x").contains("reset from 2000 to 1"));
    // The first frame after the reset falls back to the prior (no stale fit applies)...
    assert_eq!(rows[0].1, rows[0].2, "first frame after the reset: receive - latency");
    // ...and the new fit settles like the first.
    let err = worst(&rows[200..], |r| r.1);
    assert!(err <= BOUND_NS, "after the reset: worst {err} ns");
}

#[test]
fn a_rate_change_restarts_the_fit() {
    let mut clock = FrameClock::default();
    for n in 1..=100u32 {
        clock.stamp(n, 100.0, i64::from(n) * 10_000_000, 0.0);
    }
    clock.stamp(101, 200.0, 1_015_000_000, 0.0);
    assert_eq!(
        clock.take_events(),
        [FrameClockEvent::RateChanged { from_hz: 100.0, to_hz: 200.0, frame: 101 }]
    );
    assert!(clock.fit().is_none(), "the old fit is gone");
}

#[test]
fn without_a_rate_the_stamp_is_receive_minus_latency() {
    let mut clock = FrameClock::default();
    for n in 1..=50u32 {
        let receive = 1_000_000_000 + i64::from(n) * 5_000_000;
        assert_eq!(clock.stamp(n, 0.0, receive, 0.002), receive - 2_000_000);
        assert_eq!(clock.stamp(n, f64::NAN, receive, 0.002), receive - 2_000_000);
    }
    assert!(clock.fit().is_none());
}
