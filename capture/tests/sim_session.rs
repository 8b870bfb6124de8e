//! Acceptance tests of the simulated actor: a 60-second session recorded by the daemon with
//! `--markers sim --headset sim`, read back and checked against an actor rebuilt with the
//! same seed (which also checks that the actor is deterministic per seed).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::sync::Arc;

use lingo_capture::clock::HostClock;
use lingo_capture::daemon::{Daemon, DaemonConfig};
use lingo_capture::session::DAEMON_ORIGIN;
use lingo_capture::sim::source::{stage_to_vicon_mm, stage_to_vicon_rotation};
use lingo_capture::sim::{SimActor, SimConfig, SimMarkerSource};
use lingo_capture::source::MarkerSource;
use lingo_capture::take::TakeReader;
use lingo_capture::validate::validate_take;
use lingo_schemas::EventKind;

/// Stated bound on the body's penetration into the scene, m.
const MAX_PENETRATION_M: f64 = 0.05;

const SECONDS: f64 = 60.0;
const SEED: u64 = 7;

fn actor(cfg: SimConfig) -> SimActor {
    let scene = lingo_scene::builtin::resolve("living_room").unwrap();
    SimActor::new(&scene, cfg).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixty_second_session_validates_and_reproduces_the_body() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        markers: "sim:living_room".into(),
        headset: "sim".into(),
        replay_speed: "max".into(),
        synthetic_seconds: Some(SECONDS),
        sim_seed: SEED,
        auto_take: Some("sim".into()),
        exit_when_sources_end: true,
        ..DaemonConfig::default()
    };
    let daemon = Daemon::start(cfg).await.unwrap();
    // The controller advances through the whole plan while the take runs.
    let shown = {
        let session = daemon.session();
        let mut s = session.lock().unwrap();
        let mut n = 0;
        while s.advance(daemon.clock().now_ns(), DAEMON_ORIGIN).is_some() {
            n += 1;
        }
        n
    };
    let report = daemon.run(std::future::pending()).await.unwrap();
    let take = &report.takes[0];

    let v = validate_take(&take.dir).unwrap();
    assert!(v.ok, "{v:?}");

    let sim_cfg =
        SimConfig { seed: SEED, duration_s: SECONDS, pace: false, ..SimConfig::default() };
    let reference = actor(sim_cfg.clone());
    let plan = reference.instructions();
    assert!(plan.len() >= 5, "a minute holds several instructions: {}", plan.len());
    assert_eq!(shown, plan.len());
    assert!(reference.end_s() >= SECONDS);

    let reader = TakeReader::open(&take.dir).unwrap();
    // Every instruction of the (independently rebuilt) plan appears in the events, in order.
    let events: Vec<_> = reader
        .events()
        .unwrap()
        .into_iter()
        .filter_map(|e| match e.kind {
            EventKind::InstructionShown(i) => Some(i),
            _ => None,
        })
        .collect();
    assert_eq!(events, plan);

    // Markers: every frame of the minute, within the configured noise of the noiseless body.
    let frames = reader.vicon_frames().unwrap();
    assert_eq!(frames.len() as f64, (SECONDS * sim_cfg.marker_rate_hz).floor());
    let mut ws = reference.model().workspace();
    let mut clean = Vec::new();
    let sigma = sim_cfg.noise_mm;
    let (mut within, mut outside, mut occluded, mut sum_sq) = (0u64, 0u64, 0u64, 0.0);
    for f in &frames {
        let t = f64::from(f.frame_number - 1) / sim_cfg.marker_rate_hz;
        reference.markers_at(t, &mut ws, &mut clean).unwrap();
        let subject = &f.subjects[0];
        assert_eq!(subject.markers.len(), clean.len());
        for (m, p) in subject.markers.iter().zip(&clean) {
            if m.occluded {
                occluded += 1;
                continue;
            }
            let want = stage_to_vicon_mm(*p);
            for (got, want) in m.xyz.iter().zip(want) {
                let r = got - want;
                if r.abs() <= 5.0 * sigma {
                    within += 1;
                    sum_sq += r * r;
                } else {
                    outside += 1;
                }
            }
        }
    }
    let n = (within + outside) as f64;
    assert!(outside as f64 / n < 0.005, "{outside} of {n} coordinates beyond 5σ");
    let rms = (sum_sq / within as f64).sqrt();
    assert!((rms - sigma).abs() < 0.1 * sigma, "rms residual {rms} mm vs σ {sigma} mm");
    let occ = occluded as f64 / (n / 3.0 + occluded as f64);
    assert!((occ - sim_cfg.occlusion_prob).abs() < 0.005, "occluded share {occ}");

    // The headset stream and the headset segment agree where their times coincide
    // (120 Hz frame 4m and 90 Hz sample 3m are both at m/30 s).
    let samples = reader.headset_samples().unwrap();
    assert_eq!(samples.len() as f64, (SECONDS * sim_cfg.headset_rate_hz).floor());
    for m in (0..samples.len() / 3).step_by(97) {
        let f = frames.iter().find(|f| f.frame_number as usize - 1 == 4 * m).unwrap();
        let seg = &f.subjects[0].segments[0];
        let s = &samples[3 * m];
        let p = stage_to_vicon_mm(s.position.map(f64::from));
        for (a, b) in seg.translation.iter().zip(p) {
            assert!((a - b).abs() < 0.01, "segment {seg:?} vs sample {s:?}");
        }
        let q = stage_to_vicon_rotation(s.orientation_xyzw.map(f64::from));
        let dot: f64 = (0..4).map(|k| q[k] * seg.rotation_xyzw[k]).sum();
        assert!(dot.abs() > 1.0 - 1e-6);
    }

    // Penetration into the furniture, by the scene's signed distance, stays bounded.
    let mut worst: f64 = 0.0;
    for k in (0..frames.len()).step_by(20) {
        let t = k as f64 / sim_cfg.marker_rate_hz;
        worst = worst.max(reference.penetration_at(t, 8, &mut ws).unwrap());
    }
    assert!(worst <= MAX_PENETRATION_M, "penetration {worst} m");

    // Locomotion ends at the walk's goal; a reach brings the named hand towards its target.
    let model = reference.model();
    let rest_pelvis = model.rest_joints()[0];
    let joints_at = |t: f64, ws: &mut lingo_body::SkinWorkspace| {
        let (pose, trans) = reference.pose_at(t, ws);
        model
            .pose_joints_into(&lingo_body::BodyParams { betas: &[], pose: &pose, trans }, ws)
            .unwrap();
        (ws.joints().to_vec(), trans)
    };
    let (mut walks, mut reaches) = (0, 0);
    for (i, &(start, end)) in plan.iter().zip(&reference.schedule()) {
        let Some(goal) = i.goal else { continue };
        if i.motion_type.starts_with("walk") && goal[1] == 0.0 {
            let (_, trans) = joints_at(end - 1e-6, &mut ws);
            let pelvis = [trans[0] + rest_pelvis[0], trans[2] + rest_pelvis[2]];
            let d = ((pelvis[0] - goal[0]).powi(2) + (pelvis[1] - goal[2]).powi(2)).sqrt();
            assert!(d < 0.05, "{}: pelvis {pelvis:?} ends {d} m from {goal:?}", i.text);
            walks += 1;
        }
        let wrist = if i.text.contains("left hand") {
            20
        } else if i.text.contains("right hand") {
            21
        } else {
            continue;
        };
        let dist =
            |j: &[[f64; 3]]| (0..3).map(|k| (j[wrist][k] - goal[k]).powi(2)).sum::<f64>().sqrt();
        // From the grasp on, the object is in the named hand.
        if i.motion_type == "pick_up" {
            let held = reference.held_at(end - 1e-6);
            assert_eq!(held[wrist - 20], i.target_object, "{}", i.text);
            assert_eq!(reference.held_at(start + 1e-6)[wrist - 20], None, "{}", i.text);
        }
        let (j0, _) = joints_at(start + 1e-6, &mut ws);
        let (jm, _) = joints_at(0.5 * (start + end), &mut ws);
        if dist(&j0) > 0.15 {
            assert!(dist(&jm) < dist(&j0) - 0.05, "{}: {} -> {}", i.text, dist(&j0), dist(&jm));
            // Within the arm's span, the two-bone IK puts the wrist on the target at mid-step
            // (the reach weight is 1 there).
            let arm = |a: usize, b: usize| {
                let r = model.rest_joints();
                (0..3).map(|k| (r[b][k] - r[a][k]).powi(2)).sum::<f64>().sqrt()
            };
            let span = arm(wrist - 4, wrist - 2) + arm(wrist - 2, wrist);
            let to_shoulder =
                (0..3).map(|k| (jm[wrist - 4][k] - goal[k]).powi(2)).sum::<f64>().sqrt();
            if to_shoulder < span - 0.01 {
                assert!(
                    dist(&jm) < 0.01,
                    "{}: wrist {} m from a reachable target",
                    i.text,
                    dist(&jm)
                );
            }
            reaches += 1;
        }
    }
    assert!(walks >= 1, "the minute holds a walk to a goal");
    assert!(reaches >= 1, "the minute holds a reach (seed 7 picks up the phone)");
    let walk = std::path::Path::new(lingo_body::bvh::CMU_BVH_DIR).join("01_03.bvh");
    if lingo_testdata::existing(walk, lingo_testdata::ASSIMP_TESTMODELS).is_some() {
        assert!(reference.uses_captured_gait(), "the CMU walk cycle is installed but unused");
    }

    // The actor did more than stand: distinct instruction kinds and a moving pelvis.
    let kinds: BTreeSet<_> = plan.iter().map(|i| i.motion_type.clone()).collect();
    assert!(kinds.len() >= 3, "{kinds:?}");
}

#[test]
fn dropouts_leave_frame_gaps_and_noise_is_seeded() {
    let cfg = SimConfig {
        seed: 3,
        duration_s: 4.0,
        pace: false,
        dropout_prob: 0.05,
        noise_mm: 2.0,
        ..SimConfig::default()
    };
    let a = Arc::new(actor(cfg.clone()));
    let clock = HostClock::new();
    let run = |a: Arc<SimActor>| {
        let mut s = SimMarkerSource::new(a);
        s.connect(&clock).unwrap();
        let mut frames = Vec::new();
        while let Some(f) = s.next_frame(&clock).unwrap() {
            frames.push(f);
        }
        frames
    };
    let f1 = run(a.clone());
    let f2 = run(a);
    let total = (cfg.duration_s * cfg.marker_rate_hz) as usize;
    let dropped = total - f1.len();
    // Binomial(480, 0.05): mean 24, sd ≈ 4.8.
    assert!((5..=45).contains(&dropped), "{dropped} dropped");
    assert!(f1.windows(2).any(|w| w[1].frame_number > w[0].frame_number + 1));
    assert!(f1.windows(2).all(|w| w[1].frame_number > w[0].frame_number));
    let xyz = |f: &[lingo_schemas::ViconFrame]| {
        f.iter()
            .map(|f| f.subjects[0].markers.iter().map(|m| m.xyz).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    assert_eq!(xyz(&f1), xyz(&f2), "same seed, same stream");
    let long = |seed| actor(SimConfig { seed, duration_s: 30.0, ..SimConfig::default() });
    assert_ne!(long(3).instructions(), long(4).instructions(), "seeds give different plans");
}

/// Stated bound on penetration over many seeds, m (each seed: 60 s at 5 Hz, every 8th
/// vertex). Measured over seeds 1-40 (`LINGO_SIM_SEEDS=40`): seeds 1-29 stay under 5 cm;
/// getting onto the bed reaches 6.4 cm (seed 30). CI runs the first 16 seeds.
const MAX_PENETRATION_ANY_SEED_M: f64 = 0.07;

#[test]
fn penetration_stays_bounded_over_many_seeds() {
    let scene = lingo_scene::builtin::resolve("living_room").unwrap();
    // The measure: the scene's own signed distance, on the fully skinned mesh (evaluated where
    // it can be negative: inside a mesh or outside the bounds).
    let query = scene.query().unwrap();
    let bounds = query.bounds();
    let mut worst_all = (0.0f64, 0u64, 0.0f64, String::new());
    let seeds: u64 =
        std::env::var("LINGO_SIM_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(16);
    for seed in 1..=seeds {
        let a = SimActor::new(
            &scene,
            SimConfig { seed, duration_s: 60.0, pace: false, ..SimConfig::default() },
        )
        .unwrap();
        let mut ws = a.model().workspace();
        let mut t = 0.0;
        while t < 60.0 {
            let (pose, trans) = a.pose_at(t, &mut ws);
            a.model()
                .skin_into(&lingo_body::BodyParams { betas: &[], pose: &pose, trans }, &mut ws)
                .unwrap();
            for v in ws.vertices().iter().step_by(8) {
                let p = [v[0] as f32, v[1] as f32, v[2] as f32];
                if bounds.contains(p) && !query.inside_meshes(p) {
                    continue;
                }
                let d = -f64::from(query.signed_distance(p));
                if d > worst_all.0 {
                    let i = a.instruction_at(t).unwrap_or(0);
                    let text = a
                        .instructions()
                        .into_iter()
                        .find(|x| x.index == i)
                        .map_or(String::new(), |x| x.text);
                    worst_all = (d, seed, t, text);
                }
            }
            t += 0.2;
        }
    }
    let (d, seed, t, text) = &worst_all;
    eprintln!(
        "worst penetration over seeds 1-{seeds}: {d:.4} m (seed {seed}, t {t:.1} s, '{text}')"
    );
    assert!(*d <= MAX_PENETRATION_ANY_SEED_M, "{d} m at seed {seed}, t {t} s during '{text}'");
}

#[test]
fn without_the_cmu_clips_the_deepmimic_walk_drives_the_gait() {
    let Some(dir) = lingo_capture::sim::default_deepmimic_dir().filter(|d| d.is_dir()) else {
        lingo_testdata::missing(
            "the DeepMimic clips (LINGO_DEEPMIMIC_DIR, else ~/.cache/lingo/data/deepmimic)",
            lingo_testdata::FETCH_TEST_DATA,
        );
        return;
    };
    let cfg = |deepmimic_dir| SimConfig {
        seed: 2,
        duration_s: 10.0,
        pace: false,
        motion_dir: None,
        deepmimic_dir,
        ..SimConfig::default()
    };
    assert!(actor(cfg(Some(dir))).uses_captured_gait());
    assert!(!actor(cfg(None)).uses_captured_gait(), "no clips at all: the procedural gait");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_simulated_controller_advances_each_instruction_when_the_actor_starts_it() {
    let dir = tempfile::tempdir().unwrap();
    let seconds = 20.0;
    let cfg = DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        markers: "sim:living_room".into(),
        headset: "sim".into(),
        replay_speed: "max".into(),
        synthetic_seconds: Some(seconds),
        sim_seed: 5,
        auto_take: Some("auto".into()),
        exit_when_sources_end: true,
        sim_auto_advance: true,
        ..DaemonConfig::default()
    };
    let report = Daemon::start(cfg).await.unwrap().run(std::future::pending()).await.unwrap();
    let reader = TakeReader::open(&report.takes[0].dir).unwrap();
    assert_eq!(reader.manifest().marker_layout, lingo_body::MarkerLayout::builtin().name);
    let frames = reader.vicon_frames().unwrap();
    let advances: Vec<_> = reader
        .events()
        .unwrap()
        .into_iter()
        .filter_map(|e| match e.kind {
            EventKind::InstructionAdvanced(i) => Some((e.host_ns, i)),
            _ => None,
        })
        .collect();
    let reference =
        actor(SimConfig { seed: 5, duration_s: seconds, pace: false, ..SimConfig::default() });
    let schedule = reference.schedule();
    let plan = reference.instructions();
    let rate = reference.config().marker_rate_hz;
    // Every instruction that starts within the stream is advanced once, in order, at the
    // capture time of the first frame at or after its start.
    let due: Vec<usize> =
        (0..plan.len()).filter(|&k| schedule[k].0 <= (frames.len() - 1) as f64 / rate).collect();
    assert_eq!(advances.len(), due.len(), "{advances:?}");
    for (&k, (host_ns, instr)) in due.iter().zip(&advances) {
        assert_eq!(instr.index, plan[k].index);
        let f =
            frames.iter().find(|f| f.est_capture_ns == *host_ns).expect("a frame at the advance");
        let t = f64::from(f.frame_number - 1) / rate;
        assert!(
            t >= schedule[k].0 - 1e-9 && t < schedule[k].0 + 1.0 / rate + 1e-9,
            "{k}: {t} vs {:?}",
            schedule[k]
        );
    }
}
