//! The built-in living room: its spec against its own meshes, the furniture it must hold, and
//! whether the arrangement makes sense (walk space, things on the table, TV facing the sofa).
#![allow(clippy::unwrap_used)] // test helpers unwrap like the tests do

use std::collections::HashSet;
use std::path::Path;

use lingo_scene::compose::Layout;
use lingo_scene::{Affordance, AnchorKind, Mobility, builtin};

fn gltf_node_names(bytes: &[u8]) -> Vec<String> {
    let g = gltf::Gltf::from_slice(bytes).unwrap();
    g.document.nodes().filter_map(|n| n.name().map(str::to_string)).collect()
}

fn layout() -> Layout {
    Layout::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/layouts/living_room.json"))
        .unwrap()
}

#[test]
fn registry_lists_the_living_room_and_refuses_unknown_names() {
    assert!(builtin::names().contains(&"living_room"));
    let e = builtin::spec("kitchen").unwrap_err().to_string();
    assert!(e.contains("kitchen") && e.contains("living_room"), "{e}");
    assert!(builtin::resolve("no/such/file.glb").is_err());
    let glb = builtin::glb_bytes("living_room").unwrap();
    assert!(glb.len() < 4 << 20, "GLB is {} bytes", glb.len());
}

#[test]
fn spec_objects_name_existing_meshes_and_cover_the_required_furniture() {
    let spec = builtin::spec("living_room").unwrap();
    let names: HashSet<String> =
        gltf_node_names(builtin::glb_bytes("living_room").unwrap()).into_iter().collect();
    for o in &spec.objects {
        assert!(!o.meshes.is_empty(), "{}", o.id);
        for m in &o.meshes {
            assert!(names.contains(m), "object {} names missing mesh {m}", o.id);
        }
    }
    let cats: HashSet<&str> = spec.objects.iter().map(|o| o.category.as_str()).collect();
    for c in ["sofa", "bed", "chair", "table", "tv", "cup", "phone"] {
        assert!(cats.contains(c), "no {c} in the built-in room");
    }
    let offers = |cat: &str, a: Affordance| {
        spec.objects
            .iter()
            .filter(|o| o.category == cat)
            .any(|o| o.interactions.iter().any(|i| i.affordance == a))
    };
    assert!(offers("sofa", Affordance::Sit) && offers("chair", Affordance::Sit));
    assert!(offers("bed", Affordance::Lie) && offers("tv", Affordance::Watch));
    assert!(offers("table", Affordance::PutDown) && offers("cup", Affordance::Drink));
    assert!(offers("phone", Affordance::TalkOn) && offers("phone", Affordance::TakePhoto));
}

#[test]
fn anchors_and_objects_lie_inside_the_room() {
    let spec = builtin::spec("living_room").unwrap();
    let b = spec.bounds;
    // 6 m x 6 m x 2.8 m interior as the layout says.
    let lay = layout();
    for i in 0..3 {
        assert!((b.max[i] - b.min[i] - lay.room.size[i]).abs() < 1e-6);
    }
    for o in &spec.objects {
        assert!(b.contains(o.aabb.min) && b.contains(o.aabb.max), "{} leaves the room", o.id);
        for i in &o.interactions {
            assert!(!i.anchors.is_empty(), "{} {:?} has no anchor", o.id, i.affordance);
            for a in &i.anchors {
                assert!(
                    b.contains(a.position),
                    "{} {:?} anchor {:?} outside",
                    o.id,
                    i.affordance,
                    a.position
                );
                if a.kind == AnchorKind::Stand {
                    assert_eq!(a.position[1], spec.floor_y, "stand anchors lie on the floor");
                    // A stand anchor is never inside any static object's footprint.
                    for s in spec
                        .objects
                        .iter()
                        .filter(|s| s.mobility == Mobility::Static && s.aabb.min[1] < 1.0)
                    {
                        let inside = a.position[0] > s.aabb.min[0]
                            && a.position[0] < s.aabb.max[0]
                            && a.position[2] > s.aabb.min[2]
                            && a.position[2] < s.aabb.max[2];
                        assert!(!inside, "stand anchor of {} inside {}", o.id, s.id);
                    }
                }
            }
        }
    }
}

#[test]
fn hand_held_objects_rest_on_the_table_top() {
    let spec = builtin::spec("living_room").unwrap();
    let table = spec.objects.iter().find(|o| o.category == "table").unwrap();
    // The objects the layout puts on the table (the remote lies on the sofa's armrest).
    let on_table: Vec<String> = layout()
        .items
        .into_iter()
        .filter(|i| i.on.as_deref() == Some(table.id.as_str()))
        .map(|i| i.id)
        .collect();
    let held: Vec<_> = spec
        .objects
        .iter()
        .filter(|o| o.mobility == Mobility::HandHeld && on_table.contains(&o.id))
        .collect();
    assert!(held.len() >= 2);
    for o in held {
        assert!(
            (o.aabb.min[1] - table.aabb.max[1]).abs() < 0.01,
            "{} bottom {} vs table top {}",
            o.id,
            o.aabb.min[1],
            table.aabb.max[1]
        );
        for i in [0, 2] {
            assert!(
                o.aabb.min[i] >= table.aabb.min[i] && o.aabb.max[i] <= table.aabb.max[i],
                "{} overhangs the table",
                o.id
            );
        }
        // The pick-up hand anchor is on the object itself.
        let hand = o.anchors(Affordance::PickUp, AnchorKind::Hand).next().unwrap();
        assert!(
            o.aabb.contains(hand.position),
            "{}: hand anchor {:?} off the object",
            o.id,
            hand.position
        );
    }
}

/// Unit vector of a heading: 0 = +Z, 90 = +X.
fn dir(deg: f32) -> [f32; 2] {
    let r = deg.to_radians();
    [r.sin(), r.cos()]
}

#[test]
fn seats_face_out_and_the_tv_faces_the_sofa() {
    let spec = builtin::spec("living_room").unwrap();
    let tv = spec.objects.iter().find(|o| o.category == "tv").unwrap();
    let sofa = spec.objects.iter().find(|o| o.category == "sofa").unwrap();
    let tc = tv.aabb.center();
    let seats: Vec<_> = sofa.anchors(Affordance::Sit, AnchorKind::Pelvis).collect();
    assert!(seats.len() >= 2, "a 1.7 m sofa seats more than one");
    for s in &seats {
        // Seat pelvis: above the cushion (0.44 m in the catalogue) by about the pelvis offset.
        assert!((0.45..0.7).contains(&s.position[1]), "seat pelvis at {}", s.position[1]);
        assert!(sofa.aabb.contains(s.position));
        // Sitting there, the TV is ahead (within 30 degrees).
        let d = dir(s.heading_deg.unwrap());
        let to = [tc[0] - s.position[0], tc[2] - s.position[2]];
        let cos = (d[0] * to[0] + d[1] * to[1]) / to[0].hypot(to[1]);
        assert!(cos > 30f32.to_radians().cos(), "seat at {:?} does not face the TV", s.position);
    }
    // The watch anchor stands in front of the TV, facing it, between it and the sofa.
    let w = tv.anchors(Affordance::Watch, AnchorKind::Stand).next().unwrap();
    let d = dir(w.heading_deg.unwrap());
    let to = [tc[0] - w.position[0], tc[2] - w.position[2]];
    assert!((d[0] * to[0] + d[1] * to[1]) / to[0].hypot(to[1]) > 0.99);
    assert!(w.position[0] > sofa.aabb.max[0] && w.position[0] < tv.aabb.min[0]);
    // Lying on the bed: pelvis over the mattress, inside the bed's box.
    let bed = spec.objects.iter().find(|o| o.category == "bed").unwrap();
    let lie = bed.anchors(Affordance::Lie, AnchorKind::Pelvis).next().unwrap();
    assert!(bed.aabb.contains(lie.position) && lie.position[1] > 0.4);
}

#[test]
fn furniture_leaves_walk_space_and_the_bed_stands_in_a_corner() {
    let spec = builtin::spec("living_room").unwrap();
    let lay = layout();
    let grouped = |a: &str, b: &str| {
        lay.items.iter().any(|i| {
            (i.id == a && i.with.as_deref() == Some(b))
                || (i.id == b && i.with.as_deref() == Some(a))
        })
    };
    let floor: Vec<_> = spec
        .objects
        .iter()
        .filter(|o| o.mobility == Mobility::Static && o.aabb.min[1] < 0.05)
        .collect();
    for (i, a) in floor.iter().enumerate() {
        for b in &floor[i + 1..] {
            if grouped(&a.id, &b.id) {
                continue;
            }
            let gx = (b.aabb.min[0] - a.aabb.max[0]).max(a.aabb.min[0] - b.aabb.max[0]);
            let gz = (b.aabb.min[2] - a.aabb.max[2]).max(a.aabb.min[2] - b.aabb.max[2]);
            assert!(gx.max(gz) >= 0.8, "{} and {} only {:.2} m apart", a.id, b.id, gx.max(gz));
        }
    }
    let bed = spec.objects.iter().find(|o| o.category == "bed").unwrap();
    let b = spec.bounds;
    let near = |v: f32, w: f32| (v - w).abs() < 0.05;
    let at_x = near(bed.aabb.min[0], b.min[0]) || near(bed.aabb.max[0], b.max[0]);
    let at_z = near(bed.aabb.min[2], b.min[2]) || near(bed.aabb.max[2], b.max[2]);
    assert!(at_x && at_z, "bed box {:?}..{:?} is not in a corner", bed.aabb.min, bed.aabb.max);
}

#[test]
fn the_living_room_loads_as_a_validated_scene() {
    let scene = builtin::load("living_room").unwrap();
    assert_eq!(scene.id, "living_room");
    let spec = builtin::spec("living_room").unwrap();
    assert_eq!(scene.spec, spec);
    // The shell is there too: floor and walls are meshes, not spec objects.
    assert!(
        scene.mesh("floor").is_some() && scene.meshes.iter().any(|m| m.name.starts_with("wall_"))
    );
    // Everything but the floor slab sits on or above the floor.
    for m in scene.meshes.iter().filter(|m| m.name != "floor") {
        assert!(m.aabb().min[1] >= -1e-5, "{} below the floor", m.name);
    }
    let via_resolve = builtin::resolve("living_room").unwrap();
    assert_eq!(via_resolve, scene);
}

#[test]
fn resolve_reads_a_path_with_its_spec_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("copy.glb");
    std::fs::write(&glb, builtin::glb_bytes("living_room").unwrap()).unwrap();
    // Without the spec the error names the missing spec file.
    let e = builtin::resolve(glb.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("copy.spec.json"), "{e}");
    let spec = builtin::spec("living_room").unwrap();
    std::fs::write(dir.path().join("copy.spec.json"), serde_json::to_string(&spec).unwrap())
        .unwrap();
    let scene = builtin::resolve(glb.to_str().unwrap()).unwrap();
    assert_eq!(scene.spec, spec);
    assert_eq!(scene.meshes, builtin::load("living_room").unwrap().meshes);
}

#[test]
fn notice_credits_every_model_the_room_uses() {
    let Some(lib) = lingo_testdata::existing(
        lingo_scene::furniture::DEFAULT_LIBRARY,
        lingo_testdata::SWEETHOME3D_FURNITURE,
    ) else {
        return;
    };
    let cat = lingo_scene::furniture::Catalog::open(&lib).unwrap();
    let notice =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../NOTICE")).unwrap();
    assert!(notice.contains("sweethome3d-furniture 1.8-1") && notice.contains("CC0"));
    // Procedural boxes (`box` items) are ours and need no credit.
    for item in layout().items.into_iter().filter(|i| i.procedural_box.is_none()) {
        let e = cat.find(&item.catalog).unwrap();
        let line = notice
            .lines()
            .find(|l| l.contains(&format!("({},", e.id)))
            .unwrap_or_else(|| panic!("{} not credited", e.id));
        assert!(line.contains(&e.name) && line.contains(e.creator.as_deref().unwrap()), "{line}");
    }
}

#[test]
fn every_stand_anchor_is_walkable_in_the_scene() {
    use lingo_scene::walkable::{WalkableMap, WalkableParams};
    let scene = builtin::load("living_room").unwrap();
    let grid = scene.occupancy_grid(0.05).unwrap();
    let map = WalkableMap::from_grid(&grid, WalkableParams::default());
    for o in &scene.spec.objects {
        for i in &o.interactions {
            for a in i.anchors.iter().filter(|a| a.kind == AnchorKind::Stand) {
                assert!(
                    map.is_walkable(a.position[0], a.position[2]),
                    "{} {:?}: stand anchor {:?} is not walkable",
                    o.id,
                    i.affordance,
                    a.position
                );
            }
        }
    }
}
