use super::*;
use proact_protocol::catalog;

#[test]
fn the_builtin_library_covers_the_catalog() {
    for (label, category) in catalog::LABELS {
        let k = object(label).unwrap_or_else(|| panic!("{label} has no object kind"));
        assert_eq!(k.category(), *category);
        assert_eq!(k.source, library::BUILTIN);
    }
    assert_eq!(builtin().len(), catalog::LABELS.len());
}

#[test]
fn builtin_sizes_are_the_ycb_objects() {
    let want: &[(&str, [f64; 3])] = &[
        ("cube", [0.05, 0.05, 0.05]),
        ("tennis_ball", [0.0654; 3]),
        ("baseball", [0.073; 3]),
        ("mustard_bottle", [0.095, 0.058, 0.19]),
        ("sugar_box", [0.092, 0.045, 0.175]),
        ("apple", [0.075; 3]),
        ("mug", [0.102, 0.08, 0.08]),
    ];
    for (label, size) in want {
        let s = object(label).expect("kind").size();
        for i in 0..3 {
            assert!((s[i] - size[i]).abs() < 1e-6, "{label} axis {i}: {s:?}");
        }
    }
    let banana = object("banana").expect("banana").size();
    assert!((banana[0] - 0.19).abs() < 0.01, "{banana:?}");
    for k in builtin() {
        let (lo, hi) = k.mesh().bounds();
        assert!(((lo.coords + hi.coords) / 2.0).norm() < 1e-6, "{}", k.label);
        assert!(k.mesh().volume() > 0.0, "{} outward", k.label);
        assert!(k.hull().is_some(), "{}", k.label);
    }
}

#[test]
fn symmetries_and_box_faces_come_from_the_meshes() {
    let sym = |l: &str| object(l).expect("kind").symmetry;
    assert_eq!(sym("cube"), Symmetry::Box);
    assert_eq!(sym("apple"), Symmetry::Sphere);
    assert_eq!(sym("mug"), Symmetry::None);
    let boxy: Vec<&str> = builtin()
        .iter()
        .filter(|k| k.boxy())
        .map(|k| k.label)
        .collect();
    assert_eq!(boxy, ["cube", "mustard_bottle", "sugar_box"]);
    // Inferred where the file says nothing.
    let infer = |m: Mesh| ObjectKind::new("x", "y", m, [0; 3], None, "test").symmetry;
    assert_eq!(infer(mesh::sphere(0.03, 12)), Symmetry::Sphere);
    assert_eq!(infer(mesh::cylinder(0.03, 0.1, 32)), Symmetry::Cylinder);
    assert_eq!(infer(mesh::cuboid([0.03, 0.05, 0.1])), Symmetry::Box);
    let mug = object("mug").expect("mug").mesh().clone();
    assert_eq!(infer(mug), Symmetry::None);
    let banana = object("banana").expect("banana").mesh().clone();
    assert_eq!(infer(banana), Symmetry::None);
}

fn cube_mesh(_: &str) -> Result<Mesh, String> {
    Ok(mesh::cuboid([0.04, 0.04, 0.06]))
}

fn refused(text: &str, mesh: &dyn Fn(&str) -> Result<Mesh, String>) -> (Option<usize>, String) {
    match library::parse_for_test(text, mesh) {
        Ok(n) => panic!("accepted {n} kinds:\n{text}"),
        Err(e) => (e.line, format!("{e}")),
    }
}

#[test]
fn a_bad_library_is_refused_naming_the_line_and_the_field() {
    let ok = "[[kind]]\nname = \"can\"\ncategory = \"food\"\nmesh = \"can.stl\"\n";
    assert_eq!(library::parse_for_test(ok, &cube_mesh), Ok(1));

    let (line, e) = refused(&format!("{ok}colour = [1, 2, 3]\n"), &cube_mesh);
    assert!(e.contains("colour"), "{e}");
    assert_eq!(line, Some(5));

    let (line, e) = refused(
        "[[kind]]\nname = \"Soup Can\"\ncategory = \"food\"\nmesh = \"a.stl\"\n",
        &cube_mesh,
    );
    assert!(e.contains("kind[1].name"), "{e}");
    assert_eq!(line, Some(2));

    let twice = format!("{ok}\n{ok}");
    let (line, e) = refused(&twice, &cube_mesh);
    assert!(e.contains("kind[2].name") && e.contains("twice"), "{e}");
    assert_eq!(line, Some(7));

    let missing = |n: &str| Err(format!("cannot read {n}: No such file"));
    let (line, e) = refused(ok, &missing);
    assert!(e.contains("kind[1].mesh") && e.contains("can.stl"), "{e}");
    assert_eq!(line, Some(4));

    let empty = |_: &str| Ok(Mesh::empty());
    let (_, e) = refused(ok, &empty);
    assert!(e.contains("no triangles"), "{e}");

    let millimetres = |_: &str| Ok(mesh::cuboid([40.0, 40.0, 60.0]));
    let (_, e) = refused(ok, &millimetres);
    assert!(e.contains("metres") && e.contains("scale"), "{e}");
    let scaled = format!("{ok}scale = 0.001\n");
    assert_eq!(library::parse_for_test(&scaled, &millimetres), Ok(1));

    let (_, e) = refused(&format!("{ok}scale = -1.0\n"), &cube_mesh);
    assert!(e.contains("kind[1].scale"), "{e}");
    let (_, e) = refused(&format!("{ok}symmetry = \"cone\"\n"), &cube_mesh);
    assert!(e.contains("kind[1].symmetry"), "{e}");
    let (_, e) = refused(&format!("{ok}color = [300, 0, 0]\n"), &cube_mesh);
    assert!(e.contains("toml"), "{e}");
    let (_, e) = refused("name = \"lib\"\n", &cube_mesh);
    assert!(e.contains("name"), "{e}");
    let (_, e) = refused("", &cube_mesh);
    assert!(e.contains("at least one [[kind]]"), "{e}");
}

#[test]
fn a_library_file_adds_its_kinds_once_and_refuses_a_known_name() {
    let dir = tempfile::tempdir().expect("dir");
    let stl = dir.path().join("can.stl");
    let m = mesh::cylinder(0.033, 0.12, 32);
    let mut tris = Vec::new();
    for t in &m.triangles {
        let v = t.map(|i| {
            let p = m.vertices[i as usize];
            stl_io::Vertex::new([p.x as f32, p.y as f32, p.z as f32])
        });
        tris.push(stl_io::Triangle {
            normal: stl_io::Normal::new([0.0, 0.0, 0.0]),
            vertices: v,
        });
    }
    let mut f = std::fs::File::create(&stl).expect("create");
    stl_io::write_stl(&mut f, tris.iter()).expect("write");
    let lib = dir.path().join("objects.toml");
    std::fs::write(
        &lib,
        "[[kind]]\nname = \"lib_test_can\"\ncategory = \"lib_test_food\"\nmesh = \"can.stl\"\n",
    )
    .expect("write");
    let added = load_library(&lib).expect("loads");
    assert_eq!(added.len(), 1);
    let can = object("lib_test_can").expect("registered");
    assert_eq!(can.category(), "lib_test_food");
    assert_eq!(can.symmetry, Symmetry::Cylinder);
    assert!((can.size()[2] - 0.12).abs() < 1e-6);
    assert!(categories().contains(&"lib_test_food"));
    // Again: nothing new.
    let before = kinds().len();
    assert_eq!(load_library(&lib).expect("again").len(), 1);
    assert_eq!(kinds().len(), before);
    // A second file may not reuse a name.
    let other = dir.path().join("more.toml");
    std::fs::write(
        &other,
        "[[kind]]\nname = \"cube\"\ncategory = \"shape\"\nmesh = \"can.stl\"\n",
    )
    .expect("write");
    let e = load_library(&other).expect_err("cube is built in");
    assert!(
        format!("{e}").contains("already a kind (from builtin)"),
        "{e}"
    );
}
