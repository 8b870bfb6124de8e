//! Time alignment: ClockFit recovers a known offset and drift from receive times with random
//! positive delays and outliers; the headset resampler matches analytic poses.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use lingo_capture::align::{
    ClockFit, ClockFitConfig, HeadsetResampler, estimate_capture_ns, slerp,
};
use lingo_schemas::{HeadsetSample, LocationFlags};

/// SplitMix64, written here so the test does not share the code under test.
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

const OFFSET_NS: f64 = 5_000_000_000.0;
const DRIFT: f64 = 50e-6;
const MIN_DELAY_NS: f64 = 100_000.0;

/// The host time of a capture at source stamp `s` (no delay).
fn truth(s: i64) -> f64 {
    OFFSET_NS + (1.0 + DRIFT) * s as f64
}

fn feed(fit: &mut ClockFit, rng: &mut Rng, start_s: i64, n: usize, period_ns: i64) {
    for i in 0..n {
        let s = start_s + i as i64 * period_ns;
        let u = rng.next();
        let delay = if u < 0.04 {
            5e6 + 45e6 * rng.next() // late outliers, 5 to 50 ms
        } else if u < 0.05 {
            -3e6 * (1.0 + rng.next()) // impossible early stamps, -3 to -6 ms
        } else {
            MIN_DELAY_NS + 2e6 * rng.next().powi(2) // 0.1 ms to 2.1 ms, skewed low
        };
        fit.push(s, (truth(s) + delay).round() as i64);
    }
}

#[test]
fn recovers_offset_and_drift_despite_outliers() {
    let mut rng = Rng(42);
    let mut fit =
        ClockFit::new(ClockFitConfig { window_ns: 10_000_000_000, ..ClockFitConfig::default() });
    // 10 s at 1 kHz, source clock starting at 1 s.
    feed(&mut fit, &mut rng, 1_000_000_000, 10_000, 1_000_000);
    fit.refit();
    let r = *fit.result().expect("enough samples");
    // Bounds: drift within 2 ppm of 50 ppm; the lower envelope within 50 us of the least
    // delayed receive line (truth + 0.1 ms) anywhere in the window; offset within 100 us.
    assert!((r.drift_ppm() - 50.0).abs() < 2.0, "drift {} ppm", r.drift_ppm());
    for s in [1_000_000_000i64, 6_000_000_000, 10_999_000_000] {
        let err = fit.estimate(s).unwrap() as f64 - (truth(s) + MIN_DELAY_NS);
        assert!(err.abs() < 50_000.0, "estimate at {s} off by {err} ns");
    }
    let offset_err = r.offset_ns() - (OFFSET_NS + MIN_DELAY_NS);
    assert!(offset_err.abs() < 100_000.0, "offset off by {offset_err} ns");
    // About 1% early outliers must have been dropped, and the window holds every sample.
    assert_eq!(r.samples, 10_000);
    assert!(r.inliers < 9_950 && r.inliers > 8_000, "inliers {}", r.inliers);
}

#[test]
fn window_slides_and_a_reset_restarts() {
    let mut rng = Rng(7);
    let mut fit =
        ClockFit::new(ClockFitConfig { window_ns: 2_000_000_000, ..ClockFitConfig::default() });
    feed(&mut fit, &mut rng, 0, 5_000, 1_000_000);
    // 2 s window at 1 kHz holds 2001 samples (both ends inclusive).
    assert_eq!(fit.len(), 2_001);
    // A source stamp going back (a source restart) empties the window.
    fit.push(10, 10);
    assert_eq!(fit.len(), 1);
    assert!(fit.result().is_none());
}

#[test]
fn capture_estimate_never_passes_receive_and_falls_back_to_latency() {
    assert_eq!(estimate_capture_ns(None, 123, 10_000, 2_500), 7_500);
    let mut rng = Rng(1);
    let mut fit = ClockFit::new(ClockFitConfig::default());
    feed(&mut fit, &mut rng, 0, 200, 1_000_000);
    let s = 100_000_000i64;
    let est = estimate_capture_ns(Some(&fit), s, 0, 0);
    assert_eq!(est, 0, "clamped to the receive time");
    let host = (truth(s) + 1e6) as i64;
    let est = estimate_capture_ns(Some(&fit), s, host, 0);
    assert!(est < host && (est as f64 - truth(s)).abs() < 300_000.0);
}

/// Rotation about the unit axis by `angle`, x y z w, computed here independently.
fn axis_angle(axis: [f64; 3], angle: f64) -> [f64; 4] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let h = angle / 2.0;
    [axis[0] / n * h.sin(), axis[1] / n * h.sin(), axis[2] / n * h.sin(), h.cos()]
}

#[test]
fn resampler_matches_analytic_rotation_at_vicon_times() {
    let axis = [1.0, 2.0, 3.0];
    let omega = 1.5; // rad/s
    let mut rs = HeadsetResampler::new(1000, 5_000_000);
    let t0 = 1_000_000_000i64;
    for i in 0..90 {
        let t = i as f64 / 90.0;
        let host = t0 + (t * 1e9).round() as i64;
        rs.push(HeadsetSample {
            xr_time_ns: 1 + host,
            host_receive_ns: host + 1_000_000,
            est_capture_ns: host,
            position: [t as f32, 2.0 * t as f32, -(t as f32)],
            orientation_xyzw: axis_angle(axis, omega * t).map(|v| v as f32),
            flags: LocationFlags::from_bits(0xF),
            space: "view".into(),
            left_grip: None,
            right_grip: None,
        });
    }
    // VICON frames at 240 Hz over the covered span.
    let mut checked = 0;
    for k in 0..236 {
        let host = t0 + (k as f64 / 240.0 * 1e9).round() as i64;
        let t = (host - t0) as f64 / 1e9;
        let pose = rs.pose_at(host).expect("inside the samples");
        let want = axis_angle(axis, omega * t);
        let dot: f64 = pose.orientation_xyzw.iter().zip(&want).map(|(a, b)| a * b).sum();
        assert!(dot.abs() > 1.0 - 1e-9, "frame {k}: |dot| {}", dot.abs());
        let p_want = [t, 2.0 * t, -t];
        for (i, (got, want)) in pose.position.iter().zip(p_want).enumerate() {
            assert!((got - want).abs() < 1e-5, "frame {k} axis {i}");
        }
        checked += 1;
    }
    assert_eq!(checked, 236);
    assert!(rs.pose_at(t0 - 1).is_none(), "before the first sample");
    let last = t0 + (89.0 / 90.0 * 1e9_f64).round() as i64;
    assert!(rs.pose_at(last + 4_000_000).is_some(), "held within 5 ms");
    assert!(rs.pose_at(last + 6_000_000).is_none(), "too far past the last sample");
}

#[test]
fn slerp_takes_the_short_arc_and_hits_the_ends() {
    let a = axis_angle([0.0, 1.0, 0.0], 0.2);
    let b = axis_angle([0.0, 1.0, 0.0], 1.0).map(|v| -v); // same rotation, other sign
    let mid = slerp(a, b, 0.5);
    let want = axis_angle([0.0, 1.0, 0.0], 0.6);
    let dot: f64 = mid.iter().zip(&want).map(|(p, q)| p * q).sum();
    assert!(dot.abs() > 1.0 - 1e-12);
    let end = slerp(a, b, 0.0);
    assert!(end.iter().zip(&a).all(|(p, q)| (p - q).abs() < 1e-12));
}
