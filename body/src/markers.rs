//! Marker layouts: each optical marker sits on a body vertex, pushed out along the vertex
//! normal by an offset (marker radius plus base). Positions follow the posed mesh.
//!
//! A layout names its markers' places either as vertices of one model (`"vertex": 9989`) or
//! as body landmarks (a joint plus a point in its rest frame, or a named landmark of
//! `assets/landmarks.json`); [`MarkerLayout::for_model`] projects landmarks onto whatever body
//! is fitted and refuses vertex layouts made for another model. See the crate README.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BodyError, Result};
use crate::mesh::{face_cross, normalize, vertex_faces};
use crate::model::BodyModel;

/// Where on the body a marker sits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Placement {
    /// A vertex of the layout's model (`"vertex": 9989`): only valid on that model.
    Vertex {
        /// Vertex index.
        vertex: u32,
    },
    /// A point `at` (metres) from a joint's rest position, in the joint's rest frame (the
    /// SMPL-X rest frames are the body's axes: +X left, +Y up, +Z forward), projected onto
    /// the surface of the body being fitted.
    Joint {
        /// SMPL-X joint name (`left_knee`).
        joint: String,
        /// Offset from the joint, metres.
        at: [f64; 3],
    },
    /// A named landmark of the body crate's table (`"landmark": "left_asis"`).
    Landmark {
        /// Landmark name (see `assets/landmarks.json`; `right_*` mirror `left_*`).
        landmark: String,
    },
}

/// One marker of a layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerSpec {
    /// Marker name as the capture system labels it (e.g. `LFHD`).
    pub name: String,
    /// Where it sits.
    #[serde(flatten)]
    pub placement: Placement,
    /// Distance from the skin to the marker centre along the vertex normal, metres.
    pub offset: f64,
}

impl MarkerSpec {
    /// A marker on a vertex.
    pub fn on_vertex(name: impl Into<String>, vertex: u32, offset: f64) -> MarkerSpec {
        MarkerSpec { name: name.into(), placement: Placement::Vertex { vertex }, offset }
    }

    /// The vertex, for a vertex marker.
    pub fn vertex(&self) -> Option<u32> {
        match self.placement {
            Placement::Vertex { vertex } => Some(vertex),
            _ => None,
        }
    }
}

/// A named set of markers on a body model (the JSON file format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerLayout {
    /// Layout name.
    pub name: String,
    /// Which model the vertex indices refer to: `builtin` (also when empty) or the model
    /// file's name (`SMPLX_NEUTRAL.npz`). Landmark markers fit any model.
    #[serde(default)]
    pub model: String,
    /// What the layout is (free text).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Markers in capture order.
    pub markers: Vec<MarkerSpec>,
}

/// The built-in layout JSON (43 Plug-in-Gait style markers of `ThomasFechten.csm`).
pub const BUILTIN_LAYOUT_JSON: &str = include_str!("../assets/builtin_markers.json");

static BUILTIN_LAYOUT: std::sync::OnceLock<MarkerLayout> = std::sync::OnceLock::new();

impl MarkerLayout {
    /// The built-in 43-marker layout for the built-in body.
    pub fn builtin() -> &'static MarkerLayout {
        BUILTIN_LAYOUT.get_or_init(|| match Self::from_json_str(BUILTIN_LAYOUT_JSON, "built-in") {
            Ok(l) => l,
            // the asset is checked by the crate's tests; an empty layout is the safe fallback
            Err(_) => MarkerLayout {
                name: "invalid built-in".into(),
                model: String::new(),
                description: String::new(),
                markers: vec![],
            },
        })
    }

    /// Parses a layout from JSON; `source_name` is used in errors.
    pub fn from_json_str(json: &str, source_name: &str) -> Result<Self> {
        let layout: MarkerLayout = serde_json::from_str(json).map_err(|e| BodyError::Layout {
            source_name: source_name.into(),
            reason: format!("not valid layout JSON: {e}"),
        })?;
        let mut seen = std::collections::HashSet::new();
        for m in &layout.markers {
            if !seen.insert(m.name.as_str()) {
                return Err(BodyError::Layout {
                    source_name: source_name.into(),
                    reason: format!("marker `{}` appears twice", m.name),
                });
            }
            if !m.offset.is_finite() {
                return Err(BodyError::Layout {
                    source_name: source_name.into(),
                    reason: format!("marker `{}` has a non-finite offset", m.name),
                });
            }
            if let Some(reason) = placement_problem(m) {
                return Err(BodyError::Layout { source_name: source_name.into(), reason });
            }
        }
        Ok(layout)
    }

    /// Loads a layout JSON file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| BodyError::Io {
            file: path.display().to_string(),
            what: "reading marker layout".into(),
            source,
        })?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// Serialises the layout as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Marker names in order.
    pub fn names(&self) -> Vec<&str> {
        self.markers.iter().map(|m| m.name.as_str()).collect()
    }

    /// Checks the layout against a model and precomputes each marker vertex's faces, so
    /// that positions on posed meshes are cheap.
    /// Landmark markers are projected onto `model` first ([`MarkerLayout::for_model`]).
    pub fn bind(&self, model: &BodyModel) -> Result<BoundMarkers> {
        let resolved = self.for_model(model)?;
        let nv = model.num_vertices();
        let vertices: Vec<u32> = resolved.markers.iter().filter_map(MarkerSpec::vertex).collect();
        let adj = vertex_faces(nv, model.faces());
        let faces: Vec<Vec<[u32; 3]>> = vertices
            .iter()
            .map(|&v| adj[v as usize].iter().map(|&f| model.faces()[f as usize]).collect())
            .collect();
        let mut support: Vec<u32> = faces.iter().flatten().flatten().copied().collect();
        support.extend(vertices.iter().copied());
        support.sort_unstable();
        support.dedup();
        // every index below is in `support` by construction, so the search always succeeds
        let local = |v: u32| support.binary_search(&v).unwrap_or(0) as u32;
        let local_faces =
            faces.iter().map(|fs| fs.iter().map(|f| f.map(local)).collect()).collect();
        let local_vertices = vertices.iter().map(|&v| local(v)).collect();
        Ok(BoundMarkers {
            num_vertices: nv,
            vertices,
            offsets: self.markers.iter().map(|m| m.offset).collect(),
            faces,
            support,
            local_vertices,
            local_faces,
        })
    }
}

/// What is wrong with a landmark marker's joint or landmark name, if anything.
fn placement_problem(m: &MarkerSpec) -> Option<String> {
    match &m.placement {
        Placement::Vertex { .. } => None,
        Placement::Joint { joint, at } => {
            if crate::landmarks::joint_index(joint).is_none() {
                Some(format!("marker `{}`: no joint called `{joint}`", m.name))
            } else if !at.iter().all(|v| v.is_finite()) {
                Some(format!("marker `{}`: `at` has a non-finite value", m.name))
            } else {
                None
            }
        }
        Placement::Landmark { landmark } => crate::landmarks::landmark(landmark)
            .is_none()
            .then(|| format!("marker `{}`: no landmark called `{landmark}`", m.name)),
    }
}

/// A layout bound to one model: marker vertices, offsets and their adjacent faces.
#[derive(Debug, Clone)]
pub struct BoundMarkers {
    num_vertices: usize,
    vertices: Vec<u32>,
    offsets: Vec<f64>,
    faces: Vec<Vec<[u32; 3]>>,
    support: Vec<u32>,
    local_vertices: Vec<u32>,
    local_faces: Vec<Vec<[u32; 3]>>,
}

fn place(
    vertices: &[[f64; 3]],
    marker_vertices: &[u32],
    offsets: &[f64],
    faces: &[Vec<[u32; 3]>],
    out: &mut Vec<[f64; 3]>,
) {
    out.clear();
    for ((&v, &off), faces) in marker_vertices.iter().zip(offsets).zip(faces) {
        let mut n = [0.0; 3];
        for f in faces {
            let c = face_cross(vertices, *f);
            for k in 0..3 {
                n[k] += c[k];
            }
        }
        let n = normalize(n);
        let p = vertices[v as usize];
        out.push([p[0] + off * n[0], p[1] + off * n[1], p[2] + off * n[2]]);
    }
}

impl BoundMarkers {
    /// The vertex index of each marker.
    pub fn vertices(&self) -> &[u32] {
        &self.vertices
    }

    /// Vertex indices needed to place the markers (each marker vertex and its one-ring).
    pub fn support_vertices(&self) -> &[u32] {
        &self.support
    }

    /// Marker positions on a posed mesh: vertex + offset x (area-weighted vertex normal of the
    /// posed mesh). `vertices` is the full posed mesh of the bound model.
    pub fn positions_into(&self, vertices: &[[f64; 3]], out: &mut Vec<[f64; 3]>) -> Result<()> {
        if vertices.len() != self.num_vertices {
            return Err(BodyError::Length {
                what: "posed mesh vertices",
                found: vertices.len(),
                expected: self.num_vertices.to_string(),
            });
        }
        place(vertices, &self.vertices, &self.offsets, &self.faces, out);
        Ok(())
    }

    /// Like [`BoundMarkers::positions_into`], into a new vector.
    pub fn positions(&self, vertices: &[[f64; 3]]) -> Result<Vec<[f64; 3]>> {
        let mut out = Vec::with_capacity(self.vertices.len());
        self.positions_into(vertices, &mut out)?;
        Ok(out)
    }

    /// Poses only the vertices the markers need and places the markers (the fast path for
    /// fitting): same result as skinning the full mesh and calling `positions_into`.
    pub fn pose_into(
        &self,
        model: &BodyModel,
        params: &crate::skinning::BodyParams<'_>,
        ws: &mut crate::skinning::SkinWorkspace,
        out: &mut Vec<[f64; 3]>,
    ) -> Result<()> {
        if model.num_vertices() != self.num_vertices {
            return Err(BodyError::Length {
                what: "model vertices",
                found: model.num_vertices(),
                expected: format!("{} (the model this layout was bound to)", self.num_vertices),
            });
        }
        let mut scratch = std::mem::take(&mut ws.subset);
        let r = model.skin_vertices_into(params, ws, &self.support, &mut scratch);
        if r.is_ok() {
            place(&scratch, &self.local_vertices, &self.offsets, &self.local_faces, out);
        }
        ws.subset = scratch;
        r
    }
}
