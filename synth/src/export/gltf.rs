//! glTF export: one GLB with the scene, the objects the character moved and the skinned,
//! animated SMPL-X body, for viewers and DCC tools (Blender, three.js, the Khronos viewer).
//!
//! - Scene meshes that no track moves are written as `lingo_scene::glb` writes a static
//!   scene: world-frame vertices under identity nodes (grey; the scene keeps no colours).
//! - Each tracked object is a node named by its id, animated with translation and rotation
//!   channels; its meshes hang below it with vertices relative to the object's box centre
//!   `c`, so that the node's `(R, R c + t)` reproduces `p' = R p + t`.
//! - The body is one mesh (POSITION, NORMAL, JOINTS_0 as u8, WEIGHTS_0: each vertex's four
//!   largest weights renormalised to sum 1) in the bind pose of the motion's shape, one skin
//!   over 55 joint nodes (named as in [`JOINT_NAMES`], rest local translations from the
//!   shaped joints, inverse bind matrices `translate(-J)`), and per-joint LINEAR rotation
//!   channels plus a pelvis translation channel. glTF skinning is linear blend skinning
//!   without SMPL-X pose correctives: a model with correctives (the official SMPL-X files)
//!   deviates from [`BodyModel::skin`] by them; the built-in body has none.
//! - One animation, `motion`, holds every channel, keyed at `i / fps`. Same input, same bytes.

use std::path::Path;

use gltf_json as json;
use json::accessor::{ComponentType, Type};
use json::animation::Property;
use json::validation::Checked::Valid;
use lingo_body::joints::{JOINT_NAMES, NUM_JOINTS, POSE_LEN};
use lingo_body::model::SparseWeights;
use lingo_body::{BodyModel, BodyParams};
use lingo_scene::glb::{GlbBuilder, GlbError};
use lingo_scene::{Aabb, Scene, TriMesh};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::{ExportError, check_motion, shaped_joints, write_file};
use crate::motion::{ObjectTrack, SmplxMotion};

/// Base colour of the static scene meshes (linear RGBA).
const STATIC_RGBA: [f32; 4] = [0.7, 0.7, 0.7, 1.0];
/// Base colour of the moved objects.
const OBJECT_RGBA: [f32; 4] = [0.45, 0.6, 0.85, 1.0];
/// Base colour of the body.
const BODY_RGBA: [f32; 4] = [0.85, 0.55, 0.4, 1.0];
/// How far from 1 the norm of a track's quaternion may be (it is then renormalised).
const UNIT_TOLERANCE: f64 = 1e-3;

/// Writes the scene, the moved `objects` and the skinned body playing `motion` to `path` as
/// one GLB (see the module doc). Errors name the file and the object, frame or field at fault.
pub fn write_motion_glb(
    path: impl AsRef<Path>,
    scene: &Scene,
    body: &BodyModel,
    motion: &SmplxMotion,
    objects: &[ObjectTrack],
) -> Result<(), ExportError> {
    let path = path.as_ref();
    check_motion(motion, path)?;
    let moved = check_tracks(scene, motion, objects, path)?;
    let glb_err = |e: GlbError| ExportError::Glb { file: path.into(), source: Box::new(e) };
    let mut glb = GlbBuilder::new();
    let mut anim = Anim::new(&mut glb, motion, path)?;
    let mut roots = static_nodes(&mut glb, scene, &moved).map_err(glb_err)?;
    for (track, meshes) in &moved {
        roots.push(object_node(&mut glb, &mut anim, track, meshes).map_err(glb_err)?);
    }
    roots.extend(body_nodes(&mut glb, &mut anim, body, motion, path)?);
    anim.finish(&mut glb);
    let bytes = glb.finish(roots).map_err(glb_err)?;
    write_file(path, &bytes)
}

/// Each track with its scene meshes, after checking ids, lengths and values.
fn check_tracks<'s, 't>(
    scene: &'s Scene,
    motion: &SmplxMotion,
    objects: &'t [ObjectTrack],
    file: &Path,
) -> Result<Vec<(&'t ObjectTrack, Vec<&'s TriMesh>)>, ExportError> {
    let mut out = Vec::with_capacity(objects.len());
    for (i, track) in objects.iter().enumerate() {
        let err = |reason: String| ExportError::Object {
            file: file.into(),
            id: track.id.clone(),
            reason,
        };
        if objects[..i].iter().any(|o| o.id == track.id) {
            return Err(err("has two tracks".into()));
        }
        let meshes = scene
            .object_meshes(&track.id)
            .ok_or_else(|| err(format!("is no object of scene '{}'", scene.id)))?;
        if meshes.is_empty() {
            return Err(err(format!("has no meshes in scene '{}'", scene.id)));
        }
        if track.placement.len() != motion.len() {
            let n = track.placement.len();
            return Err(err(format!(
                "has {n} placements for the motion's {} frames",
                motion.len()
            )));
        }
        for (frame, (q, t)) in track.placement.iter().enumerate() {
            if unit_quaternion(*q).is_none() {
                return Err(err(format!(
                    "frame {frame}: rotation {q:?} is not a finite unit quaternion (x, y, z, w)"
                )));
            }
            if t.iter().any(|x| !x.is_finite()) {
                return Err(err(format!("frame {frame}: translation {t:?} is not finite")));
            }
        }
        out.push((track, meshes));
    }
    Ok(out)
}

/// The rotation of an `(x, y, z, w)` quaternion whose norm is within [`UNIT_TOLERANCE`] of 1.
fn unit_quaternion(q: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(q[3], q[0], q[1], q[2]);
    let norm = q.norm();
    (norm.is_finite() && (norm - 1.0).abs() <= UNIT_TOLERANCE)
        .then(|| UnitQuaternion::new_normalize(q))
}

/// The animation being built: one shared time input, one sampler per channel.
struct Anim {
    input: json::Index<json::Accessor>,
    samplers: Vec<json::animation::Sampler>,
    channels: Vec<json::animation::Channel>,
}

impl Anim {
    /// Declares the key times `i / fps` (f32, with min/max); they must stay strictly
    /// increasing in f32.
    fn new(glb: &mut GlbBuilder, motion: &SmplxMotion, file: &Path) -> Result<Self, ExportError> {
        let times: Vec<[f32; 1]> =
            (0..motion.len()).map(|i| [(i as f64 / motion.fps) as f32]).collect();
        if let Some(i) = times.windows(2).position(|w| w[1][0] <= w[0][0]) {
            return Err(ExportError::Motion {
                file: file.into(),
                field: "fps".into(),
                reason: format!(
                    "{} gives frames {i} and {} the same f32 key time",
                    motion.fps,
                    i + 1
                ),
            });
        }
        let first = times.first().map_or(0.0, |t| t[0]);
        let last = times.last().map_or(0.0, |t| t[0]);
        let view = glb.view(&times, None);
        let n = times.len() as u64;
        let minmax = Some((vec![first], vec![last]));
        let input = glb.accessor(view, n, ComponentType::F32, Type::Scalar, minmax);
        Ok(Self { input, samplers: Vec::new(), channels: Vec::new() })
    }

    /// A LINEAR channel driving `path` of `node` with one value per key time.
    fn channel<const N: usize>(
        &mut self,
        glb: &mut GlbBuilder,
        node: json::Index<json::Node>,
        path: Property,
        values: &[[f32; N]],
    ) {
        let type_ = if N == 4 { Type::Vec4 } else { Type::Vec3 };
        let view = glb.view(values, None);
        let output = glb.accessor(view, values.len() as u64, ComponentType::F32, type_, None);
        let sampler = json::Index::new(self.samplers.len() as u32);
        self.samplers.push(json::animation::Sampler {
            extensions: None,
            extras: Default::default(),
            input: self.input,
            interpolation: Valid(json::animation::Interpolation::Linear),
            output,
        });
        self.channels.push(json::animation::Channel {
            sampler,
            target: json::animation::Target {
                extensions: None,
                extras: Default::default(),
                node,
                path: Valid(path),
            },
            extensions: None,
            extras: Default::default(),
        });
    }

    fn finish(self, glb: &mut GlbBuilder) {
        glb.root.push(json::Animation {
            extensions: None,
            extras: Default::default(),
            channels: self.channels,
            name: Some("motion".into()),
            samplers: self.samplers,
        });
    }
}

/// Nodes of the scene meshes that no track moves, world-frame vertices, identity transforms.
fn static_nodes(
    glb: &mut GlbBuilder,
    scene: &Scene,
    moved: &[(&ObjectTrack, Vec<&TriMesh>)],
) -> Result<Vec<json::Index<json::Node>>, GlbError> {
    let is_moved = |m: &TriMesh| moved.iter().any(|(_, ms)| ms.iter().any(|x| x.name == m.name));
    let mut nodes = Vec::new();
    for mesh in scene.meshes.iter().filter(|m| !is_moved(m)) {
        let gl_mesh = glb.mesh(mesh, STATIC_RGBA)?;
        nodes.push(glb.root.push(json::Node {
            mesh: Some(gl_mesh),
            name: Some(mesh.name.clone()),
            ..Default::default()
        }));
    }
    Ok(nodes)
}

/// An object's animated node: its meshes as children, relative to the centre of their box.
fn object_node(
    glb: &mut GlbBuilder,
    anim: &mut Anim,
    track: &ObjectTrack,
    meshes: &[&TriMesh],
) -> Result<json::Index<json::Node>, GlbError> {
    let pivot = meshes.iter().fold(Aabb::EMPTY, |b, m| b.union(&m.aabb())).center();
    let mut children = Vec::with_capacity(meshes.len());
    for mesh in meshes {
        let vertices = mesh.vertices.iter().map(|v| [0, 1, 2].map(|k| v[k] - pivot[k])).collect();
        let local = TriMesh::new(mesh.name.clone(), vertices, mesh.triangles.clone());
        let gl_mesh = glb.mesh(&local, OBJECT_RGBA)?;
        children.push(glb.root.push(json::Node {
            mesh: Some(gl_mesh),
            name: Some(mesh.name.clone()),
            ..Default::default()
        }));
    }
    let c = Vector3::from(pivot.map(f64::from));
    let mut rotations: Vec<[f32; 4]> = Vec::with_capacity(track.placement.len());
    let mut translations: Vec<[f32; 3]> = Vec::with_capacity(track.placement.len());
    for (q, t) in &track.placement {
        // checked by `check_tracks`; identity keeps this total
        let r = unit_quaternion(*q).unwrap_or_else(UnitQuaternion::identity);
        let p = r * c + Vector3::from(*t);
        let xyzw = [r.i, r.j, r.k, r.w];
        rotations.push(continuous(xyzw, rotations.last()));
        translations.push([p.x as f32, p.y as f32, p.z as f32]);
    }
    let node = glb.root.push(json::Node {
        children: Some(children),
        name: Some(track.id.clone()),
        rotation: rotations.first().map(|r| json::scene::UnitQuaternion(*r)),
        translation: translations.first().copied(),
        ..Default::default()
    });
    anim.channel(glb, node, Property::Translation, &translations);
    anim.channel(glb, node, Property::Rotation, &rotations);
    Ok(node)
}

/// `q` (x, y, z, w) as f32, negated when that keeps it in the hemisphere of the previous key,
/// so that LINEAR interpolation takes the short way.
fn continuous(q: [f64; 4], prev: Option<&[f32; 4]>) -> [f32; 4] {
    let dot = prev.map_or(1.0, |p| (0..4).map(|k| f64::from(p[k]) * q[k]).sum::<f64>());
    let s = if dot < 0.0 { -1.0 } else { 1.0 };
    q.map(|x| (s * x) as f32)
}

/// The body: its skinned mesh node and the root of its joint hierarchy, both scene roots.
fn body_nodes(
    glb: &mut GlbBuilder,
    anim: &mut Anim,
    body: &BodyModel,
    motion: &SmplxMotion,
    file: &Path,
) -> Result<[json::Index<json::Node>; 2], ExportError> {
    let rest = shaped_joints(body, motion, file)?;
    let gl_mesh = body_mesh(glb, body, motion, file)?;
    let joints = joint_nodes(glb, body, &rest);
    let ibm: Vec<[f32; 16]> = rest.iter().map(|j| inverse_bind(*j)).collect();
    let ibm_view = glb.view(&ibm, None);
    let ibm_acc = glb.accessor(ibm_view, NUM_JOINTS as u64, ComponentType::F32, Type::Mat4, None);
    let skin = glb.root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm_acc),
        joints: joints.clone(),
        name: Some("body".into()),
        skeleton: Some(joints[0]),
    });
    let mesh_node = glb.root.push(json::Node {
        mesh: Some(gl_mesh),
        name: Some("body".into()),
        skin: Some(skin),
        ..Default::default()
    });
    animate_joints(glb, anim, &joints, &rest, motion);
    Ok([mesh_node, joints[0]])
}

/// The bind-pose mesh of the motion's shape with its four strongest joints per vertex.
fn body_mesh(
    glb: &mut GlbBuilder,
    body: &BodyModel,
    motion: &SmplxMotion,
    file: &Path,
) -> Result<json::Index<json::Mesh>, ExportError> {
    let body_err = |reason: String| ExportError::Body { file: file.into(), reason };
    let zero = [0.0; POSE_LEN];
    let params = BodyParams { betas: &motion.betas, pose: &zero, trans: [0.0; 3] };
    let shaped = body.skin(&params).map_err(|e| body_err(e.to_string()))?;
    let mut joints = Vec::with_capacity(shaped.vertices.len());
    let mut weights = Vec::with_capacity(shaped.vertices.len());
    for v in 0..shaped.vertices.len() {
        let (j, w) = top4(body.weights(), v)
            .ok_or_else(|| body_err(format!("vertex {v} has no positive skinning weight")))?;
        joints.push(j);
        weights.push(w);
    }
    let vertices = shaped.vertices.iter().map(|p| p.map(|x| x as f32)).collect();
    let tri = TriMesh::new("body", vertices, body.faces().to_vec());
    let gl_mesh = glb
        .mesh(&tri, BODY_RGBA)
        .map_err(|e| ExportError::Glb { file: file.into(), source: Box::new(e) })?;
    let target = Some(json::buffer::Target::ArrayBuffer);
    let n = joints.len() as u64;
    let j_view = glb.view(&joints, target);
    let j_acc = glb.accessor(j_view, n, ComponentType::U8, Type::Vec4, None);
    let w_view = glb.view(&weights, target);
    let w_acc = glb.accessor(w_view, n, ComponentType::F32, Type::Vec4, None);
    if let Some(prim) =
        glb.root.meshes.get_mut(gl_mesh.value()).and_then(|m| m.primitives.first_mut())
    {
        prim.attributes.insert(Valid(json::mesh::Semantic::Joints(0)), j_acc);
        prim.attributes.insert(Valid(json::mesh::Semantic::Weights(0)), w_acc);
    }
    Ok(gl_mesh)
}

/// The four largest positive weights of vertex `v` (ties to the lower joint), renormalised
/// to sum 1 in f32; unused slots are joint 0 with weight 0. `None` when it has none.
fn top4(weights: &SparseWeights, v: usize) -> Option<([u8; 4], [f32; 4])> {
    let mut entries: Vec<(usize, f64)> = weights.of(v).filter(|&(_, w)| w > 0.0).collect();
    entries.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    entries.truncate(4);
    let sum: f64 = entries.iter().map(|e| e.1).sum();
    if !(sum.is_finite() && sum > 0.0) {
        return None;
    }
    let mut joints = [0u8; 4];
    let mut w = [0f32; 4];
    for (k, &(j, x)) in entries.iter().enumerate() {
        joints[k] = u8::try_from(j).ok()?;
        w[k] = (x / sum) as f32;
    }
    // the f32 rounding residue goes to the largest weight, so the four sum to 1 in f32
    w[0] = 1.0 - (w[1] + w[2] + w[3]);
    Some((joints, w))
}

/// The 55 joint nodes in SMPL-X order, each translated from its parent by the rest offset.
fn joint_nodes(
    glb: &mut GlbBuilder,
    body: &BodyModel,
    rest: &[[f64; 3]],
) -> Vec<json::Index<json::Node>> {
    let base = glb.root.nodes.len();
    let index = |j: usize| json::Index::new((base + j) as u32);
    let parents = body.parents();
    (0..NUM_JOINTS)
        .map(|j| {
            let children: Vec<_> =
                (0..NUM_JOINTS).filter(|&c| parents[c] == Some(j)).map(index).collect();
            let origin = parents[j].map_or([0.0; 3], |p| rest[p]);
            glb.root.push(json::Node {
                children: (!children.is_empty()).then_some(children),
                name: Some(JOINT_NAMES[j].into()),
                translation: Some([0, 1, 2].map(|k| (rest[j][k] - origin[k]) as f32)),
                ..Default::default()
            })
        })
        .collect()
}

/// Column-major `translate(-joint)`: SMPL-X's bind pose has identity joint rotations.
fn inverse_bind(joint: [f64; 3]) -> [f32; 16] {
    let mut m = [0f32; 16];
    for k in 0..4 {
        m[5 * k] = 1.0;
    }
    for k in 0..3 {
        m[12 + k] = -joint[k] as f32;
    }
    m
}

/// A rotation channel per joint (its local axis-angle as a quaternion) and the pelvis
/// translation (rest pelvis + `trans`).
fn animate_joints(
    glb: &mut GlbBuilder,
    anim: &mut Anim,
    joints: &[json::Index<json::Node>],
    rest: &[[f64; 3]],
    motion: &SmplxMotion,
) {
    let root: Vec<[f32; 3]> =
        motion.trans.iter().map(|t| [0, 1, 2].map(|k| (rest[0][k] + t[k]) as f32)).collect();
    anim.channel(glb, joints[0], Property::Translation, &root);
    for (j, &node) in joints.iter().enumerate() {
        let mut keys: Vec<[f32; 4]> = Vec::with_capacity(motion.len());
        for pose in &motion.poses {
            let q = axis_angle_quaternion([pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]]);
            keys.push(continuous(q, keys.last()));
        }
        anim.channel(glb, node, Property::Rotation, &keys);
    }
}

/// The unit quaternion (x, y, z, w) of an axis-angle vector (angle = its norm, radians).
fn axis_angle_quaternion(aa: [f64; 3]) -> [f64; 4] {
    let r = UnitQuaternion::from_scaled_axis(Vector3::from(aa));
    [r.i, r.j, r.k, r.w]
}
