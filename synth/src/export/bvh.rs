//! BVH export: the full SMPL-X skeleton (all 55 joints: body, jaw, eyes and fingers, named as
//! in [`JOINT_NAMES`]), Y up, in the motion's shape.
//!
//! Layout, as `lingo_body::bvh::Bvh` reads it and as Blender's importer expects (its default
//! axes, forward -Z and up Y, turn our Y-up file into Blender's Z-up scene; the subject faces
//! +Z, its left at +X):
//! - `OFFSET`s are the shaped rest joints for the motion's betas, each relative to its parent;
//!   SMPL-X's rest pose has identity joint frames, so the BVH rest pose is the SMPL-X T-pose.
//! - The root (`pelvis`) has `OFFSET 0 0 0` and six channels, `Xposition Yposition Zposition
//!   Zrotation Xrotation Yrotation`; its positions are the absolute world pelvis position
//!   (rest pelvis + `trans`), which readers that add the root offset and readers that ignore
//!   it (Blender) both place the same way.
//! - Every other joint has `Zrotation Xrotation Yrotation`: the local rotation is
//!   `Rz · Rx · Ry`, angles in degrees.
//! - Leaf joints (feet, jaw, eyes, finger tips) get an `End Site` half their own bone long,
//!   along that bone, so that importers can give the last bones a length.
//! - `Frame Time` is `1 / fps`.

use std::fmt::Write as _;
use std::path::Path;

use lingo_body::BodyModel;
use lingo_body::joints::{JOINT_NAMES, NUM_JOINTS};
use lingo_body::kinematics::axis_angle_to_matrix;
use nalgebra::Matrix3;

use super::{ExportError, check_motion, shaped_joints, write_file};
use crate::motion::SmplxMotion;

/// The length unit of a BVH file's offsets and root positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BvhUnit {
    /// Metres, as the motion is stored.
    Metres,
    /// Centimetres (x 100), the unit many animation tools and mocap libraries assume.
    Centimetres,
}

impl BvhUnit {
    /// File units per metre.
    pub fn per_metre(self) -> f64 {
        match self {
            BvhUnit::Metres => 1.0,
            BvhUnit::Centimetres => 100.0,
        }
    }
}

/// Digits after the point of every value: 1e-6 m or cm and 1e-6 degrees, far below what any
/// pose or the 1e-4 m round trip needs.
const DECIMALS: usize = 6;

/// Writes `motion` as a BVH file of the 55-joint SMPL-X skeleton shaped by its betas (see the
/// module doc for the layout). Errors name the file and the frame or field at fault.
pub fn write_bvh(
    path: impl AsRef<Path>,
    motion: &SmplxMotion,
    body: &BodyModel,
    unit: BvhUnit,
) -> Result<(), ExportError> {
    let path = path.as_ref();
    check_motion(motion, path)?;
    let rest = shaped_joints(body, motion, path)?;
    let tree = Tree::new(body.parents());
    let scale = unit.per_metre();
    let mut text = String::new();
    write_hierarchy(&mut text, &tree, &rest, scale);
    let _ = writeln!(text, "MOTION\nFrames: {}\nFrame Time: {}", motion.len(), 1.0 / motion.fps);
    for (pose, trans) in motion.poses.iter().zip(&motion.trans) {
        write_frame(&mut text, &tree, pose, trans, &rest, scale);
    }
    write_file(path, text.as_bytes())
}

/// The kinematic tree as children lists, and the depth-first order BVH writes joints in.
struct Tree {
    children: Vec<Vec<usize>>,
    order: Vec<usize>,
}

impl Tree {
    fn new(parents: &[Option<usize>; NUM_JOINTS]) -> Self {
        let mut children = vec![Vec::new(); NUM_JOINTS];
        for (j, p) in parents.iter().enumerate() {
            if let Some(p) = *p {
                children[p].push(j);
            }
        }
        let mut order = Vec::with_capacity(NUM_JOINTS);
        // the pelvis (no parent) is joint 0; children are visited in joint order
        let mut stack = vec![0usize];
        while let Some(j) = stack.pop() {
            order.push(j);
            stack.extend(children[j].iter().rev());
        }
        Self { children, order }
    }
}

/// The HIERARCHY block: joints depth first, children in SMPL-X joint order.
fn write_hierarchy(out: &mut String, tree: &Tree, rest: &[[f64; 3]], scale: f64) {
    out.push_str("HIERARCHY\nROOT pelvis\n{\n");
    out.push_str("\tOFFSET 0.000000 0.000000 0.000000\n");
    out.push_str("\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
    for &c in &tree.children[0] {
        write_joint(out, tree, rest, scale, c, 0, 1);
    }
    out.push_str("}\n");
}

/// One JOINT block (and its subtree) at the given nesting depth.
fn write_joint(
    out: &mut String,
    tree: &Tree,
    rest: &[[f64; 3]],
    scale: f64,
    joint: usize,
    parent: usize,
    depth: usize,
) {
    let tab = "\t".repeat(depth);
    let offset = sub(rest[joint], rest[parent]).map(|x| x * scale);
    let _ = writeln!(out, "{tab}JOINT {}\n{tab}{{", JOINT_NAMES[joint]);
    let _ = writeln!(out, "{tab}\tOFFSET {}", triple(offset));
    let _ = writeln!(out, "{tab}\tCHANNELS 3 Zrotation Xrotation Yrotation");
    if tree.children[joint].is_empty() {
        let tip = offset.map(|x| 0.5 * x);
        let _ =
            writeln!(out, "{tab}\tEnd Site\n{tab}\t{{\n{tab}\t\tOFFSET {}\n{tab}\t}}", triple(tip));
    }
    for &c in &tree.children[joint] {
        write_joint(out, tree, rest, scale, c, joint, depth + 1);
    }
    let _ = writeln!(out, "{tab}}}");
}

/// One MOTION line: the root position, then each joint's Z, X, Y angles in hierarchy order.
fn write_frame(
    out: &mut String,
    tree: &Tree,
    pose: &[f64],
    trans: &[f64; 3],
    rest: &[[f64; 3]],
    scale: f64,
) {
    let root = [rest[0][0] + trans[0], rest[0][1] + trans[1], rest[0][2] + trans[2]];
    out.push_str(&triple(root.map(|x| x * scale)));
    for &j in &tree.order {
        let r = axis_angle_to_matrix([pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]]);
        out.push(' ');
        out.push_str(&triple(euler_zxy_degrees(&r)));
    }
    out.push('\n');
}

/// Angles `[z, x, y]` in degrees with `r = Rz(z) · Rx(x) · Ry(y)`. At the poles (x = ±90°)
/// only z ± y is defined; y is then 0.
pub fn euler_zxy_degrees(r: &Matrix3<f64>) -> [f64; 3] {
    // r = [[cz cy - sz sx sy, -sz cx, cz sy + sz sx cy],
    //      [sz cy + cz sx sy,  cz cx, sz sy - cz sx cy],
    //      [-cx sy,            sx,    cx cy           ]]
    let cx = r[(0, 1)].hypot(r[(1, 1)]);
    let x = r[(2, 1)].atan2(cx);
    let (z, y) = if cx > 1e-12 {
        ((-r[(0, 1)]).atan2(r[(1, 1)]), (-r[(2, 0)]).atan2(r[(2, 2)]))
    } else {
        // cx = 0: r[(1,0)] = sin(z + sx y), r[(0,0)] = cos(z + sx y); take y = 0
        (r[(1, 0)].atan2(r[(0, 0)]), 0.0)
    };
    [z.to_degrees(), x.to_degrees(), y.to_degrees()]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Three values with [`DECIMALS`] digits, negative zero written as zero.
fn triple(v: [f64; 3]) -> String {
    let f = |x: f64| {
        let s = format!("{x:.DECIMALS$}");
        if s.starts_with('-') && s[1..].bytes().all(|b| b == b'0' || b == b'.') {
            s[1..].to_string()
        } else {
            s
        }
    };
    format!("{} {} {}", f(v[0]), f(v[1]), f(v[2]))
}
