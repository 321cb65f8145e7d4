//! Tests of the pbrt-v4 loader. Each writes its small `.pbrt`, PLY and image
//! files into a temp dir; one loads the shared scenes when they are present.

use super::*;
use crate::math::{Vec2, Vec3};
use crate::scene::material::{coated_diffuse_factor, conductor_f0, dielectric_f0, Fresnel, MicrofacetLobe, Specular};
use crate::scene::{EnvMapping, FovAxis, Material, SceneLight};
use std::path::PathBuf;

/// Camera, film and one point light; the body starts at line 6.
const HEADER: &str = "LookAt 0 0 5  0 0 0  0 1 0\n\
                      Camera \"perspective\" \"float fov\" 40\n\
                      Film \"rgb\" \"integer xresolution\" 64 \"integer yresolution\" 32\n\
                      WorldBegin\n\
                      LightSource \"point\" \"point3 from\" [0 2 2] \"rgb I\" [1 1 1]\n";

/// A triangle in z = 0, counter-clockwise seen from +z.
const TRI: &str = "Shape \"trianglemesh\" \"point3 P\" [0 0 0  1 0 0  0 1 0] \"integer indices\" [0 1 2]\n";

/// A unit quad in z = 0, counter-clockwise seen from +z.
const QUAD_P: &str = "\"point3 P\" [0 0 0  1 0 0  1 1 0  0 1 0] \"integer indices\" [0 1 2  0 2 3]";

fn write(dir: &Path, name: &str, text: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

/// `scene.pbrt` = [`HEADER`] + `body`.
fn scene(dir: &Path, body: &str) -> PathBuf {
    write(dir, "scene.pbrt", format!("{HEADER}{body}"))
}

/// Load `p`; the shared interiors name a few pictures that their copies lack,
/// so missing assets are allowed (and listed as warnings).
fn load_ok(p: &Path) -> Scene {
    let opts = crate::scene::load::LoadOptions {
        allow_missing_assets: true,
    };
    match crate::scene::load::load_with(p, &opts) {
        Ok(s) => s,
        Err(e) => panic!("{} did not load: {e}", p.display()),
    }
}

fn load_err(p: &Path) -> String {
    match load(p) {
        Ok(_) => panic!("{} loaded but should not have", p.display()),
        Err(e) => e.to_string(),
    }
}

fn emitters(s: &Scene) -> Vec<usize> {
    (0..s.mesh.len())
        .filter(|&t| s.materials[s.mesh.material[t].0 as usize].is_emissive())
        .collect()
}

fn material<'a>(s: &'a Scene, name: &str) -> &'a Material {
    s.materials.iter().find(|m| m.name == name).unwrap_or_else(|| {
        panic!(
            "no material {name}: {:?}",
            s.materials.iter().map(|m| &m.name).collect::<Vec<_>>()
        )
    })
}

fn close(a: Vec3, b: Vec3, eps: f32) -> bool {
    (a - b).length() <= eps * (1.0 + b.length())
}

fn has_position(s: &Scene, p: Vec3) -> bool {
    s.mesh.positions.iter().any(|q| close(*q, p, 1e-5))
}

#[test]
fn look_at_camera_is_mirrored_and_points_where_it_looks() {
    let dir = tempfile::tempdir().unwrap();
    let body = "Camera \"perspective\" \"float fov\" 40\n\
                Film \"rgb\" \"integer xresolution\" 200 \"integer yresolution\" 100 \"string filename\" \"x.exr\"\n\
                WorldBegin\nLightSource \"point\" \"rgb I\" [1 1 1]\n";
    let p = write(dir.path(), "a.pbrt", format!("LookAt 1 2 3  4 2 3  0 1 0\n{body}"));
    let s = load_ok(&p);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let c = s.camera;
    assert!(close(c.position, Vec3::new(1.0, 2.0, 3.0), 1e-6));
    assert!(close((c.look_at - c.position).normalize(), Vec3::X, 1e-6));
    assert_eq!((c.fov_y_deg, c.fov_axis), (40.0, FovAxis::Shorter));
    assert_eq!((s.film.width, s.film.height), (200, 100));
    assert!(c.mirror_x, "pbrt's LookAt gives camera +x = up × forward");
    let ray = |x: f32, y: f32, w: u32, h: u32| c.generate_ray(Vec2::new(x, y), w, h, Vec2::splat(0.5)).dir;
    assert!(close(ray(100.0, 50.0, 200, 100), Vec3::X, 1e-5));
    // pbrt's image +x is camera +x = up × dir = -z here.
    assert!(ray(199.0, 50.0, 200, 100).z < -0.1);
    // fov spans the shorter axis: vertical for 200×100, horizontal for 100×200.
    let top = ray(100.0, 0.0, 200, 100);
    assert!((top.dot(Vec3::X).acos().to_degrees() - 20.0).abs() < 1e-3 && top.y > 0.0);
    let side = ray(100.0, 100.0, 100, 200);
    assert!((side.dot(Vec3::X).acos().to_degrees() - 20.0).abs() < 1e-3);

    // A handedness flip before LookAt (as many exporters write) un-mirrors it.
    let p = write(
        dir.path(),
        "b.pbrt",
        format!("Scale -1 1 1\nLookAt 1 2 3  4 2 3  0 1 0\n{body}"),
    );
    let c = load_ok(&p).camera;
    assert!(!c.mirror_x);
    assert!(close(c.position, Vec3::new(1.0, 2.0, 3.0), 1e-6));
    let right = c.generate_ray(Vec2::new(199.0, 50.0), 200, 100, Vec2::splat(0.5)).dir;
    assert!(right.z > 0.1, "{right}");

    // A `Transform` matrix is column-major: the translation is the last four numbers.
    let p = write(
        dir.path(),
        "c.pbrt",
        "Transform [1 0 0 0  0 1 0 0  0 0 1 0  -1 -2 -3 1]\n\
         Camera \"perspective\" \"float fov\" 30 \"float lensradius\" 0.1 \"float focaldistance\" 7\n\
         WorldBegin\nLightSource \"point\" \"rgb I\" [1 1 1]\n",
    );
    let s = load_ok(&p);
    let c = s.camera;
    assert!(close(c.position, Vec3::new(1.0, 2.0, 3.0), 1e-6));
    assert!(close((c.look_at - c.position).normalize(), Vec3::Z, 1e-6));
    assert!(
        c.mirror_x,
        "world-from-camera is a translation: camera +x = world +x = up × forward"
    );
    assert_eq!((c.aperture_radius, c.focus_distance), (0.1, Some(7.0)));
    assert_eq!((s.film.width, s.film.height), (1280, 720), "pbrt's default film");
    let right = c.generate_ray(Vec2::new(1279.0, 360.0), 1280, 720, Vec2::splat(0.5));
    assert!(right.dir.x > 0.1, "{:?}", right.dir);
}

#[test]
fn transforms_compose_as_ctm_times_t_and_blocks_restore_them() {
    let dir = tempfile::tempdir().unwrap();
    let tri = "Shape \"trianglemesh\" \"point3 P\" [1 0 0  0 1 0  0 0 1]\n";
    let p = scene(
        dir.path(),
        &format!(
            "AttributeBegin\nTranslate 10 0 0\nScale 2 2 2\nRotate 90 0 0 1\n{tri}AttributeEnd\n\
             TransformBegin\nConcatTransform [1 0 0 0  0 1 0 0  0 0 1 0  0 50 0 1]\n{tri}TransformEnd\n\
             AttributeBegin\nTranslate 0 0 7\nCoordinateSystem \"mine\"\nIdentity\nTranslate 100 0 0\n\
             CoordSysTransform \"mine\"\n{tri}AttributeEnd\n{tri}"
        ),
    );
    let s = load_ok(&p);
    assert_eq!(s.mesh.len(), 4);
    // (1,0,0): rotated to (0,1,0), scaled to (0,2,0), translated to (10,2,0).
    for q in [
        Vec3::new(10.0, 2.0, 0.0),
        Vec3::new(8.0, 0.0, 0.0),
        Vec3::new(10.0, 0.0, 2.0),
    ] {
        assert!(has_position(&s, q), "{q} missing from {:?}", s.mesh.positions);
    }
    assert!(
        has_position(&s, Vec3::new(1.0, 50.0, 0.0)),
        "ConcatTransform's translation column"
    );
    assert!(
        has_position(&s, Vec3::new(1.0, 0.0, 7.0)),
        "CoordSysTransform restores the named CTM"
    );
    assert!(
        has_position(&s, Vec3::new(1.0, 0.0, 0.0)),
        "the last triangle is untransformed"
    );
    assert!(!has_position(&s, Vec3::new(101.0, 0.0, 0.0)));
}

/// Load an area-light quad under `prefix` (inside its attribute block) and return
/// the z of every emitter's CCW normal, and of its shading normals.
fn emitter_facing(dir: &Path, prefix: &str, normals: &str) -> (Vec<f32>, Vec<f32>) {
    let p = scene(
        dir,
        &format!(
            "AttributeBegin\nAreaLightSource \"diffuse\" \"rgb L\" [1 2 3] \"float scale\" 2\n{prefix}\n\
             Material \"diffuse\" \"rgb reflectance\" [0 0 0]\nShape \"trianglemesh\" {QUAD_P} {normals}\nAttributeEnd\n{TRI}"
        ),
    );
    let s = load_ok(&p);
    let e = emitters(&s);
    assert_eq!(e.len(), 2, "the quad emits; the triangle after AttributeEnd does not");
    let m = &s.materials[s.mesh.material[e[0]].0 as usize];
    assert_eq!(
        (m.emission, m.two_sided, m.diffuse),
        (Vec3::new(2.0, 4.0, 6.0), false, Vec3::ZERO)
    );
    let ng = e.iter().map(|&t| s.mesh.cross(t).normalize().z).collect();
    let ns = e
        .iter()
        .flat_map(|&t| s.mesh.indices[t].map(|i| s.mesh.normals[i as usize].z))
        .collect();
    (ng, ns)
}

#[test]
fn area_lights_emit_from_pbrts_side() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let up = |v: &[f32]| v.iter().all(|&z| z > 0.99);
    let down = |v: &[f32]| v.iter().all(|&z| z < -0.99);
    // Without N: the winding, flipped by ReverseOrientation XOR a handedness swap.
    assert!(up(&emitter_facing(d, "", "").0));
    assert!(down(&emitter_facing(d, "ReverseOrientation", "").0));
    assert!(down(&emitter_facing(d, "Scale 1 1 -1", "").0));
    // A mirror in y keeps the object's +z side at world +z; ReverseOrientation then flips it.
    assert!(down(&emitter_facing(d, "ReverseOrientation\nScale 1 -1 1", "").0));
    assert!(up(&emitter_facing(d, "ReverseOrientation\nScale 1 1 -1", "").0));
    // With N: the side of the shading normals (negated by ReverseOrientation).
    let n_down = "\"normal N\" [0 0 -1  0 0 -1  0 0 -1  0 0 -1]";
    let (ng, ns) = emitter_facing(d, "", n_down);
    assert!(down(&ng) && down(&ns));
    let (ng, ns) = emitter_facing(d, "ReverseOrientation", n_down);
    assert!(up(&ng) && up(&ns), "{ng:?} {ns:?}");
    let (ng, ns) = emitter_facing(d, "Scale 1 1 -1", n_down);
    assert!(
        up(&ng) && up(&ns),
        "normals follow the inverse transpose: {ng:?} {ns:?}"
    );

    // twosided, blackbody L.
    let p = scene(
        d,
        &format!(
            "AttributeBegin\nAreaLightSource \"diffuse\" \"blackbody L\" [3000] \"bool twosided\" true\n\
             Shape \"trianglemesh\" {QUAD_P}\nAttributeEnd\n"
        ),
    );
    let s = load_ok(&p);
    let m = &s.materials[s.mesh.material[emitters(&s)[0]].0 as usize];
    let l = m.emission;
    assert!(m.two_sided);
    assert!(
        (0.2126 * l.x + 0.7152 * l.y + 0.0722 * l.z - 1.0).abs() < 1e-3 && l.x > l.z,
        "{l}"
    );
    assert_eq!(
        m.diffuse,
        Vec3::splat(0.5),
        "the emitter copies the current (default) material"
    );
}

#[test]
fn disks_and_spheres_are_tessellated_facing_outwards() {
    let dir = tempfile::tempdir().unwrap();
    let disk = |prefix: &str| {
        let p = scene(
            dir.path(),
            &format!(
                "AttributeBegin\nAreaLightSource \"diffuse\" \"rgb L\" [1 1 1]\nTranslate 0 0 1\n{prefix}\n\
                 Shape \"disk\" \"float radius\" 2 \"float height\" 0.5\nAttributeEnd\n"
            ),
        );
        load_ok(&p)
    };
    let s = disk("");
    assert_eq!(s.mesh.len(), shapes::SEGMENTS);
    assert_eq!(emitters(&s).len(), shapes::SEGMENTS);
    let area: f32 = (0..s.mesh.len()).map(|t| s.mesh.area(t)).sum();
    assert!((area / (std::f32::consts::PI * 4.0) - 1.0).abs() < 0.005, "{area}");
    assert!((0..s.mesh.len()).all(|t| s.mesh.cross(t).z > 0.0));
    assert!(s.mesh.positions.iter().all(|p| (p.z - 1.5).abs() < 1e-6));
    let s = disk("ReverseOrientation");
    assert!((0..s.mesh.len()).all(|t| s.mesh.cross(t).z < 0.0));

    let p = scene(
        dir.path(),
        "AttributeBegin\nTranslate 10 0 0\nShape \"sphere\" \"float radius\" 2\nAttributeEnd\n\
         Shape \"disk\" \"float radius\" 1 \"float innerradius\" 0.5\n",
    );
    let s = load_ok(&p);
    let sphere = 2 * shapes::SPHERE_RINGS * shapes::SEGMENTS - 2 * shapes::SEGMENTS;
    assert_eq!(s.mesh.len(), sphere + 2 * shapes::SEGMENTS);
    let centre = Vec3::new(10.0, 0.0, 0.0);
    let mut outward = 0;
    for t in 0..s.mesh.len() {
        let [a, b, c] = s.mesh.corners(t);
        if (a - centre).length() < 2.1 {
            assert!(
                s.mesh.cross(t).dot((a + b + c) / 3.0 - centre) > 0.0,
                "triangle {t} faces inwards"
            );
            outward += 1;
        }
    }
    assert_eq!(outward, sphere);
    assert_eq!(s.skipped_degenerate, 0);
}

#[test]
fn bilinear_patches_become_two_triangles_facing_pbrts_normal() {
    let dir = tempfile::tempdir().unwrap();
    // Patch (p00, p10, p01, p11); pbrt's normal is ∂p/∂u × ∂p/∂v = +z here.
    let patch = "Shape \"bilinearmesh\" \"point3 P\" [0 0 0  2 0 0  0 1 0  2 1 0] \"point2 uv\" [0 0 1 0 0 1 1 1]";
    let p = scene(
        dir.path(),
        &format!("AttributeBegin\nAreaLightSource \"diffuse\"\n{patch}\nAttributeEnd\nReverseOrientation\n{patch}\n"),
    );
    let s = load_ok(&p);
    assert_eq!(s.mesh.len(), 4);
    assert_eq!(emitters(&s), vec![0, 1]);
    let area: f32 = (0..2).map(|t| s.mesh.area(t)).sum();
    assert!((area - 2.0).abs() < 1e-6);
    assert!((0..2).all(|t| s.mesh.cross(t).z > 0.0) && (2..4).all(|t| s.mesh.cross(t).z < 0.0));
    let msg = load_err(&scene(
        dir.path(),
        "Shape \"bilinearmesh\" \"point3 P\" [0 0 0  2 0 0  0 1 0]\n",
    ));
    assert!(
        msg.contains("scene.pbrt:6:") && msg.contains("needs \"integer indices\""),
        "{msg}"
    );
}

#[test]
fn materials_map_as_documented() {
    let dir = tempfile::tempdir().unwrap();
    let defs = [
        ("d", "\"string type\" \"diffuse\" \"rgb reflectance\" [0.2 0.4 0.6]"),
        (
            "cd",
            "\"string type\" \"coateddiffuse\" \"rgb reflectance\" [0.8 0.8 0.8] \"float roughness\" 0.1 \
             \"bool remaproughness\" false \"float thickness\" 0.2",
        ),
        ("orange", "\"string type\" \"coateddiffuse\" \"rgb reflectance\" [1 0.378676 0.013473]"),
        ("cd2", "\"string type\" \"coateddiffuse\" \"float uroughness\" 0.04 \"float vroughness\" 0.16 \"float eta\" 1.33"),
        ("cu", "\"string type\" \"conductor\" \"float roughness\" 0.01"),
        ("ag", "\"string type\" \"conductor\" \"spectrum eta\" \"metal-Ag-eta\" \"spectrum k\" \"metal-Ag-k\" \"float roughness\" 0"),
        (
            "rgbmetal",
            "\"string type\" \"conductor\" \"rgb eta\" [0.2 0.9 1.1] \"rgb k\" [3.9 2.4 2.1] \
             \"float uroughness\" 0.2 \"float vroughness\" 0.2 \"bool remaproughness\" false",
        ),
        ("refl", "\"string type\" \"conductor\" \"rgb reflectance\" [0.9 0.5 0.1] \"float roughness\" 0.04"),
        ("glass", "\"string type\" \"dielectric\" \"float eta\" 1.33"),
        ("bk7", "\"string type\" \"dielectric\" \"spectrum eta\" \"glass-BK7\""),
        (
            "blinds",
            "\"string type\" \"diffusetransmission\" \"rgb reflectance\" [0.3 0.25 0.2] \
             \"rgb transmittance\" [0.1 0.2 0.3] \"float scale\" 2",
        ),
        ("inv", "\"string type\" \"interface\""),
        ("mixed", "\"string type\" \"mix\" \"string materials\" [\"d\" \"glass\"]"),
        ("bumpy", "\"string type\" \"diffuse\" \"texture displacement\" \"none\""),
    ];
    let mut body = String::new();
    // A NamedMaterial may come before its definition (pbrt-v4 resolves names at the end).
    body += &format!("NamedMaterial \"late\"\n{TRI}");
    for (name, params) in defs {
        body += &format!("MakeNamedMaterial \"{name}\" {params}\nNamedMaterial \"{name}\"\n{TRI}");
    }
    body += "MakeNamedMaterial \"late\" \"string type\" \"diffuse\" \"rgb reflectance\" [0.1 0.1 0.1]\n";
    body += &format!("Material \"diffuse\"\n{TRI}");
    let s = load_ok(&scene(dir.path(), &body));
    assert_eq!(s.mesh.len(), defs.len() + 2 - 1, "the interface triangle is skipped");
    assert_eq!(material(&s, "late").diffuse, Vec3::splat(0.1));

    assert_eq!(material(&s, "d").diffuse, Vec3::new(0.2, 0.4, 0.6));
    let f0 = dielectric_f0(1.5);
    let cd = material(&s, "cd");
    assert!(close(
        cd.diffuse,
        Vec3::splat(0.8 * coated_diffuse_factor(1.5, 0.8)),
        1e-6
    ));
    assert!(cd.diffuse.x < 0.8 * (1.0 - f0), "the coat darkens the base");
    // The coat: a GGX lobe of α 0.1 (remaproughness false) with the interface's Fresnel.
    assert_eq!(cd.specular, Vec3::ZERO, "no Phong lobe");
    assert_eq!(
        cd.microfacet,
        MicrofacetLobe::new(0.1, 0.1, Fresnel::Dielectric { eta: 1.5 }, Vec3::ONE)
    );
    assert!((cd.microfacet.fresnel.eval(1.0).x - f0).abs() < 1e-6);
    // The inter-reflection term is per channel (the coffee maker's orange
    // plastic): its red is lifted by 1/(1 − F_dr), its blue hardly at all.
    let orange = material(&s, "orange").diffuse;
    let want = Vec3::new(
        coated_diffuse_factor(1.5, 1.0),
        0.378676 * coated_diffuse_factor(1.5, 0.378676),
        0.013473 * coated_diffuse_factor(1.5, 0.013473),
    );
    assert!(close(orange, want, 1e-6), "{orange} vs {want}");
    assert!(orange.x / orange.y > 1.5 / 0.378676, "red lifted more than green");
    // A colour edit speaks pbrt's terms: a coated material reports and takes
    // the base's reflectance under the coat, not the darkened diffuse term.
    assert!(close(cd.reflectance(), Vec3::splat(0.8), 1e-6), "{}", cd.reflectance());
    let authored = Vec3::new(1.0, 0.378676, 0.013473);
    assert!(close(material(&s, "orange").reflectance(), authored, 1e-6));
    assert!(close(material(&s, "cd2").reflectance(), Vec3::splat(0.5), 1e-6));
    assert_eq!(
        material(&s, "d").reflectance(),
        Vec3::new(0.2, 0.4, 0.6),
        "plain diffuse: as is"
    );
    let mut edited = s.clone();
    edited.set_diffuse("cd", cd.reflectance()).unwrap();
    assert_eq!(
        material(&edited, "cd").diffuse,
        cd.diffuse,
        "setting what is reported changes nothing"
    );
    edited.set_diffuse("cd", Vec3::new(0.3, 0.6, 0.9)).unwrap();
    let want = Vec3::new(
        0.3 * coated_diffuse_factor(1.5, 0.3),
        0.6 * coated_diffuse_factor(1.5, 0.6),
        0.9 * coated_diffuse_factor(1.5, 0.9),
    );
    assert!(
        close(material(&edited, "cd").diffuse, want, 1e-6),
        "darkened as the loader darkens"
    );
    assert!(close(
        material(&edited, "cd").reflectance(),
        Vec3::new(0.3, 0.6, 0.9),
        1e-6
    ));
    edited.set_diffuse("d", Vec3::splat(0.7)).unwrap();
    assert_eq!(material(&edited, "d").diffuse, Vec3::splat(0.7));
    let cd2 = material(&s, "cd2");
    assert!(close(
        cd2.diffuse,
        Vec3::splat(0.5 * coated_diffuse_factor(1.33, 0.5)),
        1e-6
    ));
    // Anisotropic, remapped (pbrt-v4's default): αx = √0.04, αy = √0.16.
    let m2 = cd2.microfacet;
    assert!(
        (m2.alpha_x - 0.2).abs() < 1e-6 && (m2.alpha_y - 0.4).abs() < 1e-6,
        "{m2:?}"
    );
    assert_eq!(m2.fresnel, Fresnel::Dielectric { eta: 1.33 });

    let cu = material(&s, "cu");
    let cu_f0 = conductor_f0(
        Vec3::new(0.200438, 0.924033, 1.102212),
        Vec3::new(3.912949, 2.452848, 2.142188),
    );
    let cu_fresnel = cu.microfacet.fresnel.eval(1.0);
    assert!(
        close(cu_fresnel, cu_f0, 1e-5) && cu_fresnel.x > cu_fresnel.z,
        "pbrt's default conductor is copper"
    );
    assert!(matches!(cu.microfacet.fresnel, Fresnel::Conductor { .. }));
    assert!(
        (cu.microfacet.alpha_x - 0.1).abs() < 1e-6 && cu.microfacet.isotropic(),
        "α = √0.01"
    );
    assert_eq!((cu.diffuse, cu.specular), (Vec3::ZERO, Vec3::ZERO));
    match material(&s, "ag").specular_kind {
        Specular::Mirror { reflectance } => assert!(reflectance.min_element() > 0.9, "{reflectance}"),
        k => panic!("smooth silver should be a mirror, not {k:?}"),
    }
    let rgbmetal = material(&s, "rgbmetal");
    let want = conductor_f0(Vec3::new(0.2, 0.9, 1.1), Vec3::new(3.9, 2.4, 2.1));
    assert_eq!(
        rgbmetal.microfacet,
        MicrofacetLobe::new(
            0.2,
            0.2,
            Fresnel::Conductor {
                eta: Vec3::new(0.2, 0.9, 1.1),
                k: Vec3::new(3.9, 2.4, 2.1)
            },
            Vec3::ONE
        )
    );
    assert!(close(rgbmetal.microfacet.fresnel.eval(1.0), want, 1e-5));
    let refl = material(&s, "refl");
    // pbrt-v4's `reflectance` conductor: index 1, k = 2√r/√(1 − r); F(normal) = r.
    assert_eq!(refl.specular, Vec3::ZERO);
    assert!((refl.microfacet.alpha_x - 0.2).abs() < 1e-6);
    assert!(close(refl.microfacet.fresnel.eval(1.0), Vec3::new(0.9, 0.5, 0.1), 1e-4));
    assert_eq!(
        material(&s, "glass").specular_kind,
        Specular::Dielectric {
            eta: 1.33,
            tint: Vec3::ONE
        }
    );
    assert!(
        matches!(material(&s, "bk7").specular_kind, Specular::Dielectric { eta, .. } if (eta - 1.5168).abs() < 1e-4)
    );
    let blinds = material(&s, "blinds");
    assert!(close(blinds.diffuse, Vec3::new(0.6, 0.5, 0.4), 1e-6));
    assert!(close(blinds.transmission, Vec3::new(0.2, 0.4, 0.6), 1e-6));
    assert!(
        !s.materials.iter().any(|m| m.name == "mixed"),
        "mix renders as one of its materials"
    );
    assert_eq!(
        s.mesh
            .material
            .iter()
            .filter(|m| s.materials[m.0 as usize].name == "d")
            .count(),
        2
    );
    let anon = s.materials.iter().find(|m| m.name.starts_with("diffuse (")).unwrap();
    assert_eq!(anon.diffuse, Vec3::splat(0.5));

    let w = s.warnings.join("\n");
    for want in ["thickness", "glass-BK7", "interface", "mix", "displacement"] {
        assert!(w.contains(want), "no warning about {want}: {w}");
    }
}

/// A 2×2 PNG: top row red, green; bottom row blue, white.
fn quad_png(path: &Path) {
    let mut img = image::RgbImage::new(2, 2);
    img.put_pixel(0, 0, image::Rgb([255, 0, 0]));
    img.put_pixel(1, 0, image::Rgb([0, 255, 0]));
    img.put_pixel(0, 1, image::Rgb([0, 0, 255]));
    img.put_pixel(1, 1, image::Rgb([255, 255, 255]));
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}

#[test]
fn image_textures_keep_pbrts_orientation_scale_and_substitutes() {
    let dir = tempfile::tempdir().unwrap();
    quad_png(&dir.path().join("tex/wood.png"));
    let p = scene(
        dir.path(),
        "Texture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"tex/wood.tga\" \"float uscale\" 2 \
         \"float vscale\" 2 \"float scale\" 0.5 \"string filter\" \"trilinear\"\n\
         Texture \"gone\" \"spectrum\" \"imagemap\" \"string filename\" \"tex/missing.png\"\n\
         MakeNamedMaterial \"m\" \"string type\" \"diffuse\" \"texture reflectance\" \"t\"\n\
         MakeNamedMaterial \"g\" \"string type\" \"diffuse\" \"texture reflectance\" \"gone\"\n\
         NamedMaterial \"m\"\n\
         Shape \"trianglemesh\" \"point3 P\" [0 0 0  1 0 0  0 1 0] \"point2 uv\" [0.125 0.375  0.375 0.375  0.125 0.125]\n\
         NamedMaterial \"g\"\n\
         Shape \"trianglemesh\" \"point3 P\" [0 0 0  1 0 0  0 1 0]\n",
    );
    let s = load_ok(&p);
    let w = s.warnings.join("\n");
    assert!(w.contains("wood.tga") && w.contains("wood.png"), "{w}");
    assert!(w.contains("missing.png"), "{w}");
    let m = material(&s, "m");
    assert_eq!(m.diffuse, Vec3::splat(0.5), "imagemap scale");
    let tex = &s.textures[m.diffuse_texture.unwrap().0 as usize];
    // pbrt looks images up at (s, 1 - t) from the top-left, as `Texture::lookup` does:
    // after uscale/vscale 2 the three corners sit on the red, green and blue texels.
    let colours: Vec<Vec3> = s.mesh.indices[0]
        .iter()
        .map(|&i| tex.lookup(s.mesh.uvs[i as usize]))
        .collect();
    assert_eq!(colours, vec![Vec3::X, Vec3::Y, Vec3::Z]);
    let g = material(&s, "g");
    assert_eq!((g.diffuse, g.diffuse_texture), (Vec3::splat(0.5), None));
}

#[test]
fn checkerboards_match_pbrts_squares() {
    let dir = tempfile::tempdir().unwrap();
    // Sample (u, v) on a grid; each triangle's three vertices carry three samples.
    let mut uv = Vec::new();
    let mut pts = Vec::new();
    let n = 13;
    for j in 0..n {
        for i in 0..n {
            uv.push(Vec2::new((i as f32 + 0.37) / n as f32, (j as f32 + 0.61) / n as f32));
        }
    }
    while uv.len() % 3 != 0 {
        uv.pop();
    }
    for k in 0..uv.len() {
        pts.push(Vec3::new(k as f32, (k % 3 == 1) as u8 as f32, 0.0));
    }
    let fmt3 = pts
        .iter()
        .map(|p| format!("{} {} 0", p.x, p.y))
        .collect::<Vec<_>>()
        .join(" ");
    let fmt2 = uv
        .iter()
        .map(|p| format!("{} {}", p.x, p.y))
        .collect::<Vec<_>>()
        .join(" ");
    let idx = (0..uv.len()).map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
    let p = scene(
        dir.path(),
        &format!(
            "Texture \"c\" \"spectrum\" \"checkerboard\" \"float uscale\" 4 \"float vscale\" 3 \
             \"rgb tex1\" [1 0 0] \"rgb tex2\" [0 0 1]\n\
             Material \"diffuse\" \"texture reflectance\" \"c\"\n\
             Shape \"trianglemesh\" \"point3 P\" [{fmt3}] \"point2 uv\" [{fmt2}] \"integer indices\" [{idx}]\n"
        ),
    );
    let s = load_ok(&p);
    assert_eq!(s.mesh.positions.len(), uv.len(), "vertices stay in order");
    let m = &s.materials[s.mesh.material[0].0 as usize];
    let tex = &s.textures[m.diffuse_texture.unwrap().0 as usize];
    let mut checked = 0;
    for (k, orig) in uv.iter().enumerate() {
        let st = *orig * Vec2::new(4.0, 3.0);
        let frac = st - st.floor();
        if frac.min_element() < 0.08 || frac.max_element() > 0.92 {
            continue; // near an edge the bilinear lookup blends
        }
        let even = (st.x.floor() as i64 + st.y.floor() as i64) % 2 == 0;
        let want = if even { Vec3::X } else { Vec3::Z };
        assert_eq!(tex.lookup(s.mesh.uvs[k]), want, "uv {orig}");
        checked += 1;
    }
    assert!(checked > 80, "{checked}");
}

#[test]
fn includes_resolve_paths_and_report_errors_in_the_included_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "models/quad.ply",
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
         element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n",
    );
    write(
        d,
        "parts/geom.pbrt",
        "# geometry\nShape \"plymesh\" \"string filename\" \"models/quad.ply\"\nImport \"more.pbrt\"\n",
    );
    write(d, "parts/more.pbrt", TRI);
    let p = scene(d, "Include \"parts/geom.pbrt\"\n");
    assert_eq!(load_ok(&p).mesh.len(), 3, "the quad and the imported triangle");

    write(d, "parts/bad.pbrt", "# line 1\nFrobnicate 3\n");
    let msg = load_err(&scene(d, "Include \"parts/bad.pbrt\"\n"));
    assert!(msg.contains("bad.pbrt:2:") && msg.contains("Frobnicate"), "{msg}");

    write(d, "parts/a.pbrt", "Include \"parts/b.pbrt\"\n");
    write(d, "parts/b.pbrt", "\n\nInclude \"parts/a.pbrt\"\n");
    let msg = load_err(&scene(d, "Include \"parts/a.pbrt\"\n"));
    assert!(msg.contains("b.pbrt:3:") && msg.contains("cycle"), "{msg}");

    let msg = load_err(&scene(d, "\nInclude \"parts/none.pbrt\"\n"));
    assert!(msg.contains("scene.pbrt:7:") && msg.contains("none.pbrt"), "{msg}");
}

#[test]
fn errors_name_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, usize, &str)] = &[
        (
            "\nAttributeBegin\nShape \"sphere\"\n",
            7,
            "AttributeBegin is never closed",
        ),
        (
            "AttributeBegin\nAttributeBegin\nAttributeEnd\n",
            6,
            "AttributeBegin is never closed",
        ),
        ("\nAttributeEnd\n", 7, "AttributeEnd without a matching AttributeBegin"),
        (
            "AttributeBegin\nTransformEnd\n",
            7,
            "does not match the open AttributeBegin",
        ),
        ("Frobnicate\n", 6, "unknown directive `Frobnicate`"),
        ("Shape 3\n", 6, "expected a quoted string after Shape"),
        (
            "Shape \"sphere\" \"float radius\" \"big\"\n",
            6,
            "expects numbers, found the string \"big\"",
        ),
        (
            "\nShape \"cylinder\"\n",
            7,
            "unknown shape \"cylinder\" (supported: trianglemesh, plymesh",
        ),
        (
            "Material \"plastic\"\n",
            6,
            "unknown material type \"plastic\" (supported: diffuse",
        ),
        (
            "MakeNamedMaterial \"x\" \"string type\" \"matte\"\n",
            6,
            "unknown material type \"matte\"",
        ),
        (
            "NamedMaterial \"nope\"\nShape \"sphere\"\n",
            6,
            "NamedMaterial \"nope\" is not defined",
        ),
        (
            "Material \"diffuse\" \"texture reflectance\" \"nope\"\nShape \"sphere\"\n",
            6,
            "texture \"nope\"",
        ),
        (
            "Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0]\n \"integer indices\" [0 1 3]\n",
            7,
            "index 3 (entry 2 of \"indices\") is out of range",
        ),
        (
            "Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0]\n \"normal N\" [0 0 1]\n",
            7,
            "\"N\" has 1 normals for 3 vertices",
        ),
        (
            "Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0 1 1 0]\n",
            6,
            "needs \"integer indices\"",
        ),
        (
            "\n\nShape \"plymesh\" \"string filename\" \"nothere.ply\"\n",
            8,
            "nothere.ply",
        ),
        ("LightSource \"sun\"\n", 6, "unknown light \"sun\""),
        ("Camera \"perspective\"\n", 6, "must come before WorldBegin"),
        ("ObjectInstance \"nobody\"\n", 6, "object \"nobody\" is not defined"),
        (
            "Translate 1 2\nShape \"sphere\"\n",
            7,
            "Translate expects 3 numbers, found `Shape`",
        ),
    ];
    for (body, line, want) in cases {
        let msg = load_err(&scene(dir.path(), body));
        assert!(msg.contains(&format!("scene.pbrt:{line}:")), "{body:?}: {msg}");
        assert!(msg.contains(want), "{body:?}: {msg}");
    }
    // Before WorldBegin, in the options block.
    let p = write(
        dir.path(),
        "o.pbrt",
        "Camera \"perspective\"\n \"float fov\" \"abc\"\nWorldBegin\n",
    );
    let msg = load_err(&p);
    assert!(msg.contains("o.pbrt:2:") && msg.contains("\"float fov\""), "{msg}");
    let p = write(dir.path(), "s.pbrt", format!("{TRI}WorldBegin\n"));
    let msg = load_err(&p);
    assert!(msg.contains("s.pbrt:1: Shape must come after WorldBegin"), "{msg}");
    // Nothing to light it.
    let p = write(dir.path(), "dark.pbrt", format!("WorldBegin\n{TRI}"));
    assert!(load_err(&p).contains("no light"));
}

#[test]
fn unsupported_parameters_warn_once_each_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let shape = "Shape \"sphere\" \"float radius\" 1 \"float edgelength\" 2\n";
    let p = write(
        dir.path(),
        "w.pbrt",
        format!(
            "Film \"rgb\" \"float iso\" 100 \"integer xresolution\" 10 \"integer yresolution\" 10\n\
             Camera \"perspective\" \"float screenwindow\" [-1 1 -1 1]\nWorldBegin\n\
             LightSource \"point\" \"rgb I\" [1 1 1] \"float power\" 10\n{shape}{shape}MediumInterface \"a\" \"\"\n"
        ),
    );
    let s = load_ok(&p);
    let count = |word: &str| s.warnings.iter().filter(|w| w.contains(word)).count();
    assert_eq!(count("edgelength"), 1, "{:?}", s.warnings);
    assert_eq!(count("iso"), 1);
    assert_eq!(count("screenwindow"), 1);
    assert_eq!(count("media"), 1);
    assert!(s
        .warnings
        .iter()
        .any(|w| w.contains("w.pbrt:5:") && w.contains("\"float edgelength\"")));
    // `power` is supported: the intensity's luminance becomes power / 4π.
    match s.lights[0] {
        SceneLight::Point { intensity, .. } => {
            assert!(
                (intensity.y - 10.0 / (4.0 * std::f32::consts::PI)).abs() < 1e-4,
                "{intensity}"
            )
        }
        l => panic!("{l:?}"),
    }
}

#[test]
fn plymesh_instances_and_the_toml_mesh_hook() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "quad.ply",
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nelement face 1\n\
         property list uchar int vertex_indices\nend_header\n\
         0 0 0 0 0 1\n1 0 0 0 0 1\n1 1 0 0 0 1\n0 1 0 0 0 1\n4 0 1 2 3\n",
    );
    let p = scene(
        d,
        "ObjectBegin \"q\"\nTranslate 0 0 1\nShape \"plymesh\" \"string filename\" \"quad.ply\"\nObjectEnd\n\
         AttributeBegin\nTranslate 5 0 0\nObjectInstance \"q\"\nAttributeEnd\nObjectInstance \"q\"\n",
    );
    let s = load_ok(&p);
    assert_eq!(
        s.mesh.len(),
        4,
        "two instances of a two-triangle quad, nothing from the definition itself"
    );
    assert!(has_position(&s, Vec3::new(6.0, 1.0, 1.0)) && has_position(&s, Vec3::new(1.0, 1.0, 1.0)));
    assert!(s.mesh.positions.iter().all(|p| p.z == 1.0));
    assert!((0..4).all(|t| s.mesh.cross(t).z > 0.0));

    // As a [[mesh]] of a TOML scene: triangles and area lights kept, other lights ignored.
    write(
        d,
        "lamp.pbrt",
        format!(
            "{HEADER}AttributeBegin\nAreaLightSource \"diffuse\" \"rgb L\" [3 3 3]\n\
             Shape \"plymesh\" \"string filename\" \"quad.ply\"\nAttributeEnd\n{TRI}"
        ),
    );
    let toml = write(
        d,
        "s.toml",
        "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\n[[mesh]]\nfile = \"lamp.pbrt\"\n\
         transform = { translate = [0, 0, 2] }\n",
    );
    let s = crate::scene::load::load(&toml).unwrap();
    assert_eq!(s.mesh.len(), 3);
    assert_eq!(emitters(&s).len(), 2);
    assert!(s.lights.is_empty());
    assert!(
        s.mesh.positions.iter().all(|p| p.z == 2.0),
        "the [[mesh]] transform applies"
    );
    assert!(s.warnings.iter().any(|w| w.contains("ignored")), "{:?}", s.warnings);
}

#[test]
fn lights_and_environments() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let p = write(
        d,
        "l.pbrt",
        "WorldBegin\n\
         LightSource \"distant\" \"point3 from\" [0 0 0] \"point3 to\" [0 0 1] \"rgb L\" [1 2 3] \"float scale\" 2\n\
         AttributeBegin\nRotate 90 1 0 0\nLightSource \"distant\"\nAttributeEnd\n\
         AttributeBegin\nTranslate 1 2 3\nLightSource \"point\" \"point3 from\" [1 0 0] \"rgb I\" [5 5 5]\nAttributeEnd\n\
         LightSource \"spot\" \"point3 from\" [0 5 0] \"point3 to\" [0 0 0] \"float coneangle\" 30 \"float conedelta\" 10\n\
         LightSource \"goniometric\" \"string filename\" \"x.exr\"\n\
         AttributeBegin\nRotate 90 0 0 1\nLightSource \"infinite\" \"rgb L\" [0.5 0.5 0.5] \"float scale\" 2\nAttributeEnd\n\
         LightSource \"infinite\" \"rgb L\" [9 9 9]\n",
    );
    let s = load_ok(&p);
    assert_eq!(s.lights.len(), 4, "{:?}", s.lights);
    assert_eq!(
        s.lights[0],
        SceneLight::Directional {
            direction: Vec3::Z,
            irradiance: Vec3::new(2.0, 4.0, 6.0)
        }
    );
    match s.lights[1] {
        SceneLight::Directional { direction, irradiance } => {
            assert!(close(direction, -Vec3::Y, 1e-6), "{direction}");
            assert_eq!(irradiance, Vec3::ONE, "pbrt's default L");
        }
        l => panic!("{l:?}"),
    }
    assert_eq!(
        s.lights[2],
        SceneLight::Point {
            position: Vec3::new(2.0, 2.0, 3.0),
            intensity: Vec3::splat(5.0)
        }
    );
    match s.lights[3] {
        SceneLight::Spot {
            position,
            direction,
            cos_inner,
            cos_outer,
            ..
        } => {
            assert_eq!((position, direction), (Vec3::new(0.0, 5.0, 0.0), -Vec3::Y));
            assert!((cos_outer - 30f32.to_radians().cos()).abs() < 1e-6);
            assert!((cos_inner - 20f32.to_radians().cos()).abs() < 1e-6);
        }
        l => panic!("{l:?}"),
    }
    let env = s.environment.as_ref().unwrap();
    assert_eq!((env.texture, env.scale), (None, Vec3::ONE));
    assert!(
        close(env.env_from_world * Vec3::Y, Vec3::X, 1e-6),
        "the inverse of the light's rotation"
    );
    let w = s.warnings.join("\n");
    assert!(w.contains("goniometric") && w.contains("second infinite light"), "{w}");

    // Image environments: square → octahedral, 2:1 → equirectangular; missing → constant.
    quad_png(&d.join("sky.png"));
    let mut wide = image::RgbImage::new(4, 2);
    wide.put_pixel(0, 0, image::Rgb([255, 255, 255]));
    wide.save(d.join("wide.png")).unwrap();
    let env_of = |file: &str| {
        let p = write(
            d,
            "e.pbrt",
            format!("WorldBegin\nLightSource \"infinite\" \"string filename\" \"{file}\" \"float scale\" 3\n"),
        );
        load_ok(&p)
    };
    let s = env_of("sky.png");
    let env = s.environment.as_ref().unwrap();
    assert_eq!(
        (env.mapping, env.scale),
        (EnvMapping::EqualAreaOctahedral, Vec3::splat(3.0))
    );
    let t = &s.textures[env.texture.unwrap().0 as usize];
    assert_eq!((t.width, t.height), (2, 2));
    assert_eq!(
        env_of("wide.png").environment.unwrap().mapping,
        EnvMapping::Equirectangular
    );
    let s = env_of("nothere.pfm");
    let env = s.environment.as_ref().unwrap();
    assert_eq!((env.texture, env.scale), (None, Vec3::splat(3.0)));
    assert!(s.warnings.iter().any(|w| w.contains("nothere.pfm")), "{:?}", s.warnings);
}

/// The six pbrt scenes of `shared/scenes`: triangle counts from their SOURCE.md
/// (the veach-ajar count there is per PLY file; two of its meshes are placed three
/// times), lights, camera and film.
#[test]
fn shared_scenes_load_with_their_documented_counts() {
    let Some(dir) = crate::scene::load::shared_scenes() else {
        eprintln!("skipped: shared/scenes is absent");
        return;
    };
    let teapot = 78_176 + 47_872;
    // (folder, triangles, emissive triangles, explicit lights, environment, film, fov)
    let scenes = [
        ("country-kitchen", 1_443_517, 8, 0, false, (1280, 720), 35.9834),
        ("breakfast-room", 269_538, 0, 1, true, (960, 540), 35.9834),
        (
            "modern-hall",
            30_927 + 5 * shapes::SEGMENTS,
            16 + 5 * shapes::SEGMENTS,
            0,
            false,
            (1024, 1024),
            70.0,
        ),
        ("veach-ajar", 130_594 + 2 * teapot, 2, 0, false, (1280, 720), 35.9834),
        ("coffee-maker", 234_881 + 384 + 6, 6, 0, false, (800, 1000), 25.0),
        ("utah-teapot", teapot + 2, 0, 0, true, (1280, 720), 20.114292),
    ];
    for (name, tris, emissive, lights, env, film, fov) in scenes {
        let path = dir.join(name).join("pbrt/scene-v4.pbrt");
        let t0 = std::time::Instant::now();
        let s = load_ok(&path);
        let secs = t0.elapsed().as_secs_f64();
        eprintln!(
            "{name}: {} triangles + {} degenerate skipped, {} materials, {} textures, loaded in {secs:.2} s; warnings: {:?}",
            s.mesh.len(),
            s.skipped_degenerate,
            s.materials.len(),
            s.textures.len(),
            s.warnings
        );
        assert_eq!(s.mesh.len() + s.skipped_degenerate, tris, "{name}");
        assert!(
            s.skipped_degenerate * 10 < tris,
            "{name}: {} skipped",
            s.skipped_degenerate
        );
        assert_eq!(emitters(&s).len(), emissive, "{name}");
        assert_eq!(s.lights.len(), lights, "{name}");
        assert_eq!(s.environment.is_some(), env, "{name}");
        if let Some(e) = &s.environment {
            // The breakfast room's sky is a 512² PFM (octahedral); the teapot's envmap is missing.
            assert_eq!(e.texture.is_some(), name == "breakfast-room", "{name}");
            if name == "breakfast-room" {
                assert_eq!(e.mapping, EnvMapping::EqualAreaOctahedral);
            }
        }
        assert_eq!((s.film.width, s.film.height), film, "{name}");
        assert_eq!(
            (s.camera.fov_y_deg, s.camera.fov_axis),
            (fov, FovAxis::Shorter),
            "{name}"
        );
        // The camera looks into the scene: its centre ray enters the bounding box
        // (and the interiors' cameras stand inside it).
        let b = s.mesh.bounds();
        let ray = s.camera.generate_ray(
            Vec2::new(film.0 as f32 / 2.0, film.1 as f32 / 2.0),
            film.0,
            film.1,
            Vec2::splat(0.5),
        );
        let inv = ray.dir.recip();
        let (t1, t2) = ((b.min - ray.origin) * inv, (b.max - ray.origin) * inv);
        let (near, far) = (t1.min(t2).max_element(), t1.max(t2).min_element());
        assert!(near <= far && far > 0.0, "{name}: the camera looks away from the scene");
        if matches!(
            name,
            "country-kitchen" | "breakfast-room" | "modern-hall" | "veach-ajar"
        ) {
            assert!(near < 0.0, "{name}: the camera is outside the room");
        }
    }
}

#[test]
fn shared_kitchen_uses_the_wood_substitute() {
    let Some(dir) = crate::scene::load::shared_scenes() else {
        eprintln!("skipped: shared/scenes is absent");
        return;
    };
    let s = load_ok(&dir.join("country-kitchen/pbrt/scene-v4.pbrt"));
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("wood.tga") && w.contains("wood.jpg")),
        "{:?}",
        s.warnings
    );
    let floor = material(&s, "Floor");
    let tex = &s.textures[floor.diffuse_texture.expect("the floor is textured").0 as usize];
    assert_eq!((tex.width, tex.height), (2048, 910));
    let blinds = material(&s, "Blinds");
    assert!(close(blinds.transmission, Vec3::new(0.3, 0.25, 0.2), 1e-6));
}

/// A `w`×1 grey TGA whose codes are `codes`.
fn grey_tga(path: &Path, codes: &[u8]) {
    let mut img = image::RgbImage::new(codes.len() as u32, 1);
    for (i, &c) in codes.iter().enumerate() {
        img.put_pixel(i as u32, 0, image::Rgb([c, c, c]));
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save_with_format(path, image::ImageFormat::Tga).unwrap();
}

#[test]
fn bump_normal_and_alpha_maps_are_read_with_pbrts_linear_encoding() {
    let dir = tempfile::tempdir().unwrap();
    grey_tga(&dir.path().join("tex/bump.tga"), &[0, 51, 102, 255]);
    grey_tga(&dir.path().join("tex/normal.tga"), &[128, 128, 128, 128]);
    grey_tga(&dir.path().join("tex/mask.tga"), &[0, 255, 0, 255]);
    let p = scene(
        dir.path(),
        &format!(
            "Texture \"b\" \"float\" \"imagemap\" \"string filename\" \"tex/bump.tga\" \"float scale\" 0.25\n\
             Texture \"a\" \"float\" \"imagemap\" \"string filename\" \"tex/mask.tga\"\n\
             MakeNamedMaterial \"bumpy\" \"string type\" \"diffuse\" \"texture displacement\" \"b\"\n\
             MakeNamedMaterial \"mapped\" \"string type\" \"diffuse\" \"string normalmap\" \"tex/normal.tga\"\n\
             MakeNamedMaterial \"plain\" \"string type\" \"diffuse\"\n\
             NamedMaterial \"bumpy\"\n{TRI}\
             NamedMaterial \"mapped\"\n{TRI}\
             NamedMaterial \"plain\"\n\
             Shape \"trianglemesh\" {QUAD_P} \"texture alpha\" \"a\"\n\
             Shape \"trianglemesh\" {QUAD_P} \"float alpha\" 0\n\
             Shape \"trianglemesh\" {QUAD_P} \"float alpha\" 1\n"
        ),
    );
    let s = load_ok(&p);
    let w = s.warnings.join("\n");
    assert!(!w.contains("not supported"), "{w}");
    let bumpy = material(&s, "bumpy");
    let bt = &s.textures[bumpy.maps.displacement.expect("a bump map").0 as usize];
    assert_eq!(bumpy.maps.displacement_scale, 0.25);
    // Linear codes (pbrt-v4's default for a TGA float texture), not sRGB-decoded.
    assert!((bt.texels[1].x - 0.2).abs() < 1e-6, "{:?}", bt.texels);
    let mapped = material(&s, "mapped");
    let nt = &s.textures[mapped.maps.normal_map.expect("a normal map").0 as usize];
    assert!((nt.texels[0].x - 128.0 / 255.0).abs() < 1e-6);
    assert!(!material(&s, "plain").is_alpha_masked());
    let masked = material(&s, "plain (alpha-masked)");
    let at = &s.textures[masked.maps.alpha_texture.expect("an alpha texture").0 as usize];
    assert_eq!((masked.maps.alpha, at.texels[1].x), (1.0, 1.0));
    // The constant 0 gets its own material; alpha 1 is no mask at all.
    assert!(s
        .materials
        .iter()
        .any(|m| m.maps.alpha == 0.0 && m.maps.alpha_texture.is_none()));
    let plain_tris = s
        .mesh
        .material
        .iter()
        .filter(|m| s.materials[m.0 as usize].name == "plain")
        .count();
    assert_eq!(plain_tris, 2, "the alpha-1 quad keeps the plain material");
}

/// Issue 14, breakfast room: the sky's `Rotate -7 0 0 1` then `ConcatTransform
/// [...]` (a y-up/z-up swap with a reflection) and the sun's `from`/`to` read as
/// pbrt-v4 reads them: world = Rz(−7°)·M·(map direction), M the transposed
/// (column-major) matrix; the sun travels from `from` to `to`. The
/// equal-area map is looked up at pbrt-v4's `EqualAreaSphereToSquare` of the
/// map-space direction (the square's top-left texel first).
#[test]
fn breakfast_room_sky_and_sun_transforms_read_as_pbrt_v4() {
    use crate::scene::environment::equal_area_square_to_sphere;
    let dir = tempfile::tempdir().unwrap();
    // 64×64 texels: a texel spans about 3°, less than the 7° rotation.
    let n = 64usize;
    let (bright_col, bright_row) = (50usize, 27usize);
    let mut pfm = format!("PF\n{n} {n}\n-1.0\n").into_bytes();
    // PFM rows run bottom to top.
    for file_row in 0..n {
        let row = n - 1 - file_row;
        for col in 0..n {
            let v = if (col, row) == (bright_col, bright_row) {
                100.0f32
            } else {
                0.0
            };
            for _ in 0..3 {
                pfm.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    write(dir.path(), "sky.pfm", pfm);
    let p = write(
        dir.path(),
        "sky.pbrt",
        "WorldBegin\n\
         LightSource \"distant\" \"rgb L\" [10 10 10] \"point3 to\" [0 0 0] \"point3 from\" [0.88698 0.288862 0.360313]\n\
         AttributeBegin\n    Rotate -7 0 0 1\n\
         ConcatTransform [ -1 0 8.74228e-8 0 -8.74228e-8 0 -1 0 0 1 0 0 0 0 0 1 ]\n\
         LightSource \"infinite\" \"string filename\" \"sky.pfm\"\nAttributeEnd\n",
    );
    let s = load_ok(&p);
    let env = s.environment.as_ref().unwrap();
    assert_eq!(env.mapping, EnvMapping::EqualAreaOctahedral);
    // The bright texel's direction in the map's frame, then pbrt's world_from_light.
    let local = equal_area_square_to_sphere(Vec2::new(
        (bright_col as f32 + 0.5) / n as f32,
        (bright_row as f32 + 0.5) / n as f32,
    ));
    let m = glam::Mat3::from_cols(Vec3::new(-1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -1.0), Vec3::Y);
    let world = glam::Mat3::from_rotation_z((-7.0f32).to_radians()) * m * local;
    assert!(env.radiance(&s.textures, world).x > 50.0, "{world}");
    // Neither the reflected nor the unrotated reading sees it.
    for wrong in [
        glam::Mat3::from_rotation_z((-7.0f32).to_radians()) * m * Vec3::new(-local.x, local.y, local.z),
        m * glam::Mat3::from_rotation_z((-7.0f32).to_radians()) * local,
    ] {
        assert_eq!(env.radiance(&s.textures, wrong), Vec3::ZERO, "{wrong}");
    }
    let sun = Vec3::new(0.88698, 0.288862, 0.360313).normalize();
    let SceneLight::Directional { direction, .. } = s.lights[0] else {
        panic!("{:?}", s.lights)
    };
    assert!((direction + sun).length() < 1e-5, "{direction}");
    // The file's sky is brightest where it has no sun: pbrt-v4 reads the map's
    // glow (light-space +x, near its horizon) at world −x, far from the sun.
    let glow = glam::Mat3::from_rotation_z((-7.0f32).to_radians()) * m * Vec3::X;
    assert!(glow.dot(sun) < -0.8, "{glow}");
}

/// Issue 14, modern hall: a `disk` lies in z = height facing +z in object
/// space (pbrt-v4's Disk), so under the hall's near-identity transforms the
/// emitters are vertical, facing world +z, one-sided.
#[test]
fn modern_hall_disks_face_plus_z_under_their_transform() {
    let dir = tempfile::tempdir().unwrap();
    let p = scene(
        dir.path(),
        "AttributeBegin\nAreaLightSource \"diffuse\" \"rgb L\" [1.5 1.5 1.5]\n\
         Material \"diffuse\" \"rgb reflectance\" [0 0 0]\n\
         Transform [ 1 -1.50996e-7 -1.50996e-7 0 1.50996e-7 1 8.74227e-8 0 1.50996e-7 -8.74228e-8 1 0 1.80703 5.61029 1.498 1 ]\n\
         Shape \"disk\" \"float radius\" [ 0.104916 ]\nAttributeEnd\n",
    );
    let s = load_ok(&p);
    let lit = emitters(&s);
    assert!(!lit.is_empty());
    for t in lit {
        let n = s.mesh.cross(t).normalize();
        assert!((n - Vec3::Z).length() < 1e-5, "triangle {t}: {n}");
        assert!(!s.materials[s.mesh.material[t].0 as usize].two_sided);
        for c in s.mesh.corners(t) {
            assert!(
                (c.z - 1.498).abs() < 1e-5 && (c.y - 5.61029).abs() < 0.105 + 1e-5,
                "{c}"
            );
        }
    }
}

/// Issue 14, Veach Ajar: the file's floor is a plain conductor; no texture
/// of the file belongs to it (the reference's checkerboard is not in the file).
#[test]
fn shared_veach_ajar_floor_is_an_untextured_conductor_in_the_file() {
    let Some(dir) = crate::scene::load::shared_scenes() else {
        eprintln!("skipped: shared/scenes is absent");
        return;
    };
    let s = load_ok(&dir.join("veach-ajar/pbrt/scene-v4.pbrt"));
    let floor = material(&s, "Floor");
    assert_eq!(
        (floor.diffuse, floor.diffuse_texture, floor.specular_texture),
        (Vec3::ZERO, None, None)
    );
    // A conductor: a GGX lobe (roughness 0.1) with the metal's Fresnel.
    let lobe = &floor.microfacet;
    assert!(lobe.tint.min_element() > 0.5 && lobe.alpha_x > 0.0, "{lobe:?}");
    assert!(
        matches!(lobe.fresnel, crate::scene::microfacet::Fresnel::Conductor { .. }),
        "{lobe:?}"
    );
    assert!(
        // The file name only: the checkout's own path may contain "check".
        s.textures.iter().all(|t| {
            let name = Path::new(&t.path)
                .file_name()
                .map(|n| n.to_string_lossy().to_lowercase());
            !name.unwrap_or_default().contains("check")
        }),
        "{:?}",
        s.textures.iter().map(|t| &t.path).collect::<Vec<_>>()
    );
}

#[test]
fn a_textured_coated_base_gets_the_inter_reflection_texel_by_texel() {
    use crate::scene::material::diffuse_fresnel_reflectance;
    let dir = tempfile::tempdir().unwrap();
    let p = scene(
        dir.path(),
        &format!(
            "Texture \"c\" \"spectrum\" \"checkerboard\" \"rgb tex1\" [1 0.5 0] \"rgb tex2\" [0.2 0.2 0.2]\n\
             MakeNamedMaterial \"plain\" \"string type\" \"diffuse\" \"texture reflectance\" \"c\"\n\
             MakeNamedMaterial \"coated\" \"string type\" \"coateddiffuse\" \"texture reflectance\" \"c\"\n\
             NamedMaterial \"plain\"\n{TRI}NamedMaterial \"coated\"\n{TRI}"
        ),
    );
    let s = load_ok(&p);
    let (plain, coated) = (material(&s, "plain"), material(&s, "coated"));
    let tex = |m: &Material| &s.textures[m.diffuse_texture.unwrap().0 as usize];
    assert_ne!(
        plain.diffuse_texture, coated.diffuse_texture,
        "the coated base has its own copy"
    );
    let f0 = dielectric_f0(1.5);
    assert!(close(coated.diffuse, Vec3::splat((1.0 - f0) * (1.0 - f0) / 2.25), 1e-6));
    let fdr = diffuse_fresnel_reflectance(1.0 / 1.5);
    let (a, b) = (tex(plain), tex(coated));
    assert_eq!(a.texels.len(), b.texels.len());
    for (t, c) in a.texels.iter().zip(&b.texels) {
        let want = *t / (Vec3::ONE - *t * fdr);
        assert!(close(*c, want, 1e-5), "{t} -> {c}, want {want}");
    }
    // Exactly the constant-base factor, texel by texel.
    let white = coated.diffuse * b.texels.iter().copied().fold(Vec3::ZERO, Vec3::max);
    assert!((white.x - coated_diffuse_factor(1.5, 1.0)).abs() < 1e-5, "{white}");
    // Its colour, as a colour edit sees it, is the texture's tint: 1 as loaded.
    assert!(close(coated.reflectance(), Vec3::ONE, 1e-6), "{}", coated.reflectance());
    let mut edited = s.clone();
    edited.set_diffuse("coated", Vec3::splat(0.5)).unwrap();
    assert!(close(material(&edited, "coated").diffuse, coated.diffuse * 0.5, 1e-6));
}
