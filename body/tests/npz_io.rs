//! Loading model files: round trip of the built-in body, accepted dtypes and layouts, and
//! errors that name the key for malformed files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Arr, synthetic, write_npz};
use lingo_body::{BodyError, BodyModel, BodyParams};

#[test]
fn write_npz_then_load_gives_the_same_model() {
    let m = BodyModel::builtin();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("builtin.npz");
    m.write_npz(&path).unwrap();
    let back = BodyModel::load(&path).unwrap();
    assert!(back == *m, "reloaded model differs");
    assert_eq!(back.rest_joints(), m.rest_joints());
    assert_eq!(back.mirror_correspondence(), m.mirror_correspondence());
    let mut a = m.info();
    let b = back.info();
    assert_eq!(b.source, path.display().to_string());
    a.source = b.source.clone();
    assert_eq!(a, b);
    let pose = vec![0.2; 165];
    let p = BodyParams { betas: &[0.5, 0.5], pose: &pose, trans: [0.0; 3] };
    assert_eq!(m.skin(&p).unwrap(), back.skin(&p).unwrap());
}

#[test]
fn info_reports_counts_and_serialises() {
    let m = BodyModel::builtin();
    let info = m.info();
    assert_eq!(info.source, "built-in");
    assert_eq!(info.vertices, m.v_template().len());
    assert_eq!(info.faces, m.faces().len());
    assert_eq!(info.joints, 55);
    assert_eq!(info.betas, 10);
    assert!(!info.has_pose_correctives && !info.has_hand_pca && info.has_mirror_correspondence);
    let json = serde_json::to_value(&info).unwrap();
    assert_eq!(json["vertices"], info.vertices);
    assert!(json["standing_height_m"].as_f64().unwrap() > 1.5);
}

fn load_with(arrays: Vec<(&'static str, Arr)>, fortran: &[&str]) -> Result<BodyModel, BodyError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.npz");
    write_npz(&path, &arrays, fortran);
    BodyModel::load(&path)
}

fn without(key: &str) -> Vec<(&'static str, Arr)> {
    synthetic().arrays().into_iter().filter(|(k, _)| *k != key).collect()
}

fn replace(key: &'static str, a: Arr) -> Vec<(&'static str, Arr)> {
    let mut v = without(key);
    v.push((key, a));
    v
}

#[test]
fn missing_key_is_named() {
    let err = load_with(without("J_regressor"), &[]).unwrap_err();
    assert!(matches!(&err, BodyError::MissingKey { key, .. } if key == "J_regressor"), "{err:?}");
    assert!(err.to_string().contains("J_regressor") && err.to_string().contains("model.npz"));
}

#[test]
fn misshapen_array_names_key_expected_and_found_shape() {
    let err =
        load_with(replace("weights", Arr::F64(vec![6, 54], vec![0.0; 6 * 54])), &[]).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("weights") && msg.contains("(6, 55)") && msg.contains("[6, 54]"), "{msg}");
    let err =
        load_with(replace("kintree_table", Arr::I64(vec![55], vec![0; 55])), &[]).unwrap_err();
    assert!(err.to_string().contains("kintree_table"), "{err}");
}

#[test]
fn wrong_dtype_names_key() {
    let err =
        load_with(replace("v_template", Arr::Bool(vec![6, 3], vec![true; 18])), &[]).unwrap_err();
    assert!(matches!(&err, BodyError::BadDtype { key, .. } if key == "v_template"), "{err:?}");
    assert!(err.to_string().contains("|b1") || err.to_string().contains("b1"), "{err}");
    // float indices that are not whole numbers
    let err = load_with(replace("f", Arr::F32(vec![3, 3], vec![0.5; 9])), &[]).unwrap_err();
    assert!(err.to_string().contains("`f`"), "{err}");
}

#[test]
fn bad_values_are_rejected_with_the_key() {
    let err = load_with(replace("f", Arr::I32(vec![1, 3], vec![0, 1, 6])), &[]).unwrap_err();
    assert!(err.to_string().contains("`f`") && err.to_string().contains("vertex 6"), "{err}");
    let mut kin: Vec<i64> =
        lingo_body::joints::SMPLX_PARENTS.iter().map(|&p| i64::from(p)).collect();
    kin[5] = 30; // parent after child
    kin.extend(0..55);
    let err = load_with(replace("kintree_table", Arr::I64(vec![2, 55], kin)), &[]).unwrap_err();
    assert!(
        err.to_string().contains("kintree_table") && err.to_string().contains("joint 5"),
        "{err}"
    );
    let mut vt = synthetic().v_template;
    vt[4] = f64::NAN;
    let err = load_with(replace("v_template", Arr::F64(vec![6, 3], vt)), &[]).unwrap_err();
    assert!(
        err.to_string().contains("v_template") && err.to_string().contains("not finite"),
        "{err}"
    );
}

#[test]
fn pickle_and_non_npz_files_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let pkl = dir.path().join("SMPLX_NEUTRAL.pkl");
    std::fs::write(&pkl, b"\x80\x02}q\x00.").unwrap();
    let msg = BodyModel::load(&pkl).unwrap_err().to_string();
    assert!(msg.contains(".npz") && msg.contains("SMPLX_NEUTRAL.pkl"), "{msg}");
    let junk = dir.path().join("junk.npz");
    std::fs::write(&junk, b"not a zip at all").unwrap();
    let msg = BodyModel::load(&junk).unwrap_err().to_string();
    assert!(msg.contains("junk.npz"), "{msg}");
    let msg = BodyModel::load(dir.path().join("absent.npz")).unwrap_err().to_string();
    assert!(msg.contains("absent.npz"), "{msg}");
    assert!(BodyModel::from_npz_bytes(b"PK\x03\x04garbage", "bytes").is_err());
}

#[test]
fn accepts_f64_int64_fortran_order_and_minus_one_root() {
    let s = synthetic();
    let reference = load_with(s.arrays(), &[]).unwrap();
    let nv = s.nv;
    // J_regressor in Fortran order: element [j, v] at v * 55 + j
    let mut jr_f = vec![0.0; 55 * nv];
    for j in 0..55 {
        for v in 0..nv {
            jr_f[v * 55 + j] = s.j_regressor[j * nv + v];
        }
    }
    let mut kin: Vec<i64> =
        lingo_body::joints::SMPLX_PARENTS.iter().map(|&p| i64::from(p)).collect();
    kin.extend(0..55);
    let mut arrays = without("J_regressor");
    arrays.retain(|(k, _)| *k != "kintree_table" && *k != "f");
    arrays.push(("J_regressor", Arr::F64(vec![55, nv as u64], jr_f)));
    arrays.push(("kintree_table", Arr::I64(vec![2, 55], kin)));
    arrays.push(("f", Arr::I64(vec![3, 3], s.faces.iter().map(|&x| i64::from(x)).collect())));
    let m = load_with(arrays, &["J_regressor"]).unwrap();
    assert!(m == reference);
    assert_eq!(m.parents()[0], None);
    assert_eq!(m.parents()[20], Some(18));
}

#[test]
fn hand_pca_is_read_and_expands_to_hand_poses() {
    let mut arrays = synthetic().arrays();
    let comps: Vec<f64> = (0..6 * 45).map(|i| (i % 45) as f64 * 0.01 + (i / 45) as f64).collect();
    let mean: Vec<f64> = (0..45).map(|i| i as f64 * 0.001).collect();
    arrays.push(("hands_componentsl", Arr::F64(vec![6, 45], comps.clone())));
    arrays.push(("hands_meanl", Arr::F64(vec![45], mean.clone())));
    arrays.push((
        "hands_componentsr",
        Arr::F32(vec![6, 45], comps.iter().map(|&x| x as f32).collect()),
    ));
    arrays.push(("hands_meanr", Arr::F64(vec![45], mean.clone())));
    let m = load_with(arrays, &[]).unwrap();
    assert!(m.info().has_hand_pca);
    let hp = m.hand_pose_from_pca(&[1.0, 0.0, 2.0], &[]).unwrap();
    assert_eq!(hp.len(), 90);
    for k in 0..45 {
        let want = mean[k] + comps[k] + 2.0 * comps[2 * 45 + k];
        assert!((hp[k] - want).abs() < 1e-12);
        assert_eq!(hp[45 + k], mean[k]);
    }
    assert!(m.hand_pose_from_pca(&[0.0; 7], &[]).is_err());
}

#[test]
fn corrupted_and_truncated_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.npz");
    write_npz(&good, &synthetic().arrays(), &[]);
    let bytes = std::fs::read(&good).unwrap();
    // truncations at many lengths
    for cut in (0..bytes.len()).step_by(97) {
        let r = BodyModel::from_npz_bytes(&bytes[..cut], "cut");
        assert!(r.is_err(), "truncated at {cut} still loaded");
    }
    // single-byte corruptions: must never panic (they may or may not be detected)
    let mut rng = common::Lcg(99);
    for _ in 0..300 {
        let mut b = bytes.clone();
        let i = ((rng.next() + 1.0) * 0.5 * b.len() as f64) as usize % b.len();
        b[i] ^= 0x5a;
        let _ = BodyModel::from_npz_bytes(&b, "flipped");
    }
    // a header that claims far more data than is stored
    let huge = dir.path().join("huge.npz");
    let raw = [("weights", common::raw_npy_f64("(100000000000, 55)", &[0.0; 6 * 55]))];
    common::write_npz_raw(&huge, &without("weights"), &[], &raw);
    let err = BodyModel::load(&huge).unwrap_err();
    assert!(matches!(&err, BodyError::BadShape { key, .. } if key == "weights"), "{err:?}");
    // the hand-written member itself is well formed: with the right shape it loads
    let ok = dir.path().join("ok.npz");
    let mut w = vec![0.0; 6 * 55];
    for v in 0..6 {
        w[v * 55] = 1.0;
    }
    common::write_npz_raw(
        &ok,
        &without("weights"),
        &[],
        &[("weights", common::raw_npy_f64("(6, 55)", &w))],
    );
    assert!(BodyModel::load(&ok).is_ok());
}

#[test]
fn written_members_carry_the_zip_epoch_not_the_time_of_writing() {
    // A fixed date makes the same arrays the same file (synth's motion.npz, compared byte for
    // byte by the end-to-end determinism test).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.npz");
    let mut out = lingo_body::npz::NpzOut::create(&path).unwrap();
    out.array("trans", &[2, 3], [0.0f64, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
    out.unicode("gender", "neutral").unwrap();
    out.finish().unwrap();
    let mut zip = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
    assert_eq!(zip.len(), 2);
    for i in 0..zip.len() {
        let member = zip.by_index(i).unwrap();
        let t = member.last_modified();
        let date = (t.year(), t.month(), t.day(), t.hour(), t.minute(), t.second());
        assert_eq!(date, (1980, 1, 1, 0, 0, 0), "{}", member.name());
    }
}

/// The synthetic model with `columns` shapedirs columns whose expression part (from column
/// `shape` on) is large, so that skinning it by mistake would move the vertices.
fn with_columns(columns: usize, shape: usize) -> (Vec<(&'static str, Arr)>, Vec<f32>) {
    let s = synthetic();
    let sd: Vec<f32> = (0..s.nv * 3 * columns)
        .map(|i| {
            let b = i % columns;
            let base = ((i * 13 % 7) as f32 - 3.0) * 0.01;
            if b < shape { base } else { 10.0 + base }
        })
        .collect();
    (replace("shapedirs", Arr::F32(vec![s.nv as u64, 3, columns as u64], sd.clone())), sd)
}

/// Issue 18 item 8: a 2020 file's 400 columns are 300 shape and 100 expression; betas index
/// the shape columns only, expression is neither counted nor skinned, and the file writes back
/// with all 400 columns.
#[test]
fn smplx_2020_shapedirs_count_300_shape_and_100_expression_columns() {
    let (arrays, sd) = with_columns(400, 300);
    let m = load_with(arrays, &[]).unwrap();
    assert_eq!((m.num_betas(), m.num_expression()), (300, 100));
    let info = m.info();
    assert_eq!((info.betas, info.expression), (300, 100));
    assert_eq!(m.shapedirs().len(), m.num_vertices() * 3 * 300);

    // every shape column is usable; a 301st coefficient is refused rather than skinned
    let pose = vec![0.1; 165];
    let betas: Vec<f64> = (0..300).map(|b| ((b % 5) as f64 - 2.0) * 0.1).collect();
    let out = m.skin(&BodyParams { betas: &betas, pose: &pose, trans: [0.0; 3] }).unwrap();
    let s = synthetic();
    let f = |x: f64| f64::from(x as f32);
    let vt: Vec<[f64; 3]> = s.v_template.chunks(3).map(|c| [f(c[0]), f(c[1]), f(c[2])]).collect();
    let sd64: Vec<f64> = sd.iter().map(|&x| f64::from(x)).collect();
    let pd: Vec<f64> = s.posedirs.iter().map(|&x| f(x)).collect();
    let (_, want) = common::reference_pose(
        &vt,
        &sd64,
        400,
        Some(&pd),
        &s.j_regressor,
        &s.weights,
        &betas,
        &pose,
        [0.0; 3],
    );
    for (a, b) in out.vertices.iter().zip(&want) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-5, "vertex differs: {a:?} vs {b:?}");
        }
    }
    let too_many = vec![0.0; 301];
    assert!(m.skin(&BodyParams { betas: &too_many, pose: &pose, trans: [0.0; 3] }).is_err());

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("back.npz");
    m.write_npz(&path).unwrap();
    let back = BodyModel::load(&path).unwrap();
    assert!(back == m, "the written file does not load back as the same model");
    assert_eq!((back.num_betas(), back.num_expression()), (300, 100));
}

/// Files of another topology (the built-in body's, or a custom model's) are all shape, and an
/// older SMPL-X-layout file of under 400 columns is not split unless it has the SMPL-X
/// vertex count.
#[test]
fn files_of_other_topologies_are_all_shape_columns() {
    for columns in [2usize, 16, 20, 399] {
        let (arrays, _) = with_columns(columns, columns);
        let m = load_with(arrays, &[]).unwrap();
        assert_eq!((m.num_betas(), m.num_expression()), (columns, 0), "{columns} columns");
    }
    let b = BodyModel::builtin().info();
    assert_eq!((b.betas, b.expression), (10, 0));
}
