//! Production materials end to end: mirrors and glass (camera paths and
//! particles follow them, shadow rays pass through glass), diffuse
//! transmission (a blind lit from behind), each checked against an exact
//! value and the cut methods against brute force on the same lights.

mod common;

use common::{push_floor, push_quad, run, setup};
use lightcuts::math::{luminance, Vec3};
use lightcuts::render::{Method, RenderParams};
use lightcuts::scene::material::Specular;
use lightcuts::scene::{Camera, Film, FovAxis, Material, Scene, SceneLight, TriangleMesh};
use std::f32::consts::PI;

fn camera(position: Vec3, look_at: Vec3) -> Camera {
    Camera {
        position,
        look_at,
        up: Vec3::Y,
        fov_y_deg: 40.0,
        fov_axis: FovAxis::Vertical,
        mirror_x: false,
        aperture_radius: 0.0,
        focus_distance: None,
    }
}

fn diffuse(name: &str, kd: f32) -> Material {
    Material {
        name: name.into(),
        diffuse: Vec3::splat(kd),
        ..Material::default()
    }
}

/// The floor y = 0, x and z in [-50, 50], of material 0, facing +y.
fn large_floor() -> TriangleMesh {
    let mut mesh = TriangleMesh::default();
    push_floor(&mut mesh, 50.0, 0);
    mesh
}

/// A constant white sky: an environment light of radiance 1 and no image.
fn white_sky() -> lightcuts::scene::Environment {
    lightcuts::scene::Environment {
        texture: None,
        mapping: lightcuts::scene::EnvMapping::Equirectangular,
        env_from_world: glam::Mat3::IDENTITY,
        scale: Vec3::ONE,
    }
}

/// The floor y = 0 (x, z in [-1, 1]) under a point light, with a horizontal
/// sheet of material `sheet` at y = 0.5 over x in [-1, 0] (the left half).
fn sheet_scene(sheet: Material, light: SceneLight) -> Scene {
    let v = Vec3::new;
    let mut mesh = TriangleMesh::default();
    push_floor(&mut mesh, 1.0, 0);
    push_quad(
        &mut mesh,
        [v(-1., 0.5, -1.), v(0., 0.5, -1.), v(0., 0.5, 1.), v(-1., 0.5, 1.)],
        Vec3::Y,
        1,
    );
    Scene::new(
        "sheet",
        // Looking straight down from below the sheet's height is impossible, so
        // look at the floor from the front, under the sheet.
        camera(v(0.0, 0.4, -2.0), v(0.0, 0.0, 0.0)),
        Film { width: 32, height: 16 },
        mesh,
        vec![diffuse("floor", 0.5), sheet],
        vec![light],
    )
}

fn glass() -> Material {
    Material {
        name: "glass".into(),
        diffuse: Vec3::ZERO,
        specular_kind: Specular::Dielectric {
            eta: 1.5,
            tint: Vec3::ONE,
        },
        ..Material::default()
    }
}

#[test]
fn shadow_rays_pass_through_glass_but_not_through_an_opaque_sheet() {
    let light = SceneLight::Point {
        position: Vec3::new(-0.5, 1.5, 0.0),
        intensity: Vec3::splat(1.0),
    };
    let p = RenderParams {
        method: Method::Brute,
        width: 32,
        height: 16,
        spp: 1,
        ..RenderParams::default()
    };
    let glass = run(&setup(sheet_scene(glass(), light), 0), &p);
    let opaque = run(&setup(sheet_scene(diffuse("sheet", 0.5), light), 0), &p);
    let mut bare = sheet_scene(diffuse("sheet", 0.5), light);
    bare.mesh.indices.truncate(2);
    bare.mesh.material.truncate(2);
    let bare = run(&setup(bare, 0), &p);
    // The camera is below the sheet and sees only the floor: with glass above,
    // the floor is lit exactly as with no sheet at all.
    let lit = under_sheet(&bare);
    assert!(lit > 1e-3, "the floor under the light is dark: {lit}");
    assert!(
        (under_sheet(&glass) - lit).abs() < 1e-4 * lit,
        "glass: {} vs {lit}",
        under_sheet(&glass)
    );
    assert!(under_sheet(&opaque) < 1e-9 * lit, "the opaque sheet lets light through");
}

/// Summed luminance of the floor under the sheet (world x < 0 is the image's right half).
fn under_sheet(img: &lightcuts::render::RenderOutput) -> f64 {
    let mut sum = 0.0;
    for y in 6..16 {
        for x in 17..32 {
            sum += luminance(img.image.pixels[y * 32 + x]) as f64;
        }
    }
    sum
}

#[test]
fn a_blind_passes_light_only_as_transmission_vpls_and_cut_methods_agree() {
    let blind = Material {
        name: "blind".into(),
        diffuse: Vec3::splat(0.3),
        transmission: Vec3::new(0.3, 0.25, 0.2),
        ..Material::default()
    };
    let light = SceneLight::Point {
        position: Vec3::new(-0.5, 1.5, 0.0),
        intensity: Vec3::splat(1.0),
    };
    let p = RenderParams {
        width: 32,
        height: 16,
        spp: 2,
        ..RenderParams::default()
    };
    let brute_p = RenderParams {
        method: Method::Brute,
        ..p.clone()
    };
    // Direct light only: the floor under the blind is dark.
    let direct = setup(sheet_scene(blind.clone(), light), 0);
    let d = run(&direct, &brute_p);
    let s = setup(sheet_scene(blind, light), 4000);
    let b = run(&s, &brute_p);
    let left = under_sheet;
    assert!(left(&d) < 1e-9, "direct light reached the floor under the blind");
    assert!(left(&b) > 1e-3, "no light came through the blind");
    for method in [Method::Lightcuts, Method::Mdlc] {
        let img = run(&s, &RenderParams { method, ..p.clone() });
        let (a, r) = (left(&img), left(&b));
        println!("blind, {method}: floor under the blind {a:.5} vs brute {r:.5}");
        assert!((a - r).abs() < 0.03 * r, "{method}: {a} vs brute {r}");
    }
    // The blind's underside is lit through it (gather points see kt from the light above).
    assert!(s.lights.vpl_count > 0);
}

/// A mirror wall behind a lit floor: the camera sees the floor reflected, as
/// bright as the floor itself times the mirror's reflectance.
#[test]
fn camera_paths_follow_mirrors_and_glass() {
    let v = Vec3::new;
    let mut mesh = TriangleMesh::default();
    push_floor(&mut mesh, 4.0, 0);
    // A vertical mirror at z = 1 facing -z (towards the camera).
    push_quad(
        &mut mesh,
        [v(-4., 0., 1.), v(4., 0., 1.), v(4., 4., 1.), v(-4., 4., 1.)],
        -Vec3::Z,
        1,
    );
    let sun = SceneLight::Directional {
        direction: Vec3::new(0.0, -1.0, 0.0),
        irradiance: Vec3::splat(1.0),
    };
    let mirror = Material {
        name: "mirror".into(),
        diffuse: Vec3::ZERO,
        specular_kind: Specular::Mirror {
            reflectance: Vec3::splat(0.8),
        },
        ..Material::default()
    };
    let scene = Scene::new(
        "mirror",
        camera(v(0.0, 1.0, -1.0), v(0.0, 1.0, 1.0)),
        Film { width: 16, height: 16 },
        mesh,
        vec![diffuse("floor", 0.5), mirror],
        vec![sun],
    );
    let s = setup(scene, 0);
    let p = RenderParams {
        method: Method::Brute,
        width: 16,
        height: 16,
        spp: 1,
        ..RenderParams::default()
    };
    let img = run(&s, &p);
    // Bottom rows look at the mirror below the horizon: they see the floor
    // (radiance kd/π · E = 0.5/π) times 0.8. The sun is straight above, so the
    // floor is unshadowed everywhere except... nowhere: the mirror is vertical.
    let exact = 0.8 * 0.5 / PI;
    let px = luminance(img.image.pixels[14 * 16 + 8]);
    assert!(
        (px - exact).abs() < 1e-3 * exact.max(1.0),
        "mirror pixel {px}, exact {exact}"
    );
    // Top rows see the reflected sky: black without an environment.
    assert_eq!(luminance(img.image.pixels[8]), 0.0);

    // The same with glass: a glass slab does not hide the floor behind it much.
    let mut scene2 = s.scene.clone();
    scene2.materials[1] = glass();
    let s2 = setup(scene2, 0);
    let img2 = run(&s2, &RenderParams { spp: 16, ..p.clone() });
    let px2 = luminance(img2.image.pixels[14 * 16 + 8]);
    // Behind the (single-sided) glass sheet is the floor beyond z = 1, lit by
    // the sun through nothing: 0.5/π, seen through one interface (transmitted
    // fraction about 0.96 at these angles, reflected part sees the front floor).
    assert!(px2 > 0.8 * 0.5 / PI && px2 < 1.05 * 0.5 / PI, "through glass: {px2}");
}

/// A floor under a constant white sky (an environment light with no image):
/// the sky is seen directly where camera rays leave the scene, and the floor's
/// radiance is `kd · L` (irradiance `π·L`), from the environment's directional
/// lights; the cut methods agree with brute force on those lights.
#[test]
fn a_constant_environment_lights_the_floor_and_is_seen_by_escaping_rays() {
    let v = Vec3::new;
    let mesh = large_floor();
    let mut scene = Scene::new(
        "sky",
        camera(v(0.0, 1.0, -2.0), v(0.0, 0.8, 0.0)),
        Film { width: 16, height: 16 },
        mesh,
        vec![diffuse("floor", 0.5)],
        vec![],
    );
    scene.environment = Some(white_sky());
    let s = setup(scene, 0);
    assert!(
        s.lights.directional.len() >= 512,
        "{} directional lights",
        s.lights.directional.len()
    );
    let p = RenderParams {
        method: Method::Brute,
        width: 16,
        height: 16,
        spp: 1,
        ..RenderParams::default()
    };
    let brute = run(&s, &p);
    let sky = luminance(brute.image.pixels[8]);
    assert!((sky - 1.0).abs() < 1e-5, "sky pixel {sky}");
    let floor = luminance(brute.image.pixels[15 * 16 + 8]);
    assert!((floor - 0.5).abs() < 0.03 * 0.5, "floor pixel {floor}, exact 0.5");
    for method in [Method::Lightcuts, Method::Mdlc] {
        let img = run(&s, &RenderParams { method, ..p.clone() });
        let f = luminance(img.image.pixels[15 * 16 + 8]);
        println!("sky: {method} floor {f} vs brute {floor}");
        // ε = 2% bounds each cluster's error against the pixel's total, so a pixel may be off by a bit more.
        assert!((f - floor).abs() < 0.03 * floor, "{method}: floor {f} vs brute {floor}");
    }
}

/// A sharp glossy floor (Phong exponent 300, followed by camera paths rather
/// than gathered) seen straight down under a constant sky of radiance 1: its
/// radiance is `ks` (a normalised lobe about the normal reflects all of it),
/// plus `kd` for the diffuse term; the same floor gathered (every lobe
/// gathered) gives the same mean.
#[test]
fn sharp_glossy_lobes_are_followed_and_unbiased() {
    for (kd, ks) in [(0.0, 0.5), (0.3, 0.4)] {
        let m = Material {
            name: "glossy".into(),
            diffuse: Vec3::splat(kd),
            specular: Vec3::splat(ks),
            exponent: 300.0,
            ..Material::default()
        };
        // (n+2)/(n+1)·E[cos θ] under lobe sampling about the normal ≈ 1 for n = 300: radiance kd + ks.
        floor_under_sky(m, (kd + ks) as f64, 0.1);
    }
}

/// The same for GGX lobes (`scene::microfacet`): a sharp one (α 0.05, followed
/// by visible-normal sampling) and a rough one (α 0.3, gathered and bounded by
/// `cut::microfacet_bound`), F = 1, over a diffuse base. The exact radiance is
/// `kd + ks·E`, with the lobe's directional albedo `E` at normal incidence
/// integrated here from its evaluation over the hemisphere.
#[test]
fn ggx_lobes_under_a_sky_match_their_albedo() {
    use lightcuts::scene::material::{Fresnel, MicrofacetLobe};
    for (kd, ks, alpha) in [(0.0, 0.5, 0.05), (0.3, 0.4, 0.05), (0.3, 0.5, 0.3)] {
        let lobe = MicrofacetLobe::new(alpha, alpha, Fresnel::One, Vec3::ONE);
        // E = ∫ f cos dω by a midpoint rule, uniform in (cos θ, φ): dω = d(cos θ) dφ.
        let n = 2000;
        let mut e = 0.0f64;
        for i in 0..n {
            let c = (i as f32 + 0.5) / n as f32;
            let s = (1.0 - c * c).sqrt();
            // Isotropic: φ does not matter.
            e += lobe.eval_m(Vec3::Z, Vec3::Z, Vec3::new(s, 0.0, c)).x as f64;
        }
        let e = e * 2.0 * std::f64::consts::PI / n as f64;
        // GGX's long tail reflects part of the light below the horizon: at α 0.3
        // about α²/(1 + α²) ≈ 8% of the normals lie beyond 45°, so E ≈ 0.88.
        assert!(e > 0.85 && e <= 1.0 + 1e-3, "α {alpha}: albedo {e}");
        let m = Material {
            name: "ggx".into(),
            diffuse: Vec3::splat(kd),
            microfacet: MicrofacetLobe::new(alpha, alpha, Fresnel::One, Vec3::splat(ks)),
            ..Material::default()
        };
        floor_under_sky(m, kd as f64 + ks as f64 * e, if alpha > 0.2 { 0.03 } else { 0.1 });
    }
}

/// A large floor of material `m` seen straight down (8 × 8 pixels, 2° field
/// of view) under a constant sky of radiance 1.
fn floor_setup(m: Material) -> common::Setup {
    let v = Vec3::new;
    let mesh = large_floor();
    let mut scene = Scene::new(
        "glossy",
        Camera {
            up: Vec3::Z,
            fov_y_deg: 2.0,
            ..camera(v(0.0, 1.0, 0.0), v(0.0, 0.0, 0.0))
        },
        Film { width: 8, height: 8 },
        mesh,
        vec![m],
        vec![],
    );
    scene.environment = Some(white_sky());
    setup(scene, 0)
}

/// A camera sample that meets a followed (sharp) lobe over a diffuse base
/// splits there: one gather point for the base at full weight, and one down
/// each of the lobe's `SHARP_LOBE_SAMPLES` sampled directions. A weak sharp lobe over a bright base (a clear
/// coat, 2% reflectance, over kd 0.8) is the case a choice between the two
/// got wrong: the lobe was taken by at least 10% of the paths at ten times
/// the weight (and the base by the rest at 1/0.9), so 8 samples left pixels
/// about 9% apart under a uniform sky. Split, every pixel is within 1% of
/// the image's mean (itself within 2% of `kd + ks`), and each sample made
/// `1 + SHARP_LOBE_SAMPLES` gather points.
#[test]
fn a_sharp_lobe_over_a_diffuse_base_splits_the_camera_path() {
    let (kd, ks) = (0.8f32, 0.02f32);
    let s = floor_setup(Material {
        name: "coat".into(),
        diffuse: Vec3::splat(kd),
        specular: Vec3::splat(ks),
        exponent: 300.0,
        ..Material::default()
    });
    let p = RenderParams {
        method: Method::Brute,
        width: 8,
        height: 8,
        spp: 8,
        ..RenderParams::default()
    };
    // Each sample: the floor's point (the base alone, full weight) and the
    // lobe's legs, which escape to the sky (emission-only points, each
    // with its share of the lobe).
    let mut points = Vec::new();
    lightcuts::gather::point::points_for_pixel(&s.scene, &s.accel, (3, 4), &p.sampling(), &mut points);
    let k = lightcuts::gather::point::SHARP_LOBE_SAMPLES;
    assert_eq!(
        points.len(),
        8 * (1 + k),
        "the base's and the lobe's gather points per camera sample"
    );
    let on_floor: Vec<_> = points.iter().filter(|g| g.bsdf.kd.x > 0.0).collect();
    assert_eq!(on_floor.len(), 8);
    for g in &on_floor {
        assert_eq!(
            (g.bsdf.kd, g.bsdf.ks, g.strength),
            (Vec3::splat(kd), Vec3::ZERO, 1.0 / 8.0)
        );
    }
    for g in points.iter().filter(|g| g.bsdf.kd.x == 0.0) {
        assert!(
            g.emitted.x * (k as f32) > 0.5 * ks && g.emitted.x * (k as f32) < 1.5 * ks,
            "the sky through the lobe: {}",
            g.emitted
        );
    }
    let out = run(&s, &p);
    let exact = (kd + ks) as f64;
    let lum: Vec<f64> = out.image.pixels.iter().map(|c| luminance(*c) as f64).collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    assert!((mean - exact).abs() < 0.02 * exact, "mean {mean} vs {exact}");
    for (i, l) in lum.iter().enumerate() {
        assert!((l - mean).abs() < 0.01 * mean, "pixel {i}: {l} vs the mean {mean}");
    }
}

/// A large floor of material `m` seen straight down under a constant sky of
/// radiance 1: the followed render (default) must be within 2% of `exact`, the
/// gathered one (`glossy_follow` off) within `gathered_tol`.
fn floor_under_sky(m: Material, exact: f64, gathered_tol: f64) {
    let name = m.name.clone();
    let s = floor_setup(m);
    let p = RenderParams {
        method: Method::Brute,
        width: 8,
        height: 8,
        spp: 64,
        ..RenderParams::default()
    };
    let mean = |img: &lightcuts::render::RenderOutput| {
        img.image.pixels.iter().map(|&c| luminance(c) as f64).sum::<f64>() / 64.0
    };
    let followed = mean(&run(&s, &p));
    assert!(
        (followed - exact).abs() < 0.02 * exact,
        "{name}: followed {followed}, exact {exact}"
    );
    let gathered = mean(&run(
        &s,
        &RenderParams {
            glossy_follow: f32::INFINITY,
            spp: 4,
            ..p.clone()
        },
    ));
    // 1,024 directional lights cannot resolve a sharp lobe well; the mean still matches.
    assert!(
        (gathered - exact).abs() < gathered_tol * exact,
        "{name}: gathered {gathered}, exact {exact}"
    );
    println!("{name}: followed {followed:.4}, gathered {gathered:.4}, exact {exact:.4}");
}

/// A glossy metal (GGX, α = 0.1, white, Fresnel 1) seen at 45° mirrors a
/// small square area light (0.3 × 0.3 at distance 1, across its mirror
/// direction; nothing else lights the scene). The lobe is followed, so each
/// pixel's light is the lobe's directions meeting the light, weighted by
/// multiple importance sampling against the points next-event estimation
/// draws on it (`LOBE_EMISSION_SAMPLES` of each per camera sample, the lobe's
/// albedo being 1). Against
/// the exact reflected radiance (a 256 × 256 quadrature over the light of
/// `f·cos θ·L·cos θy / d²` at each pixel's centre) the image's mean must be
/// within 2%, every pixel within 10% and the relative RMS error under 4%
/// (measured: 2.4%). With the two legs' directions alone (the renderer
/// before next-event estimation) it was 16%, with one point of next-event
/// estimation per leg 7%: a direction either meets the light at full
/// strength or misses it.
#[test]
fn a_glossy_metal_mirrors_an_area_light_smoothly() {
    use lightcuts::scene::material::{Fresnel, MicrofacetLobe};
    let v = Vec3::new;
    let lobe = MicrofacetLobe::new(0.1, 0.1, Fresnel::One, Vec3::ONE);
    let r = v(0.0, 1.0, 1.0).normalize();
    let (e1, e2) = (Vec3::X, v(0.0, 1.0, -1.0).normalize());
    let (c, h) = (r, 0.15f32);
    let quad = [
        c - e1 * h - e2 * h,
        c + e1 * h - e2 * h,
        c + e1 * h + e2 * h,
        c - e1 * h + e2 * h,
    ];
    let mut mesh = large_floor();
    push_quad(&mut mesh, quad, -r, 1);
    let metal = Material {
        name: "metal".into(),
        diffuse: Vec3::ZERO,
        microfacet: lobe,
        ..Material::default()
    };
    let light = Material {
        name: "light".into(),
        diffuse: Vec3::ZERO,
        emission: Vec3::ONE,
        ..Material::default()
    };
    let cam = v(0.0, 1.0, -1.0);
    let scene = Scene::new(
        "metal",
        Camera {
            fov_y_deg: 2.0,
            ..camera(cam, v(0.0, 0.0, 0.0))
        },
        Film { width: 8, height: 8 },
        mesh,
        vec![metal, light],
        vec![],
    );
    let s = setup(scene, 0);
    let p = RenderParams {
        method: Method::Brute,
        width: 8,
        height: 8,
        spp: 16,
        ..RenderParams::default()
    };
    let out = run(&s, &p);
    // Exact radiance at each pixel centre's floor point.
    let exact_at = |x: u32, y: u32| -> f64 {
        let ray = s.scene.camera.generate_ray(
            lightcuts::math::Vec2::new(x as f32 + 0.5, y as f32 + 0.5),
            8,
            8,
            lightcuts::math::Vec2::splat(0.5),
        );
        let t = -ray.origin.y / ray.dir.y;
        let p = ray.origin + ray.dir * t;
        let wo = (cam - p).normalize();
        let n = 256;
        let mut sum = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                let (a, b) = ((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                let y = quad[0] + (quad[1] - quad[0]) * a + (quad[3] - quad[0]) * b;
                let d = y - p;
                let d2 = d.length_squared();
                let wi = d / d2.sqrt();
                let cos_y = r.dot(wi).max(0.0);
                sum += (luminance(lobe.eval_m(Vec3::Y, wo, wi)) * cos_y / d2) as f64;
            }
        }
        sum * (4.0 * h as f64 * h as f64) / (n * n) as f64
    };
    let (mut mean, mut mean_exact, mut sq) = (0.0f64, 0.0f64, 0.0f64);
    for y in 0..8 {
        for x in 0..8 {
            let got = luminance(out.image.pixels[(y * 8 + x) as usize]) as f64;
            let exact = exact_at(x, y);
            assert!(exact > 0.1, "the light is in the lobe: {exact}");
            sq += ((got - exact) / exact).powi(2) / 64.0;
            assert!(
                (got - exact).abs() < 0.1 * exact,
                "pixel ({x}, {y}): {got} vs exact {exact}"
            );
            mean += got / 64.0;
            mean_exact += exact / 64.0;
        }
    }
    assert!(
        (mean - mean_exact).abs() < 0.02 * mean_exact,
        "mean {mean} vs {mean_exact}"
    );
    let rms = sq.sqrt();
    println!("glossy metal: mean {mean:.4} vs exact {mean_exact:.4}, relative RMS {rms:.4}");
    assert!(rms < 0.04, "relative RMS error {rms}");
}
