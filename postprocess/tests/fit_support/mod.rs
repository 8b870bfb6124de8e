//! Shared pieces of the fitting tests: a seeded noise source, synthetic markers from a
//! retargeted CMU clip, and a small CSM reader (postprocess must not depend on capture).

#![allow(dead_code)]

use std::path::Path;

use lingo_body::{BodyModel, BodyParams, MarkerLayout};

/// SplitMix64 with a Box–Muller normal, so test data are the same on every run.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Ground truth of a synthetic take: per frame the clean markers, the observed (noisy,
/// occluded) markers and the posed joints.
pub struct Synthetic {
    pub clean: Vec<Vec<[f64; 3]>>,
    pub observed: Vec<Vec<Option<[f64; 3]>>>,
    pub joints: Vec<Vec<[f64; 3]>>,
}

/// Markers of `layout` on `model` playing the poses of `clip` with `betas`, with Gaussian
/// noise of `noise_m` per coordinate and each marker hidden with probability `occlusion`.
pub fn synthesize(
    model: &BodyModel,
    layout: &MarkerLayout,
    betas: &[f64],
    clip: &lingo_body::clip::MotionClip,
    noise_m: f64,
    occlusion: f64,
    seed: u64,
) -> Synthetic {
    let bound = layout.bind(model).expect("layout binds");
    let mut ws = model.workspace();
    let mut rng = Rng(seed);
    let mut out = Synthetic { clean: vec![], observed: vec![], joints: vec![] };
    let mut m = Vec::new();
    for f in 0..clip.len() {
        let params = BodyParams { betas, pose: &clip.poses[f], trans: clip.trans[f] };
        bound.pose_into(model, &params, &mut ws, &mut m).expect("pose markers");
        out.joints.push(ws.joints().to_vec());
        out.observed.push(
            m.iter()
                .map(|p| {
                    let noisy = p.map(|c| c + noise_m * rng.normal());
                    (rng.unit() >= occlusion).then_some(noisy)
                })
                .collect(),
        );
        out.clean.push(m.clone());
    }
    out
}

/// A CSM file's marker names and frames, converted from VICON (Z up, mm) to the canonical
/// world (Y up, metres): (x, y, z) -> (x, z, -y) / 1000.
pub struct Csm {
    pub names: Vec<String>,
    pub rate_hz: f64,
    pub frames: Vec<Vec<Option<[f64; 3]>>>,
}

/// Reads a CSM file (header `$Rate`, `$Order` names, `$Points` rows; `DROPOUT` as one token
/// or three).
pub fn read_csm(path: &Path) -> Result<Csm, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut names = Vec::new();
    let mut rate = 0.0;
    let mut section = "";
    let mut frames = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        if let Some(rest) = line.strip_prefix('$') {
            let mut it = rest.split_whitespace();
            section = match it.next().unwrap_or("") {
                "Rate" => {
                    rate = it
                        .next()
                        .and_then(|v| v.parse().ok())
                        .ok_or(format!("line {}: bad $Rate", ln + 1))?;
                    ""
                }
                "Order" => {
                    names.extend(it.map(str::to_string));
                    "order"
                }
                "Points" => "points",
                _ => "",
            };
            continue;
        }
        match section {
            "order" => names.extend(line.split_whitespace().map(str::to_string)),
            "points" => {
                let toks: Vec<&str> = line.split_whitespace().skip(1).collect();
                let mut row = Vec::with_capacity(names.len());
                let mut i = 0;
                while i < toks.len() {
                    if toks[i] == "DROPOUT" {
                        let triple = toks.get(i + 1) == Some(&"DROPOUT")
                            && toks.get(i + 2) == Some(&"DROPOUT");
                        i += if triple { 3 } else { 1 };
                        row.push(None);
                        continue;
                    }
                    let v: Option<Vec<f64>> = toks
                        .get(i..i + 3)
                        .map(|t| t.iter().filter_map(|s| s.parse().ok()).collect());
                    let v = v
                        .filter(|v| v.len() == 3)
                        .ok_or(format!("line {}: bad coordinates", ln + 1))?;
                    row.push(Some([v[0] / 1000.0, v[2] / 1000.0, -v[1] / 1000.0]));
                    i += 3;
                }
                if row.len() != names.len() {
                    return Err(format!(
                        "line {}: {} markers, expected {}",
                        ln + 1,
                        row.len(),
                        names.len()
                    ));
                }
                frames.push(row);
            }
            _ => {}
        }
    }
    Ok(Csm { names, rate_hz: rate, frames })
}

/// Root mean square of a list of values.
pub fn rms(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() }
}

/// Standard deviation over the take of marker `i`'s distance to its nearest marker at frame 0.
pub fn neighbour_spread(frames: &[Vec<Option<[f64; 3]>>], i: usize) -> f64 {
    let d = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let Some(p0) = frames[0][i] else { return 0.0 };
    let Some(j) = (0..frames[0].len())
        .filter(|&j| j != i)
        .filter_map(|j| frames[0][j].map(|q| (j, d(p0, q))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(j, _)| j)
    else {
        return 0.0;
    };
    let ds: Vec<f64> = frames.iter().filter_map(|f| Some(d(f[i]?, f[j]?))).collect();
    let mean = ds.iter().sum::<f64>() / ds.len() as f64;
    (ds.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / ds.len() as f64).sqrt()
}
