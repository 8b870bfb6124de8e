//! The Sweet Home 3D furniture library reader against Debian's installed CC0 library.
#![allow(clippy::unwrap_used)] // test helpers unwrap like the tests do

use std::io::Read;

use lingo_scene::furniture::{Catalog, DEFAULT_LIBRARY};

/// The library, or `None` after the missing-data note (a failure under CI).
fn library() -> Option<Catalog> {
    let path = lingo_testdata::existing(DEFAULT_LIBRARY, lingo_testdata::SWEETHOME3D_FURNITURE)?;
    Some(Catalog::open(&path).unwrap())
}

#[test]
fn catalog_lists_175_entries_with_names_categories_and_sizes() {
    let Some(cat) = library() else { return };
    assert_eq!(cat.entries.len(), 175);
    let mut ids = std::collections::BTreeSet::new();
    for e in &cat.entries {
        assert!(!e.name.is_empty() && !e.category.is_empty(), "entry #{}", e.index);
        assert!(e.width_cm > 0.0 && e.depth_cm > 0.0 && e.height_cm > 0.0, "entry {}", e.id);
        assert!(e.model.ends_with(".obj") && !e.model.starts_with('/'), "{}", e.model);
        assert!(ids.insert(e.id.clone()), "duplicate id {}", e.id);
    }
    // Spot checks read off the properties file by hand.
    let sofa = cat.find("Blend Swap CC-0#sofa2").unwrap();
    assert_eq!((sofa.name.as_str(), sofa.category.as_str()), ("Sofa", "Living room"));
    assert_eq!((sofa.width_cm, sofa.depth_cm, sofa.height_cm), (166.9, 74.7, 84.8));
    assert_eq!(sofa.creator.as_deref(), Some("BlendSwap"));
    let phone = cat.find("Apple iPhone").unwrap();
    assert_eq!(phone.model_rotation, Some([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]));
    assert_eq!(phone.license.as_deref(), Some("Public domain"));
    // "Chair" names several entries: a lookup by that name must refuse to guess.
    assert!(cat.find("Chair").unwrap_err().to_string().contains("ambiguous"));
    assert!(cat.find("no such thing").is_err());
}

#[test]
fn loaded_models_match_catalogue_dimensions_within_a_millimetre() {
    let Some(cat) = library() else { return };
    // The sofa is in cm already, the tablecloth table is not (raw ~129 x 121 x 131 units),
    // the phone and the deck chair carry a modelRotation.
    for id in [
        "Blend Swap CC-0#sofa2",
        "Blend Swap CC-0#tableWithTablecloth",
        "Blend Swap CC-0#iphone",
        "Blend Swap CC-0#deckChair",
        "Blend Swap CC-0#bed1",
    ] {
        let entry = cat.find(id).unwrap();
        let model = cat.load_model(entry).unwrap();
        let b = model.aabb();
        let size = entry.size_m();
        for (i, want) in size.iter().enumerate() {
            let got = b.max[i] - b.min[i];
            assert!((got - want).abs() < 1e-3, "{id} axis {i}: {got} vs {want}");
        }
        assert!(b.min[1].abs() < 1e-6, "{id}: bottom at {}", b.min[1]);
        assert!(
            (b.min[0] + b.max[0]).abs() < 1e-4 && (b.min[2] + b.max[2]).abs() < 1e-4,
            "{id} not centred"
        );
        for p in &model.parts {
            assert!(!p.mesh.triangles.is_empty());
            assert!(p.rgba.iter().all(|c| (0.0..=1.0).contains(c)), "{id}: {:?}", p.rgba);
        }
    }
}

/// Raw OBJ extents read straight from the zip, with a rotation applied, for an independent check.
fn raw_rotated_extents(member: &str, rot: [[f32; 3]; 3]) -> [f32; 3] {
    let f = std::fs::File::open(DEFAULT_LIBRARY).unwrap();
    let mut zip = zip::ZipArchive::new(f).unwrap();
    let mut text = String::new();
    zip.by_name(member).unwrap().read_to_string(&mut text).unwrap();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for line in text.lines().filter(|l| l.starts_with("v ")) {
        let v: Vec<f32> = line[2..].split_whitespace().map(|t| t.parse().unwrap()).collect();
        for i in 0..3 {
            let r = rot[i][0] * v[0] + rot[i][1] * v[1] + rot[i][2] * v[2];
            lo[i] = lo[i].min(r);
            hi[i] = hi[i].max(r);
        }
    }
    [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
}

#[test]
fn model_rotation_is_applied_so_the_scale_is_uniform() {
    let Some(cat) = library() else { return };
    // The phone lies flat only after its modelRotation; without it the OBJ's 11.5-unit long
    // axis would be squashed to the 0.9 cm height and the scale would be far from uniform.
    let entry = cat.find("Blend Swap CC-0#iphone").unwrap();
    let raw = raw_rotated_extents(&entry.model, entry.model_rotation.unwrap());
    let b = cat.load_model(entry).unwrap().aabb();
    let s: Vec<f32> = (0..3).map(|i| (b.max[i] - b.min[i]) / raw[i]).collect();
    for i in 1..3 {
        assert!((s[i] / s[0] - 1.0).abs() < 0.05, "per-axis scales {s:?} are not uniform");
    }
}

#[test]
fn textured_materials_take_their_texture_mean_colour() {
    let Some(cat) = library() else { return };
    // The tablecloth's MTL says Kd 1 1 1 with map_Kd red_checked.jpg (red and white checks):
    // the mean must come out clearly red, not the plain white Kd.
    let entry = cat.find("Blend Swap CC-0#tableWithTablecloth").unwrap();
    let model = cat.load_model(entry).unwrap();
    let cloth = model.parts.iter().find(|p| p.material == "tablecloth").unwrap();
    let [r, g, b, a] = cloth.rgba;
    assert!(r > 1.5 * g && r > 1.5 * b && a == 1.0, "tablecloth colour {:?}", cloth.rgba);
    // An untextured material keeps its Kd exactly (0.7254902 in the MTL).
    let wood = model.parts.iter().find(|p| p.material == "table").unwrap();
    assert_eq!(wood.rgba, [0.7254902, 0.7254902, 0.7254902, 1.0]);
}

#[test]
fn a_file_that_is_no_zip_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken.sh3f");
    std::fs::write(&p, b"this is not a zip archive").unwrap();
    let e = Catalog::open(&p).unwrap_err().to_string();
    assert!(e.contains("broken.sh3f") && e.contains("zip"), "{e}");
    let e = Catalog::open(&dir.path().join("missing.sh3f")).unwrap_err().to_string();
    assert!(e.contains("missing.sh3f"), "{e}");
}
