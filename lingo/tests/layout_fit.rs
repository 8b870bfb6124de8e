//! Issue 18's "done when" for layouts: a take labelled with the Qualisys Sports names and a
//! Vicon Nexus take with `Subject:`-prefixed Plug-in Gait names, each made from the built-in
//! body (full-mesh skinning at the layout's landmark placements) and written as C3D by
//! `scripts/c3d-fixtures.py`'s writer, are imported with `lingo capture import` and fitted
//! with `lingo postprocess --layout` (and with the take's own layout) with no hand editing:
//! every layout marker is matched and seen, the per-marker residual column holds one finite
//! residual per marker, and the fit's marker RMS is small. A vertex layout is refused for
//! another body model with a message naming both.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lingo_body::{BodyModel, BodyParams, MarkerLayout};
use lingo_postprocess::store::{StorePaths, read_parquet};
use lingo_schemas::FrameRow;

const RATE_HZ: f64 = 60.0;
const FRAMES: usize = 120;

fn lingo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lingo"))
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// A 2 s motion: stepping in place, arms swinging, the body turning and walking forward.
fn pose_at(t: f64) -> (Vec<f64>, [f64; 3]) {
    let w = std::f64::consts::TAU * 0.75 * t;
    let mut pose = vec![0.0; lingo_body::POSE_LEN];
    pose[1] = 0.4 * t; // root yaw
    pose[3] = -0.5 * w.sin().max(0.0); // left hip flexion
    pose[6] = -0.5 * (-w.sin()).max(0.0); // right hip
    pose[12] = 0.9 * w.sin().max(0.0); // left knee
    pose[15] = 0.9 * (-w.sin()).max(0.0); // right knee
    pose[3 * 16 + 2] = -0.9 + 0.3 * w.cos(); // left shoulder down from the T
    pose[3 * 17 + 2] = 0.9 + 0.3 * w.cos(); // right shoulder
    pose[3 * 18 + 1] = 0.6 + 0.3 * w.sin(); // left elbow
    pose[3 * 19 + 1] = -0.6 - 0.3 * w.sin(); // right elbow
    (pose, [0.1 * t, 0.95, 0.3 * t])
}

/// The layout's markers on the skinned built-in body, VICON frame (Z up, millimetres).
fn synthesize(layout: &MarkerLayout) -> Vec<Vec<[f64; 3]>> {
    let model = BodyModel::builtin();
    let bound = layout.bind(model).unwrap();
    let mut ws = model.workspace();
    let betas = [0.4, -0.3, 0.2];
    (0..FRAMES)
        .map(|f| {
            let (pose, trans) = pose_at(f as f64 / RATE_HZ);
            model.skin_into(&BodyParams { betas: &betas, pose: &pose, trans }, &mut ws).unwrap();
            let markers = bound.positions(ws.vertices()).unwrap();
            // canonical (Y up, m) -> VICON (Z up, mm): a proper rotation about X
            markers.iter().map(|p| [p[0] * 1e3, -p[2] * 1e3, p[1] * 1e3]).collect()
        })
        .collect()
}

/// Writes `frames` as an Intel float C3D with these labels by the fixtures script's writer;
/// `None` (skipped with a note, failing under CI) without python3.
fn write_c3d(
    dir: &Path,
    name: &str,
    labels: &[String],
    frames: &[Vec<[f64; 3]>],
) -> Option<PathBuf> {
    let json = dir.join(format!("{name}.json"));
    let c3d = dir.join(format!("{name}.c3d"));
    let body = serde_json::json!({ "labels": labels, "points": frames, "rate": RATE_HZ });
    std::fs::write(&json, body.to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/c3d-fixtures.py");
    let code = "import importlib.util, json, sys\n\
                spec = importlib.util.spec_from_file_location('fx', sys.argv[1])\n\
                fx = importlib.util.module_from_spec(spec); spec.loader.exec_module(fx)\n\
                d = json.load(open(sys.argv[2]))\n\
                fx.write_c3d(sys.argv[3], fx.INTEL, d['points'], d['rate'], 1, -1.0, labels=d['labels'])\n";
    let Ok(out) =
        Command::new("python3").arg("-c").arg(code).arg(&script).arg(&json).arg(&c3d).output()
    else {
        lingo_testdata::missing("python3", "install python3");
        return None;
    };
    assert!(out.status.success(), "c3d writer: {}", text(&out));
    Some(c3d)
}

/// `lingo capture import FILE --out TAKES --layout LAYOUT`; the take's id.
fn import(file: &Path, takes: &Path, layout: &str) -> String {
    let out = lingo()
        .args(["capture", "import"])
        .arg(file)
        .arg("--out")
        .arg(takes)
        .args(["--layout", layout])
        .output()
        .unwrap();
    assert!(out.status.success(), "import failed: {}", text(&out));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let dir = stdout.lines().find_map(|l| l.strip_prefix("take ")).expect("no take line");
    Path::new(dir).file_name().unwrap().to_string_lossy().into_owned()
}

/// `lingo postprocess --takes TAKES --out STORE [ARGS]`; the run report.
fn postprocess(takes: &Path, store: &Path, args: &[&str]) -> serde_json::Value {
    let report = store.with_extension("report.json");
    let out = lingo()
        .arg("postprocess")
        .arg("--takes")
        .arg(takes)
        .arg("--out")
        .arg(store)
        .arg("--report")
        .arg(&report)
        .args(["--variants", "1"])
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "postprocess failed: {}", text(&out));
    serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap()
}

/// Checks one fitted take: no layout marker unseen, RMS small, one residual per marker.
fn check_fit(report: &serde_json::Value, store: &Path, take_id: &str, layout: &MarkerLayout) {
    let t = report["takes"].as_array().unwrap().iter().find(|t| t["take_id"] == take_id).unwrap();
    assert_eq!(t["status"], "processed", "{t}");
    let warnings = t["warnings"].to_string();
    assert!(!warnings.contains("never seen"), "{take_id}: {warnings}");
    assert!(!warnings.contains("matched by name against"), "{take_id}: {warnings}");
    let rms = t["fit_rms_mm_mean"].as_f64().unwrap();
    println!("{take_id} ({}): mean marker RMS {rms:.2} mm", layout.name);
    assert!(rms < 3.0, "{take_id}: mean marker RMS {rms} mm");
    let file = StorePaths::new(store).frames_dir("none", take_id).join("original.parquet");
    let rows: Vec<FrameRow> = read_parquet(&file).unwrap();
    assert_eq!(rows.len(), 60, "2 s at 30 fps");
    for r in &rows {
        assert_eq!(r.marker_residual_m.len(), layout.markers.len());
        assert!(r.marker_residual_m.iter().all(|v| v.is_finite()), "frame {}", r.frame_index);
        // the stored RMS is the RMS of the stored residuals
        let n = r.marker_residual_m.len() as f32;
        let rms = (r.marker_residual_m.iter().map(|v| v * v).sum::<f32>() / n).sqrt();
        assert!((rms - r.marker_rms_m).abs() < 1e-4, "{rms} vs {}", r.marker_rms_m);
    }
}

#[test]
fn qualisys_and_nexus_prefixed_takes_import_and_fit_by_layout() {
    let dir = tempfile::tempdir().unwrap();
    let qualisys = MarkerLayout::named("qualisys-sports").unwrap();
    let pig = MarkerLayout::named("plug-in-gait").unwrap();
    // QTM's own files spell one of them `RelbowOut`: matched without case
    let q_labels: Vec<String> = qualisys
        .names()
        .iter()
        .map(|n| if *n == "RElbowOut" { "RelbowOut".to_string() } else { n.to_string() })
        .collect();
    let n_labels: Vec<String> = pig.names().iter().map(|n| format!("Ann:{n}")).collect();
    let Some(q_c3d) = write_c3d(dir.path(), "qualisys", &q_labels, &synthesize(&qualisys)) else {
        return;
    };
    let n_c3d = write_c3d(dir.path(), "nexus", &n_labels, &synthesize(&pig)).unwrap();

    // each take fitted with the layout given on the command line
    let (q_takes, n_takes) = (dir.path().join("q_takes"), dir.path().join("n_takes"));
    let q_id = import(&q_c3d, &q_takes, "qualisys-sports");
    let n_id = import(&n_c3d, &n_takes, "plug-in-gait");
    let q_store = dir.path().join("q_store");
    let r = postprocess(&q_takes, &q_store, &["--layout", "qualisys-sports", "--sheets"]);
    check_fit(&r, &q_store, &q_id, &qualisys);
    let sheet = q_store.join("_reports").join("sheets").join(format!("{q_id}.png"));
    let png = std::fs::read(&sheet).unwrap();
    assert_eq!(&png[1..4], b"PNG", "{}", sheet.display());
    // a layout file works as well as a shipped name
    let pig_file = dir.path().join("pig.json");
    std::fs::write(&pig_file, pig.to_json()).unwrap();
    let n_store = dir.path().join("n_store");
    let r = postprocess(&n_takes, &n_store, &["--layout", pig_file.to_str().unwrap()]);
    check_fit(&r, &n_store, &n_id, &pig);

    // both takes in one folder, each fitted with the layout its manifest names
    let both = dir.path().join("both");
    let q2 = import(&q_c3d, &both, "qualisys-sports");
    let n2 = import(&n_c3d, &both, "plug-in-gait");
    let store = dir.path().join("store");
    let r = postprocess(&both, &store, &[]);
    check_fit(&r, &store, &q2, &qualisys);
    check_fit(&r, &store, &n2, &pig);
}

#[test]
fn a_vertex_layout_is_refused_for_another_body_model() {
    let dir = tempfile::tempdir().unwrap();
    // the built-in body with its vertices re-ordered is another mesh to a vertex layout
    let model = dir.path().join("OTHER_BODY.npz");
    write_reordered_body(&model);
    let takes = dir.path().join("takes");
    std::fs::create_dir_all(&takes).unwrap();
    let out = lingo()
        .arg("postprocess")
        .arg("--takes")
        .arg(&takes)
        .arg("--out")
        .arg(dir.path().join("store"))
        .arg("--body-model")
        .arg(&model)
        .args(["--layout", "builtin"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let t = text(&out);
    assert!(t.contains("'builtin'") && t.contains("OTHER_BODY.npz"), "{t}");
    // a landmark layout is accepted for it
    let out = lingo()
        .arg("postprocess")
        .arg("--takes")
        .arg(&takes)
        .arg("--out")
        .arg(dir.path().join("store"))
        .arg("--body-model")
        .arg(&model)
        .args(["--layout", "plug-in-gait"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));

    // a take whose manifest names the built-in vertex layout fails on that body, naming both
    let layout = MarkerLayout::builtin();
    let labels: Vec<String> = layout.names().iter().map(|n| n.to_string()).collect();
    let Some(c3d) = write_c3d(dir.path(), "csm_names", &labels, &synthesize(layout)) else {
        return;
    };
    import(&c3d, &takes, "builtin");
    let out = lingo()
        .arg("postprocess")
        .arg("--takes")
        .arg(&takes)
        .arg("--out")
        .arg(dir.path().join("store"))
        .arg("--body-model")
        .arg(&model)
        .output()
        .unwrap();
    assert!(!out.status.success(), "{}", text(&out));
    let t = text(&out);
    assert!(t.contains("'builtin'") && t.contains("OTHER_BODY.npz") && t.contains("FAILED"), "{t}");
}

/// The built-in body with its vertex order reversed, as an SMPL-X npz.
fn write_reordered_body(path: &Path) {
    use lingo_body::NUM_JOINTS;
    let m = BodyModel::builtin();
    let (nv, nb) = (m.num_vertices(), m.num_betas());
    let old = |k: usize| nv - 1 - k;
    let mut out = lingo_body::npz::NpzOut::create(path).unwrap();
    let v: Vec<f64> = (0..nv).flat_map(|k| m.v_template()[old(k)]).collect();
    out.array("v_template", &[nv as u64, 3], v.iter().copied()).unwrap();
    let f: Vec<u32> =
        m.faces().iter().flat_map(|f| f.map(|i| (nv - 1 - i as usize) as u32)).collect();
    out.array("f", &[m.faces().len() as u64, 3], f.iter().copied()).unwrap();
    let sd = m.shapedirs();
    let s: Vec<f32> =
        (0..nv).flat_map(|k| sd[old(k) * 3 * nb..(old(k) + 1) * 3 * nb].to_vec()).collect();
    out.array("shapedirs", &[nv as u64, 3, nb as u64], s.iter().copied()).unwrap();
    let pf = lingo_body::model::POSE_FEATURES;
    out.array("posedirs", &[nv as u64, 3, pf as u64], std::iter::repeat_n(0.0f32, nv * 3 * pf))
        .unwrap();
    let jr = m.j_regressor();
    let r: Vec<f64> =
        (0..NUM_JOINTS).flat_map(|j| (0..nv).map(move |k| jr[j * nv + old(k)])).collect();
    out.array("J_regressor", &[NUM_JOINTS as u64, nv as u64], r.iter().copied()).unwrap();
    let mut kin = vec![0i64; 2 * NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        kin[j] = m.parents()[j].map_or(-1, |p| p as i64);
        kin[NUM_JOINTS + j] = j as i64;
    }
    out.array("kintree_table", &[2, NUM_JOINTS as u64], kin.iter().copied()).unwrap();
    let dense = m.weights().to_dense();
    let w: Vec<f64> = (0..nv)
        .flat_map(|k| dense[old(k) * NUM_JOINTS..(old(k) + 1) * NUM_JOINTS].to_vec())
        .collect();
    out.array("weights", &[nv as u64, NUM_JOINTS as u64], w.iter().copied()).unwrap();
    out.finish().unwrap();
}
