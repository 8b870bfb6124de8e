//! Triangle-mesh helpers: vertex normals and per-vertex face adjacency.

/// Area-weighted vertex normals (unit length; zero for isolated vertices).
pub fn vertex_normals(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Vec<[f64; 3]> {
    let mut n = vec![[0.0f64; 3]; vertices.len()];
    for f in faces {
        let c = face_cross(vertices, *f);
        for &i in f {
            let ni = &mut n[i as usize];
            for k in 0..3 {
                ni[k] += c[k];
            }
        }
    }
    for ni in &mut n {
        *ni = normalize(*ni);
    }
    n
}

/// Twice the area vector of a triangle, (b - a) x (c - a).
pub fn face_cross(v: &[[f64; 3]], [a, b, c]: [u32; 3]) -> [f64; 3] {
    let (a, b, c) = (v[a as usize], v[b as usize], v[c as usize]);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
}

/// Unit vector in the direction of `v` (zero stays zero).
pub fn normalize(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if l > 0.0 { [v[0] / l, v[1] / l, v[2] / l] } else { [0.0; 3] }
}

/// For each vertex, the faces that use it.
pub fn vertex_faces(num_vertices: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut adj = vec![Vec::new(); num_vertices];
    for (fi, f) in faces.iter().enumerate() {
        for &i in f {
            if let Some(a) = adj.get_mut(i as usize) {
                a.push(fi as u32);
            }
        }
    }
    adj
}
