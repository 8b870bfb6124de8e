//! Live consumers get each VICON frame with the headset pose at its capture time: checked
//! against an analytic head motion (constant-rate yaw, linear drift), where position lerp and
//! orientation slerp between two samples are exact.

use lingo_capture::live::LiveAligner;
use lingo_capture::source::runner::SourceOutput;
use lingo_schemas::{HeadsetSample, LocationFlags, SubjectFrame, ViconFrame};

const OMEGA: f64 = 0.9; // rad/s about +Y
const VEL: [f64; 3] = [0.3, 0.0, -0.2]; // m/s

fn head_at(t_s: f64) -> ([f64; 3], [f64; 4]) {
    let p = [1.0 + VEL[0] * t_s, 1.6, 2.0 + VEL[2] * t_s];
    let half = 0.5 * OMEGA * t_s;
    (p, [0.0, half.sin(), 0.0, half.cos()])
}

fn frame(k: u32, t_ns: i64) -> ViconFrame {
    ViconFrame {
        frame_number: k,
        hardware_frame_number: Some(k),
        frame_rate_hz: 240.0,
        timecode: None,
        host_receive_ns: t_ns + 2_000_000,
        est_capture_ns: t_ns,
        latency_s: 0.002,
        subjects: vec![SubjectFrame { name: "a".into(), markers: vec![], segments: vec![] }],
        unlabeled_markers: vec![],
    }
}

fn sample(t_ns: i64) -> HeadsetSample {
    let (p, q) = head_at(t_ns as f64 * 1e-9);
    HeadsetSample {
        xr_time_ns: t_ns + 123,
        host_receive_ns: t_ns + 11_000_000,
        est_capture_ns: t_ns,
        position: p.map(|v| v as f32),
        orientation_xyzw: q.map(|v| v as f32),
        flags: LocationFlags::from_bits(0xF),
        space: "stage".into(),
        left_grip: None,
        right_grip: None,
    }
}

#[test]
fn frames_get_the_interpolated_head_pose_in_order_and_none_is_lost() {
    // Two seconds of 240 Hz frames and 90 Hz samples, delivered in receive-time order.
    let mut items: Vec<(i64, SourceOutput)> = Vec::new();
    let start = 1_000_000_000i64;
    for k in 0..480u32 {
        let t = start + (f64::from(k) * 1e9 / 240.0).round() as i64;
        let f = frame(k, t);
        items.push((f.host_receive_ns, SourceOutput::Vicon(f)));
    }
    for j in 0..185 {
        let t = start - 20_000_000 + (f64::from(j) * 1e9 / 90.0).round() as i64;
        let s = sample(t);
        items.push((s.host_receive_ns, SourceOutput::Headset(s)));
    }
    items.sort_by_key(|(recv, _)| *recv);

    let mut aligner = LiveAligner::new(25_000_000, 4096);
    let mut out = Vec::new();
    for (_, item) in &items {
        out.extend(aligner.push(item));
    }
    let numbers: Vec<u32> = out.iter().map(|f| f.frame.frame_number).collect();
    assert_eq!(numbers, (0..numbers.len() as u32).collect::<Vec<_>>(), "in order, no gaps");
    assert!(numbers.len() >= 470, "only {} of 480 frames were released", numbers.len());
    for f in &out {
        let pose = f.headset.as_ref().expect("every frame lies inside the headset samples");
        assert_eq!(pose.host_ns, f.frame.est_capture_ns);
        let (p, q) = head_at(f.frame.est_capture_ns as f64 * 1e-9);
        for (got, want) in pose.position.iter().zip(p) {
            assert!((got - want).abs() < 1e-5, "frame {}", f.frame.frame_number);
        }
        let dot: f64 = (0..4).map(|k| pose.orientation_xyzw[k] * q[k]).sum();
        assert!(dot.abs() > 1.0 - 1e-6, "frame {}: {:?} vs {q:?}", f.frame.frame_number, pose);
    }
}

#[test]
fn without_a_headset_frames_still_flow_after_the_wait() {
    let mut aligner = LiveAligner::new(10_000_000, 4096);
    let mut out = Vec::new();
    for k in 0..100u32 {
        let t = (f64::from(k) * 1e9 / 240.0) as i64;
        out.extend(aligner.push(&SourceOutput::Vicon(frame(k, t))));
    }
    // Frames older than 10 ms behind the newest are released, with no pose.
    assert!(out.len() >= 97 && out.len() < 100, "{}", out.len());
    assert!(out.iter().all(|f| f.headset.is_none()));
}
