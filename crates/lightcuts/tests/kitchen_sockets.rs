//! `scenes/country-kitchen-sockets.toml`: the Country Kitchen pbrt scene as
//! the static part (`base`), with the table items and the microwave taken
//! into sockets (`take_static`) and filled with other objects. Needs
//! `../shared/scenes` (relative to the repository root); skipped, saying so,
//! when it is absent.

use lightcuts::math::Vec3;
use lightcuts::scene::load::load;
use lightcuts::scene::{Scene, SceneLight};
use std::path::PathBuf;

/// The repository root.
fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// The kitchen's pbrt file, or `None` (with a message) when the shared scenes are absent.
fn kitchen_pbrt() -> Option<PathBuf> {
    let p = root().join("../shared/scenes/country-kitchen/pbrt/scene-v4.pbrt");
    if p.is_file() {
        Some(p)
    } else {
        println!("skipped: {} is absent (needs ../shared/scenes)", p.display());
        None
    }
}

/// Emissive triangles of `s`.
fn emissive_triangles(s: &Scene) -> usize {
    s.mesh
        .material
        .iter()
        .filter(|m| s.materials[m.0 as usize].is_emissive())
        .count()
}

#[test]
fn kitchen_sockets_scene_loads_with_its_variants() {
    let Some(pbrt) = kitchen_pbrt() else { return };
    let plain = load(&pbrt).unwrap();
    let s = load(&root().join("scenes/country-kitchen-sockets.toml")).unwrap();

    // The base scene's camera, film, lights and materials are kept.
    assert_eq!((s.film.width, s.film.height), (1280, 720));
    assert_eq!(s.film, plain.film);
    assert_eq!(s.camera.position, plain.camera.position);
    assert_eq!(s.camera.look_at, plain.camera.look_at);
    assert_eq!(s.camera.fov_y_deg, plain.camera.fov_y_deg);
    assert_eq!(s.camera.fov_axis, plain.camera.fov_axis);
    assert_eq!(s.camera.mirror_x, plain.camera.mirror_x);
    assert_eq!(s.lights.len(), plain.lights.len());
    assert_eq!(s.materials.len(), plain.materials.len());
    assert_eq!(s.textures.len(), plain.textures.len());
    assert_eq!(emissive_triangles(&s), 8, "the 4 area-light quads stay static");
    assert_eq!(emissive_triangles(&plain), 8);
    assert!(s.has_light());

    // Sockets and variants.
    let names: Vec<_> = s.sockets.iter().map(|x| x.name.as_str()).collect();
    assert_eq!(names, ["table", "microwave"]);
    let (table, micro) = (&s.sockets[0], &s.sockets[1]);
    assert_eq!(table.variant_names(), "empty, original, teapot, coffee-maker, lamp");
    assert_eq!(micro.variant_names(), "empty, original, coffee-maker, teapot");
    assert_eq!(table.tolerance(), 0.001);
    assert!((micro.tolerance() - 1e-4 * micro.bounds.diagonal()).abs() < 1e-9);
    assert!(!table.overlaps(micro));

    let count = |socket: &lightcuts::scene::Socket, v: &str| socket.variants[socket.variant(v).unwrap()].mesh.len();
    let expect = [
        (table, "original", 149_408),
        (table, "teapot", 126_048),
        (table, "coffee-maker", 234_657),
        (table, "lamp", 1_032),
        (micro, "original", 96_776),
        (micro, "coffee-maker", 234_657),
        (micro, "teapot", 126_048),
    ];
    for (socket, v, _) in expect {
        println!("socket `{}` variant `{v}`: {} triangles", socket.name, count(socket, v));
    }
    // The coffee maker's 224 zero-area triangles are skipped, once per variant.
    assert_eq!(s.skipped_degenerate, plain.skipped_degenerate + 2 * 224);
    for (socket, v, n) in expect {
        assert_eq!(count(socket, v), n, "socket `{}` variant `{v}`", socket.name);
    }
    // Static + the originals == the plain pbrt scene.
    assert_eq!(
        s.mesh.len() + count(table, "original") + count(micro, "original"),
        plain.mesh.len()
    );
    assert_eq!(plain.mesh.len(), 1_443_517 - plain.skipped_degenerate);
    println!(
        "static {} + table original {} + microwave original {} = plain {} triangles",
        s.mesh.len(),
        count(table, "original"),
        count(micro, "original"),
        plain.mesh.len()
    );

    // Only the lamp emits; the originals keep the kitchen's materials (named, some textured).
    for socket in [table, micro] {
        for v in &socket.variants {
            assert_eq!(v.has_light(), v.name == "lamp", "`{}` `{}`", socket.name, v.name);
            assert!(v.lights.is_empty());
            assert!(v.mesh.positions.iter().all(|&p| socket.contains(p)));
            assert!(v.mesh.material.iter().all(|m| (m.0 as usize) < v.materials.len()));
        }
    }
    let original = &table.variants[table.variant("original").unwrap()];
    let mut names: Vec<_> = original.materials.iter().map(|m| m.name.as_str()).collect();
    names.sort_unstable();
    assert_eq!(names, ["Cutlery", "Plates", "TableMats", "WineGlasses"]);
    let original = &micro.variants[micro.variant("original").unwrap()];
    assert!(original.materials.iter().any(|m| m.name == "MicrowaveGlass"));

    // No static triangle enters a box.
    for socket in &s.sockets {
        assert!((0..s.mesh.len()).all(|t| !socket.triangle_enters(s.mesh.corners(t))));
    }

    // Every variant fills (the other socket empty), and the originals together
    // give back the plain scene's triangles.
    for (i, socket) in s.sockets.iter().enumerate() {
        for v in &socket.variants {
            let f = s.with_variants(&[(socket.name.clone(), v.name.clone())]).unwrap();
            assert_eq!(
                f.mesh.len(),
                s.mesh.len() + v.mesh.len(),
                "`{}` `{}`",
                socket.name,
                v.name
            );
            assert_eq!(f.static_triangles(), s.mesh.len());
            let fill = f.sockets[i].fill.as_ref().unwrap();
            assert_eq!(fill.triangles.len(), v.mesh.len());
            assert_eq!(emissive_triangles(&f), 8 + if v.name == "lamp" { 1_032 } else { 0 });
            assert!(f.mesh.material.iter().all(|m| (m.0 as usize) < f.materials.len()));
            assert!(f
                .materials
                .iter()
                .filter_map(|m| m.diffuse_texture)
                .all(|t| (t.0 as usize) < f.textures.len()));
        }
    }
    let both = [
        ("table".to_string(), "original".to_string()),
        ("microwave".into(), "original".into()),
    ];
    let f = s.with_variants(&both).unwrap();
    assert_eq!(f.mesh.len(), plain.mesh.len());
    let bounds = |m: &lightcuts::scene::TriangleMesh| {
        m.positions
            .iter()
            .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), &p| {
                (a.min(p), b.max(p))
            })
    };
    assert_eq!(bounds(&f.mesh), bounds(&plain.mesh));
    let area = |m: &lightcuts::scene::TriangleMesh| (0..m.len()).map(|t| m.area(t) as f64).sum::<f64>();
    assert!((area(&f.mesh) - area(&plain.mesh)).abs() < 1e-6 * area(&plain.mesh));
    let point_lights = f
        .lights
        .iter()
        .filter(|l| matches!(l, SceneLight::Point { .. }))
        .count();
    assert_eq!(point_lights, 0);
}
