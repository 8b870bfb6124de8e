//! Where a marker sits on the body: the vertex of the posed mesh that follows the marker best
//! over the sampled frames (a robust sum of squared distances, the marker held at its offset
//! along the posed normal), and the refinement that moves each placed marker to the point
//! the fitter's offset calibration put it. Places are written as joint points (`joint` +
//! `at`), so the layout serves any body model.

use lingo_body::joints::JOINT_NAMES;
use lingo_body::mesh::vertex_normals;
use lingo_body::{BodyParams, MarkerLayout, MarkerSpec, Placement};

use super::{Ctx, LayoutFitError, Progress, SampledFit};

/// A marker further than this from a candidate place in a frame costs no more than at this
/// distance (a mislabelled frame cannot pull the marker across the body).
const ROBUST_M: f64 = 0.05;

/// One posed mesh of a sampled frame: vertices and unit normals.
struct PosedMesh {
    /// Index into the sampled frames.
    sample: usize,
    vertices: Vec<[f64; 3]>,
    normals: Vec<[f64; 3]>,
}

/// Each vertex's most-weighted joint.
fn dominant_joints(body: &lingo_body::BodyModel) -> Vec<usize> {
    let w = body.weights();
    (0..body.num_vertices())
        .map(|v| w.of(v).max_by(|a, b| a.1.total_cmp(&b.1)).map_or(0, |(j, _)| j))
        .collect()
}

/// Rounds to 0.1 mm, so that the JSON reads well.
fn round_m(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

impl Ctx<'_> {
    /// The full mesh posed at each fitted sampled frame of `fit`.
    fn posed_meshes(&self, fit: &SampledFit) -> Result<Vec<PosedMesh>, LayoutFitError> {
        let mut ws = self.body.workspace();
        let mut out = Vec::new();
        for (sample, f) in fit.fits.iter().enumerate() {
            let Some(f) = f else { continue };
            let params = BodyParams { betas: &fit.betas, pose: &f.pose, trans: f.trans };
            self.body.skin_into(&params, &mut ws).map_err(|source| LayoutFitError::Body {
                take: self.take.into(),
                source: Box::new(source),
            })?;
            let vertices = ws.vertices().to_vec();
            let normals = vertex_normals(&vertices, self.body.faces());
            out.push(PosedMesh { sample, vertices, normals });
        }
        Ok(out)
    }

    /// The marker on vertex `v` of the rest mesh, as a joint point of `v`'s joint.
    fn joint_point(&self, dominant: &[usize], name: &str, v: usize, offset: f64) -> MarkerSpec {
        let j = dominant[v];
        let rest = self.body.rest_joints()[j];
        let p = self.body.v_template()[v];
        MarkerSpec {
            name: name.to_string(),
            placement: Placement::Joint {
                joint: JOINT_NAMES[j].to_string(),
                at: [0, 1, 2].map(|c| round_m(p[c] - rest[c])),
            },
            offset,
        }
    }

    /// The vertex that best follows take marker `i` over `meshes` at `offset` from the skin;
    /// `None` when no frame with a mesh sees it.
    fn best_vertex(&self, meshes: &[PosedMesh], i: usize, offset: f64) -> Option<usize> {
        let obs: Vec<(&PosedMesh, [f64; 3])> = meshes
            .iter()
            .filter_map(|m| self.frames[self.sampled[m.sample]][i].map(|o| (m, o)))
            .collect();
        if obs.is_empty() {
            return None;
        }
        let c2 = ROBUST_M * ROBUST_M;
        (0..self.body.num_vertices())
            .filter(|&v| meshes[0].normals[v] != [0.0; 3])
            .map(|v| {
                let cost: f64 = obs
                    .iter()
                    .map(|(m, o)| {
                        let (p, n) = (m.vertices[v], m.normals[v]);
                        let d2: f64 = (0..3).map(|c| (p[c] + offset * n[c] - o[c]).powi(2)).sum();
                        d2.min(c2)
                    })
                    .sum();
                (v, cost)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(v, _)| v)
    }

    /// Places each take marker of `idx` on the body posed by the coarse fit.
    pub(super) fn place_all(
        &mut self,
        coarse: &SampledFit,
        idx: &[usize],
        offset: f64,
    ) -> Result<Vec<(usize, MarkerSpec)>, LayoutFitError> {
        self.stage("placing the other markers", idx.len());
        let meshes = self.posed_meshes(coarse)?;
        let dominant = dominant_joints(self.body);
        let mut out = Vec::with_capacity(idx.len());
        for &i in idx {
            match self.best_vertex(&meshes, i, offset) {
                Some(v) => out.push((i, self.joint_point(&dominant, &self.names[i], v, offset))),
                None => self.warnings.push(format!(
                    "marker {} is not seen in any frame used; left out of the layout",
                    self.names[i]
                )),
            }
            (self.progress)(Progress::Step);
        }
        Ok(out)
    }

    /// One refinement round: fits `layout` (anchors and `placed`: offset calibration, then
    /// each sampled frame) and puts each placed marker on the vertex that follows it best on
    /// the body posed by that fit. Returns the largest move on the rest mesh, metres.
    pub(super) fn refine(
        &mut self,
        layout: &MarkerLayout,
        placed: &mut [(usize, MarkerSpec)],
        round: usize,
    ) -> Result<f64, LayoutFitError> {
        let idx = self.indices(layout);
        let stage = format!("refining, round {}/{}", round + 1, self.cfg.refine_rounds);
        let fit = self.fit_sampled(&stage, layout, &idx, true)?;
        let body_err =
            |source| LayoutFitError::Body { take: self.take.into(), source: Box::new(source) };
        let resolved = layout.for_model(self.body).map_err(body_err)?;
        let meshes = self.posed_meshes(&fit)?;
        let dominant = dominant_joints(self.body);
        let rest = self.body.v_template();
        let mut largest = 0.0f64;
        for (i, spec) in placed.iter_mut() {
            let j = idx.iter().position(|k| k == i).unwrap_or(0);
            let v = resolved.markers[j].vertex().unwrap_or(0) as usize;
            let Some(w) = self.best_vertex(&meshes, *i, spec.offset) else { continue };
            let step: f64 = (0..3).map(|c| (rest[w][c] - rest[v][c]).powi(2)).sum::<f64>().sqrt();
            largest = largest.max(step);
            *spec = self.joint_point(&dominant, &spec.name, w, spec.offset);
        }
        Ok(largest)
    }
}
