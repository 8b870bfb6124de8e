//! Marker layouts: each optical marker sits on a body vertex, pushed out along the vertex
//! normal by an offset (marker radius plus base). Positions follow the posed mesh.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BodyError, Result};
use crate::mesh::{face_cross, normalize, vertex_faces};
use crate::model::BodyModel;

/// One marker of a layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerSpec {
    /// Marker name as the capture system labels it (e.g. `LFHD`).
    pub name: String,
    /// Index of the body vertex the marker sits on.
    pub vertex: u32,
    /// Distance from the skin to the marker centre along the vertex normal, metres.
    pub offset: f64,
}

/// A named set of markers on a body model (the JSON file format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerLayout {
    /// Layout name.
    pub name: String,
    /// Which model the vertex indices refer to (informative, e.g. `builtin`).
    #[serde(default)]
    pub model: String,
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
    pub fn bind(&self, model: &BodyModel) -> Result<BoundMarkers> {
        let nv = model.num_vertices();
        if let Some(m) = self.markers.iter().find(|m| m.vertex as usize >= nv) {
            return Err(BodyError::Layout {
                source_name: self.name.clone(),
                reason: format!(
                    "marker `{}` refers to vertex {}, but the model has {nv} vertices",
                    m.name, m.vertex
                ),
            });
        }
        let adj = vertex_faces(nv, model.faces());
        let faces: Vec<Vec<[u32; 3]>> = self
            .markers
            .iter()
            .map(|m| adj[m.vertex as usize].iter().map(|&f| model.faces()[f as usize]).collect())
            .collect();
        let mut support: Vec<u32> = faces.iter().flatten().flatten().copied().collect();
        support.extend(self.markers.iter().map(|m| m.vertex));
        support.sort_unstable();
        support.dedup();
        // every index below is in `support` by construction, so the search always succeeds
        let local = |v: u32| support.binary_search(&v).unwrap_or(0) as u32;
        let local_faces =
            faces.iter().map(|fs| fs.iter().map(|f| f.map(local)).collect()).collect();
        let local_vertices = self.markers.iter().map(|m| local(m.vertex)).collect();
        Ok(BoundMarkers {
            num_vertices: nv,
            vertices: self.markers.iter().map(|m| m.vertex).collect(),
            offsets: self.markers.iter().map(|m| m.offset).collect(),
            faces,
            support,
            local_vertices,
            local_faces,
        })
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
