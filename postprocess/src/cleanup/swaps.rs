//! Label-swap repair on rigid evidence. Each marker's rigid neighbours (markers whose distance
//! to it the take shows to stay nearly constant, as on one body segment) are learnt from the
//! take; two markers are exchanged back over a run of frames only where their distances to
//! those neighbours clearly exchange: each is off its own distances as labelled and fits them
//! with the other's position. Fast motion alone never triggers a repair (a constant-velocity
//! guess is wrong for a bat swing or a kick); how much more evidence is needed depends on who
//! labelled the take ([`LabelTrust`]).

use std::collections::BTreeMap;

use serde::Serialize;

use super::{FLAG_SWAP, dist};
use crate::fit::MarkerObs;

type P = [f64; 3];

/// Who labelled a take's markers: it sets the evidence a swap repair needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelTrust {
    /// Labelled by the capture system's own processing (a VICON live take, a C3D or CSM file
    /// from Nexus, Qualisys, Cortex, ...): trusted unless the rigid evidence is strong and the
    /// exchange is undone inside the take ([`SwapConfig::system`]).
    System,
    /// Labels nothing vouches for (the simulated actor, unknown sources): repaired on rigid
    /// evidence that the constant-velocity prediction does not contradict
    /// ([`SwapConfig::unverified`]).
    Unverified,
}

impl LabelTrust {
    fn as_str(self) -> &'static str {
        match self {
            LabelTrust::System => "system-labelled",
            LabelTrust::Unverified => "unverified-labels",
        }
    }
}

/// The evidence a swap repair needs under one [`LabelTrust`]. A marker's *deviation* at a
/// frame is the median, over its rigid neighbours seen there (for a pair under test, other
/// than its partner), of how far its distance to each is from the usual one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SwapRule {
    /// A frame shows the exchange clearly when both markers deviate more than this as
    /// labelled, metres (each plus its slack: twice its median deviation over the take, so
    /// that a marker its neighbours hold loosely needs more)...
    pub off_m: f64,
    /// ...and at most this (plus its slack) with their positions exchanged, metres. Both
    /// deviating at most this as labelled means the labels are right at that frame (it ends
    /// a run).
    pub fit_m: f64,
    /// ...or at most this fraction of its deviation as labelled (a far exchange of a marker
    /// its neighbours hold loosely, such as a knee marker in a deep kick).
    pub fit_ratio: f64,
    /// Least share of a run's frames (from its first clear frame to its last, those where
    /// both markers can be judged) that must show the exchange clearly.
    pub min_share: f64,
    /// The exchange must be undone inside the take: frames where both labels fit come before
    /// and after the run ("exchange and exchange back").
    pub must_return: bool,
    /// Prediction test: at each end of the run inside the take, exchanging must not take the
    /// two markers further from their constant-velocity predictions than this in total,
    /// metres at 120 Hz (scaled like the spike threshold); `None`: no prediction test.
    pub prediction_m: Option<f64>,
}

/// Label-swap repair settings: how rigid neighbours are learnt, and the rule per trust.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SwapConfig {
    /// Two markers are rigid neighbours when the robust spread (1.4826 x the median absolute
    /// deviation) of their distance over the take is at most this, metres.
    pub rigid_spread_m: f64,
    /// Most rigid neighbours kept per marker (the least spread first).
    pub max_neighbours: usize,
    /// Fewest rigid neighbours seen at a frame for a marker to be judged there; a marker
    /// with fewer in the whole take is never repaired (counted in the stats).
    pub min_neighbours: usize,
    /// Frames, spread evenly over the take, from which the neighbour distances are learnt.
    pub learn_frames: usize,
    /// Most passes over the take: a swap next to another (a rigid neighbour's labels
    /// exchanged at the same frames) shows clearly only once that one is undone.
    pub passes: usize,
    /// Rule for takes labelled by the capture system ([`LabelTrust::System`]).
    pub system: SwapRule,
    /// Rule for takes whose labels nothing vouches for ([`LabelTrust::Unverified`]).
    pub unverified: SwapRule,
}

impl Default for SwapConfig {
    fn default() -> Self {
        SwapConfig {
            rigid_spread_m: 0.01,
            max_neighbours: 6,
            min_neighbours: 2,
            learn_frames: 2000,
            passes: 3,
            system: SwapRule {
                off_m: 0.02,
                fit_m: 0.01,
                fit_ratio: 0.05,
                min_share: 0.7,
                must_return: true,
                prediction_m: None,
            },
            unverified: SwapRule {
                off_m: 0.015,
                fit_m: 0.012,
                fit_ratio: 0.05,
                min_share: 0.5,
                must_return: false,
                prediction_m: Some(0.03),
            },
        }
    }
}

impl SwapConfig {
    /// The rule for a take labelled by `trust`.
    pub fn rule(&self, trust: LabelTrust) -> &SwapRule {
        match trust {
            LabelTrust::System => &self.system,
            LabelTrust::Unverified => &self.unverified,
        }
    }
}

/// One swap repaired, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwapRepair {
    /// The two markers (layout order).
    pub markers: [usize; 2],
    /// Their names.
    pub names: [String; 2],
    /// First source frame exchanged back.
    pub first_frame: usize,
    /// Last source frame exchanged back (inclusive).
    pub last_frame: usize,
    /// Frames of the run where both markers could be judged.
    pub judged_frames: usize,
    /// Frames of the run that showed the exchange clearly.
    pub clear_frames: usize,
    /// Mean over the clear frames of the smaller deviation of the two as labelled, metres.
    pub deviation_labelled_m: f64,
    /// Mean over the clear frames of the larger deviation with their positions exchanged,
    /// metres.
    pub deviation_exchanged_m: f64,
    /// The rule applied.
    pub trust: LabelTrust,
    /// The above in words.
    pub reason: String,
}

/// What the swap repair did.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct SwapOutcome {
    /// Marker samples exchanged (two per frame of each repair).
    pub samples: usize,
    pub repairs: Vec<SwapRepair>,
    /// Runs of clear frames the last pass did not repair (too small a share, not undone,
    /// contradicted by the prediction, or overlapping another repair of one of the markers).
    pub declined: usize,
    /// Markers with too few rigid neighbours to be judged at all.
    pub unjudged: usize,
}

/// Per marker, its rigid neighbours and their usual distances (metres).
type Neighbours = Vec<Vec<(usize, f64)>>;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Learns each marker's rigid neighbours from frames spread over the take; medians, so that
/// a minority of swapped or spiky frames does not move them.
fn learn_neighbours(frames: &[MarkerObs], cfg: &SwapConfig) -> Neighbours {
    let markers = frames[0].len();
    let step = (frames.len() / cfg.learn_frames.max(1)).max(1);
    let sample: Vec<&MarkerObs> = frames.iter().step_by(step).collect();
    let need = (sample.len() / 4).max(8);
    let mut found: Vec<Vec<(f64, usize, f64)>> = vec![Vec::new(); markers];
    let mut d = Vec::with_capacity(sample.len());
    let mut dev = Vec::with_capacity(sample.len());
    for a in 0..markers {
        for b in a + 1..markers {
            d.clear();
            d.extend(sample.iter().filter_map(|f| Some(dist(f[a]?, f[b]?))));
            if d.len() < need {
                continue;
            }
            let usual = median(&mut d);
            dev.clear();
            dev.extend(d.iter().map(|x| (x - usual).abs()));
            let spread = 1.4826 * median(&mut dev);
            if spread <= cfg.rigid_spread_m {
                found[a].push((spread, b, usual));
                found[b].push((spread, a, usual));
            }
        }
    }
    found
        .into_iter()
        .map(|mut c| {
            c.sort_by(|x, y| x.0.total_cmp(&y.0));
            c.into_iter().take(cfg.max_neighbours).map(|(_, n, usual)| (n, usual)).collect()
        })
        .collect()
}

/// Per marker, twice its median deviation as labelled over the frames the neighbours were
/// learnt from: a marker its neighbours hold loosely (a knee marker) needs more to be judged
/// off, and is allowed more to fit.
fn slack(frames: &[MarkerObs], nb: &Neighbours, cfg: &SwapConfig) -> Vec<f64> {
    let step = (frames.len() / cfg.learn_frames.max(1)).max(1);
    let mut buf = Vec::new();
    (0..nb.len())
        .map(|m| {
            let mut d: Vec<f64> = frames
                .iter()
                .step_by(step)
                .filter_map(|f| deviation(f, &nb[m], f[m]?, None, cfg.min_neighbours, &mut buf))
                .collect();
            if d.is_empty() { 0.0 } else { 2.0 * median(&mut d) }
        })
        .collect()
}

/// A marker's deviation at `at` in `frame` (see [`SwapRule`]), leaving out the neighbour
/// `skip` (the other marker of a pair under test: their distance is the same either way, so
/// it says nothing). `None` with fewer than `min` neighbours seen.
fn deviation(
    frame: &MarkerObs,
    neighbours: &[(usize, f64)],
    at: P,
    skip: Option<usize>,
    min: usize,
    buf: &mut Vec<f64>,
) -> Option<f64> {
    buf.clear();
    for &(n, usual) in neighbours.iter().filter(|(n, _)| Some(*n) != skip) {
        if let Some(p) = frame[n] {
            buf.push((dist(at, p) - usual).abs());
        }
    }
    (buf.len() >= min.max(1)).then(|| median(buf))
}

/// Two markers' deviations at a frame, each without the other as a neighbour: as labelled,
/// and with their positions exchanged.
#[derive(Debug, Clone, Copy)]
struct PairDev {
    labelled: [f64; 2],
    exchanged: [f64; 2],
    /// Each marker's allowance for how loosely its neighbours hold it: twice its median
    /// deviation over the take, added to both thresholds.
    slack: [f64; 2],
}

impl PairDev {
    /// The frame shows the exchange clearly.
    fn clear(&self, rule: &SwapRule) -> bool {
        (0..2).all(|i| {
            self.labelled[i] > rule.off_m + self.slack[i]
                && (self.exchanged[i] <= rule.fit_m + self.slack[i]
                    || self.exchanged[i] <= rule.fit_ratio * self.labelled[i])
        })
    }
    /// Both labels are right at the frame.
    fn fits(&self, fit_m: f64) -> bool {
        (0..2).all(|i| self.labelled[i] <= fit_m + self.slack[i])
    }
    /// The exchange explains the frame better than the labels, however weakly.
    fn leans(&self) -> bool {
        self.exchanged[0].max(self.exchanged[1]) < self.labelled[0].min(self.labelled[1])
    }
}

/// Reads pairs of markers in the frames as they are.
struct Judge<'a> {
    frames: &'a [MarkerObs],
    nb: &'a Neighbours,
    /// Per marker, its slack (see [`PairDev`]).
    slack: &'a [f64],
    min: usize,
}

impl Judge<'_> {
    /// The pair's deviations at frame `k`; `None` where either cannot be judged.
    fn pair(&self, k: usize, a: usize, b: usize) -> Option<PairDev> {
        let f = &self.frames[k];
        let (nb, min, buf) = (self.nb, self.min, &mut Vec::new());
        let (xa, xb) = (f[a]?, f[b]?);
        Some(PairDev {
            labelled: [
                deviation(f, &nb[a], xa, Some(b), min, buf)?,
                deviation(f, &nb[b], xb, Some(a), min, buf)?,
            ],
            exchanged: [
                deviation(f, &nb[a], xb, Some(b), min, buf)?,
                deviation(f, &nb[b], xa, Some(a), min, buf)?,
            ],
            slack: [self.slack[a], self.slack[b]],
        })
    }

    /// Both labels of the pair are right at frame `k`.
    fn fits(&self, k: usize, a: usize, b: usize, fit_m: f64) -> bool {
        self.pair(k, a, b).is_some_and(|d| d.fits(fit_m))
    }

    /// Every frame: the markers with a distance off, and among them the pairs whose
    /// exchange shows clearly (each marker in at most one pair per frame, the best first).
    fn clear_frames(&self, rule: &SwapRule) -> BTreeMap<(usize, usize), Vec<Clear>> {
        let markers = self.nb.len();
        let mut clear: BTreeMap<(usize, usize), Vec<Clear>> = BTreeMap::new();
        for (k, f) in self.frames.iter().enumerate() {
            // a marker is in a clear pair only if some distance to a neighbour is off
            let off: Vec<usize> = (0..markers)
                .filter(|&m| {
                    f[m].is_some_and(|x| {
                        self.nb[m].iter().any(|&(n, usual)| {
                            f[n].is_some_and(|p| {
                                (dist(x, p) - usual).abs() > rule.off_m + self.slack[m]
                            })
                        })
                    })
                })
                .collect();
            let mut pairs: Vec<(f64, usize, usize, f64)> = Vec::new();
            for (i, &a) in off.iter().enumerate() {
                for &b in &off[i + 1..] {
                    if let Some(d) = self.pair(k, a, b).filter(|d| d.clear(rule)) {
                        let labelled = d.labelled[0].min(d.labelled[1]);
                        pairs.push((d.exchanged[0].max(d.exchanged[1]), a, b, labelled));
                    }
                }
            }
            pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut taken = vec![false; markers];
            for (exchanged, a, b, labelled) in pairs {
                if !taken[a] && !taken[b] {
                    taken[a] = true;
                    taken[b] = true;
                    clear.entry((a, b)).or_default().push(Clear { frame: k, labelled, exchanged });
                }
            }
        }
        clear
    }

    /// The runs of every pair's clear frames: a run ends where both labels fit.
    fn runs(&self, clear: &BTreeMap<(usize, usize), Vec<Clear>>, fit_m: f64) -> Vec<Run> {
        let mut out = Vec::new();
        for (&(a, b), frames) in clear {
            let mut run: Vec<Clear> = Vec::new();
            for c in frames {
                let broken = run
                    .last()
                    .is_some_and(|p| (p.frame + 1..c.frame).any(|k| self.fits(k, a, b, fit_m)));
                if broken {
                    out.push(self.close_run(a, b, std::mem::take(&mut run)));
                }
                run.push(*c);
            }
            if !run.is_empty() {
                out.push(self.close_run(a, b, run));
            }
        }
        out
    }

    fn close_run(&self, a: usize, b: usize, clear: Vec<Clear>) -> Run {
        let (first, last) = (clear[0].frame, clear[clear.len() - 1].frame);
        let judged = (first..=last).filter(|&k| self.pair(k, a, b).is_some()).count();
        Run { a, b, clear, judged, first, last }
    }

    /// Widens `run` over the frames next to it that still lean towards the exchange: where
    /// two markers pass close, the first and last frames of a swap show it only weakly.
    fn widen(&self, run: &mut Run) {
        let leans = |k: usize| self.pair(k, run.a, run.b).is_some_and(|d| d.leans());
        while run.first > 0 && leans(run.first - 1) {
            run.first -= 1;
        }
        while run.last + 1 < self.frames.len() && leans(run.last + 1) {
            run.last += 1;
        }
    }
}

/// A frame where a pair's exchange shows clearly.
#[derive(Debug, Clone, Copy)]
struct Clear {
    frame: usize,
    labelled: f64,
    exchanged: f64,
}

/// A candidate repair: a pair's clear frames with no frame between them where both labels fit.
struct Run {
    a: usize,
    b: usize,
    clear: Vec<Clear>,
    judged: usize,
    /// First and last frame to exchange: the clear frames, widened by [`Judge::widen`].
    first: usize,
    last: usize,
}

/// Constant-velocity extrapolation of marker `m` to frame `k` from the two frames before it
/// (`back`: after it).
fn extrapolate(frames: &[MarkerObs], m: usize, k: usize, back: bool) -> Option<P> {
    let at = |i: usize| if back { k.checked_add(i) } else { k.checked_sub(i) };
    let p1 = frames.get(at(1)?)?[m]?;
    match at(2).and_then(|i| frames.get(i)).and_then(|f| f[m]) {
        Some(p2) => Some([2.0 * p1[0] - p2[0], 2.0 * p1[1] - p2[1], 2.0 * p1[2] - p2[2]]),
        None => Some(p1),
    }
}

/// Whether exchanging `a` and `b` at frame `k` takes them no further than `tol` in total from
/// their predictions (true when a prediction or a sample is missing).
fn prediction_allows(
    frames: &[MarkerObs],
    a: usize,
    b: usize,
    k: usize,
    back: bool,
    tol: f64,
) -> bool {
    let (Some(pa), Some(pb)) = (extrapolate(frames, a, k, back), extrapolate(frames, b, k, back))
    else {
        return true;
    };
    let (Some(xa), Some(xb)) = (frames[k][a], frames[k][b]) else { return true };
    let gain = dist(pa, xa) + dist(pb, xb) - dist(pa, xb) - dist(pb, xa);
    gain >= -tol
}

/// Why a run is not repaired under `rule`, or `None` when it is. Its clear frames must still
/// be clear in the frames as they are now (an earlier repair can explain them instead).
fn decline(judge: &Judge<'_>, run: &Run, rule: &SwapRule, tol: f64) -> Option<&'static str> {
    let (frames, a, b, first, last) = (judge.frames, run.a, run.b, run.first, run.last);
    if !run.clear.iter().all(|c| judge.pair(c.frame, a, b).is_some_and(|d| d.clear(rule))) {
        return Some("explained by another repair");
    }
    if (run.clear.len() as f64) < rule.min_share * run.judged.max(1) as f64 {
        return Some("too few clear frames");
    }
    if rule.must_return {
        let before = (0..first).rev().any(|k| judge.fits(k, a, b, rule.fit_m));
        let after = (last + 1..frames.len()).any(|k| judge.fits(k, a, b, rule.fit_m));
        if !(before && after) {
            return Some("not exchanged back inside the take");
        }
    }
    if rule.prediction_m.is_some() {
        let start_ok = first == 0 || prediction_allows(frames, a, b, first, false, tol);
        let end_ok = last + 1 >= frames.len() || prediction_allows(frames, a, b, last, true, tol);
        if !(start_ok && end_ok) {
            return Some("contradicted by the constant-velocity prediction");
        }
    }
    None
}

fn name_of(names: &[String], m: usize) -> String {
    names.get(m).cloned().unwrap_or_else(|| format!("#{m}"))
}

/// The record of a repaired run.
fn repair_of(run: &Run, names: &[String], trust: LabelTrust, rule: &SwapRule) -> SwapRepair {
    let n = run.clear.len() as f64;
    let labelled = run.clear.iter().map(|c| c.labelled).sum::<f64>() / n;
    let exchanged = run.clear.iter().map(|c| c.exchanged).sum::<f64>() / n;
    let names = [name_of(names, run.a), name_of(names, run.b)];
    let back = if rule.must_return { ", both fitting before and after" } else { "" };
    let reason = format!(
        "{} and {} exchanged back over source frames {}-{}: their distances to their rigid \
         neighbours exchange on {} of {} judged frames ({:.1} mm off as labelled, {:.1} mm \
         exchanged){back}; {} rule",
        names[0],
        names[1],
        run.first,
        run.last,
        run.clear.len(),
        run.judged,
        labelled * 1e3,
        exchanged * 1e3,
        trust.as_str()
    );
    SwapRepair {
        markers: [run.a, run.b],
        names,
        first_frame: run.first,
        last_frame: run.last,
        judged_frames: run.judged,
        clear_frames: run.clear.len(),
        deviation_labelled_m: labelled,
        deviation_exchanged_m: exchanged,
        trust,
        reason,
    }
}

/// What a pass over the take works with.
struct Pass<'a> {
    nb: &'a Neighbours,
    slack: &'a [f64],
    names: &'a [String],
    trust: LabelTrust,
    cfg: &'a SwapConfig,
    /// Prediction tolerance, metres, scaled to the frame rate.
    tol: f64,
}

impl Pass<'_> {
    /// One pass: the evidence of the frames as they are, then each run repaired or declined;
    /// `claimed` holds each marker's repaired frames, so that two repairs never overlap on one.
    fn run(
        &self,
        frames: &mut [MarkerObs],
        flags: &mut [Vec<u8>],
        claimed: &mut [Vec<(usize, usize)>],
        out: &mut SwapOutcome,
    ) -> usize {
        let rule = self.cfg.rule(self.trust);
        let min = self.cfg.min_neighbours;
        let mut runs = {
            let judge = Judge { frames, nb: self.nb, slack: self.slack, min };
            judge.runs(&judge.clear_frames(rule), rule.fit_m)
        };
        // the strongest first: where two exchanges explain the same frames (two diagonal
        // pairs of a rectangle of markers), the one repaired first leaves the other unclear
        runs.sort_by_key(|r| (std::cmp::Reverse(r.clear.len()), r.first, r.a, r.b));
        let mut repaired = 0;
        out.declined = 0;
        for mut run in runs {
            let judge = Judge { frames, nb: self.nb, slack: self.slack, min };
            judge.widen(&mut run);
            let (a, b, first, last) = (run.a, run.b, run.first, run.last);
            let overlaps =
                [a, b].iter().any(|&m| claimed[m].iter().any(|&(s, e)| s <= last && first <= e));
            if overlaps || decline(&judge, &run, rule, self.tol).is_some() {
                out.declined += 1;
                continue;
            }
            for k in first..=last {
                frames[k].swap(a, b);
                flags[k][a] |= FLAG_SWAP;
                flags[k][b] |= FLAG_SWAP;
            }
            claimed[a].push((first, last));
            claimed[b].push((first, last));
            out.samples += 2 * (last - first + 1);
            out.repairs.push(repair_of(&run, self.names, self.trust, rule));
            repaired += 1;
        }
        repaired
    }
}

/// Finds and undoes label swaps (see the module docs) in up to [`SwapConfig::passes`] passes;
/// `scale` is the frame interval relative to 120 Hz (at least 1), applied to the prediction
/// tolerance.
pub(super) fn fix_swaps(
    frames: &mut [MarkerObs],
    flags: &mut [Vec<u8>],
    names: &[String],
    trust: LabelTrust,
    cfg: &SwapConfig,
    scale: f64,
) -> SwapOutcome {
    let nb = learn_neighbours(frames, cfg);
    let mut out = SwapOutcome {
        unjudged: nb.iter().filter(|n| n.len() < cfg.min_neighbours.max(1)).count(),
        ..SwapOutcome::default()
    };
    let tol = cfg.rule(trust).prediction_m.unwrap_or(0.0) * scale;
    let slack = slack(frames, &nb, cfg);
    let pass = Pass { nb: &nb, slack: &slack, names, trust, cfg, tol };
    let mut claimed: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nb.len()];
    for _ in 0..cfg.passes.max(1) {
        if pass.run(frames, flags, &mut claimed, &mut out) == 0 {
            break;
        }
    }
    out.repairs.sort_by_key(|r| (r.first_frame, r.markers));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six markers of one rigid body turning and moving at 120 Hz.
    fn body(n: usize) -> Vec<MarkerObs> {
        let local = [
            [0.1, 0.0, 0.0],
            [-0.1, 0.05, 0.0],
            [0.0, 0.2, 0.05],
            [0.0, -0.1, -0.1],
            [0.12, 0.1, 0.1],
            [-0.05, -0.05, 0.15],
        ];
        (0..n)
            .map(|k| {
                let t = k as f64 / 120.0;
                let (s, c) = (2.0 * t).sin_cos();
                local
                    .iter()
                    .map(|p| Some([c * p[0] + s * p[2] + t, p[1] + 1.0, -s * p[0] + c * p[2]]))
                    .collect()
            })
            .collect()
    }

    fn repair(frames: &mut [MarkerObs], trust: LabelTrust) -> SwapOutcome {
        let mut flags = vec![vec![0u8; frames[0].len()]; frames.len()];
        fix_swaps(frames, &mut flags, &[], trust, &SwapConfig::default(), 1.0)
    }

    #[test]
    fn a_swap_that_runs_to_the_end_is_kept_on_system_labels_and_undone_on_unverified_ones() {
        let truth = body(300);
        let mut data = truth.clone();
        for f in &mut data[200..] {
            f.swap(1, 4);
        }
        let mut system = data.clone();
        let kept = repair(&mut system, LabelTrust::System);
        assert!(kept.repairs.is_empty() && kept.declined == 1, "{kept:?}");
        assert_eq!(system, data);
        let undone = repair(&mut data, LabelTrust::Unverified);
        assert_eq!(undone.repairs.len(), 1, "{undone:?}");
        let r = &undone.repairs[0];
        assert_eq!((r.markers, r.first_frame, r.last_frame), ([1, 4], 200, 299));
        assert!(r.reason.contains("#1 and #4") && r.reason.contains("200-299"), "{}", r.reason);
        assert_eq!(data, truth);
    }

    #[test]
    fn a_bounded_swap_is_undone_under_both_rules_and_a_clean_take_is_left_alone() {
        let truth = body(300);
        for trust in [LabelTrust::System, LabelTrust::Unverified] {
            let mut clean = truth.clone();
            assert_eq!(repair(&mut clean, trust), SwapOutcome::default());
            let mut data = truth.clone();
            for f in &mut data[100..130] {
                f.swap(0, 5);
            }
            let out = repair(&mut data, trust);
            assert_eq!(out.samples, 60, "{trust:?} {out:?}");
            assert_eq!(data, truth, "{trust:?}");
        }
    }
}
