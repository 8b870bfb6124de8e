//! The importers on miniatures written in the exact dataset layouts by
//! `scripts/make-import-fixtures.py` (python3 with numpy): AMASS against the analytic motion
//! it was made from (the Z-up to Y-up turn, 60 fps to 30), HumanML3D texts cutting clips, the
//! LINGO release's takes, merged clips and occupancy scenes, BVH through the retargeter, and
//! every kind of bad input named in its error while the other files are imported.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use lingo_body::BodyModel;
use lingo_postprocess::import::writer::ImportSettings;
use lingo_postprocess::import::{amass, bvh, lingo_release};
use lingo_postprocess::reader::Store;
use lingo_postprocess::store::{NO_SCENE, SCENE_GRID_FILE, TakeSource};
use lingo_scene::grid::OccupancyGrid;
use lingo_schemas::{GoalKind, Hand, Stage};
use nalgebra::{Rotation3, Vector3};

/// The fixtures, made once per test binary; `None` (skipped, or a failure under CI) without
/// python3 and numpy.
fn fixtures() -> Option<&'static Path> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        let ok = std::process::Command::new("python3")
            .args(["-c", "import numpy"])
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            return None;
        }
        let dir = tempfile::tempdir().unwrap().keep();
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/make-import-fixtures.py");
        let o = std::process::Command::new("python3").arg(script).arg(&dir).output().unwrap();
        assert!(o.status.success(), "fixtures: {}", String::from_utf8_lossy(&o.stderr));
        Some(dir)
    })
    .as_deref()
    .or_else(|| {
        lingo_testdata::missing("python3 with numpy", ".ci/run installs numpy (pip install numpy)");
        None
    })
}

fn amass_opts<'a>(model: &'a BodyModel, texts: Option<&'a Path>) -> amass::AmassOptions<'a> {
    amass::AmassOptions { model, model_id: "builtin", texts }
}

#[test]
fn amass_is_turned_to_y_up_and_60_fps_gives_half_the_frames() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let model = BodyModel::builtin();
    let file = fx.join("amass/walk_poses.npz");
    let r = amass::import(&file, store.path(), ImportSettings::default(), amass_opts(model, None))
        .unwrap();
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    let s = Store::open(store.path()).unwrap();
    let t = &s.manifest().takes[0];
    assert_eq!(
        (t.take_id.as_str(), t.scene_id.as_str(), t.source),
        ("amass-walk_poses", NO_SCENE, TakeSource::Amass)
    );
    assert!(t.mirrored && !t.source_mirrored);
    let frames = s.take_frames("amass-walk_poses", false).unwrap();
    // 121 frames over 2 s at 60 fps: 61 at 30 fps
    assert_eq!(frames.len(), 61);
    assert_eq!(s.take_frames("amass-walk_poses", true).unwrap().len(), 61);
    let j0 = Vector3::from(model.shaped_joints(&[0.0; 10]).unwrap()[0]);
    let turn = Rotation3::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
    let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    for (k, f) in frames.iter().enumerate() {
        let t = k as f64 / 30.0;
        // Z up: the pelvis is at trans + J0 = (0, t, 0.9) + J0; Y up: (x, z, -y) of that
        let p = Vector3::new(0.0, t, 0.9) + j0;
        let want = Vector3::new(p.x, p.z, -p.y);
        let got = Vector3::from(f.joints[0].map(f64::from));
        assert!((got - want).norm() < 1e-4, "frame {k}: pelvis {got:?}, expected {want:?}");
        let root = Rotation3::new(Vector3::new(f.poses[0], f.poses[1], f.poses[2]).map(f64::from));
        assert!((root.matrix() - (turn * yaw).matrix()).norm() < 1e-5, "frame {k}: root");
        // the elbow swing 0.3 sin(2 pi t), sampled at 30 fps
        let elbow = f64::from(f.poses[3 * 18 + 1]);
        assert!((elbow - 0.3 * (2.0 * std::f64::consts::PI * t).sin()).abs() < 1e-5, "frame {k}");
    }
    let clips = s.clips().unwrap();
    assert_eq!(clips.len(), 2, "one clip and its mirror");
    assert_eq!((clips[0].start_frame, clips[0].end_frame, clips[0].text.as_str()), (0, 61, ""));
}

#[test]
fn humanml3d_texts_cut_clips_with_their_sentences() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let model = BodyModel::builtin();
    let texts = fx.join("humanml3d");
    let settings = ImportSettings { mirror: false, ..ImportSettings::default() };
    let r =
        amass::import(&fx.join("amass"), store.path(), settings, amass_opts(model, Some(&texts)))
            .unwrap();
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    let s = Store::open(store.path()).unwrap();
    let ids: Vec<&str> = s.manifest().takes.iter().map(|t| t.take_id.as_str()).collect();
    assert_eq!(ids, ["amass-sub-jump_poses", "amass-walk_poses"]);
    // 90 frames at 30 fps (mocap_frame_rate) stay 90
    assert_eq!(s.take_frames("amass-sub-jump_poses", false).unwrap().len(), 90);
    let clips = s.clips().unwrap();
    let walk: Vec<_> = clips.iter().filter(|c| c.take_id == "amass-walk_poses").collect();
    assert_eq!(walk.len(), 2);
    assert_eq!((walk[0].start_frame, walk[0].end_frame), (0, 61));
    assert_eq!(walk[0].text, "a person walks forward.");
    assert_eq!(walk[0].text_variants, ["someone strolls ahead."]);
    // 0.0#1.6 s: frames 0..48
    assert_eq!((walk[1].start_frame, walk[1].end_frame), (0, 48));
    assert_eq!(walk[1].text, "the person takes a few steps.");
    assert!(!walk[1].text_variants.is_empty(), "rule paraphrases for a single sentence");
    let frames = s.take_frames("amass-walk_poses", false).unwrap();
    assert_eq!(walk[1].goal, Some(frames[47].joints[0]));
    assert_eq!(walk[1].goal_kind, GoalKind::Pelvis);
}

#[test]
fn bad_amass_files_and_texts_are_named_and_the_others_imported() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let model = BodyModel::builtin();
    let r = amass::import(
        &fx.join("amass-mixed"),
        store.path(),
        ImportSettings::default(),
        amass_opts(model, None),
    )
    .unwrap();
    let mut failed: Vec<(String, String)> = r
        .failed
        .iter()
        .map(|f| (f.file.file_name().unwrap().to_string_lossy().into_owned(), f.error.clone()))
        .collect();
    failed.sort();
    assert_eq!(failed.len(), 3, "{failed:?}");
    for ((name, err), key) in failed.iter().zip(["poses", "trans", "poses"]) {
        assert!(err.contains(name.as_str()) && err.contains(key), "{name}: {err}");
    }
    assert!(failed[0].1.contains("(N, 156) or (N, 165)"), "{}", failed[0].1); // bad_shape
    assert!(failed[1].1.contains("missing"), "{}", failed[1].1); // no_trans
    assert_eq!(r.imported.len(), 2);
    assert_eq!(Store::open(store.path()).unwrap().manifest().takes.len(), 2);

    let store = tempfile::tempdir().unwrap();
    let texts = fx.join("humanml3d-bad");
    let r = amass::import(
        &fx.join("amass"),
        store.path(),
        ImportSettings::default(),
        amass_opts(model, Some(&texts)),
    )
    .unwrap();
    assert_eq!(r.failed.len(), 1);
    let e = &r.failed[0].error;
    assert!(e.contains("texts/walk_poses.txt:4:") && e.contains("expected 4"), "{e}");
    assert_eq!(r.imported.len(), 1, "the jump has its own text file");
}

#[test]
fn a_rerun_of_an_unchanged_import_rewrites_nothing() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let model = BodyModel::builtin();
    let file = fx.join("amass/walk_poses.npz");
    amass::import(&file, store.path(), ImportSettings::default(), amass_opts(model, None)).unwrap();
    let parquet = store.path().join("frames/scene=none/take=amass-walk_poses/original.parquet");
    let before = std::fs::metadata(&parquet).unwrap().modified().unwrap();
    let r = amass::import(&file, store.path(), ImportSettings::default(), amass_opts(model, None))
        .unwrap();
    assert!(r.imported[0].warnings.iter().any(|w| w.contains("unchanged")));
    assert_eq!(std::fs::metadata(&parquet).unwrap().modified().unwrap(), before);
}

#[test]
fn lingo_release_gives_takes_in_their_scenes_with_merged_clips_and_no_new_mirror() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let r =
        lingo_release::import(&fx.join("lingo-release"), store.path(), ImportSettings::default())
            .unwrap();
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    let s = Store::open(store.path()).unwrap();
    let takes = &s.manifest().takes;
    assert_eq!(takes.len(), 2);
    for (t, (id, scene, n)) in
        takes.iter().zip([("lingo-00000", "sceneA", 60), ("lingo-00001", "sceneB", 72)])
    {
        assert_eq!((t.take_id.as_str(), t.scene_id.as_str(), t.frames), (id, scene, n));
        assert_eq!(t.source, TakeSource::LingoRelease);
        assert!(
            t.source_mirrored && !t.mirrored,
            "marked as mirrored in the source, not mirrored again"
        );
        assert!(
            !store.path().join(format!("frames/scene={scene}/take={id}/mirrored.parquet")).exists()
        );
    }
    assert_eq!(s.manifest().stats.sources.get("lingo-release"), Some(&2));
    // joints are the release's: pelvis (-1 + 0.5 t, 0.9, 0), joint j at fixed offsets
    let pelvis = |g: usize| [(-1.0 + 0.5 * g as f64 / 30.0) as f32, 0.9, 0.0];
    let f1 = s.take_frames("lingo-00001", false).unwrap();
    assert_eq!(f1[5].joints[0], pelvis(65));
    assert!((f1[5].trans[1] - 0.6).abs() < 1e-6);
    assert_eq!(f1[5].poses[1], 0.5); // human_orient
    assert_eq!(f1[5].poses[3 + 3 * 17 + 2], 0.2); // human_pose at body joint 18
    assert!(
        !f1[39].contact_left && f1[40].contact_left && f1[59].contact_left && !f1[60].contact_left
    );
    let clips = s.clips().unwrap();
    assert_eq!(clips.len(), 3, "{clips:#?}");
    let walk = &clips[0];
    assert_eq!((walk.start_frame, walk.end_frame, walk.stage), (0, 60, Stage::Locomotion));
    assert_eq!(walk.goal, Some(pelvis(57)), "pelvis 3 frames before the end");
    assert_eq!(walk.text_variants, ["move ahead", "go forward"]);
    let pick = &clips[1];
    assert_eq!((pick.start_frame, pick.end_frame, pick.stage), (0, 60, Stage::Grasp));
    assert_eq!(
        (pick.hand, pick.hand_contact_frame, pick.goal_kind),
        (Some(Hand::Left), Some(40), GoalKind::Hand)
    );
    assert_eq!(pick.goal, Some(f1[40].joints[24]));
    let sit = &clips[2];
    assert_eq!((sit.start_frame, sit.end_frame, sit.stage), (24, 72, Stage::Interaction));
    assert_eq!(sit.goal, Some(pelvis(125)));
    // scenes: the box of cells x 200..220 (sceneA) / 100..150 (sceneB), y 0..40, z 180..220
    let grid = |scene: &str| {
        OccupancyGrid::load(&store.path().join("scenes").join(scene).join(SCENE_GRID_FILE)).unwrap()
    };
    let (a, b) = (grid("sceneA"), grid("sceneB"));
    assert_eq!(a.dims(), [300, 100, 400]);
    let at = |ix: f32, iy: f32, iz: f32| {
        [-3.0 + 0.02 * (ix + 0.5), 0.02 * (iy + 0.5), -4.0 + 0.02 * (iz + 0.5)]
    };
    assert!(a.occupied_at(at(210.0, 20.0, 200.0)) && !a.occupied_at(at(150.0, 20.0, 200.0)));
    assert!(!a.occupied_at(at(210.0, 40.0, 200.0)) && !a.occupied_at(at(210.0, 20.0, 220.0)));
    assert!(b.occupied_at(at(149.0, 0.0, 180.0)) && !b.occupied_at(at(210.0, 20.0, 200.0)));
    assert_eq!(a.count_occupied(), 20 * 40 * 40);
}

#[test]
fn a_malicious_pickle_is_refused_unrun_and_a_truncated_grid_named() {
    let Some(fx) = fixtures() else { return };
    let store = tempfile::tempdir().unwrap();
    let r = lingo_release::import(
        &fx.join("lingo-release-bad"),
        store.path(),
        ImportSettings::default(),
    )
    .unwrap();
    assert!(!fx.join("PWNED").exists(), "the pickle's os.system call ran");
    let errors: Vec<&str> = r.failed.iter().map(|f| f.error.as_str()).collect();
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert!(
        errors.iter().any(|e| e.contains("text_aug.pkl") && e.contains("class or function")),
        "{errors:?}"
    );
    assert!(
        errors.iter().any(|e| e.contains("sceneB.npy") && e.contains("truncated")),
        "{errors:?}"
    );
    let s = Store::open(store.path()).unwrap();
    let ids: Vec<&str> = s.manifest().takes.iter().map(|t| t.take_id.as_str()).collect();
    assert_eq!(ids, ["lingo-00000"], "the take of the good scene is imported");
    assert_ne!(s.clips().unwrap()[0].text_variants, ["move ahead", "go forward"]);

    let e = lingo_release::import(
        &fx.join("lingo-release-shape"),
        store.path(),
        ImportSettings::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("human_pose.npy") && e.contains("(N, 63)"), "{e}");
}

#[test]
fn bvh_goes_through_the_retargeter_at_30_fps() {
    let Some(file) = lingo_testdata::existing(
        Path::new(lingo_body::bvh::CMU_BVH_DIR).join("01_01.bvh"),
        lingo_testdata::ASSIMP_TESTMODELS,
    ) else {
        return;
    };
    let store = tempfile::tempdir().unwrap();
    let model = BodyModel::builtin();
    let r = bvh::import(
        &file,
        store.path(),
        ImportSettings::default(),
        model,
        "builtin",
        "walk around",
    )
    .unwrap();
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    let s = Store::open(store.path()).unwrap();
    let t = &s.manifest().takes[0];
    assert_eq!(
        (t.take_id.as_str(), t.scene_id.as_str(), t.source),
        ("bvh-01_01", NO_SCENE, TakeSource::Bvh)
    );
    let b = lingo_body::bvh::Bvh::load(&file).unwrap();
    let clip = lingo_body::retarget::retarget_bvh(&b, model).unwrap();
    let frames = s.take_frames("bvh-01_01", false).unwrap();
    // 120 fps: a quarter of the frames
    assert!((b.fps() - 120.0).abs() < 0.01);
    assert_eq!(frames.len(), (b.frames.len() - 1) / 4 + 1);
    let mut ws = model.workspace();
    for k in [0, frames.len() / 2, frames.len() - 1] {
        let (pose, trans) = clip.sample(k as f64 / 30.0);
        let params = lingo_body::BodyParams { betas: &[], pose: &pose, trans };
        model.pose_joints_into(&params, &mut ws).unwrap();
        let want = ws.joints()[0];
        let got = frames[k].joints[0];
        assert!(
            (0..3).all(|c| (f64::from(got[c]) - want[c]).abs() < 1e-4),
            "frame {k}: {got:?} vs {want:?}"
        );
    }
    let clips = s.clips().unwrap();
    assert_eq!(clips[0].text, "walk around");
    assert_eq!(clips[1].text, "walk around");
    assert!(clips[1].mirrored);
}
