//! Loading glTF/GLB and OBJ: transforms applied, names kept, corrupt input named in errors.
#![allow(clippy::unwrap_used)] // tests may unwrap, also in their helpers

use gltf_json as json;
use json::validation::Checked::Valid;
use json::validation::USize64;
use lingo_scene::load::{load_gltf_slice, load_path};
use std::borrow::Cow;

/// A GLB with a parent node (translation + 90° about +Y) and a child node (scale 2) holding one
/// triangle, built with gltf-json.
fn test_glb() -> Vec<u8> {
    let (json_bytes, bin) = build(json::mesh::Mode::Triangles, None);
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
        json: Cow::Owned(json_bytes),
        bin: Some(Cow::Owned(bin)),
    };
    glb.to_vec().unwrap()
}

/// The document's JSON and its binary buffer; `uri` names an external buffer file.
fn build(mode: json::mesh::Mode, uri: Option<&str>) -> (Vec<u8>, Vec<u8>) {
    let positions: [[f32; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let indices: [u32; 3] = [0, 1, 2];
    let mut bin = Vec::new();
    for p in positions {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in indices {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    let mut root = json::Root::default();
    let buffer = root.push(json::Buffer {
        byte_length: USize64(bin.len() as u64),
        name: None,
        uri: uri.map(str::to_string),
        extensions: None,
        extras: Default::default(),
    });
    let view = |offset: u64, len: u64| json::buffer::View {
        buffer,
        byte_length: USize64(len),
        byte_offset: Some(USize64(offset)),
        byte_stride: None,
        name: None,
        target: None,
        extensions: None,
        extras: Default::default(),
    };
    let pos_view = root.push(view(0, 36));
    let idx_view = root.push(view(36, 12));
    let pos = root.push(json::Accessor {
        buffer_view: Some(pos_view),
        byte_offset: None,
        count: USize64(3),
        component_type: Valid(json::accessor::GenericComponentType(
            json::accessor::ComponentType::F32,
        )),
        extensions: None,
        extras: Default::default(),
        type_: Valid(json::accessor::Type::Vec3),
        min: Some(json::Value::from(vec![0.0, 0.0, 0.0])),
        max: Some(json::Value::from(vec![1.0, 1.0, 1.0])),
        name: None,
        normalized: false,
        sparse: None,
    });
    let idx = root.push(json::Accessor {
        buffer_view: Some(idx_view),
        byte_offset: None,
        count: USize64(3),
        component_type: Valid(json::accessor::GenericComponentType(
            json::accessor::ComponentType::U32,
        )),
        extensions: None,
        extras: Default::default(),
        type_: Valid(json::accessor::Type::Scalar),
        min: None,
        max: None,
        name: None,
        normalized: false,
        sparse: None,
    });
    let mut attributes = std::collections::BTreeMap::new();
    attributes.insert(Valid(json::mesh::Semantic::Positions), pos);
    let mesh = root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some("tri_mesh".into()),
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(idx),
            material: None,
            mode: Valid(mode),
            targets: None,
        }],
        weights: None,
    });
    let child = root.push(json::Node {
        mesh: Some(mesh),
        name: Some("child".into()),
        scale: Some([2.0, 2.0, 2.0]),
        ..Default::default()
    });
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let parent = root.push(json::Node {
        name: Some("parent".into()),
        translation: Some([1.0, 2.0, 3.0]),
        rotation: Some(json::scene::UnitQuaternion([0.0, h, 0.0, h])),
        children: Some(vec![child]),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: vec![parent],
    });
    root.scene = Some(scene);
    (root.to_vec().unwrap(), bin)
}

#[test]
fn glb_node_transforms_are_applied_and_names_kept() {
    let meshes = load_gltf_slice(&test_glb(), "test.glb").unwrap();
    assert_eq!(meshes.len(), 1);
    let m = &meshes[0];
    assert_eq!(m.name, "child");
    assert_eq!(m.triangles.len(), 1);
    // World = T(1,2,3) · Ry(90°) · S(2) · v, with Ry(90°): (x, y, z) -> (z, y, -x).
    let expect = |v: [f32; 3]| {
        let s = [2.0 * v[0], 2.0 * v[1], 2.0 * v[2]];
        [s[2] + 1.0, s[1] + 2.0, -s[0] + 3.0]
    };
    let src = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (got, v) in m.vertices.iter().zip(src) {
        let e = expect(v);
        for i in 0..3 {
            assert!((got[i] - e[i]).abs() < 1e-5, "vertex {got:?} expected {e:?}");
        }
    }
}

#[test]
fn glb_from_path_matches_slice() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("scene.glb");
    std::fs::write(&p, test_glb()).unwrap();
    let a = load_path(&p).unwrap();
    let b = load_gltf_slice(&test_glb(), "x").unwrap();
    assert_eq!(a, b);
}

#[test]
fn obj_objects_are_triangulated_with_names() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("two.obj");
    let text = "o quad\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 2 3 4\no tri\nv 0 1 0\nv 1 1 0\nv 0 1 1\nf 5 6 7\n";
    std::fs::write(&p, text).unwrap();
    let meshes = load_path(&p).unwrap();
    assert_eq!(meshes.len(), 2);
    let quad = meshes.iter().find(|m| m.name == "quad").unwrap();
    let tri = meshes.iter().find(|m| m.name == "tri").unwrap();
    assert_eq!(quad.triangles.len(), 2);
    assert_eq!(tri.triangles.len(), 1);
    // Every triangle of the quad lies on y = 0 and together they cover area 1.
    let area: f32 = quad
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| quad.vertices[i as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n =
                [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
        })
        .sum();
    assert!((area - 1.0).abs() < 1e-6);
    assert!(quad.vertices.iter().all(|v| v[1] == 0.0));
    let mut ys: Vec<f32> = tri.triangles[0].iter().map(|&i| tri.vertices[i as usize][1]).collect();
    ys.dedup();
    assert_eq!(ys, vec![1.0]);
}

#[test]
fn corrupt_files_give_errors_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("broken.glb");
    std::fs::write(&glb, b"glTF\x02\x00\x00\x00garbage").unwrap();
    let e = load_path(&glb).unwrap_err().to_string();
    assert!(e.contains("broken.glb"), "{e}");

    let truncated = dir.path().join("truncated.glb");
    let full = test_glb();
    std::fs::write(&truncated, &full[..full.len() - 20]).unwrap();
    let e = load_path(&truncated).unwrap_err().to_string();
    assert!(e.contains("truncated.glb"), "{e}");

    let obj = dir.path().join("bad.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nf 1 2 9\n").unwrap();
    let e = load_path(&obj).unwrap_err().to_string();
    assert!(e.contains("bad.obj"), "{e}");

    let other = dir.path().join("scene.fbx");
    std::fs::write(&other, "x").unwrap();
    let e = load_path(&other).unwrap_err().to_string();
    assert!(e.contains("scene.fbx") && e.contains("fbx"), "{e}");

    let e = load_gltf_slice(b"{not json", "label-xyz").unwrap_err().to_string();
    assert!(e.contains("label-xyz"), "{e}");
}

#[test]
fn gltf_with_external_buffer_and_strip_primitive() {
    let dir = tempfile::tempdir().unwrap();
    let (json_bytes, bin) = build(json::mesh::Mode::TriangleStrip, Some("data.bin"));
    std::fs::write(dir.path().join("data.bin"), &bin).unwrap();
    let p = dir.path().join("scene.gltf");
    std::fs::write(&p, &json_bytes).unwrap();
    let meshes = load_path(&p).unwrap();
    // A 3-index strip is one triangle, transformed like the GLB's.
    let glb = load_gltf_slice(&test_glb(), "x").unwrap();
    assert_eq!(meshes[0].vertices, glb[0].vertices);
    assert_eq!(meshes[0].triangles, vec![[0, 1, 2]]);
    // Without its buffer file the error names the document.
    std::fs::remove_file(dir.path().join("data.bin")).unwrap();
    let e = load_path(&p).unwrap_err().to_string();
    assert!(e.contains("scene.gltf"), "{e}");
    // A points-only document holds no triangles: an error, not an empty scene.
    let (points, bin) = build(json::mesh::Mode::Points, None);
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
        json: Cow::Owned(points),
        bin: Some(Cow::Owned(bin)),
    };
    let e = load_gltf_slice(&glb.to_vec().unwrap(), "points.glb").unwrap_err().to_string();
    assert!(e.contains("points.glb") && e.contains("no triangle"), "{e}");
}
