//! The committed built-in room is exactly what the layout and the catalogue produce.
//!
//! Run with `LINGO_WRITE_ROOM=1` to (re)write `assets/rooms/living_room.{glb,spec.json}`.
#![allow(clippy::unwrap_used)] // test helpers unwrap like the tests do

use std::path::{Path, PathBuf};

use lingo_scene::compose::{compose_from_layout, spec_json, spec_path_for, write_room};
use lingo_scene::furniture::DEFAULT_LIBRARY;
use lingo_scene::glb::glb_bytes;

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

#[test]
fn regenerating_the_living_room_gives_identical_bytes() {
    if lingo_testdata::existing(DEFAULT_LIBRARY, lingo_testdata::SWEETHOME3D_FURNITURE).is_none() {
        return;
    }
    let layout = assets().join("layouts/living_room.json");
    let glb_path = assets().join("rooms/living_room.glb");
    let (meshes, spec) = compose_from_layout(Path::new(DEFAULT_LIBRARY), &layout).unwrap();
    if std::env::var_os("LINGO_WRITE_ROOM").is_some() {
        write_room(&glb_path, &meshes, &spec).unwrap();
    }
    let committed_glb = std::fs::read(&glb_path).unwrap();
    let committed_spec = std::fs::read_to_string(spec_path_for(&glb_path)).unwrap();
    assert!(
        glb_bytes(&meshes).unwrap() == committed_glb,
        "living_room.glb differs from a fresh composition"
    );
    assert_eq!(spec_json(&spec), committed_spec);
    // A second composition in the same process is identical too (no hidden state or hashing).
    let (meshes2, spec2) = compose_from_layout(Path::new(DEFAULT_LIBRARY), &layout).unwrap();
    assert_eq!(spec2, spec);
    assert!(meshes2 == meshes);
}
