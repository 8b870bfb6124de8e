//! Issue 18 item 5: label-swap repair only where the evidence is strong. Markers of the
//! built-in layout are skinned on the built-in body (`BoundMarkers::pose_into`, the same as
//! skinning the full mesh) playing fast motions with known labels: an analytic bat swing at
//! 240 Hz (no data needed), and DeepMimic's kick and jump and CMU's forward jumps (01_01) and
//! 01_03, played three times faster than recorded (the short DeepMimic clips four times, to
//! and fro). Clean-up must make no swap repair on
//! them (under either label trust), none on the real Vicon capture ThomasFechten.csm, and it
//! must find and undo every swap planted on the same motions: near and far pairs, 1 to 60
//! frames long, the cleaned frames then equal to those of the take without the swaps.

mod fit_support;

use std::path::Path;

use fit_support::Rng;
use lingo_body::bvh::{Bvh, CMU_BVH_DIR};
use lingo_body::clip::MotionClip;
use lingo_body::deepmimic::DeepMimicClip;
use lingo_body::{BodyModel, BodyParams, MarkerLayout, POSE_LEN, retarget};
use lingo_postprocess::cleanup::{CleanupConfig, CleanupStats, FLAG_SWAP, LabelTrust, clean};
use lingo_postprocess::fit::MarkerObs;

const TRUSTS: [LabelTrust; 2] = [LabelTrust::System, LabelTrust::Unverified];

/// A take's markers with known labels.
struct Take {
    name: String,
    rate_hz: f64,
    names: Vec<String>,
    /// Noiseless positions, to tell which markers are rigid neighbours in truth.
    truth: Vec<Vec<[f64; 3]>>,
    /// As observed: 1 mm noise, 2% of samples occluded.
    frames: Vec<MarkerObs>,
}

/// The built-in layout's markers on the built-in body playing `clip` at `speed` times its
/// speed, sampled at `rate_hz`, `plays` times (forwards, backwards, forwards, ...: a short
/// clip makes a longer take without a jump).
fn skinned(
    name: &str,
    clip: &MotionClip,
    speed: f64,
    rate_hz: f64,
    plays: usize,
    seed: u64,
) -> Take {
    let model = BodyModel::builtin();
    let layout = MarkerLayout::builtin();
    let bound = layout.bind(model).expect("layout binds");
    let betas = [0.5, -0.3, 0.2, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut ws = model.workspace();
    let mut rng = Rng(seed);
    let length = clip.duration_s();
    let n = (length * plays as f64 / speed * rate_hz).floor() as usize;
    let mut take = Take {
        name: format!("{name} ({speed}x, {rate_hz} Hz)"),
        rate_hz,
        names: layout.names().iter().map(|s| s.to_string()).collect(),
        truth: Vec::with_capacity(n),
        frames: Vec::with_capacity(n),
    };
    let mut m = Vec::new();
    for k in 0..n {
        let t = k as f64 * speed / rate_hz;
        let (play, into) = ((t / length) as usize, t % length);
        let (pose, trans) = clip.sample(if play % 2 == 0 { into } else { length - into });
        let params = BodyParams { betas: &betas, pose: &pose, trans };
        bound.pose_into(model, &params, &mut ws, &mut m).expect("pose markers");
        take.frames.push(
            m.iter()
                .map(|p| (rng.unit() >= 0.02).then(|| p.map(|c| c + 0.001 * rng.normal())))
                .collect(),
        );
        take.truth.push(m.clone());
    }
    take
}

/// A right-handed bat swing and back, twice a second, for 3 s at 240 fps: the pelvis and the
/// three spine joints turn about the vertical by up to 80 degrees in all (the hands, held
/// together in front, reach about 7 m/s), the shoulders and elbows swing with them.
fn swing_clip() -> MotionClip {
    let fps = 240.0;
    let mut poses = Vec::new();
    let mut trans = Vec::new();
    for k in 0..(3.0 * fps) as usize {
        let t = k as f64 / fps;
        let turn = 1.4 * (std::f64::consts::TAU * t / 0.5).sin();
        let lift = 0.3 * (std::f64::consts::TAU * t / 0.5).cos();
        let mut p = vec![0.0; POSE_LEN];
        let mut set = |joint: usize, aa: [f64; 3]| p[3 * joint..3 * joint + 3].copy_from_slice(&aa);
        set(0, [0.0, 0.2 * turn, 0.0]); // pelvis
        for spine in [3, 6, 9] {
            set(spine, [0.05, 0.27 * turn, 0.0]);
        }
        set(1, [-0.2, 0.0, 0.1]); // hips: an athletic stance
        set(2, [-0.2, 0.0, -0.1]);
        set(4, [0.35, 0.0, 0.0]); // knees
        set(5, [0.35, 0.0, 0.0]);
        set(16, [0.0, -1.3, -0.6 + lift]); // left shoulder: the arm forward and down
        set(17, [0.0, 1.3, 0.6 + lift]); // right shoulder
        set(18, [0.0, -0.4, 0.0]); // elbows a little bent
        set(19, [0.0, 0.4, 0.0]);
        set(20, [0.0, 0.0, 0.5 * lift]); // wrists cock and release
        set(21, [0.0, 0.0, 0.5 * lift]);
        poses.push(p);
        trans.push([0.0, 0.0, 0.0]);
    }
    MotionClip { name: "bat swing".into(), fps, poses, trans }
}

/// A DeepMimic clip retargeted to the built-in body, or `None` (skipped) without the data.
fn deepmimic(stem: &str) -> Option<MotionClip> {
    let dir =
        lingo_testdata::from_env("LINGO_DEEPMIMIC_DIR", None, lingo_testdata::FETCH_TEST_DATA)?;
    let dm = DeepMimicClip::load(dir.join(format!("humanoid3d_{stem}.txt"))).expect("deepmimic");
    let model = BodyModel::builtin();
    Some(retarget::retarget_named(&dm.named_motion(), model, &[0.0; 10]).expect("retarget"))
}

/// `seconds` of a CMU BVH clip retargeted to the built-in body, or `None` without the data.
fn cmu(file: &str, seconds: (f64, f64)) -> Option<MotionClip> {
    let path = lingo_testdata::existing(
        Path::new(CMU_BVH_DIR).join(file),
        lingo_testdata::ASSIMP_TESTMODELS,
    )?;
    let bvh = Bvh::load(&path).expect("bvh");
    let clip =
        retarget::retarget_bvh_shaped(&bvh, BodyModel::builtin(), &[0.0; 10]).expect("retarget");
    Some(clip.subclip(seconds.0, seconds.1))
}

/// The fast motions whose data are present: the swing always, the clips when installed.
fn fast_takes() -> Vec<Take> {
    let mut takes = vec![skinned("bat swing", &swing_clip(), 1.0, 240.0, 1, 1)];
    if let Some(c) = deepmimic("kick") {
        takes.push(skinned("deepmimic kick", &c, 3.0, 240.0, 4, 2));
    }
    if let Some(c) = deepmimic("jump") {
        takes.push(skinned("deepmimic jump", &c, 3.0, 120.0, 4, 3));
    }
    if let Some(c) = cmu("01_01.bvh", (0.0, 12.0)) {
        takes.push(skinned("cmu 01_01 forward jumps", &c, 3.0, 120.0, 1, 4));
    }
    if let Some(c) = cmu("01_03.bvh", (0.0, 12.0)) {
        takes.push(skinned("cmu 01_03", &c, 3.0, 240.0, 1, 5));
    }
    takes
}

fn cleaned(
    take: &Take,
    frames: &[MarkerObs],
    trust: LabelTrust,
) -> (Vec<MarkerObs>, Vec<Vec<u8>>, CleanupStats) {
    let mut out = frames.to_vec();
    let (flags, stats) =
        clean(&mut out, &take.names, take.rate_hz, trust, &CleanupConfig::default());
    (out, flags, stats)
}

fn reasons(stats: &CleanupStats) -> Vec<&str> {
    stats.swap_repairs.iter().take(10).map(|r| r.reason.as_str()).collect()
}

#[test]
fn fast_motions_with_known_labels_get_no_swap_repairs() {
    for take in fast_takes() {
        for trust in TRUSTS {
            let (_, flags, stats) = cleaned(&take, &take.frames, trust);
            let flagged = flags.iter().flatten().filter(|f| **f & FLAG_SWAP != 0).count();
            println!(
                "{} {trust:?}: {} frames, swaps {}, declined runs {}, unjudged markers {}",
                take.name,
                take.frames.len(),
                stats.swaps,
                stats.swap_runs_declined,
                stats.swap_unjudged_markers
            );
            assert_eq!(
                stats.swaps,
                0,
                "{} {trust:?}: false repairs {:?}",
                take.name,
                reasons(&stats)
            );
            assert_eq!(flagged, 0, "{}", take.name);
        }
    }
}

#[test]
fn the_real_thomas_fechten_capture_gets_no_swap_repairs() {
    let csm_path = "/usr/share/assimp/models/CSM/ThomasFechten.csm";
    if lingo_testdata::existing(csm_path, lingo_testdata::ASSIMP_TESTMODELS).is_none() {
        return;
    }
    let csm = fit_support::read_csm(Path::new(csm_path)).expect("read CSM");
    let take = Take {
        name: "ThomasFechten".into(),
        rate_hz: csm.rate_hz,
        names: csm.names,
        truth: vec![],
        frames: csm.frames,
    };
    let (_, _, stats) = cleaned(&take, &take.frames, LabelTrust::System);
    println!(
        "ThomasFechten: swaps {}, declined runs {}, unjudged markers {}",
        stats.swaps, stats.swap_runs_declined, stats.swap_unjudged_markers
    );
    assert_eq!(stats.swaps, 0, "false repairs {:?}", reasons(&stats));
}

/// A planted swap: markers `a` and `b` exchanged over frames `first..=last`.
#[derive(Debug, Clone, Copy)]
struct Planted {
    a: usize,
    b: usize,
    first: usize,
    last: usize,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median over the take of the true distance between two markers, and its robust spread.
fn pair_stats(truth: &[Vec<[f64; 3]>], a: usize, b: usize) -> (f64, f64) {
    let mut d: Vec<f64> = truth.iter().map(|f| dist(f[a], f[b])).collect();
    let med = median(&mut d);
    let mut dev: Vec<f64> = d.iter().map(|x| (x - med).abs()).collect();
    (med, 1.4826 * median(&mut dev))
}

/// The markers rigid with each marker in truth (distance spread under 5 mm over the take),
/// and the candidate pairs: near (8-20 cm apart) and far (over 50 cm).
struct Geometry {
    rigid: Vec<Vec<usize>>,
    near: Vec<(usize, usize)>,
    far: Vec<(usize, usize)>,
}

fn geometry(take: &Take) -> Geometry {
    let m = take.names.len();
    // (median distance, spread) of every pair, symmetric
    let stats: Vec<Vec<(f64, f64)>> = (0..m)
        .map(|a| (0..m).map(|b| pair_stats(&take.truth, a.min(b), a.max(b))).collect())
        .collect();
    let rigid: Vec<Vec<usize>> =
        (0..m).map(|a| (0..m).filter(|&n| n != a && stats[a][n].1 < 0.005).collect()).collect();
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for (a, row) in stats.iter().enumerate() {
        for (b, &(d, _)) in row.iter().enumerate().skip(a + 1) {
            if (0.08..0.2).contains(&d) {
                near.push((a, b));
            } else if d > 0.5 {
                far.push((a, b));
            }
        }
    }
    Geometry { rigid, near, far }
}

/// Whether exchanging `a` and `b` at frame `k` is visible in the rigid geometry: each has at
/// least two rigid neighbours in truth besides the other seen (not occluded) at `k`, and the
/// exchange moves its true distances to them by 3 cm or more (median). Two markers about the same distance from every
/// marker rigid with them (the two wrist markers seen from the hand) look the same exchanged,
/// to this test and to any test on distances.
fn visible(take: &Take, g: &Geometry, a: usize, b: usize, k: usize) -> bool {
    let t = &take.truth[k];
    let shows = |x: usize, y: usize| {
        let mut moved: Vec<f64> = g.rigid[x]
            .iter()
            .filter(|&&n| n != y && take.frames[k][n].is_some())
            .map(|&n| (dist(t[y], t[n]) - dist(t[x], t[n])).abs())
            .collect();
        moved.len() >= 2 && median(&mut moved) >= 0.03
    };
    shows(a, b) && shows(b, a) && !ambiguous(g, t, a, b)
}

/// Whether another exchange, of two markers rigid with `a` or `b`, would explain the frame as
/// well: in four markers at the corners of a rectangle (the head markers), exchanging one side
/// pair leaves the same distances as exchanging the opposite pair, and distances cannot tell
/// which labels were swapped.
fn ambiguous(g: &Geometry, t: &[[f64; 3]], a: usize, b: usize) -> bool {
    let swapped = |x: usize, pairs: &[(usize, usize)]| {
        pairs.iter().fold(x, |x, &(p, q)| {
            if x == p {
                q
            } else if x == q {
                p
            } else {
                x
            }
        })
    };
    let mut local: Vec<usize> = g.rigid[a].iter().chain(&g.rigid[b]).copied().collect();
    local.sort_unstable();
    local.dedup();
    let fits = |x: usize, pairs: &[(usize, usize)]| {
        let mut off: Vec<f64> = g.rigid[x]
            .iter()
            .map(|&n| {
                let seen = dist(t[swapped(x, pairs)], t[swapped(n, pairs)]);
                (seen - dist(t[x], t[n])).abs()
            })
            .collect();
        !off.is_empty() && median(&mut off) < 0.01
    };
    local.iter().enumerate().any(|(i, &c)| {
        local[i + 1..].iter().any(|&d| {
            let other = [(a, b), (c, d)];
            (c, d) != (a, b)
                && c != a
                && c != b
                && d != a
                && d != b
                && fits(c, &other)
                && fits(d, &other)
        })
    })
}

/// Plants up to 6 near and 6 far swaps, 1 to 60 frames long, 20 frames apart from any other
/// on the same markers or markers rigid with them (swaps in one cluster at once can explain
/// each other), with both markers seen at their first and last frame and the exchange
/// visible ([`visible`]) at every frame.
fn plant(take: &Take, rng: &mut Rng) -> (Vec<MarkerObs>, Vec<Planted>) {
    let g = geometry(take);
    let n = take.frames.len();
    let mut frames = take.frames.clone();
    let mut planted: Vec<Planted> = Vec::new();
    for (pairs, count) in [(&g.near, 6), (&g.far, 6)] {
        let mut tries = 0;
        let mut made = 0;
        while made < count && !pairs.is_empty() && tries < 5000 {
            tries += 1;
            let (a, b) = pairs[rng.next_u64() as usize % pairs.len()];
            let len = [1, 3, 10, 30, 60][rng.next_u64() as usize % 5];
            let first = 20 + rng.next_u64() as usize % (n - len - 40);
            let last = first + len - 1;
            let seen = |k: usize| frames[k][a].is_some() && frames[k][b].is_some();
            // 20 frames clear of any other swap of these markers or of markers rigid with them
            let near_ab =
                |m: usize| m == a || m == b || g.rigid[a].contains(&m) || g.rigid[b].contains(&m);
            let clash = planted.iter().any(|p| {
                (near_ab(p.a) || near_ab(p.b)) && p.first <= last + 20 && first <= p.last + 20
            });
            if clash
                || !seen(first)
                || !seen(last)
                || !(first..=last).all(|k| visible(take, &g, a, b, k))
            {
                continue;
            }
            for f in &mut frames[first..=last] {
                f.swap(a, b);
            }
            planted.push(Planted { a, b, first, last });
            made += 1;
        }
    }
    (frames, planted)
}

#[test]
fn planted_swaps_near_and_far_are_all_found_and_undone() {
    let mut rng = Rng(18);
    for take in fast_takes() {
        let (frames, planted) = plant(&take, &mut rng);
        assert!(planted.len() >= 8, "{}: only {} swaps planted", take.name, planted.len());
        let samples: usize = planted.iter().map(|p| 2 * (p.last - p.first + 1)).sum();
        for trust in TRUSTS {
            let (reference, _, _) = cleaned(&take, &take.frames, trust);
            let (out, flags, stats) = cleaned(&take, &frames, trust);
            println!(
                "{} {trust:?}: {} planted ({} samples), {} repaired ({} samples), {} declined",
                take.name,
                planted.len(),
                samples,
                stats.swap_repairs.len(),
                stats.swaps,
                stats.swap_runs_declined
            );
            for p in &planted {
                let found = stats.swap_repairs.iter().any(|r| {
                    r.markers == [p.a.min(p.b), p.a.max(p.b)]
                        && r.first_frame == p.first
                        && r.last_frame == p.last
                });
                assert!(
                    found,
                    "{} {trust:?}: planted {} <-> {} over {}-{} not undone exactly; repairs {:?}",
                    take.name,
                    take.names[p.a],
                    take.names[p.b],
                    p.first,
                    p.last,
                    reasons(&stats)
                );
                assert!(flags[p.first][p.a] & FLAG_SWAP != 0);
            }
            let extra: Vec<&str> = stats
                .swap_repairs
                .iter()
                .filter(|r| {
                    !planted.iter().any(|p| {
                        r.markers == [p.a.min(p.b), p.a.max(p.b)]
                            && r.first_frame == p.first
                            && r.last_frame == p.last
                    })
                })
                .map(|r| r.reason.as_str())
                .collect();
            assert!(
                extra.is_empty(),
                "{} {trust:?}: repairs of no planted swap {extra:?}",
                take.name
            );
            assert_eq!(stats.swaps, samples, "{}", take.name);
            assert!(
                out == reference,
                "{} {trust:?}: the cleaned frames differ from the take's without the swaps",
                take.name
            );
        }
    }
}
