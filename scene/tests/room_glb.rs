//! The GLB writer: files read back by the `gltf` crate with the same geometry and names.
#![allow(clippy::unwrap_used)] // test helpers unwrap like the tests do

use lingo_scene::TriMesh;
use lingo_scene::glb::{glb_bytes, vertex_normals, write_glb};

fn sample() -> Vec<(TriMesh, [f32; 4])> {
    let cube = TriMesh::cuboid("box one", [-1.0, 0.0, -0.5], [1.0, 0.75, 0.5]);
    let tet = TriMesh::new(
        "tetra/part_0",
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    );
    let cube2 = TriMesh::cuboid("box two", [2.0, 0.0, 2.0], [2.5, 0.1, 2.25]);
    vec![(cube, [0.8, 0.1, 0.1, 1.0]), (tet, [0.1, 0.2, 0.9, 0.5]), (cube2, [0.8, 0.1, 0.1, 1.0])]
}

#[test]
fn glb_round_trips_through_the_gltf_crate() {
    let meshes = sample();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.glb");
    write_glb(&path, &meshes).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    // GLB header: magic, version 2, total length equal to the file size, 4-byte chunks.
    assert_eq!(&bytes[0..4], b"glTF");
    assert_eq!(u32::from_le_bytes(bytes[4..8].try_into().unwrap()), 2);
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, bytes.len());
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    assert_eq!(&bytes[16..20], b"JSON");
    assert_eq!(json_len % 4, 0);
    let bin_at = 20 + json_len;
    assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
    assert_eq!(u32::from_le_bytes(bytes[bin_at..bin_at + 4].try_into().unwrap()) % 4, 0);

    let (doc, buffers, _) = gltf::import(&path).unwrap();
    assert_eq!(doc.as_json().asset.generator.as_deref(), Some("lingo"));
    // Two distinct colours, so two materials.
    assert_eq!(doc.materials().count(), 2);
    let nodes: Vec<_> = doc.default_scene().unwrap().nodes().collect();
    assert_eq!(nodes.len(), meshes.len());
    for (node, (src, rgba)) in nodes.iter().zip(&meshes) {
        assert_eq!(node.name(), Some(src.name.as_str()));
        let mesh = node.mesh().unwrap();
        let prim = mesh.primitives().next().unwrap();
        assert_eq!(prim.material().pbr_metallic_roughness().base_color_factor(), *rgba);
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let pos: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        assert_eq!(pos, src.vertices);
        let idx: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
        let want: Vec<u32> = src.triangles.iter().flatten().copied().collect();
        assert_eq!(idx, want);
        let normals: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
        assert_eq!(normals.len(), pos.len());
        // Accessor bounds are the true extremes of the positions.
        let acc = prim.get(&gltf::Semantic::Positions).unwrap();
        let b = src.aabb();
        let min: Vec<f32> = acc
            .min()
            .unwrap()
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        let max: Vec<f32> = acc
            .max()
            .unwrap()
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(min, b.min.to_vec());
        assert_eq!(max, b.max.to_vec());
    }
    // Same input, same bytes.
    assert_eq!(glb_bytes(&meshes).unwrap(), bytes);
}

#[test]
fn glb_reads_back_through_the_scene_loader() {
    let meshes = sample();
    let bytes = glb_bytes(&meshes).unwrap();
    let loaded = lingo_scene::load::load_gltf_slice(&bytes, "sample").unwrap();
    assert_eq!(loaded.len(), meshes.len());
    for (l, (m, _)) in loaded.iter().zip(&meshes) {
        assert_eq!(l.name, m.name);
        assert_eq!(l.vertices, m.vertices);
        assert_eq!(l.triangles, m.triangles);
    }
}

#[test]
fn normals_are_unit_and_point_out_of_a_box() {
    let cube = TriMesh::cuboid("c", [0.0, 0.0, 0.0], [2.0, 1.0, 3.0]);
    let c = [1.0f32, 0.5, 1.5];
    for (v, n) in cube.vertices.iter().zip(vertex_normals(&cube)) {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-5);
        let out = (0..3).map(|i| (v[i] - c[i]) * n[i]).sum::<f32>();
        assert!(out > 0.0, "normal {n:?} at {v:?} points inwards");
    }
}

#[test]
fn empty_or_broken_meshes_are_refused_by_name() {
    let empty = TriMesh::new("nothing_here", vec![[0.0; 3]], vec![]);
    let e = glb_bytes(&[(empty, [1.0; 4])]).unwrap_err();
    assert!(e.to_string().contains("nothing_here"), "{e}");
    let bad = TriMesh::new("bad_index", vec![[0.0; 3]; 3], vec![[0, 1, 7]]);
    let e = glb_bytes(&[(bad, [1.0; 4])]).unwrap_err();
    assert!(e.to_string().contains("bad_index") && e.to_string().contains('7'), "{e}");
}
