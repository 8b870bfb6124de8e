//! The SMPL-X body model: its arrays, loading from the official `.npz`, writing it back, and
//! the summary printed by `lingo body info`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{BodyError, Result};
use crate::joints::{NUM_JOINTS, POSE_LEN};
use crate::npz::{NpzIn, NpzOut};

/// Number of pose-corrective features: (R_j - I) of joints 1..54, 9 values each.
pub const POSE_FEATURES: usize = (NUM_JOINTS - 1) * 9;

/// Where a model came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelSource {
    /// The procedural body built into this crate.
    Builtin,
    /// An npz file on disk.
    File(PathBuf),
    /// An in-memory archive, with the name used in messages.
    Memory(String),
}

impl std::fmt::Display for ModelSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModelSource::Builtin => write!(f, "built-in"),
            ModelSource::File(p) => write!(f, "{}", p.display()),
            ModelSource::Memory(n) => write!(f, "{n}"),
        }
    }
}

/// Skinning weights kept sparse: for vertex `v`, entries `start[v]..start[v+1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseWeights {
    /// Offsets into `joint`/`weight`, length V+1.
    pub start: Vec<u32>,
    /// Joint index of each entry.
    pub joint: Vec<u8>,
    /// Weight of each entry.
    pub weight: Vec<f64>,
}

impl SparseWeights {
    /// The (joint, weight) entries of vertex `v`.
    pub fn of(&self, v: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let (a, b) = (self.start[v] as usize, self.start[v + 1] as usize);
        self.joint[a..b].iter().zip(&self.weight[a..b]).map(|(&j, &w)| (j as usize, w))
    }

    /// Builds from a dense V x 55 matrix, keeping every nonzero entry.
    pub fn from_dense(dense: &[f64], num_vertices: usize) -> Self {
        let mut start = Vec::with_capacity(num_vertices + 1);
        let mut joint = Vec::new();
        let mut weight = Vec::new();
        start.push(0u32);
        for v in 0..num_vertices {
            for j in 0..NUM_JOINTS {
                let w = dense[v * NUM_JOINTS + j];
                if w != 0.0 {
                    joint.push(j as u8);
                    weight.push(w);
                }
            }
            start.push(joint.len() as u32);
        }
        Self { start, joint, weight }
    }

    /// Expands to a dense V x 55 row-major matrix.
    pub fn to_dense(&self) -> Vec<f64> {
        let nv = self.start.len().saturating_sub(1);
        let mut d = vec![0.0; nv * NUM_JOINTS];
        for v in 0..nv {
            for (j, w) in self.of(v) {
                d[v * NUM_JOINTS + j] = w;
            }
        }
        d
    }
}

/// Hand pose PCA of one hand: `pose = mean + coeffs . components`.
#[derive(Debug, Clone, PartialEq)]
pub struct HandPca {
    /// Components, row-major (n x 45).
    pub components: Vec<f64>,
    /// Mean hand pose (45).
    pub mean: Vec<f64>,
}

impl HandPca {
    /// Number of PCA components.
    pub fn len(&self) -> usize {
        self.components.len() / 45
    }
    /// Whether there are no components.
    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }
}

static NEXT_MODEL_ID: AtomicU64 = AtomicU64::new(1);

/// An SMPL-X body model (official file or the built-in body), ready to pose.
///
/// Arrays follow the npz layout: `shapedirs[v][c][b]`, `posedirs[v][c][k]`,
/// `J_regressor[j][v]`. Pose vectors are absolute AMASS poses (flat hand mean).
#[derive(Debug, Clone)]
pub struct BodyModel {
    pub(crate) id: u64,
    pub(crate) source: ModelSource,
    pub(crate) v_template: Vec<[f64; 3]>,
    pub(crate) faces: Vec<[u32; 3]>,
    pub(crate) num_betas: usize,
    pub(crate) shapedirs: Vec<f32>,
    /// Expression blend shapes `[v][c][e]`, kept for writing the file back; not skinned.
    pub(crate) num_expression: usize,
    pub(crate) exprdirs: Vec<f32>,
    /// `None` when all pose correctives are zero (detected at load; skinning skips them).
    pub(crate) posedirs: Option<Vec<f32>>,
    /// Dense 55 x V regressor as stored.
    pub(crate) j_regressor: Vec<f64>,
    pub(crate) parents: [Option<usize>; NUM_JOINTS],
    pub(crate) weights: SparseWeights,
    pub(crate) hands: Option<(HandPca, HandPca)>,
    // derived
    pub(crate) j_template: Vec<[f64; 3]>,
    /// 55 x 3 x B: joints' response to each beta.
    pub(crate) j_shapedirs: Vec<f64>,
    pub(crate) mirror_perm: Option<Vec<u32>>,
}

impl PartialEq for BodyModel {
    /// Two models are equal when all their arrays are equal (the source is not compared).
    fn eq(&self, o: &Self) -> bool {
        self.v_template == o.v_template
            && self.faces == o.faces
            && self.num_betas == o.num_betas
            && self.shapedirs == o.shapedirs
            && self.num_expression == o.num_expression
            && self.exprdirs == o.exprdirs
            && self.posedirs == o.posedirs
            && self.j_regressor == o.j_regressor
            && self.parents == o.parents
            && self.weights == o.weights
            && self.hands == o.hands
    }
}

/// Summary of a model for `lingo body info`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyInfo {
    /// `built-in` or the file path.
    pub source: String,
    /// Vertex count.
    pub vertices: usize,
    /// Triangle count.
    pub faces: usize,
    /// Joint count (55).
    pub joints: usize,
    /// Number of shape coefficients (betas) the model has, expression columns not counted.
    pub betas: usize,
    /// Number of expression coefficients in the file's `shapedirs` (not skinned by lingo).
    #[serde(default)]
    pub expression: usize,
    /// Whether the model has nonzero pose-corrective blend shapes.
    pub has_pose_correctives: bool,
    /// Whether hand PCA components are present.
    pub has_hand_pca: bool,
    /// Whether a left/right vertex correspondence was found for mesh mirroring.
    pub has_mirror_correspondence: bool,
    /// Height of the rest mesh (max y - min y) at zero betas, metres.
    pub standing_height_m: f64,
}

/// Raw arrays from which a model is assembled (shared by the loader and the generator).
pub(crate) struct RawModel {
    pub v_template: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
    pub num_betas: usize,
    pub shapedirs: Vec<f32>,
    pub num_expression: usize,
    pub exprdirs: Vec<f32>,
    /// `None` means all zero.
    pub posedirs: Option<Vec<f32>>,
    pub j_regressor: Vec<f64>,
    pub parents: [Option<usize>; NUM_JOINTS],
    pub weights: SparseWeights,
    pub hands: Option<(HandPca, HandPca)>,
}

fn check_shape(
    file: &str,
    key: &str,
    found: &[u64],
    want: &[Option<u64>],
    words: &str,
) -> Result<()> {
    let ok =
        found.len() == want.len() && found.iter().zip(want).all(|(f, w)| w.is_none_or(|w| *f == w));
    if ok {
        Ok(())
    } else {
        Err(BodyError::BadShape {
            file: file.into(),
            key: key.into(),
            expected: words.into(),
            found: found.to_vec(),
        })
    }
}

fn check_finite(file: &str, key: &str, data: impl IntoIterator<Item = f64>) -> Result<()> {
    if let Some(i) = data.into_iter().position(|x| !x.is_finite()) {
        return Err(BodyError::BadValue {
            file: file.into(),
            key: key.into(),
            reason: format!("element {i} is not finite"),
        });
    }
    Ok(())
}

impl BodyModel {
    /// Loads an official SMPL-X `.npz` (or one written by [`BodyModel::write_npz`]).
    /// A `.pkl` path gets an error asking for the npz release.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("pkl")) {
            return Err(BodyError::PickleNotSupported { path: path.to_path_buf() });
        }
        let mut npz = NpzIn::open(path)?;
        let raw = read_raw(&mut npz)?;
        Ok(Self::from_raw(raw, ModelSource::File(path.to_path_buf())))
    }

    /// The model at `path`, or the built-in body when no path is given (for `--model`).
    pub fn load_or_builtin(path: Option<&Path>) -> Result<std::borrow::Cow<'static, BodyModel>> {
        match path {
            Some(p) => Ok(std::borrow::Cow::Owned(Self::load(p)?)),
            None => Ok(std::borrow::Cow::Borrowed(Self::builtin())),
        }
    }

    /// Loads a model from npz bytes in memory; `name` is used in error messages.
    pub fn from_npz_bytes(bytes: &[u8], name: &str) -> Result<Self> {
        let mut npz = NpzIn::from_reader(std::io::Cursor::new(bytes), name)?;
        let raw = read_raw(&mut npz)?;
        Ok(Self::from_raw(raw, ModelSource::Memory(name.to_string())))
    }

    pub(crate) fn from_raw(raw: RawModel, source: ModelSource) -> Self {
        let nv = raw.v_template.len();
        let nb = raw.num_betas;
        let posedirs = raw.posedirs.filter(|p| p.iter().any(|&x| x != 0.0));
        let mut j_template = vec![[0.0; 3]; NUM_JOINTS];
        let mut j_shapedirs = vec![0.0; NUM_JOINTS * 3 * nb];
        for (j, jt) in j_template.iter_mut().enumerate() {
            let row = &raw.j_regressor[j * nv..(j + 1) * nv];
            for (v, &w) in row.iter().enumerate() {
                if w == 0.0 {
                    continue;
                }
                for c in 0..3 {
                    jt[c] += w * raw.v_template[v][c];
                    let sd = &raw.shapedirs[(v * 3 + c) * nb..(v * 3 + c + 1) * nb];
                    let js = &mut j_shapedirs[(j * 3 + c) * nb..(j * 3 + c + 1) * nb];
                    for (a, &s) in js.iter_mut().zip(sd) {
                        *a += w * f64::from(s);
                    }
                }
            }
        }
        let mirror_perm = crate::mirror::vertex_correspondence(&raw.v_template);
        BodyModel {
            id: NEXT_MODEL_ID.fetch_add(1, Ordering::Relaxed),
            source,
            v_template: raw.v_template,
            faces: raw.faces,
            num_betas: nb,
            shapedirs: raw.shapedirs,
            num_expression: raw.num_expression,
            exprdirs: raw.exprdirs,
            posedirs,
            j_regressor: raw.j_regressor,
            parents: raw.parents,
            weights: raw.weights,
            hands: raw.hands,
            j_template,
            j_shapedirs,
            mirror_perm,
        }
    }

    /// Writes the model in the SMPL-X npz layout (v_template, f, shapedirs, posedirs,
    /// J_regressor, kintree_table, weights, and hand PCA when present).
    pub fn write_npz(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut out = NpzOut::create(path)?;
        let nv = self.v_template.len() as u64;
        let flat: Vec<f64> = self.v_template.iter().flatten().copied().collect();
        out.array("v_template", &[nv, 3], flat.iter().copied())?;
        let f: Vec<u32> = self.faces.iter().flatten().copied().collect();
        out.array("f", &[self.faces.len() as u64, 3], f.iter().copied())?;
        let columns = (self.num_betas + self.num_expression) as u64;
        out.array("shapedirs", &[nv, 3, columns], self.shape_and_expression_columns())?;
        match &self.posedirs {
            Some(p) => out.array("posedirs", &[nv, 3, POSE_FEATURES as u64], p.iter().copied())?,
            None => {
                let n = self.v_template.len() * 3 * POSE_FEATURES;
                out.array(
                    "posedirs",
                    &[nv, 3, POSE_FEATURES as u64],
                    std::iter::repeat_n(0.0f32, n),
                )?
            }
        }
        out.array("J_regressor", &[NUM_JOINTS as u64, nv], self.j_regressor.iter().copied())?;
        let mut kin = vec![0i64; 2 * NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            kin[j] = self.parents[j].map_or(-1, |p| p as i64);
            kin[NUM_JOINTS + j] = j as i64;
        }
        out.array("kintree_table", &[2, NUM_JOINTS as u64], kin.iter().copied())?;
        out.array("weights", &[nv, NUM_JOINTS as u64], self.weights.to_dense())?;
        if let Some((l, r)) = &self.hands {
            out.array("hands_componentsl", &[l.len() as u64, 45], l.components.iter().copied())?;
            out.array("hands_meanl", &[45], l.mean.iter().copied())?;
            out.array("hands_componentsr", &[r.len() as u64, 45], r.components.iter().copied())?;
            out.array("hands_meanr", &[45], r.mean.iter().copied())?;
        }
        out.finish()
    }

    /// This model with its pose-corrective blend shapes replaced (npz layout `[v][c][k]`,
    /// V·3·486 values; all zeros removes them). For experiments and for benchmarking the
    /// corrective product on the built-in body, which ships without correctives.
    pub fn with_posedirs(&self, posedirs: Vec<f32>) -> Result<BodyModel> {
        let want = self.v_template.len() * 3 * POSE_FEATURES;
        if posedirs.len() != want {
            return Err(BodyError::BadShape {
                file: self.source.to_string(),
                key: "posedirs".into(),
                expected: format!("{want} values (V, 3, 486)"),
                found: vec![posedirs.len() as u64],
            });
        }
        let mut model = self.clone();
        model.posedirs = Some(posedirs).filter(|p| p.iter().any(|&x| x != 0.0));
        Ok(model)
    }

    /// Where the model came from.
    pub fn source(&self) -> &ModelSource {
        &self.source
    }
    /// Rest-pose template vertices (V).
    pub fn v_template(&self) -> &[[f64; 3]] {
        &self.v_template
    }
    /// Triangles (F), counter-clockwise seen from outside.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    /// Vertex count.
    pub fn num_vertices(&self) -> usize {
        self.v_template.len()
    }
    /// Number of shape coefficients (betas) available; expression columns are not counted.
    pub fn num_betas(&self) -> usize {
        self.num_betas
    }
    /// Number of expression coefficients the file carried after its shape columns.
    pub fn num_expression(&self) -> usize {
        self.num_expression
    }

    /// `shapedirs` as the npz stores it: per vertex and axis, the shape columns, then the
    /// expression columns.
    fn shape_and_expression_columns(&self) -> impl Iterator<Item = f32> + '_ {
        let (nb, ne) = (self.num_betas, self.num_expression);
        (0..self.v_template.len() * 3).flat_map(move |row| {
            let shape = self.shapedirs[row * nb..(row + 1) * nb].iter();
            shape.chain(self.exprdirs[row * ne..(row + 1) * ne].iter()).copied()
        })
    }
    /// Parent of each joint (`None` for the pelvis).
    pub fn parents(&self) -> &[Option<usize>; NUM_JOINTS] {
        &self.parents
    }
    /// Sparse skinning weights.
    pub fn weights(&self) -> &SparseWeights {
        &self.weights
    }
    /// Dense 55 x V joint regressor, row-major.
    pub fn j_regressor(&self) -> &[f64] {
        &self.j_regressor
    }
    /// Shape blend shapes `[v][c][b]` (V x 3 x B).
    pub fn shapedirs(&self) -> &[f32] {
        &self.shapedirs
    }
    /// Pose correctives `[v][c][k]` (V x 3 x 486), `None` when all zero.
    pub fn posedirs(&self) -> Option<&[f32]> {
        self.posedirs.as_deref()
    }
    /// Rest joints at zero betas (J_regressor . v_template).
    pub fn rest_joints(&self) -> &[[f64; 3]] {
        &self.j_template
    }
    /// Hand PCA (left, right) when the file has it.
    pub fn hand_pca(&self) -> Option<&(HandPca, HandPca)> {
        self.hands.as_ref()
    }
    /// Left/right vertex correspondence (an involution), if the template is symmetric.
    pub fn mirror_correspondence(&self) -> Option<&[u32]> {
        self.mirror_perm.as_deref()
    }

    /// Rest joints for the given betas: J_regressor . (v_template + shapedirs . betas).
    pub fn shaped_joints(&self, betas: &[f64]) -> Result<Vec<[f64; 3]>> {
        self.check_betas(betas)?;
        let nb = self.num_betas;
        let mut out = self.j_template.clone();
        for (j, o) in out.iter_mut().enumerate() {
            for (c, oc) in o.iter_mut().enumerate() {
                let js = &self.j_shapedirs[(j * 3 + c) * nb..(j * 3 + c) * nb + betas.len()];
                *oc += js.iter().zip(betas).map(|(a, b)| a * b).sum::<f64>();
            }
        }
        Ok(out)
    }

    pub(crate) fn check_betas(&self, betas: &[f64]) -> Result<()> {
        if betas.len() > self.num_betas {
            return Err(BodyError::Length {
                what: "betas",
                found: betas.len(),
                expected: format!("at most {}", self.num_betas),
            });
        }
        Ok(())
    }

    /// Expands hand PCA coefficients into the 90 hand-pose values (AMASS 75:165), left first.
    pub fn hand_pose_from_pca(&self, left: &[f64], right: &[f64]) -> Result<Vec<f64>> {
        let Some((l, r)) = &self.hands else {
            return Err(BodyError::Length {
                what: "hand PCA coefficients",
                found: left.len() + right.len(),
                expected: "none: this model has no hand PCA".into(),
            });
        };
        let mut out = Vec::with_capacity(90);
        for (pca, c, what) in
            [(l, left, "left hand PCA coefficients"), (r, right, "right hand PCA coefficients")]
        {
            if c.len() > pca.len() {
                return Err(BodyError::Length {
                    what,
                    found: c.len(),
                    expected: format!("at most {}", pca.len()),
                });
            }
            for k in 0..45 {
                let v: f64 =
                    c.iter().enumerate().map(|(i, &ci)| ci * pca.components[i * 45 + k]).sum();
                out.push(pca.mean[k] + v);
            }
        }
        Ok(out)
    }

    /// The summary shown by `lingo body info`.
    pub fn info(&self) -> BodyInfo {
        let (lo, hi) = self
            .v_template
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v[1]), hi.max(v[1])));
        BodyInfo {
            source: self.source.to_string(),
            vertices: self.v_template.len(),
            faces: self.faces.len(),
            joints: NUM_JOINTS,
            betas: self.num_betas,
            expression: self.num_expression,
            has_pose_correctives: self.posedirs.is_some(),
            has_hand_pca: self.hands.is_some(),
            has_mirror_correspondence: self.mirror_perm.is_some(),
            standing_height_m: if hi >= lo { hi - lo } else { 0.0 },
        }
    }

    /// Checks a pose vector's length (55 x 3 AMASS order).
    pub(crate) fn check_pose(pose: &[f64]) -> Result<()> {
        if pose.len() != POSE_LEN {
            return Err(BodyError::Length {
                what: "pose",
                found: pose.len(),
                expected: "165 (55 joints x axis-angle, AMASS order)".into(),
            });
        }
        Ok(())
    }
}

fn read_raw<R: std::io::Read + std::io::Seek>(npz: &mut NpzIn<R>) -> Result<RawModel> {
    let file = npz.file().to_string();
    let (v_template, nv) = read_template(npz, &file)?;
    let nvu = nv as u64;
    let faces = read_faces(npz, &file, nv)?;

    let sd = npz.require_f32("shapedirs", "(V, 3, B)")?;
    check_shape(
        &file,
        "shapedirs",
        &sd.shape,
        &[Some(nvu), Some(3), None],
        &format!("({nv}, 3, B)"),
    )?;
    check_finite(&file, "shapedirs", sd.data.iter().map(|&x| f64::from(x)))?;
    let (num_betas, num_expression) = shape_expression_split(nv, sd.shape[2] as usize);
    let (shapedirs, exprdirs) = split_columns(&sd.data, num_betas, num_expression);

    let posedirs = read_posedirs(npz, &file, nv)?;

    let jr = npz.require_f64("J_regressor", "(55, V)")?;
    check_shape(&file, "J_regressor", &jr.shape, &[Some(55), Some(nvu)], &format!("(55, {nv})"))?;
    check_finite(&file, "J_regressor", jr.data.iter().copied())?;

    let parents = read_parents(npz, &file)?;

    let w = npz.require_f64("weights", "(V, 55)")?;
    check_shape(&file, "weights", &w.shape, &[Some(nvu), Some(55)], &format!("({nv}, 55)"))?;
    check_finite(&file, "weights", w.data.iter().copied())?;
    let weights = SparseWeights::from_dense(&w.data, nv);

    let hands = read_hands(npz, &file)?;
    Ok(RawModel {
        v_template,
        faces,
        num_betas,
        shapedirs,
        num_expression,
        exprdirs,
        posedirs: Some(posedirs),
        j_regressor: jr.data,
        parents,
        weights,
        hands,
    })
}

/// Reads `v_template`: finite (V, 3) with at least one vertex; returns it and V.
fn read_template<R: std::io::Read + std::io::Seek>(
    npz: &mut NpzIn<R>,
    file: &str,
) -> Result<(Vec<[f64; 3]>, usize)> {
    let vt = npz.require_f64("v_template", "(V, 3)")?;
    check_shape(file, "v_template", &vt.shape, &[None, Some(3)], "(V, 3)")?;
    check_finite(file, "v_template", vt.data.iter().copied())?;
    let nv = vt.shape[0] as usize;
    if nv == 0 {
        return Err(BodyError::BadShape {
            file: file.to_string(),
            key: "v_template".into(),
            expected: "(V, 3) with V > 0".into(),
            found: vt.shape,
        });
    }
    Ok((vt.data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(), nv))
}

/// Reads the triangles `f`, each index within the `nv` vertices.
fn read_faces<R: std::io::Read + std::io::Seek>(
    npz: &mut NpzIn<R>,
    file: &str,
    nv: usize,
) -> Result<Vec<[u32; 3]>> {
    let f = npz.require_i64("f", "(F, 3)")?;
    check_shape(file, "f", &f.shape, &[None, Some(3)], "(F, 3)")?;
    if let Some(i) = f.data.iter().position(|&x| x < 0 || x >= nv as i64) {
        return Err(BodyError::BadValue {
            file: file.to_string(),
            key: "f".into(),
            reason: format!(
                "face {} refers to vertex {}, but there are {nv} vertices",
                i / 3,
                f.data[i]
            ),
        });
    }
    Ok(f.data.chunks_exact(3).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32]).collect())
}

/// Reads `posedirs` as [v][c][k], from (V, 3, 486) or the transposed (486, V*3) layout.
fn read_posedirs<R: std::io::Read + std::io::Seek>(
    npz: &mut NpzIn<R>,
    file: &str,
    nv: usize,
) -> Result<Vec<f32>> {
    let nvu = nv as u64;
    let pd = npz.require_f32("posedirs", "(V, 3, 486)")?;
    let pd_words = format!("({nv}, 3, 486)");
    let posedirs = if pd.shape.len() == 3 {
        check_shape(file, "posedirs", &pd.shape, &[Some(nvu), Some(3), Some(486)], &pd_words)?;
        pd.data
    } else if pd.shape.len() == 2 && pd.shape == [486, nvu * 3] {
        // already transposed (486, V*3): bring back to [v][c][k]
        let mut t = vec![0.0f32; pd.data.len()];
        for k in 0..486 {
            for vc in 0..nv * 3 {
                t[vc * 486 + k] = pd.data[k * nv * 3 + vc];
            }
        }
        t
    } else {
        return Err(BodyError::BadShape {
            file: file.to_string(),
            key: "posedirs".into(),
            expected: pd_words,
            found: pd.shape,
        });
    };
    check_finite(file, "posedirs", posedirs.iter().map(|&x| f64::from(x)))?;
    Ok(posedirs)
}

/// Reads the parents from `kintree_table`: the root's is -1 (or its u32 form) and every
/// other joint's precedes it.
fn read_parents<R: std::io::Read + std::io::Seek>(
    npz: &mut NpzIn<R>,
    file: &str,
) -> Result<[Option<usize>; NUM_JOINTS]> {
    let kt = npz.require_i64("kintree_table", "(2, 55)")?;
    check_shape(file, "kintree_table", &kt.shape, &[Some(2), Some(55)], "(2, 55)")?;
    let mut parents = [None; NUM_JOINTS];
    for (j, p) in parents.iter_mut().enumerate() {
        let raw = kt.data[j];
        if j == 0 {
            if raw != -1 && raw != i64::from(u32::MAX) {
                return Err(BodyError::BadValue {
                    file: file.to_string(),
                    key: "kintree_table".into(),
                    reason: format!("root parent is {raw}, expected -1 or 4294967295"),
                });
            }
        } else if raw < 0 || raw as usize >= j {
            return Err(BodyError::BadValue {
                file: file.to_string(),
                key: "kintree_table".into(),
                reason: format!("joint {j} has parent {raw}; parents must precede their children"),
            });
        } else {
            *p = Some(raw as usize);
        }
    }
    Ok(parents)
}

/// Vertex count of the official SMPL-X topology.
const SMPLX_VERTICES: usize = 10_475;

/// How a file's `shapedirs` columns divide into shape and expression, as the SMPL-X release
/// lays them out: 2020 files (400 or more columns) hold 300 shape then expression columns;
/// older files of the SMPL-X topology hold 10 shape then expression columns. Any other file
/// (the built-in body, another topology) is all shape.
pub(crate) fn shape_expression_split(vertices: usize, columns: usize) -> (usize, usize) {
    if columns >= 400 {
        (300, columns - 300)
    } else if vertices == SMPLX_VERTICES && columns > 10 {
        (10, columns - 10)
    } else {
        (columns, 0)
    }
}

/// Splits `[v][c][b]` columns into the first `nb` (shape) and the next `ne` (expression).
fn split_columns(data: &[f32], nb: usize, ne: usize) -> (Vec<f32>, Vec<f32>) {
    let width = nb + ne;
    let rows = data.len().checked_div(width).unwrap_or(0);
    let mut shape = Vec::with_capacity(rows * nb);
    let mut expr = Vec::with_capacity(rows * ne);
    for row in data.chunks_exact(width.max(1)) {
        shape.extend_from_slice(&row[..nb]);
        expr.extend_from_slice(&row[nb..]);
    }
    (shape, expr)
}

fn read_hands<R: std::io::Read + std::io::Seek>(
    npz: &mut NpzIn<R>,
    file: &str,
) -> Result<Option<(HandPca, HandPca)>> {
    let keys = ["hands_componentsl", "hands_meanl", "hands_componentsr", "hands_meanr"];
    if !keys.iter().all(|k| npz.has(k)) {
        return Ok(None);
    }
    let mut side = |ck: &str, mk: &str| -> Result<HandPca> {
        let c = npz.require_f64(ck, "(n, 45)")?;
        check_shape(file, ck, &c.shape, &[None, Some(45)], "(n, 45)")?;
        let m = npz.require_f64(mk, "(45,)")?;
        check_shape(file, mk, &m.shape, &[Some(45)], "(45,)")?;
        Ok(HandPca { components: c.data, mean: m.data })
    };
    let l = side("hands_componentsl", "hands_meanl")?;
    let r = side("hands_componentsr", "hands_meanr")?;
    Ok(Some((l, r)))
}

#[cfg(test)]
mod tests {
    use super::{shape_expression_split, split_columns};

    /// The SMPL-X release's layouts: 2020 (300 + 100), v1.0 of the SMPL-X topology (10 + 10),
    /// and everything else all shape.
    #[test]
    fn shapedirs_columns_split_as_the_smplx_release_lays_them_out() {
        assert_eq!(shape_expression_split(10_475, 400), (300, 100));
        assert_eq!(shape_expression_split(10_475, 20), (10, 10));
        assert_eq!(shape_expression_split(10_475, 10), (10, 0));
        assert_eq!(shape_expression_split(9_383, 20), (20, 0));
        assert_eq!(shape_expression_split(6, 400), (300, 100));
        let data: Vec<f32> = (0..12).map(|x| x as f32).collect();
        let (s, e) = split_columns(&data, 2, 1);
        assert_eq!(s, [0.0, 1.0, 3.0, 4.0, 6.0, 7.0, 9.0, 10.0]);
        assert_eq!(e, [2.0, 5.0, 8.0, 11.0]);
    }
}
