//! BVH parsing: forward kinematics on a hand-computed hierarchy, errors that name the line and
//! field, and the real CMU file from Debian's assimp-testmodels.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lingo_body::bvh::{Bvh, BvhError, CMU_BVH_DIR, Channel};

fn tiny(root_rot: &str) -> String {
    format!(
        "HIERARCHY\nROOT Hips\n{{\n  OFFSET 0 0 0\n  CHANNELS 5 Xposition Yposition Zposition {root_rot}\n  \
         JOINT Arm\n  {{\n    OFFSET 1 0 0\n    CHANNELS 1 Xrotation\n    End Site\n    {{\n      OFFSET 0 1 0\n    }}\n  }}\n}}\n\
         MOTION\nFrames: 2\nFrame Time: 0.5\n0 0 0 0 0 0\n1 2 3 90 90 90\n"
    )
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() < 1e-9)
}

#[test]
fn forward_kinematics_matches_hand_computation() {
    let b = Bvh::parse(&tiny("Zrotation Xrotation"), "tiny").unwrap();
    assert_eq!(b.joints.len(), 2);
    assert_eq!(b.num_channels(), 6);
    assert_eq!(b.joints[1].first_channel, 5);
    assert_eq!(b.joints[0].channels[3], Channel::Zrotation);
    assert!((b.fps() - 2.0).abs() < 1e-12);
    // frame 0: rest pose
    let p0 = b.pose(0).unwrap();
    assert!(close(p0.positions[1], [1.0, 0.0, 0.0]));
    assert!(close(p0.end_sites[1].unwrap(), [1.0, 1.0, 0.0]));
    // frame 1: R_root = Rz(90) Rx(90): (1,0,0) -> Rx -> (1,0,0) -> Rz -> (0,1,0)
    let p1 = b.pose(1).unwrap();
    assert!(close(p1.positions[0], [1.0, 2.0, 3.0]));
    assert!(close(p1.positions[1], [1.0, 3.0, 3.0]));
    // end site: Rz Rx (root) * Rx (arm) * (0,1,0): Rx(90)(0,1,0)=(0,0,1); Rx again -> (0,-1,0);
    // Rz(90)(0,-1,0) = (1,0,0)
    assert!(close(p1.end_sites[1].unwrap(), [2.0, 3.0, 3.0]));
    assert!(b.pose(2).is_none());
}

#[test]
fn rotation_channels_compose_in_file_order() {
    // Rx(90) Rz(90) (1,0,0): Rz -> (0,1,0), Rx -> (0,0,1)
    let b = Bvh::parse(&tiny("Xrotation Zrotation"), "tiny").unwrap();
    let p1 = b.pose(1).unwrap();
    assert!(close(p1.positions[1], [1.0, 2.0, 4.0]));
}

fn syntax(text: &str) -> (usize, String, String) {
    match Bvh::parse(text, "bad.bvh") {
        Err(e @ BvhError::Syntax { .. }) => {
            let msg = e.to_string();
            let BvhError::Syntax { line, expected, .. } = e else { unreachable!() };
            (line, expected, msg)
        }
        other => panic!("expected a syntax error, got {other:?}"),
    }
}

#[test]
fn errors_name_file_line_and_field() {
    let good = tiny("Zrotation Xrotation");
    // line 9 is "    OFFSET 1 0 0" of joint Arm
    let bad = good.replace("OFFSET 1 0 0", "OFFSET 1 zero 0");
    let (line, expected, msg) = syntax(&bad);
    assert_eq!(line, 8, "{msg}");
    assert!(expected.contains("OFFSET y of joint Arm"), "{msg}");
    assert!(msg.starts_with("bad.bvh:8:"), "{msg}");
    assert!(msg.contains("`zero`"), "{msg}");

    // a missing value in the last frame: the error names the frame and channel
    let short = good.trim_end().strip_suffix(" 90").unwrap().to_string() + "\n";
    let (_, expected, msg) = syntax(&short);
    assert!(expected.contains("channel 5 of frame 1"), "{msg}");
    assert!(msg.contains("end of file"), "{msg}");

    // trailing junk after the frames: a partial frame, or a whole frame with a bad value
    let (line, _, msg) = syntax(&(good.clone() + "7\n"));
    assert_eq!(line, good.lines().count() + 1, "{msg}");
    let (line, _, msg) = syntax(&(good.clone() + "1 2 3 4 5 x\n"));
    assert_eq!(line, good.lines().count() + 1, "{msg}");
    // a whole extra frame is tolerated and not kept
    assert_eq!(Bvh::parse(&(good.clone() + "1 2 3 4 5 6\n"), "x").unwrap().frames.len(), 2);

    let (_, expected, _) = syntax(&good.replace("Xrotation\n", "Wrotation\n"));
    assert!(expected.contains("channel name"), "{expected}");
    let (_, expected, _) = syntax(&good.replace("Frame Time: 0.5", "Frame Time: 0"));
    assert!(expected.contains("positive"), "{expected}");
    let (_, expected, _) = syntax("HIERARCHY\nJOINT x");
    assert!(expected.contains("ROOT"), "{expected}");
}

#[test]
fn hostile_nesting_is_an_error_not_a_stack_overflow() {
    let mut t = String::from("HIERARCHY\nROOT a\n{ OFFSET 0 0 0 CHANNELS 0\n");
    for _ in 0..100_000 {
        t.push_str("JOINT j { OFFSET 0 0 0 CHANNELS 0\n");
    }
    let (_, expected, _) = syntax(&t);
    assert!(expected.contains("levels deep"), "{expected}");
}

#[test]
fn missing_file_names_the_path() {
    let e = Bvh::load("/nonexistent/dir/clip.bvh").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/dir/clip.bvh"), "{e}");
}

/// The CMU clip, or `None` after the missing-data note (a failure under CI).
pub fn cmu_text(file: &str) -> Option<String> {
    let path = format!("{CMU_BVH_DIR}/{file}");
    lingo_testdata::existing(&path, lingo_testdata::ASSIMP_TESTMODELS)?;
    Some(std::fs::read_to_string(&path).unwrap())
}

#[test]
fn cmu_clip_parses_with_counts_from_its_text() {
    let Some(text) = cmu_text("01_01.bvh") else { return };
    let b = Bvh::parse(&text, "01_01.bvh").unwrap();
    let count = |w: &str| text.lines().filter(|l| l.split_whitespace().next() == Some(w)).count();
    assert_eq!(b.joints.len(), count("ROOT") + count("JOINT"));
    let channels: usize = text
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            (it.next() == Some("CHANNELS")).then(|| it.next().unwrap().parse::<usize>().unwrap())
        })
        .sum();
    assert_eq!(b.num_channels(), channels);
    let frames_line = text.lines().find(|l| l.starts_with("Frames:")).unwrap();
    let n: usize = frames_line[7..].trim().parse().unwrap();
    assert_eq!(b.frames.len(), n);
    let last = text.lines().rev().find(|l| !l.trim().is_empty()).unwrap();
    let last: Vec<f64> = last.split_whitespace().map(|v| v.parse().unwrap()).collect();
    assert_eq!(b.frames[n - 1], last);
    assert!((b.fps() - 120.0).abs() < 0.01);
}

#[test]
fn every_truncation_and_corruption_is_an_error_not_a_panic() {
    let good = tiny("Zrotation Xrotation");
    let tokens: Vec<&str> = good.split_whitespace().collect();
    for cut in 0..tokens.len() {
        let text = tokens[..cut].join(" ");
        assert!(Bvh::parse(&text, "cut.bvh").is_err(), "accepted a file cut after {cut} tokens");
    }
    for i in 0..tokens.len() {
        if i > 0 && ["ROOT", "JOINT"].contains(&tokens[i - 1]) {
            continue; // joint names are free text
        }
        let mut t = tokens.clone();
        t[i] = "@";
        // every token is load-bearing, so replacing any one with garbage must fail cleanly
        assert!(Bvh::parse(&t.join(" "), "junk.bvh").is_err(), "accepted junk at token {i}");
    }
}

#[test]
fn a_non_cmu_skeleton_parses_but_does_not_retarget() {
    let Some(text) = cmu_text("Boxing_Toes.bvh") else { return };
    // this file holds one whole frame more than its `Frames:` line declares
    let b = Bvh::parse(&text, "Boxing_Toes.bvh").unwrap();
    assert_eq!(b.frames.len(), 3069);
    assert!(b.joint_index("Ab").is_some());
    let e = lingo_body::retarget::retarget_bvh(&b, lingo_body::BodyModel::builtin()).unwrap_err();
    assert!(e.to_string().contains("Boxing_Toes.bvh: cannot retarget: no joint named"), "{e}");
}
