//! Scene loading and spec validation, and the preview images.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::preview::{TopDownOverlay, height_color, top_down, voxel_tiles};
use lingo_scene::spec::{Interaction, SPEC_VERSION};
use lingo_scene::walkable::{WalkableMap, WalkableParams};
use lingo_scene::{
    Aabb, Affordance, Anchor, AnchorKind, InteractionSpec, Mobility, Scene, SceneError,
    SceneObject, TriMesh, VoxelStage, dual_voxels,
};

fn spec(mesh: &str, anchor: [f32; 3]) -> InteractionSpec {
    InteractionSpec {
        version: SPEC_VERSION,
        scene: "test_room".into(),
        bounds: Aabb { min: [0.0; 3], max: [4.0, 2.4, 4.0] },
        floor_y: 0.0,
        objects: vec![SceneObject {
            id: "table_0".into(),
            category: "table".into(),
            meshes: vec![mesh.into()],
            mobility: Mobility::Static,
            aabb: Aabb { min: [1.0, 0.0, 1.0], max: [2.0, 0.7, 1.6] },
            interactions: vec![Interaction {
                affordance: Affordance::PutDown,
                anchors: vec![Anchor {
                    kind: AnchorKind::Hand,
                    position: anchor,
                    heading_deg: None,
                }],
            }],
        }],
    }
}

fn table() -> TriMesh {
    TriMesh::cuboid("table", [1.0, 0.0, 1.0], [2.0, 0.7, 1.6])
}

#[test]
fn from_parts_validates_mesh_names_anchors_and_version() {
    let ok = Scene::from_parts(vec![table()], spec("table", [1.5, 0.72, 1.3])).unwrap();
    assert_eq!(ok.id, "test_room");
    assert_eq!(ok.object_meshes("table_0").unwrap()[0].name, "table");
    assert!(ok.object_meshes("nope").is_none());
    assert_eq!(ok.bounds().max, [4.0, 2.4, 4.0]);

    match Scene::from_parts(vec![table()], spec("chair", [1.5, 0.72, 1.3])) {
        Err(SceneError::Spec { field, what, .. }) => {
            assert_eq!(field, "objects[0].meshes[0]");
            assert!(what.contains("chair"), "{what}");
        }
        other => panic!("expected a spec error, got {other:?}"),
    }
    match Scene::from_parts(vec![table()], spec("table", [1.5, 0.72, 4.5])) {
        Err(SceneError::Spec { field, .. }) => {
            assert_eq!(field, "objects[0].interactions[0].anchors[0].position")
        }
        other => panic!("expected a spec error, got {other:?}"),
    }
    let mut s = spec("table", [1.5, 0.72, 1.3]);
    s.version = SPEC_VERSION + 1;
    assert!(
        matches!(Scene::from_parts(vec![table()], s), Err(SceneError::Spec { field, .. }) if field == "version")
    );
    let mut s = spec("table", [1.5, 0.72, 1.3]);
    s.objects.push(s.objects[0].clone());
    assert!(Scene::from_parts(vec![table()], s).is_err());
}

#[test]
fn load_reads_mesh_and_spec_files_and_names_a_bad_spec() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("room.obj");
    std::fs::write(&obj, "o table\nv 1 0 1\nv 2 0 1\nv 2 0.7 1.6\nf 1 2 3\n").unwrap();
    let sp = dir.path().join("room.spec.json");
    std::fs::write(&sp, serde_json::to_string(&spec("table", [1.5, 0.72, 1.3])).unwrap()).unwrap();
    let s = Scene::load(&obj, &sp).unwrap();
    assert_eq!(s.meshes.len(), 1);
    assert_eq!(s.spec.objects[0].id, "table_0");

    std::fs::write(&sp, "{\"version\": 1, \"scene\": 3}").unwrap();
    let e = Scene::load(&obj, &sp).unwrap_err().to_string();
    assert!(e.contains("room.spec.json"), "{e}");
    let e = Scene::load(&obj, &dir.path().join("missing.json")).unwrap_err().to_string();
    assert!(e.contains("missing.json"), "{e}");
}

#[test]
fn voxel_tiles_put_forward_up_and_left_on_the_left() {
    // A box ahead and to the left of the pelvis (heading 0: forward +Z, left +X), low.
    let bounds = Aabb { min: [0.0; 3], max: [3.0, 2.0, 3.0] };
    let b = TriMesh::cuboid("b", [1.9, 0.0, 1.9], [2.1, 0.3, 2.1]);
    let g = OccupancyGrid::build(&[b], bounds, 0.0, 0.02).unwrap();
    let d = dual_voxels(&g, [1.5, 0.9, 1.5], 0.0, VoxelStage::HandHeld);
    let img = voxel_tiles(&d);
    assert_eq!(img.rgb.len(), img.width * img.height * 3);
    // Slice 0 is the first tile: 2 px gap, 14 px header, 2 px gap, 8 px strip.
    let (x0, y0) = (2usize, 14 + 2 + 8);
    let occupied = height_color(0.0);
    // Voxel (h 0, forward 28, lateral 28) holds the box (0.45 m ahead, 0.45 m left): drawn at
    // image column 31 − 28 = 3, row 31 − 28 = 3, i.e. top left of the tile.
    assert_eq!(d.current.get(0, 28, 28), 1);
    assert_eq!(img.pixel(x0 + 3 * 6 + 3, y0 + 3 * 6 + 3), Some(occupied));
    // The mirrored position (behind, right) is free and drawn dark.
    assert_eq!(d.current.get(0, 3, 3), 0);
    assert_ne!(img.pixel(x0 + 28 * 6 + 3, y0 + 28 * 6 + 3), Some(occupied));
}

#[test]
fn top_down_map_shows_furniture_floor_and_markers() {
    let bounds = Aabb { min: [0.0; 3], max: [3.0, 2.0, 3.0] };
    let b = TriMesh::cuboid("b", [1.0, 0.0, 2.0], [2.0, 0.5, 2.6]);
    let g = OccupancyGrid::build(&[b], bounds, 0.0, 0.02).unwrap();
    let w = WalkableMap::from_grid(&g, WalkableParams::default());
    let d =
        dual_voxels(&g, [0.6, 0.9, 0.6], 90.0, VoxelStage::Locomotion { goal: [2.5, 0.0, 0.6] });
    let overlay = TopDownOverlay {
        dual: Some(&d),
        pelvis: Some(([0.6, 0.9, 0.6], 90.0)),
        goal: None,
        path: &[],
    };
    let img = top_down(&g, Some(&w), &overlay, 2);
    assert_eq!((img.width, img.height), (300, 300));
    // Pixel over the box (x 1.5, z 2.3 -> column 75·2, row 115·2): not the free-floor colour.
    let free = [228, 228, 220];
    let over_box = img.pixel(150, 230).unwrap();
    assert_ne!(over_box, free);
    assert_ne!(over_box, [225, 180, 180]);
    // Far from everything (x 2.5, z 1.2): free floor.
    assert_eq!(img.pixel(250, 120), Some(free));
    // The pelvis disc is drawn red at its position.
    assert_eq!(img.pixel(60, 60), Some([200, 20, 20]));
}

#[test]
fn static_grid_leaves_hand_held_objects_out() {
    let mut s = spec("table", [1.5, 0.72, 1.3]);
    let cup_box = Aabb { min: [1.4, 0.7, 1.2], max: [1.5, 0.82, 1.3] };
    s.objects.push(SceneObject {
        id: "cup_0".into(),
        category: "cup".into(),
        meshes: vec!["cup".into()],
        mobility: Mobility::HandHeld,
        aabb: cup_box,
        interactions: vec![],
    });
    let scene =
        Scene::from_parts(vec![table(), TriMesh::cuboid("cup", cup_box.min, cup_box.max)], s)
            .unwrap();
    let all = scene.occupancy_grid(0.02).unwrap();
    let fixed = scene.static_occupancy_grid(0.02).unwrap();
    let in_cup = [1.45, 0.76, 1.25];
    let in_table = [1.5, 0.3, 1.3];
    assert!(all.occupied_at(in_cup) && all.occupied_at(in_table));
    assert!(!fixed.occupied_at(in_cup) && fixed.occupied_at(in_table));
    assert_eq!(scene.static_meshes().len(), 1);
}
