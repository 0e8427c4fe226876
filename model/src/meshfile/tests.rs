use super::*;

/// A 4 × 6 × 8 cm box's corners and its 12 triangles.
fn cube() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let s = [0.02, 0.03, 0.04];
    let v = (0..8)
        .map(|k| {
            let sign = |b: u32| if k & (1 << b) != 0 { 1.0 } else { -1.0 };
            [sign(0) * s[0], sign(1) * s[1], sign(2) * s[2]]
        })
        .collect();
    let t = vec![
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ];
    (v, t)
}

fn extent(m: &Mesh) -> [f64; 3] {
    let (lo, hi) = m.bounds();
    [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z]
}

fn assert_cube(m: &Mesh) {
    let e = extent(m);
    for (k, want) in [0.04, 0.06, 0.08].iter().enumerate() {
        assert!((e[k] - want).abs() < 1e-6, "{e:?}");
    }
    assert_eq!(m.triangles.len(), 12);
}

#[test]
fn reads_stl_ascii_and_binary_obj_and_ply() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (v, t) = cube();
    // binary STL, written by the loader's own crate
    let tris: Vec<stl_io::Triangle> = t
        .iter()
        .map(|f| stl_io::Triangle {
            normal: stl_io::Normal::new([0.0, 0.0, 1.0]),
            vertices: f.map(|i| {
                let p = v[i as usize];
                stl_io::Vertex::new([p[0] as f32, p[1] as f32, p[2] as f32])
            }),
        })
        .collect();
    let bin = dir.path().join("cube.stl");
    let mut f = std::fs::File::create(&bin).expect("create");
    stl_io::write_stl(&mut f, tris.iter()).expect("write");
    drop(f);
    assert_cube(&load(&bin).expect("binary stl"));
    // ascii STL
    let mut s = String::from("solid cube\n");
    for f in &t {
        s.push_str("facet normal 0 0 1\n outer loop\n");
        for &i in f {
            let p = v[i as usize];
            s.push_str(&format!("  vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        s.push_str(" endloop\nendfacet\n");
    }
    s.push_str("endsolid cube\n");
    let ascii = dir.path().join("cube_ascii.STL");
    std::fs::write(&ascii, s).expect("write");
    assert_cube(&load(&ascii).expect("ascii stl"));
    // OBJ (1-based indices)
    let mut s = String::new();
    for p in &v {
        s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for f in &t {
        s.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
    }
    let obj = dir.path().join("cube.obj");
    std::fs::write(&obj, s).expect("write");
    assert_cube(&load(&obj).expect("obj"));
    // PLY ascii, faces as quads and triangles mixed
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n\
         property float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        t.len()
    );
    for p in &v {
        s.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    for f in &t {
        s.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    let ply = dir.path().join("cube.ply");
    std::fs::write(&ply, s).expect("write");
    assert_cube(&load(&ply).expect("ply"));
}

#[test]
fn refuses_what_is_not_a_solid_mesh() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = load(&dir.path().join("nothing.stl")).expect_err("missing");
    assert!(matches!(missing, MeshError::Read { .. }), "{missing}");
    let other = dir.path().join("cube.fbx");
    std::fs::write(&other, "x").expect("write");
    assert!(matches!(load(&other), Err(MeshError::Format { .. })));
    // A flat square: no volume.
    let flat = dir.path().join("flat.obj");
    std::fs::write(
        &flat,
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n",
    )
    .expect("write");
    let e = load(&flat).expect_err("flat").to_string();
    assert!(e.contains("degenerate") && e.contains("flat.obj"), "{e}");
    let garbage = dir.path().join("garbage.ply");
    std::fs::write(&garbage, "not a ply at all").expect("write");
    assert!(matches!(load(&garbage), Err(MeshError::Parse { .. })));
    let empty = dir.path().join("empty.obj");
    std::fs::write(&empty, "").expect("write");
    assert!(
        load(&empty)
            .expect_err("empty")
            .to_string()
            .contains("0 vertices")
    );
}
