//! The distribution metrics on cases whose answer is known: FID of a set against itself is 0,
//! against a disjoint half of the same distribution small, and for two Gaussians with
//! diagonal covariances the closed form; precision and recall of a set against itself are 1
//! and against a far set 0; texts equal to their motions rank first.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use lingo_eval::distribution::{diversity, fid, multimodality, precision_recall, r_precision};
use lingo_planner::rng::SplitMix64;

/// `n` samples of a Gaussian with per-dimension means and standard deviations.
fn gaussian(n: usize, mean: &[f64], sd: &[f64], seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    (0..n).map(|_| mean.iter().zip(sd).map(|(m, s)| m + s * rng.normal()).collect()).collect()
}

#[test]
fn fid_is_zero_on_itself_small_on_a_disjoint_half_and_closed_form_on_gaussians() {
    let x = gaussian(4000, &[0.0; 8], &[1.0; 8], 1);
    assert!(fid(&x, &x).unwrap() < 1e-8, "{}", fid(&x, &x).unwrap());
    let (a, b) = x.split_at(2000);
    let halves = fid(a, b).unwrap();
    // two Gaussians of diagonal covariance: |dmu|^2 + sum (sd_a - sd_b)^2
    let y = gaussian(
        4000,
        &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5],
        &[2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        2,
    );
    let want = 1.0 + 0.25 + 1.0;
    let got = fid(&x, &y).unwrap();
    println!("FID halves {halves:.4}, shifted {got:.4} (closed form {want})");
    assert!(halves < 0.05, "{halves}");
    assert!((got - want).abs() < 0.15 * want, "{got} vs {want}");
    assert!(fid(&x[..1], &x).is_err());
}

#[test]
fn precision_and_recall_are_one_on_itself_and_zero_far_away() {
    let x = gaussian(200, &[0.0; 4], &[1.0; 4], 3);
    assert_eq!(precision_recall(&x, &x, 3).unwrap(), (1.0, 1.0, 1.0));
    let far = gaussian(200, &[50.0; 4], &[1.0; 4], 4);
    assert_eq!(precision_recall(&x, &far, 3).unwrap(), (0.0, 0.0, 0.0));
    // a generated set that covers half of the real one: high precision, recall about half
    let real: Vec<Vec<f64>> = x.iter().cloned().chain(far.iter().cloned()).collect();
    let (p, r, _) = precision_recall(&real, &x, 3).unwrap();
    assert!(p > 0.95 && (r - 0.5).abs() < 0.05, "{p} {r}");
}

#[test]
fn texts_equal_to_their_motions_rank_first_and_diversity_scales() {
    let m = gaussian(64, &[0.0; 16], &[1.0; 16], 5);
    let r = r_precision(&m, &m, 32, 3, &mut SplitMix64(6)).unwrap();
    assert_eq!(r, vec![1.0, 1.0, 1.0]);
    // texts unrelated to the motions: top 1 near 1/32
    let t = gaussian(64, &[0.0; 16], &[1.0; 16], 7);
    let r = r_precision(&m, &t, 32, 3, &mut SplitMix64(8)).unwrap();
    assert!(r[0] < 0.2 && r[0] <= r[1] && r[1] <= r[2], "{r:?}");
    // diversity of N(0, s^2 I) in d dims is about s * sqrt(2d); doubling s doubles it
    let d1 =
        diversity(&gaussian(500, &[0.0; 16], &[1.0; 16], 9), 2000, &mut SplitMix64(1)).unwrap();
    let d2 =
        diversity(&gaussian(500, &[0.0; 16], &[2.0; 16], 9), 2000, &mut SplitMix64(1)).unwrap();
    assert!((d1 - (32f64).sqrt()).abs() < 0.3, "{d1}");
    assert!((d2 / d1 - 2.0).abs() < 1e-9, "{d1} {d2}");
    let groups =
        vec![gaussian(20, &[0.0; 4], &[0.1; 4], 10), gaussian(20, &[5.0; 4], &[0.1; 4], 11)];
    let mm = multimodality(&groups, 200, &mut SplitMix64(2)).unwrap();
    assert!(mm < 0.4, "within-text spread only: {mm}");
}
