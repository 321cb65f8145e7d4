//! Integration tests of `render`: images do not depend on the thread count
//! (bit for bit), do depend on the seed, and every kind of light — point,
//! spot, directional, emissive quad — gives the same image with brute force,
//! lightcuts and MDLC, and the analytic value where there is one.

mod common;

use common::{push_floor, push_quad, run, setup};
use lightcuts::accel::thread_pool;
use lightcuts::gather::point::{points_for_pixel, PixelSampling};
use lightcuts::math::{luminance, Vec3};
use lightcuts::render::{Method, RenderOutput, RenderParams};
use lightcuts::scene::{cornell, Camera, Film, Material, Scene, SceneLight, TriangleMesh};
use std::f32::consts::FRAC_1_PI;

fn bits(o: &RenderOutput) -> Vec<[u32; 3]> {
    o.image
        .pixels
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect()
}

#[test]
fn cornell_renders_are_bit_identical_across_thread_counts() {
    let s = setup(cornell::cornell_box(), 5_000);
    for method in [Method::Mdlc, Method::Lightcuts] {
        let p = RenderParams {
            method,
            width: 24,
            height: 24,
            ..RenderParams::default()
        };
        let one = thread_pool(1).unwrap().install(|| run(&s, &p));
        let two = thread_pool(2).unwrap().install(|| run(&s, &p));
        assert!(
            luminance(one.image.pixels.iter().copied().sum::<Vec3>()) > 0.0,
            "{method}: black image"
        );
        assert!(
            bits(&one) == bits(&two),
            "{method}: pixels differ between 1 and 2 threads"
        );
        assert_eq!(one.cut_size, two.cut_size, "{method}: cut sizes differ");
        assert_eq!(one.stats, two.stats, "{method}: counters differ");
        // Control: another seed samples other gather points, so another image.
        let other = thread_pool(2)
            .unwrap()
            .install(|| run(&s, &RenderParams { seed: 2, ..p.clone() }));
        let differ = bits(&one).iter().zip(bits(&other)).filter(|(a, b)| **a != *b).count();
        assert!(differ > 24 * 24 / 2, "{method}: seed 2 changed only {differ} pixels");
    }
}

// ---------------------------------------------------------------------------
// One light of each kind over a floor.

const KD: f32 = 0.5;

/// The floor `y = 0`, `x, z ∈ [-1, 1]` (Kd 0.5), seen from above at an angle;
/// with `emitter`, a 0.5 × 0.5 square at y = 1 facing down (radiance 4, Kd 0).
fn floor_scene(lights: Vec<SceneLight>, emitter: bool) -> Scene {
    let mut mesh = TriangleMesh::default();
    let v = Vec3::new;
    push_floor(&mut mesh, 1.0, 0);
    if emitter {
        let (a, b) = (-0.25, 0.25);
        push_quad(
            &mut mesh,
            [v(a, 1., a), v(b, 1., a), v(b, 1., b), v(a, 1., b)],
            -Vec3::Y,
            1,
        );
    }
    Scene::new(
        "floor",
        Camera {
            position: v(0.0, 2.2, -2.2),
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 45.0,
            fov_axis: lightcuts::scene::FovAxis::Vertical,
            mirror_x: false,
            aperture_radius: 0.0,
            focus_distance: None,
        },
        Film { width: 16, height: 16 },
        mesh,
        vec![
            Material {
                name: "floor".into(),
                diffuse: Vec3::splat(KD),
                ..Material::default()
            },
            Material {
                name: "emitter".into(),
                diffuse: Vec3::ZERO,
                emission: Vec3::splat(4.0),
                ..Material::default()
            },
        ],
        lights,
    )
}

/// Mean relative luminance error of `img` against `reference` over pixels brighter
/// than 1% of the reference's brightest, and the number of those pixels.
fn mean_rel_error(img: &RenderOutput, reference: &RenderOutput) -> (f64, usize) {
    let max = reference
        .image
        .pixels
        .iter()
        .map(|&p| luminance(p))
        .fold(0.0f32, f32::max);
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (a, b) in img.image.pixels.iter().zip(&reference.image.pixels) {
        let r = luminance(*b);
        if r > 0.01 * max {
            sum += ((luminance(*a) - r) / r).abs() as f64;
            n += 1;
        }
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn every_light_kind_agrees_across_methods() {
    let point = SceneLight::Point {
        position: Vec3::new(0.3, 1.0, 0.2),
        intensity: Vec3::new(2.0, 1.5, 1.0),
    };
    let spot = SceneLight::Spot {
        position: Vec3::new(-0.1, 1.2, 0.1),
        direction: Vec3::new(0.1, -1.0, 0.05).normalize(),
        intensity: Vec3::splat(3.0),
        cos_inner: 25f32.to_radians().cos(),
        cos_outer: 35f32.to_radians().cos(),
    };
    let sun = SceneLight::Directional {
        direction: Vec3::new(0.3, -1.0, 0.2).normalize(),
        irradiance: Vec3::new(1.0, 0.9, 0.8),
    };
    let cases = [
        ("point", floor_scene(vec![point], false)),
        ("spot", floor_scene(vec![spot], false)),
        ("directional", floor_scene(vec![sun], false)),
        ("emissive quad", floor_scene(vec![], true)),
    ];
    for (name, scene) in cases {
        let s = setup(scene, 0);
        let p = RenderParams {
            width: 16,
            height: 16,
            ..RenderParams::default()
        };
        let brute = run(
            &s,
            &RenderParams {
                method: Method::Brute,
                ..p.clone()
            },
        );
        let (_, lit) = mean_rel_error(&brute, &brute);
        assert!(lit > 40, "{name}: only {lit} lit pixels");
        for method in [Method::Lightcuts, Method::Mdlc] {
            let img = run(&s, &RenderParams { method, ..p.clone() });
            let (err, _) = mean_rel_error(&img, &brute);
            println!(
                "{name}: {method} vs brute: mean relative error {:.3}% over {lit} pixels",
                100.0 * err
            );
            assert!(err < 0.02, "{name}: {method} is {:.2}% off brute force", 100.0 * err);
        }
    }
}

/// Brute force against `kd/π · I · cos θ / d²` (point light), the spot's cone,
/// and `kd/π · E · cos θ` (sun), at the gather point of each pixel (spp 1).
#[test]
fn brute_force_matches_analytic_values() {
    let (lp, li) = (Vec3::new(0.3, 1.0, 0.2), Vec3::new(2.0, 1.5, 1.0));
    let spot_dir = Vec3::new(0.1, -1.0, 0.05).normalize();
    let (cos_inner, cos_outer) = (25f32.to_radians().cos(), 35f32.to_radians().cos());
    let (sun_dir, sun_e) = (Vec3::new(0.3, -1.0, 0.2).normalize(), Vec3::new(1.0, 0.9, 0.8));
    type Analytic = Box<dyn Fn(Vec3, Vec3) -> Option<Vec3>>;
    let cases: [(&str, SceneLight, Analytic); 3] = [
        (
            "point",
            SceneLight::Point {
                position: lp,
                intensity: li,
            },
            Box::new(move |x: Vec3, n: Vec3| {
                let d = lp - x;
                let cos = n.dot(d.normalize());
                Some(li * (KD * FRAC_1_PI * cos / d.length_squared()))
            }),
        ),
        (
            "spot",
            SceneLight::Spot {
                position: lp,
                direction: spot_dir,
                intensity: li,
                cos_inner,
                cos_outer,
            },
            Box::new(move |x: Vec3, n: Vec3| {
                let d = lp - x;
                let c = spot_dir.dot(-d.normalize());
                // Inside the inner cone: a point light; outside the outer: dark; between: not checked.
                if c >= cos_inner + 1e-3 {
                    Some(li * (KD * FRAC_1_PI * n.dot(d.normalize()) / d.length_squared()))
                } else if c <= cos_outer - 1e-3 {
                    Some(Vec3::ZERO)
                } else {
                    None
                }
            }),
        ),
        (
            "directional",
            SceneLight::Directional {
                direction: sun_dir,
                irradiance: sun_e,
            },
            Box::new(move |_x: Vec3, n: Vec3| Some(sun_e * (KD * FRAC_1_PI * n.dot(-sun_dir)))),
        ),
    ];
    for (name, light, analytic) in cases {
        let s = setup(floor_scene(vec![light], false), 0);
        let p = RenderParams {
            method: Method::Brute,
            width: 16,
            height: 16,
            spp: 1,
            ..RenderParams::default()
        };
        let img = run(&s, &p);
        let sampling = PixelSampling {
            width: 16,
            height: 16,
            spp: 1,
            seed: p.seed,
            specular_depth: p.specular_depth,
            glossy_follow: p.glossy_follow,
        };
        let mut pts = Vec::new();
        let (mut checked, mut lit, mut dark) = (0, 0, 0);
        for y in 0..16 {
            for x in 0..16 {
                points_for_pixel(&s.scene, &s.accel, (x, y), &sampling, &mut pts);
                let got = img.image.get(x, y);
                let Some(g) = pts.first() else {
                    assert_eq!(got, Vec3::ZERO, "{name}: pixel ({x}, {y}) misses the floor but is lit");
                    continue;
                };
                // The gather point lies on the floor, facing up, on its camera ray.
                assert!(g.position.y.abs() < 1e-5 && (g.ng - Vec3::Y).length() < 1e-5);
                assert!((g.wo - (s.scene.camera.position - g.position).normalize()).length() < 1e-4);
                let Some(want) = analytic(g.position, g.ns) else {
                    continue;
                };
                let tol = 1e-4 * want.max_element().max(1e-6);
                assert!(
                    (got - want).abs().max_element() <= tol,
                    "{name}: pixel ({x}, {y}) at {}: {got} vs analytic {want}",
                    g.position
                );
                checked += 1;
                if want.max_element() > 0.0 {
                    lit += 1;
                } else {
                    dark += 1;
                }
            }
        }
        println!("{name}: {checked} pixels checked ({lit} lit, {dark} dark)");
        assert!(lit >= 10, "{name}: only {lit} lit pixels checked");
        if name == "spot" {
            assert!(dark >= 10, "spot: only {dark} pixels outside the cone checked");
        }
    }
}

/// A glossy floor (diffuse + normalised-Phong lobe) under many lights of all
/// kinds plus VPLs: the glossy bounds drive real cuts, and both cut methods
/// must stay within the error threshold of brute force on the same lights.
#[test]
fn glossy_floor_under_many_lights_agrees_with_brute_force() {
    glossy_floor_agrees("Phong", |m| {
        m.diffuse = Vec3::splat(0.3);
        m.specular = Vec3::splat(0.4);
        m.exponent = 40.0;
    });
}

/// The same with GGX microfacet floors (`cut::microfacet_bound`): a rough
/// copper conductor, an anisotropic one, and a coated diffuse (coat lobe +
/// diffuse base), all too rough to be followed, so they are gathered and bounded.
#[test]
fn microfacet_floors_under_many_lights_agree_with_brute_force() {
    use lightcuts::scene::material::{Fresnel, MicrofacetLobe};
    let copper = Fresnel::Conductor {
        eta: Vec3::new(0.2, 0.92, 1.1),
        k: Vec3::new(3.9, 2.45, 2.14),
    };
    glossy_floor_agrees("GGX conductor", |m| {
        m.diffuse = Vec3::ZERO;
        m.microfacet = MicrofacetLobe::new(0.3, 0.3, copper, Vec3::ONE);
    });
    glossy_floor_agrees("anisotropic GGX conductor", |m| {
        m.diffuse = Vec3::ZERO;
        m.microfacet = MicrofacetLobe::new(0.2, 0.5, copper, Vec3::ONE);
    });
    glossy_floor_agrees("GGX coated diffuse", |m| {
        m.diffuse = Vec3::splat(0.4);
        m.microfacet = MicrofacetLobe::new(0.25, 0.25, Fresnel::Dielectric { eta: 1.5 }, Vec3::ONE);
    });
}

fn glossy_floor_agrees(what: &str, set: impl Fn(&mut lightcuts::scene::Material)) {
    let mut rng = lightcuts::math::Rng::new(5, 0, 0);
    let mut lights: Vec<SceneLight> = (0..150)
        .map(|_| SceneLight::Point {
            position: Vec3::new(
                rng.next_f32() * 2.0 - 1.0,
                0.6 + rng.next_f32(),
                rng.next_f32() * 2.0 - 1.0,
            ),
            intensity: Vec3::splat(0.02 + 0.05 * rng.next_f32()),
        })
        .collect();
    lights.push(SceneLight::Directional {
        direction: Vec3::new(0.2, -1.0, 0.4).normalize(),
        irradiance: Vec3::splat(0.3),
    });
    let mut scene = floor_scene(lights, true);
    set(&mut scene.materials[0]);
    let s = setup(scene, 2000);
    let p = RenderParams {
        width: 16,
        height: 16,
        spp: 4,
        // ε 1.5%, the mean error held under 2%: a cut's error is a sum of
        // clusters' errors each bounded by ε·total, so the mean can pass ε; at
        // the default 2% lightcuts' Phong floor sat at 2.07% since the engine's
        // signed, slab-capped cosine bounds (issue 10) stopped over-refining.
        error: 0.015,
        ..RenderParams::default()
    };
    let brute = run(
        &s,
        &RenderParams {
            method: Method::Brute,
            ..p.clone()
        },
    );
    for method in [Method::Lightcuts, Method::Mdlc] {
        let out = run(&s, &RenderParams { method, ..p.clone() });
        let (err, lit) = mean_rel_error(&out, &brute);
        println!(
            "{what} floor, {method}: mean rel. error {:.3}% over {lit} pixels, mean cut {:.1}, {} lights",
            err * 100.0,
            out.stats.cut_mean,
            s.lights.len()
        );
        assert!(lit > 100, "{what}: too few lit pixels: {lit}");
        assert!(err < 0.02, "{what}, {method}: mean relative error {err}");
        assert!(out.stats.cut_mean > 2.0, "{what}, {method}: the cut never refined");
        assert!(
            out.stats.shadow_rays * 3 < brute.stats.shadow_rays,
            "{what}, {method}: no saving over brute force"
        );
    }
}
