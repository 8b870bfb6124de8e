//! Test helpers: writing npz files with chosen dtypes, a small synthetic SMPL-X-layout model,
//! and an independent reference implementation of SMPL-X posing built on nalgebra.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use std::path::Path;

use lingo_body::joints::SMPLX_PARENTS;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use npyz::WriterBuilder;

/// One array to write, with its dtype.
pub enum Arr {
    F32(Vec<u64>, Vec<f32>),
    F64(Vec<u64>, Vec<f64>),
    I32(Vec<u64>, Vec<i32>),
    I64(Vec<u64>, Vec<i64>),
    U32(Vec<u64>, Vec<u32>),
    Bool(Vec<u64>, Vec<bool>),
}

fn put<T: npyz::AutoSerialize + Copy>(
    w: &mut npyz::npz::NpzWriter<std::io::BufWriter<std::fs::File>>,
    name: &str,
    shape: &[u64],
    data: &[T],
    fortran: bool,
) {
    let opts = npyz::zip::write::FileOptions::default();
    let b = w.array::<T>(name, opts).unwrap().default_dtype().shape(shape);
    let b = if fortran { b.order(npyz::Order::Fortran) } else { b };
    let mut out = b.begin_nd().unwrap();
    out.extend(data.iter().copied()).unwrap();
    out.finish().unwrap();
}

/// Writes the arrays into an npz; names listed in `fortran` are stored in Fortran order
/// (their data must then be given in Fortran order too).
pub fn write_npz(path: &Path, arrays: &[(&str, Arr)], fortran: &[&str]) {
    write_npz_raw(path, arrays, fortran, &[]);
}

/// Like [`write_npz`], plus members whose `.npy` bytes are given verbatim.
pub fn write_npz_raw(
    path: &Path,
    arrays: &[(&str, Arr)],
    fortran: &[&str],
    raw: &[(&str, Vec<u8>)],
) {
    let mut w = npyz::npz::NpzWriter::create(path).unwrap();
    for (name, bytes) in raw {
        use std::io::Write;
        let zw = w.zip_writer();
        zw.start_file(format!("{name}.npy"), npyz::zip::write::FileOptions::default()).unwrap();
        zw.write_all(bytes).unwrap();
    }
    for (name, a) in arrays {
        let f = fortran.contains(name);
        match a {
            Arr::F32(s, d) => put(&mut w, name, s, d, f),
            Arr::F64(s, d) => put(&mut w, name, s, d, f),
            Arr::I32(s, d) => put(&mut w, name, s, d, f),
            Arr::I64(s, d) => put(&mut w, name, s, d, f),
            Arr::U32(s, d) => put(&mut w, name, s, d, f),
            Arr::Bool(s, d) => put(&mut w, name, s, d, f),
        }
    }
    w.zip_writer().finish().unwrap();
}

/// A small SMPL-X-layout model with nonzero pose correctives, as plain arrays.
pub struct Synthetic {
    pub nv: usize,
    pub nb: usize,
    pub v_template: Vec<f64>,
    pub faces: Vec<i32>,
    pub shapedirs: Vec<f64>,
    pub posedirs: Vec<f64>,
    pub j_regressor: Vec<f64>,
    pub weights: Vec<f64>,
}

pub fn synthetic() -> Synthetic {
    let nv = 6;
    let nb = 2;
    let v_template: Vec<f64> = (0..nv * 3).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.05).collect();
    let faces = vec![0, 1, 2, 2, 3, 4, 4, 5, 0];
    let shapedirs: Vec<f64> =
        (0..nv * 3 * nb).map(|i| ((i * 13 % 7) as f64 - 3.0) * 0.01).collect();
    let posedirs: Vec<f64> = (0..nv * 3 * 486).map(|i| ((i as f64) * 0.37).sin() * 0.01).collect();
    let mut j_regressor = vec![0.0; 55 * nv];
    for j in 0..55 {
        let raw: Vec<f64> = (0..nv).map(|i| ((j + 1) * (i + 2) % 7) as f64 + 1.0).collect();
        let s: f64 = raw.iter().sum();
        for i in 0..nv {
            j_regressor[j * nv + i] = raw[i] / s;
        }
    }
    let mut weights = vec![0.0; nv * 55];
    for i in 0..nv {
        // each vertex on a joint and its parent-ish neighbour; vertex 0 on the root only
        let a = (i * 7 + 4) % 55;
        weights[i * 55 + a] = 0.6;
        weights[i * 55 + (a + 1) % 55] = 0.4;
    }
    Synthetic { nv, nb, v_template, faces, shapedirs, posedirs, j_regressor, weights }
}

impl Synthetic {
    /// The full set of arrays with typical dtypes (f32 bases, uint32 kintree with 2^32-1 root).
    pub fn arrays(&self) -> Vec<(&'static str, Arr)> {
        let nv = self.nv as u64;
        let mut kin: Vec<u32> =
            SMPLX_PARENTS.iter().map(|&p| if p < 0 { u32::MAX } else { p as u32 }).collect();
        kin.extend(0..55u32);
        vec![
            (
                "v_template",
                Arr::F32(vec![nv, 3], self.v_template.iter().map(|&x| x as f32).collect()),
            ),
            ("f", Arr::I32(vec![3, 3], self.faces.clone())),
            (
                "shapedirs",
                Arr::F32(
                    vec![nv, 3, self.nb as u64],
                    self.shapedirs.iter().map(|&x| x as f32).collect(),
                ),
            ),
            (
                "posedirs",
                Arr::F32(vec![nv, 3, 486], self.posedirs.iter().map(|&x| x as f32).collect()),
            ),
            ("J_regressor", Arr::F64(vec![55, nv], self.j_regressor.clone())),
            ("kintree_table", Arr::U32(vec![2, 55], kin)),
            ("weights", Arr::F64(vec![nv, 55], self.weights.clone())),
        ]
    }
}

/// Independent SMPL-X forward pass (standard form: v' = sum_j w_j G_j (v_posed - J_j) + t),
/// with the model given as dense arrays in the npz layout.
#[allow(clippy::too_many_arguments)]
pub fn reference_pose(
    v_template: &[[f64; 3]],
    shapedirs: &[f64],
    nb: usize,
    posedirs: Option<&[f64]>,
    j_regressor: &[f64],
    weights: &[f64],
    betas: &[f64],
    pose: &[f64],
    trans: [f64; 3],
) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let nv = v_template.len();
    let mut vs = v_template.to_vec();
    for v in 0..nv {
        for c in 0..3 {
            for (b, beta) in betas.iter().enumerate() {
                vs[v][c] += shapedirs[(v * 3 + c) * nb + b] * beta;
            }
        }
    }
    let mut jr = vec![Vector3::zeros(); 55];
    for j in 0..55 {
        for v in 0..nv {
            jr[j] += Vector3::from(vs[v]) * j_regressor[j * nv + v];
        }
    }
    let rots: Vec<Rotation3<f64>> = (0..55)
        .map(|j| Rotation3::new(Vector3::new(pose[3 * j], pose[3 * j + 1], pose[3 * j + 2])))
        .collect();
    let mut vp = vs.clone();
    if let Some(pd) = posedirs {
        let mut feat = vec![0.0; 486];
        for j in 1..55 {
            let m: Matrix3<f64> = rots[j].matrix() - Matrix3::identity();
            for a in 0..3 {
                for b in 0..3 {
                    feat[(j - 1) * 9 + a * 3 + b] = m[(a, b)];
                }
            }
        }
        for v in 0..nv {
            for c in 0..3 {
                vp[v][c] += (0..486).map(|k| feat[k] * pd[(v * 3 + c) * 486 + k]).sum::<f64>();
            }
        }
    }
    let mut g: Vec<Isometry3<f64>> = Vec::with_capacity(55);
    for j in 0..55 {
        let q = UnitQuaternion::from_rotation_matrix(&rots[j]);
        let local = match SMPLX_PARENTS[j] {
            -1 => Isometry3::from_parts(Translation3::from(jr[j] + Vector3::from(trans)), q),
            p => {
                let p = p as usize;
                g[p] * Isometry3::from_parts(Translation3::from(jr[j] - jr[p]), q)
            }
        };
        g.push(local);
    }
    let joints: Vec<[f64; 3]> =
        g.iter().map(|t| [t.translation.x, t.translation.y, t.translation.z]).collect();
    let verts = (0..nv)
        .map(|v| {
            let mut acc = Vector3::zeros();
            for j in 0..55 {
                let w = weights[v * 55 + j];
                if w != 0.0 {
                    let local = Point3::from(Vector3::from(vp[v]) - jr[j]);
                    acc += (g[j] * local).coords * w;
                }
            }
            [acc.x, acc.y, acc.z]
        })
        .collect();
    (joints, verts)
}

/// Deterministic pseudo-random numbers in [-1, 1).
pub struct Lcg(pub u64);
impl Lcg {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// Generalised winding number of a closed mesh about a point (1 inside, 0 outside).
pub fn winding_number(v: &[[f64; 3]], f: &[[u32; 3]], p: [f64; 3]) -> f64 {
    let mut total = 0.0;
    for t in f {
        let a = wsub(v[t[0] as usize], p);
        let b = wsub(v[t[1] as usize], p);
        let c = wsub(v[t[2] as usize], p);
        let (la, lb, lc) = (wnorm(a), wnorm(b), wnorm(c));
        let det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]);
        let den = la * lb * lc + wdot(a, b) * lc + wdot(b, c) * la + wdot(c, a) * lb;
        total += 2.0 * det.atan2(den);
    }
    total / (4.0 * std::f64::consts::PI)
}

fn wsub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn wdot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn wnorm(a: [f64; 3]) -> f64 {
    wdot(a, a).sqrt()
}

/// A version-1.0 `.npy` file with a hand-written header and raw little-endian f64 data.
pub fn raw_npy_f64(shape_text: &str, data: &[f64]) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape_text}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for x in data {
        out.extend(x.to_le_bytes());
    }
    out
}
