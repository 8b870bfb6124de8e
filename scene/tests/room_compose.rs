//! Room composition: the shell (floor, walls, doorways) and layout errors that name their field.
#![allow(clippy::unwrap_used)] // test helpers unwrap like the tests do

use std::path::{Path, PathBuf};

use lingo_scene::TriMesh;
use lingo_scene::compose::{Layout, compose, compose_from_layout};
use lingo_scene::furniture::{Catalog, DEFAULT_LIBRARY};

fn layout(json: &str) -> Layout {
    serde_json::from_str(json).unwrap()
}

fn empty_catalog() -> Catalog {
    Catalog { path: PathBuf::from("none.sh3f"), license: None, entries: vec![] }
}

fn in_any(meshes: &[(TriMesh, [f32; 4])], p: [f32; 3]) -> bool {
    meshes.iter().any(|(m, _)| m.aabb().contains(p))
}

#[test]
fn shell_has_floor_walls_and_a_doorway_gap() {
    let lay = layout(
        r#"{"scene": "box", "room": {"size": [4.0, 2.5, 3.0], "wall_thickness": 0.2,
            "doors": [{"wall": "south", "span": [0.5, 1.4], "height": 2.0}]}, "items": []}"#,
    );
    let (meshes, spec) = compose(&empty_catalog(), &lay, "test").unwrap();
    assert_eq!(spec.bounds.min, [-2.0, 0.0, -1.5]);
    assert_eq!(spec.bounds.max, [2.0, 2.5, 1.5]);
    assert!(spec.objects.is_empty());
    // Inside each wall's thickness, at mid height.
    for p in
        [[0.0, 1.0, -1.6], [-2.1, 1.0, 0.0], [2.1, 1.0, 0.0], [-1.0, 1.0, 1.6], [1.8, 1.0, 1.6]]
    {
        assert!(in_any(&meshes, p), "no wall at {p:?}");
    }
    // The doorway: open below 2.0 m, lintel above it.
    assert!(!in_any(&meshes, [0.95, 1.0, 1.6]), "doorway is blocked");
    assert!(in_any(&meshes, [0.95, 2.2, 1.6]), "no lintel over the door");
    // The interior is free and the floor is under it.
    assert!(!in_any(&meshes, [0.0, 1.0, 0.0]));
    assert!(in_any(&meshes, [0.0, -0.01, 0.0]));
    // Every shell mesh is a closed box of 12 triangles.
    assert!(meshes.iter().all(|(m, _)| m.triangles.len() == 12));
}

#[test]
fn overlapping_doors_are_refused() {
    let lay = layout(
        r#"{"scene": "box", "room": {"size": [4.0, 2.5, 3.0], "doors": [
            {"wall": "east", "span": [-1.0, 0.0]}, {"wall": "east", "span": [-0.5, 0.5]}]}, "items": []}"#,
    );
    let e = compose(&empty_catalog(), &lay, "lay.json").unwrap_err().to_string();
    assert!(e.contains("lay.json") && e.contains("wall_east"), "{e}");
}

#[test]
fn unknown_layout_keys_are_json_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.json");
    std::fs::write(
        &p,
        r#"{"scene": "x", "room": {"size": [3, 2.5, 3]}, "items": [], "colour": 1}"#,
    )
    .unwrap();
    let e = Layout::read(&p).unwrap_err().to_string();
    assert!(e.contains("bad.json") && e.contains("colour"), "{e}");
    let e = compose_from_layout(Path::new("/nonexistent/lib.sh3f"), &p).unwrap_err().to_string();
    assert!(e.contains("bad.json"), "{e}");
}

#[test]
fn item_errors_name_the_item_field() {
    let Some(lib) =
        lingo_testdata::existing(DEFAULT_LIBRARY, lingo_testdata::SWEETHOME3D_FURNITURE)
    else {
        return;
    };
    let cat = Catalog::open(&lib).unwrap();
    let with_item = |item: &str| {
        layout(&format!(
            r#"{{"scene": "t", "room": {{"size": [4.0, 2.6, 4.0]}}, "items": [{item}]}}"#
        ))
    };
    let cases = [
        (
            r#"{"id": "c", "category": "cup", "catalog": "Plastic cup", "position": [0, 0], "on": "table"}"#,
            "items[0].on",
        ),
        (
            r#"{"id": "s", "category": "sofa", "catalog": "Sofa", "position": [1.9, 0]}"#,
            "items[0].position",
        ),
        (
            r#"{"id": "s", "category": "sofa", "catalog": "No such sofa", "position": [0, 0]}"#,
            "No such sofa",
        ),
        // Facing the wall from 0.1 m away: no seat can be approached.
        (
            r#"{"id": "s", "category": "sofa", "catalog": "Sofa", "position": [0, -1.5], "heading_deg": 180, "interactions": ["sit"]}"#,
            "items[0].interactions[0]",
        ),
    ];
    for (item, want) in cases {
        let e = compose(&cat, &with_item(item), "t.json").unwrap_err().to_string();
        assert!(e.contains(want), "expected '{want}' in: {e}");
    }
}

#[test]
fn placement_rotates_about_y_by_the_heading() {
    let Some(lib) =
        lingo_testdata::existing(DEFAULT_LIBRARY, lingo_testdata::SWEETHOME3D_FURNITURE)
    else {
        return;
    };
    let cat = Catalog::open(&lib).unwrap();
    let sofa = cat.find("Sofa").unwrap().size_m();
    for (heading, along_x) in [(0.0, true), (90.0, false), (270.0, false)] {
        let lay = layout(&format!(
            r#"{{"scene": "t", "room": {{"size": [5.0, 2.6, 5.0]}}, "items": [
                {{"id": "s", "category": "sofa", "catalog": "Sofa", "position": [0.5, -0.25],
                  "heading_deg": {heading}, "interactions": ["sit"]}}]}}"#
        ));
        let (_, spec) = compose(&cat, &lay, "t").unwrap();
        let o = &spec.objects[0];
        let ext = [o.aabb.max[0] - o.aabb.min[0], o.aabb.max[2] - o.aabb.min[2]];
        let want = if along_x { [sofa[0], sofa[2]] } else { [sofa[2], sofa[0]] };
        assert!(
            (ext[0] - want[0]).abs() < 2e-3 && (ext[1] - want[1]).abs() < 2e-3,
            "heading {heading}: {ext:?}"
        );
        let c = o.aabb.center();
        assert!((c[0] - 0.5).abs() < 2e-3 && (c[2] + 0.25).abs() < 2e-3);
        // Seats face the heading: the stand anchor lies ahead of its seat.
        let h = (heading as f32).to_radians();
        let seat = o.interactions[0].anchors[0].position;
        let stand = o.interactions[0].anchors[1].position;
        let ahead = (stand[0] - seat[0]) * h.sin() + (stand[2] - seat[2]) * h.cos();
        assert!(ahead > 0.3, "heading {heading}: stand {stand:?} not ahead of seat {seat:?}");
    }
}
