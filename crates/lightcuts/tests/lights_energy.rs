//! Integration tests of light generation: energy conservation of the particle
//! trace in a closed box (a furnace-like test), the VPLs' invariants, and the
//! thread-count independence of `LightSet::generate` and `LightTrees::build`.
//!
//! Energy bookkeeping (lights/particle.rs): a VPL left at a hit with diffuse
//! reflectance `kd` has intensity `Φ·kd/π`, where `Φ` is the power of the
//! particle arriving there, already divided by the number of paths. So
//! `Σ π·I/kd` over all VPLs estimates the total power arriving at surfaces,
//! summed over all bounces. In a closed box of grey albedo ρ lit by emitted
//! power P, the first hits receive P, the second ρP, …: in all P/(1 − ρ).

mod common;

use common::push_quad;
use lightcuts::accel::{thread_pool, Accel};
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightKind, LightParams, LightSet};
use lightcuts::math::{luminance, Vec3};
use lightcuts::scene::{cornell, Film, Material, Scene, SceneLight, TriangleMesh};
use std::f32::consts::PI;

/// The closed box `[0, s]³`, walls facing inwards, material 0 of albedo `rho`;
/// with `emitter`, a small square (side `s/10`, radiance 10, Kd 0, material 1)
/// floating just under the ceiling, facing down.
fn furnace(s: f32, rho: f32, emitter: bool, lights: Vec<SceneLight>) -> Scene {
    let mut mesh = TriangleMesh::default();
    let centre = Vec3::splat(0.5 * s);
    for axis in 0..3 {
        for c in [0.0, s] {
            let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |u: f32, v: f32| {
                let mut p = [0.0f32; 3];
                p[axis] = c;
                p[a1] = u;
                p[a2] = v;
                Vec3::from(p)
            };
            let q = [corner(0.0, 0.0), corner(s, 0.0), corner(s, s), corner(0.0, s)];
            let facing = centre - q[0];
            let mut n = [0.0f32; 3];
            n[axis] = facing[axis].signum();
            push_quad(&mut mesh, q, Vec3::from(n), 0);
        }
    }
    if emitter {
        let (y, a, b) = (0.98 * s, 0.45 * s, 0.55 * s);
        push_quad(
            &mut mesh,
            [
                Vec3::new(a, y, a),
                Vec3::new(b, y, a),
                Vec3::new(b, y, b),
                Vec3::new(a, y, b),
            ],
            -Vec3::Y,
            1,
        );
    }
    Scene::new(
        "furnace",
        cornell::camera(),
        Film { width: 8, height: 8 },
        mesh,
        vec![
            Material {
                name: "wall".into(),
                diffuse: Vec3::splat(rho),
                ..Material::default()
            },
            Material {
                name: "emitter".into(),
                diffuse: Vec3::ZERO,
                emission: Vec3::splat(10.0),
                ..Material::default()
            },
        ],
        lights,
    )
}

/// `Σ π·luminance(I)/ρ` over the VPLs: the power arriving at the walls, all bounces.
fn vpl_power(lights: &LightSet, rho: f32) -> f64 {
    lights
        .oriented
        .iter()
        .filter(|l| l.is_vpl)
        .map(|l| (PI * luminance(l.intensity) / rho) as f64)
        .sum()
}

/// The invariants every VPL set must have, inside the box `[0, s]³`.
fn check_vpls(lights: &LightSet, s: f32) {
    assert!(lights.particle_paths > 0);
    let direct = lights.oriented.iter().filter(|l| !l.is_vpl).count();
    assert_eq!(lights.vpl_count, lights.oriented.len() - direct);
    assert!(lights.vpl_count > 0);
    // Area-light samples first, then the VPLs.
    let first_vpl = lights.oriented.len() - lights.vpl_count;
    assert!(lights.oriented[..first_vpl].iter().all(|l| !l.is_vpl));
    let centre = Vec3::splat(0.5 * s);
    for (i, l) in lights.oriented[first_vpl..].iter().enumerate() {
        assert!(l.is_vpl, "VPL {i} not marked as one");
        assert!(
            l.intensity.is_finite() && l.intensity.min_element() > 0.0,
            "VPL {i}: intensity {}",
            l.intensity
        );
        assert!((l.normal.length() - 1.0).abs() < 1e-4, "VPL {i}: normal {}", l.normal);
        assert!(l.position.cmpge(Vec3::splat(-1e-4 * s)).all() && l.position.cmple(Vec3::splat(1.0001 * s)).all());
        // On a wall, facing into the room (the side the particle came from).
        assert!(
            l.normal.dot(centre - l.position) > 0.0,
            "VPL {i} at {} faces {}",
            l.position,
            l.normal
        );
    }
}

#[test]
fn particle_trace_conserves_energy_in_a_closed_box() {
    for (s, rho) in [(1.0f32, 0.5f32), (1000.0, 0.5), (1.0, 0.8)] {
        // The emitter (Kd 0) absorbs what hits it: its two faces are 0.02 s² of the
        // 6.02 s² of surface, so about ρ·0.33% of each bounce's power is lost; the
        // sum is lower than P/(1 − ρ) by about ρ·0.33%/(1 − ρ): 0.33% at ρ = 0.5, 1.3% at
        // ρ = 0.8. Statistics: ~N(1 − ρ) paths, each contributing P/paths times its number
        // of hits (geometric, mean 1/(1 − ρ), variance ρ/(1 − ρ)²): relative standard
        // error √(ρ/(N(1 − ρ))) = 0.45% (ρ = 0.5) and 0.9% (ρ = 0.8) for N = 50,000.
        // The tolerance, 3% (4% at ρ = 0.8), is > 5σ above the bias; a lost first bounce
        // (P·ρ/(1 − ρ)) or a missing Russian-roulette weight (P/(1 − ρ²)) is far outside it.
        let scene = furnace(s, rho, true, vec![]);
        let accel = Accel::build(&scene).unwrap();
        let params = LightParams {
            indirect: 50_000,
            clamp_distance: 0.0,
            seed: 7,
            ..LightParams::default()
        };
        let lights = LightSet::generate(&scene, &accel, &params).unwrap();
        check_vpls(&lights, s);
        assert_eq!(lights.clamp_distance, 0.0);
        assert!(lights.vpl_count >= 50_000);
        // Emitted power: π·L·A, one-sided.
        let area = (0.1 * s) * (0.1 * s);
        let p = (PI * 10.0 * area) as f64;
        // The direct lights carry it too: Σ π·I over the area samples (I = L·A/n each).
        let direct: f64 = lights
            .oriented
            .iter()
            .filter(|l| !l.is_vpl)
            .map(|l| (PI * luminance(l.intensity)) as f64)
            .sum();
        assert!(
            (direct / p - 1.0).abs() < 1e-4,
            "area samples carry {direct}, emitted {p}"
        );
        let want = p / (1.0 - rho as f64);
        let got = vpl_power(&lights, rho);
        let rel = got / want - 1.0;
        println!(
            "s={s} rho={rho}: {} VPLs from {} paths, power {got:.6e} vs P/(1-rho) {want:.6e} ({:+.2}%)",
            lights.vpl_count,
            lights.particle_paths,
            100.0 * rel
        );
        let tol = if rho > 0.6 { 0.04 } else { 0.03 };
        assert!(rel.abs() < tol, "s={s} rho={rho}: VPL power off by {:.2}%", 100.0 * rel);
        // Paths: each leaves on average 1/(1 − ρ) VPLs.
        let per_path = lights.vpl_count as f64 / lights.particle_paths as f64;
        assert!(
            (per_path * (1.0 - rho as f64) - 1.0).abs() < 0.05,
            "{per_path} VPLs per path"
        );
    }
}

#[test]
fn particle_trace_from_point_and_spot_lights_conserves_energy() {
    // No emitter: nothing absorbs but the walls, so the expectation is exact.
    let (s, rho) = (1.0f32, 0.5f32);
    let centre = Vec3::splat(0.5);
    let cos_outer = 0.6f32;
    let cases = [
        (
            SceneLight::Point {
                position: Vec3::new(0.3, 0.6, 0.55),
                intensity: Vec3::new(1.0, 2.0, 0.5),
            },
            4.0 * PI * luminance(Vec3::new(1.0, 2.0, 0.5)),
        ),
        (
            // A hard-edged cone (inner = outer): power I·2π(1 − cos).
            SceneLight::Spot {
                position: centre,
                direction: Vec3::new(0.2, -1.0, 0.1).normalize(),
                intensity: Vec3::splat(3.0),
                cos_inner: cos_outer,
                cos_outer,
            },
            2.0 * PI * (1.0 - cos_outer) * 3.0,
        ),
    ];
    for (light, p) in cases {
        let scene = furnace(s, rho, false, vec![light]);
        let accel = Accel::build(&scene).unwrap();
        let params = LightParams {
            indirect: 50_000,
            clamp_distance: 0.0,
            seed: 3,
            ..LightParams::default()
        };
        let lights = LightSet::generate(&scene, &accel, &params).unwrap();
        check_vpls(&lights, s);
        assert_eq!(lights.omni.len(), 1);
        let want = p as f64 / (1.0 - rho as f64);
        let got = vpl_power(&lights, rho);
        let rel = got / want - 1.0;
        println!("{light:?}: power {got:.6e} vs {want:.6e} ({:+.2}%)", 100.0 * rel);
        assert!(rel.abs() < 0.03, "{light:?}: VPL power off by {:.2}%", 100.0 * rel);
    }
}

#[test]
fn lights_and_trees_do_not_depend_on_the_thread_count() {
    let scene = cornell::cornell_box();
    let accel = Accel::build(&scene).unwrap();
    let params = LightParams {
        indirect: 20_000,
        ..LightParams::default()
    };
    let tree_params = TreeParams::default();
    let make = |threads: usize| {
        thread_pool(threads).unwrap().install(|| {
            let lights = LightSet::generate(&scene, &accel, &params).unwrap();
            let trees = LightTrees::build(&lights, &tree_params);
            (lights, trees)
        })
    };
    let (l1, t1) = make(1);
    let (l2, t2) = make(2);
    assert!(l1.oriented.len() > 20_000, "enough lights for a parallel tree build");
    assert_eq!(l1.omni, l2.omni);
    assert_eq!(l1.directional, l2.directional);
    assert!(
        l1.oriented == l2.oriented,
        "oriented lights differ between 1 and 2 threads"
    );
    assert_eq!(
        (l1.vpl_count, l1.particle_paths, l1.clamp_distance),
        (l2.vpl_count, l2.particle_paths, l2.clamp_distance)
    );
    for kind in LightKind::ALL {
        let (a, b) = (t1.get(kind), t2.get(kind));
        a.validate(l1.of(kind), kind).unwrap();
        assert!(a.nodes == b.nodes, "{kind:?} tree differs between 1 and 2 threads");
        // Bit-identical, not just equal as floats.
        assert_eq!(format!("{:?}", a.nodes), format!("{:?}", b.nodes));
    }
    assert_eq!(t1.oriented.nodes.len(), 2 * l1.oriented.len() - 1);

    // Control: another seed gives other VPLs and another tree.
    let other = LightSet::generate(
        &scene,
        &accel,
        &LightParams {
            seed: 2,
            ..params.clone()
        },
    )
    .unwrap();
    assert!(other.oriented != l1.oriented);
    let other_tree = LightTrees::build(&l1, &TreeParams { seed: 2, ..tree_params });
    assert!(
        other_tree.oriented.nodes != t1.oriented.nodes,
        "the tree seed must change the representatives"
    );
}
