//! Body landmarks and the shipped marker layouts: a landmark is a joint plus a point in that
//! joint's rest frame; [`MarkerLayout::for_model`] projects each landmark marker onto the
//! nearest rest-mesh vertex of the body being fitted (among the vertices its joint and the
//! joint's neighbours move), so one layout serves the built-in body and official SMPL-X files.

use std::sync::OnceLock;

use serde::Deserialize;

use crate::error::{BodyError, Result};
use crate::joints::JOINT_NAMES;
use crate::markers::{MarkerLayout, MarkerSpec, Placement};
use crate::model::{BodyModel, ModelSource};

/// One named landmark: a point `at` metres from `joint`'s rest position.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Landmark {
    /// Landmark name (`left_asis`, `c7`).
    pub name: String,
    /// SMPL-X joint name the point is given from.
    pub joint: String,
    /// Offset from the joint in its rest frame (+X left, +Y up, +Z forward), metres.
    pub at: [f64; 3],
}

#[derive(Deserialize)]
struct LandmarkFile {
    landmarks: Vec<Landmark>,
}

/// The landmark table JSON (left and midline landmarks; `right_*` are mirrored).
pub const LANDMARKS_JSON: &str = include_str!("../assets/landmarks.json");

/// The shipped layouts: name and JSON. `builtin` is the CSM-named vertex layout.
pub const SHIPPED_LAYOUTS: [(&str, &str); 3] = [
    ("plug-in-gait", include_str!("../assets/layouts/plug-in-gait.json")),
    ("mosh-53", include_str!("../assets/layouts/mosh-53.json")),
    ("qualisys-sports", include_str!("../assets/layouts/qualisys-sports.json")),
];

static LANDMARKS: OnceLock<Vec<Landmark>> = OnceLock::new();

/// Every landmark, `right_*` mirrors included (empty if the asset is broken: a test checks it).
pub fn landmarks() -> &'static [Landmark] {
    LANDMARKS.get_or_init(|| {
        let Ok(file) = serde_json::from_str::<LandmarkFile>(LANDMARKS_JSON) else {
            return Vec::new();
        };
        let mut all = file.landmarks.clone();
        for l in &file.landmarks {
            if let Some(rest) = l.name.strip_prefix("left_") {
                // a left landmark on a midline joint (the pelvis) keeps its joint
                let joint = l.joint.strip_prefix("left_").map(|j| format!("right_{j}"));
                all.push(Landmark {
                    name: format!("right_{rest}"),
                    joint: joint.unwrap_or_else(|| l.joint.clone()),
                    at: [-l.at[0], l.at[1], l.at[2]],
                });
            }
        }
        all
    })
}

/// The landmark called `name`.
pub fn landmark(name: &str) -> Option<&'static Landmark> {
    landmarks().iter().find(|l| l.name == name)
}

/// The name a vertex layout's `model` must carry to be used on `model`: `builtin` for the
/// built-in body (or a file holding the same mesh), else the model file's name.
pub fn model_key(model: &BodyModel) -> String {
    let builtin = BodyModel::builtin();
    let same_mesh = || {
        model.num_vertices() == builtin.num_vertices()
            && model.faces() == builtin.faces()
            && model.v_template() == builtin.v_template()
    };
    match model.source() {
        ModelSource::Builtin => "builtin".into(),
        _ if same_mesh() => "builtin".into(),
        ModelSource::File(p) => {
            p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        }
        ModelSource::Memory(n) => n.clone(),
    }
}

/// Each vertex's most-weighted joint.
fn dominant_joints(model: &BodyModel) -> Vec<usize> {
    let w = model.weights();
    (0..model.num_vertices())
        .map(|v| w.of(v).max_by(|a, b| a.1.total_cmp(&b.1)).map_or(usize::MAX, |(j, _)| j))
        .collect()
}

/// The joint, its parent and its children: the part of the body a landmark may land on.
fn joint_region(model: &BodyModel, joint: usize) -> Vec<usize> {
    let parents = model.parents();
    let mut region = vec![joint];
    region.extend(parents[joint]);
    region.extend((0..parents.len()).filter(|&c| parents[c] == Some(joint)));
    region
}

/// The rest-mesh vertex nearest to `joint + at` among those its region moves (all vertices
/// when the region has none).
fn project(model: &BodyModel, dominant: &[usize], joint: usize, at: [f64; 3]) -> u32 {
    let j = model.rest_joints()[joint];
    let p = [j[0] + at[0], j[1] + at[1], j[2] + at[2]];
    let region = joint_region(model, joint);
    let d2 = |v: &[f64; 3]| (0..3).map(|k| (v[k] - p[k]).powi(2)).sum::<f64>();
    let nearest = |only_region: bool| {
        model
            .v_template()
            .iter()
            .enumerate()
            .filter(|(v, _)| !only_region || region.contains(&dominant[*v]))
            // ties (mirror pairs on the midline) go by position, not index, so that the
            // choice does not depend on the mesh's vertex order
            .min_by(|a, b| {
                d2(a.1).total_cmp(&d2(b.1)).then_with(|| {
                    (0..3)
                        .map(|k| a.1[k].total_cmp(&b.1[k]))
                        .find(|o| o.is_ne())
                        .unwrap_or(std::cmp::Ordering::Equal)
                })
            })
            .map(|(v, _)| v as u32)
    };
    nearest(true).or_else(|| nearest(false)).unwrap_or(0)
}

impl MarkerLayout {
    /// The shipped layout called `name` (`builtin` or its full name, `plug-in-gait`,
    /// `mosh-53`, `qualisys-sports`), case-insensitive.
    pub fn named(name: &str) -> Option<MarkerLayout> {
        let builtin = Self::builtin();
        if name.eq_ignore_ascii_case("builtin") || name == builtin.name {
            return Some(builtin.clone());
        }
        SHIPPED_LAYOUTS
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .and_then(|(n, json)| Self::from_json_str(json, n).ok())
    }

    /// The layout a command-line argument names: a layout JSON file, else a shipped name.
    pub fn from_arg(arg: &str) -> Result<MarkerLayout> {
        let path = std::path::Path::new(arg);
        if path.is_file() {
            return Self::load(path);
        }
        Self::named(arg).ok_or_else(|| BodyError::Layout {
            source_name: arg.to_string(),
            reason: format!(
                "no such file, and not a shipped layout ({})",
                Self::shipped_names().join(", ")
            ),
        })
    }

    /// Names accepted by [`MarkerLayout::named`].
    pub fn shipped_names() -> Vec<&'static str> {
        let mut names = vec!["builtin"];
        names.extend(SHIPPED_LAYOUTS.iter().map(|(n, _)| *n));
        names
    }

    /// Whether every marker is a landmark (the layout fits any body model).
    pub fn is_landmark_based(&self) -> bool {
        self.markers.iter().all(|m| m.vertex().is_none())
    }

    /// This layout as vertices of `model`: landmark markers projected onto its rest mesh,
    /// vertex markers kept. A vertex marker refers to the layout's `model` (`builtin` when
    /// empty); on any other model it is refused with a message naming both.
    pub fn for_model(&self, model: &BodyModel) -> Result<MarkerLayout> {
        let err = |reason: String| BodyError::Layout { source_name: self.name.clone(), reason };
        let key = model_key(model);
        let made_for = if self.model.is_empty() { "builtin" } else { self.model.as_str() };
        let nv = model.num_vertices();
        let mut dominant: Option<Vec<usize>> = None;
        let mut markers = Vec::with_capacity(self.markers.len());
        for m in &self.markers {
            let vertex = match &m.placement {
                Placement::Vertex { vertex } => {
                    if made_for != key {
                        return Err(err(format!(
                            "marker `{}` is vertex {vertex} of model '{made_for}', but the body \
                             being fitted is '{key}': use a landmark-based layout (e.g. \
                             plug-in-gait) or a layout made for '{key}'",
                            m.name
                        )));
                    }
                    if *vertex as usize >= nv {
                        return Err(err(format!(
                            "marker `{}` refers to vertex {vertex}, but the model has {nv} \
                             vertices",
                            m.name
                        )));
                    }
                    *vertex
                }
                Placement::Joint { joint, at } => {
                    let j = joint_index(joint).ok_or_else(|| {
                        err(format!("marker `{}`: no joint called `{joint}`", m.name))
                    })?;
                    project(model, dominant.get_or_insert_with(|| dominant_joints(model)), j, *at)
                }
                Placement::Landmark { landmark: name } => {
                    let l = landmark(name).ok_or_else(|| {
                        err(format!("marker `{}`: no landmark called `{name}`", m.name))
                    })?;
                    let j = joint_index(&l.joint).ok_or_else(|| {
                        err(format!("landmark `{name}`: no joint called `{}`", l.joint))
                    })?;
                    project(model, dominant.get_or_insert_with(|| dominant_joints(model)), j, l.at)
                }
            };
            markers.push(MarkerSpec::on_vertex(m.name.clone(), vertex, m.offset));
        }
        Ok(MarkerLayout {
            name: self.name.clone(),
            model: key,
            description: self.description.clone(),
            markers,
        })
    }
}

/// Index of the SMPL-X joint called `name`.
pub fn joint_index(name: &str) -> Option<usize> {
    JOINT_NAMES.iter().position(|n| *n == name)
}
