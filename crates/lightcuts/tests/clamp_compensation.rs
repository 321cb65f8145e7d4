//! The VPL clamp's bias compensation (`lightcuts::compensation`) end to end:
//! on the built-in Cornell box with a wide clamp, the compensated image's mean
//! is much closer to the *unclamped* brute-force image with the same lights
//! than the clamped image's, for brute force, lightcuts, MDLC and hybrid MDLC;
//! the correction keeps the same-seed, any-thread-count determinism.
//! Run with `--nocapture` for the figures.

mod common;

use common::{run, setup, Setup};
use lightcuts::accel::thread_pool;
use lightcuts::compensation::CompensationParams;
use lightcuts::hybrid::{self, HybridParams};
use lightcuts::lights::LightSet;
use lightcuts::math::{luminance, Vec3};
use lightcuts::render::{Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box;

/// The Cornell box with 3,000 VPLs and a clamp of 20% of the diagonal (so
/// the clamp removes several percent of the light).
fn wide_clamp() -> Setup {
    let mut s = setup(cornell_box(), 3_000);
    let diag = s.scene.bounds().diagonal();
    s.lights.clamp_distance = 0.2 * diag;
    s
}

fn params(method: Method, compensate: bool) -> RenderParams {
    RenderParams {
        method,
        width: 32,
        height: 32,
        spp: 4,
        clamp_compensation: CompensationParams {
            enabled: compensate,
            ..CompensationParams::default()
        },
        ..RenderParams::default()
    }
}

fn mean(o: &RenderOutput) -> f64 {
    o.image.pixels.iter().map(|&p| luminance(p) as f64).sum::<f64>() / o.image.pixels.len() as f64
}

fn render(s: &Setup, p: &RenderParams) -> RenderOutput {
    match p.method {
        Method::Hybrid(h) => {
            hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, p, &h, &|_| {})
                .unwrap()
                .0
        }
        _ => run(s, p),
    }
}

#[test]
fn compensation_recovers_the_clamped_energy() {
    let s = wide_clamp();
    // The reference: brute force with the same lights, clamp off.
    let unclamped_lights = LightSet {
        clamp_distance: 0.0,
        ..s.lights.clone()
    };
    let reference = Setup {
        scene: s.scene.clone(),
        accel: lightcuts::accel::Accel::build(&s.scene).unwrap(),
        lights: unclamped_lights,
        trees: s.trees.clone(),
    };
    let u = mean(&run(&reference, &params(Method::Brute, false)));
    let clamped = run(&s, &params(Method::Brute, false));
    let c = mean(&clamped);
    let lost = (u - c) / u;
    println!(
        "unclamped brute {u:.5}, clamped brute {c:.5}: the clamp removes {:.2}%",
        100.0 * lost
    );
    assert!(
        lost > 0.02,
        "the test needs a clamp that removes light (removed {lost})"
    );
    assert!(
        (clamped.stats.clamp_removed_fraction - lost).abs() < 0.1 * lost,
        "stat {} vs measured {lost}",
        clamped.stats.clamp_removed_fraction
    );
    for method in [
        Method::Brute,
        Method::Lightcuts,
        Method::Mdlc,
        Method::Hybrid(HybridParams::default()),
    ] {
        let without = mean(&render(&s, &params(method, false)));
        let out = render(&s, &params(method, true));
        let with = mean(&out);
        let (e0, e1) = ((without - u).abs() / u, (with - u).abs() / u);
        println!(
            "{method}: mean off by {:.3}% clamped, {:.3}% compensated; stats: removed {:.4}, compensated {:.4}",
            100.0 * e0,
            100.0 * e1,
            out.stats.clamp_removed_fraction,
            out.stats.clamp_compensated_fraction
        );
        // A compensation that did nothing, doubled the correction or dropped
        // the weight (every hit within the clamp counted in full) misses this.
        assert!(e1 < 0.25 * e0, "{method}: compensated {e1} vs clamped {e0}");
        assert!(
            (out.stats.clamp_compensated_fraction - lost).abs() < 0.25 * lost,
            "{method}: compensated {} of {lost}",
            out.stats.clamp_compensated_fraction
        );
    }
}

#[test]
fn compensated_renders_are_bit_identical_across_thread_counts() {
    let s = wide_clamp();
    let bits = |o: &RenderOutput| -> Vec<[u32; 3]> {
        o.image
            .pixels
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect()
    };
    for method in [
        Method::Brute,
        Method::Lightcuts,
        Method::Mdlc,
        Method::Hybrid(HybridParams::default()),
    ] {
        let p = RenderParams {
            width: 16,
            height: 16,
            ..params(method, true)
        };
        let one = thread_pool(1).unwrap().install(|| render(&s, &p));
        let two = thread_pool(2).unwrap().install(|| render(&s, &p));
        assert!(
            one.stats.clamp_compensated_fraction > 0.0,
            "{method}: nothing compensated"
        );
        assert!(
            bits(&one) == bits(&two),
            "{method}: pixels differ between 1 and 2 threads"
        );
        assert_eq!(one.stats, two.stats, "{method}: counters differ");
        // Control: the correction is in the image, and a seed changes it.
        let off = render(
            &s,
            &RenderParams {
                width: 16,
                height: 16,
                ..params(method, false)
            },
        );
        assert!(bits(&one) != bits(&off), "{method}: the correction changed nothing");
        let sum = |o: &RenderOutput| o.image.pixels.iter().copied().sum::<Vec3>();
        assert!(luminance(sum(&one)) > luminance(sum(&off)), "{method}: no light added");
    }
}

/// The correction's noise against the cut's error at the defaults (20,000
/// VPLs, clamp 5%, MDLC, ε = 2%, 8 gather points) on a 32 × 32 Cornell box.
/// With the lights fixed, a render's seed draws its gather points, its cut's
/// representatives and its correction paths; the correction of a pixel is
/// the compensated minus the uncompensated image at the same seed, and its
/// noise the per-pixel standard deviation of that over 8 seeds; the cut's
/// error is MDLC against clamped brute force at the same seed. Both as RMS over
/// the pixels relative to the image's mean. A measurement, slow (brute force
/// with every light): `cargo test --release --test clamp_compensation -- --ignored --nocapture`.
#[test]
#[ignore]
fn correction_noise_against_the_cut_error() {
    let s = setup(cornell_box(), 20_000);
    let p = |method, compensate, seed| RenderParams {
        seed,
        ..params(method, compensate)
    };
    let lum = |o: &RenderOutput| o.image.pixels.iter().map(|&p| luminance(p) as f64).collect::<Vec<_>>();
    let seeds = 1..=8u64;
    let mut corr: Vec<Vec<f64>> = Vec::new();
    let mut img_mean = 0.0;
    for seed in seeds.clone() {
        let on = lum(&run(
            &s,
            &RenderParams {
                spp: 8,
                ..p(Method::Mdlc, true, seed)
            },
        ));
        let off = lum(&run(
            &s,
            &RenderParams {
                spp: 8,
                ..p(Method::Mdlc, false, seed)
            },
        ));
        img_mean += off.iter().sum::<f64>() / off.len() as f64;
        corr.push(on.iter().zip(&off).map(|(a, b)| a - b).collect());
    }
    let k = corr.len() as f64;
    img_mean /= k;
    let n = corr[0].len();
    let (mut var_sum, mut mean_corr) = (0.0, 0.0);
    for i in 0..n {
        let m = corr.iter().map(|c| c[i]).sum::<f64>() / k;
        mean_corr += m;
        var_sum += corr.iter().map(|c| (c[i] - m).powi(2)).sum::<f64>() / (k - 1.0);
    }
    let noise = (var_sum / n as f64).sqrt() / img_mean;
    let brute = lum(&run(
        &s,
        &RenderParams {
            spp: 8,
            ..p(Method::Brute, false, 1)
        },
    ));
    let mdlc = lum(&run(
        &s,
        &RenderParams {
            spp: 8,
            ..p(Method::Mdlc, false, 1)
        },
    ));
    let cut_err = (brute.iter().zip(&mdlc).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n as f64).sqrt() / img_mean;
    println!(
        "image mean {img_mean:.5}; mean correction {:.3}% of it; correction noise (per-pixel std over {k} seeds, RMS) {:.3}%; cut error (MDLC vs brute, RMS) {:.3}%",
        100.0 * mean_corr / n as f64 / img_mean,
        100.0 * noise,
        100.0 * cut_err
    );
    assert!(noise < 0.1, "correction noise {noise}");
}

/// A hit on a rough metal holds no VPL (VPLs are left by diffuse reflection
/// only), so the correction must not light it: with the box's red and green
/// walls made rough GGX conductors, compensated brute force does not pass
/// the unclamped brute force with the same lights. (The first compensation lit
/// the hits' GGX lobe: on Veach Ajar, with its metal floor, it put back 12.1%
/// where the clamp removed 9.0%.)
#[test]
fn hits_on_rough_metal_add_nothing() {
    use lightcuts::scene::material::{Fresnel, MicrofacetLobe};
    let mut scene = cornell_box();
    let copper = Fresnel::Conductor {
        eta: Vec3::new(0.2, 0.92, 1.1),
        k: Vec3::new(3.9, 2.45, 2.14),
    };
    for m in [1, 2] {
        scene.materials[m].diffuse = Vec3::ZERO;
        scene.materials[m].microfacet = MicrofacetLobe::new(0.3, 0.3, copper, Vec3::ONE);
    }
    let mut s = setup(scene, 3_000);
    s.lights.clamp_distance = 0.2 * s.scene.bounds().diagonal();
    let unclamped = Setup {
        scene: s.scene.clone(),
        accel: lightcuts::accel::Accel::build(&s.scene).unwrap(),
        lights: LightSet {
            clamp_distance: 0.0,
            ..s.lights.clone()
        },
        trees: s.trees.clone(),
    };
    let u = mean(&run(&unclamped, &params(Method::Brute, false)));
    let c = mean(&run(&s, &params(Method::Brute, false)));
    let out = run(&s, &params(Method::Brute, true));
    let with = mean(&out);
    let (e0, e1) = ((c - u).abs() / u, (with - u).abs() / u);
    println!(
        "metal walls: clamped off by {:.3}%, compensated {:.3}% (put back {:.4})",
        100.0 * e0,
        100.0 * e1,
        out.stats.clamp_compensated_fraction
    );
    assert!(e0 > 0.01, "the test needs a clamp that removes light ({e0})");
    // Lighting the metal hits would overshoot the unclamped image; the
    // correction must put light back without passing it. It does not put
    // back all of it yet (2.3% of 5.2% is still missing here: not separated;
    // docs/accuracy.md).
    assert!(
        with > c + 0.25 * (u - c),
        "compensated {with}, clamped {c}, unclamped {u}"
    );
    assert!(
        with < u * (1.0 + 0.25 * e0),
        "compensated {with} overshoots unclamped {u}"
    );
}

/// The joint cut of a pixel's hits (`CompensationParams::joint`, the
/// default) estimates the same term as a cut per hit and as brute force:
/// with exact cuts (ε → 0, no cap) the three are the same sum over the same
/// paths, pixel by pixel (the paths' random numbers do not depend on how
/// their hits are lit); at the defaults the joint cut's image mean is within
/// a small fraction of the correction of the per-hit cuts'. Lightcuts and
/// MDLC.
#[test]
fn the_joint_cut_of_a_pixels_hits_is_the_per_hit_sum() {
    let s = wide_clamp();
    let exact = |joint: bool| CompensationParams {
        joint,
        error: 1e-7,
        max_cut: 1 << 24,
        ..CompensationParams::default()
    };
    let off = run(&s, &params(Method::Mdlc, false));
    let brute = run(
        &s,
        &RenderParams {
            method: Method::Brute,
            ..params(Method::Mdlc, true)
        },
    );
    let brute_off = run(
        &s,
        &RenderParams {
            method: Method::Brute,
            ..params(Method::Mdlc, false)
        },
    );
    for method in [Method::Lightcuts, Method::Mdlc] {
        let with = |c: CompensationParams| {
            run(
                &s,
                &RenderParams {
                    clamp_compensation: c,
                    ..params(method, true)
                },
            )
        };
        let (joint, per_hit) = (with(exact(true)), with(exact(false)));
        let base = if method == Method::Mdlc {
            &off
        } else {
            &run(&s, &params(method, false))
        };
        let mut worst = 0.0f64;
        for (i, ((j, h), b)) in joint
            .image
            .pixels
            .iter()
            .zip(&per_hit.image.pixels)
            .zip(&base.image.pixels)
            .enumerate()
        {
            // The corrections of one pixel (compensated minus uncompensated).
            let (cj, ch) = (*j - *b, *h - *b);
            let d = (luminance(cj) - luminance(ch)).abs() as f64;
            let scale = luminance(ch).abs().max(1e-3 * luminance(*b)) as f64 + 1e-9;
            worst = worst.max(d / scale);
            assert!(
                d <= 2e-3 * scale + 1e-7,
                "{method}: pixel {i}: joint correction {cj} against per hit {ch}"
            );
        }
        // Brute force's correction (same paths, every light) agrees in the mean.
        let (cb, cj) = (mean(&brute) - mean(&brute_off), mean(&joint) - mean(base));
        println!(
            "{method}: worst per-pixel difference {worst:.2e}; mean correction joint {cj:.5}, brute force {cb:.5}"
        );
        assert!(
            (cj - cb).abs() < 0.05 * cb.abs(),
            "{method}: joint {cj} against brute force {cb}"
        );
        // At the defaults: the same term within its noise.
        let (d, ph) = (
            run(&s, &params(method, true)),
            with(CompensationParams {
                joint: false,
                max_cut: 60,
                ..CompensationParams::default()
            }),
        );
        let (cd, cp) = (mean(&d) - mean(base), mean(&ph) - mean(base));
        println!("{method}: defaults: joint {cd:.5}, per hit (60) {cp:.5}");
        assert!(
            (cd - cp).abs() < 0.1 * cp.abs(),
            "{method}: joint {cd} against per hit {cp}"
        );
    }
}

/// Hybrid MDLC adds the same correction as MDLC, pixel by pixel: the
/// correction depends only on a pixel's gather points (in camera order) and
/// its random numbers, so with and without compensation the two methods'
/// images differ by the same amount at every pixel (up to the float rounding
/// of adding it to different cut values). Covers the pixels the hybrid's
/// regional pass renders itself (one per region of a 3×2 grid: their points
/// are regenerated) and all the others (their points kept from the gather
/// stage); a correction computed from the points in another order, or from
/// another pixel's, fails it.
#[test]
fn the_hybrids_correction_is_mdlcs_pixel_by_pixel() {
    use lightcuts::hybrid::{Footprint, Regions};
    let s = wide_clamp();
    let hybrid = Method::Hybrid(HybridParams {
        regions: Regions::Grid(3, 2),
        footprint: Footprint::Pixel,
        ..HybridParams::default()
    });
    let delta = |m: Method| -> Vec<Vec3> {
        let with = render(&s, &params(m, true));
        let without = render(&s, &params(m, false));
        with.image
            .pixels
            .iter()
            .zip(&without.image.pixels)
            .map(|(&a, &b)| a - b)
            .collect()
    };
    let (dm, dh) = (delta(Method::Mdlc), delta(hybrid));
    let scale = dm.iter().map(|d| d.abs().max_element()).fold(0.0f32, f32::max);
    assert!(scale > 0.0, "the clamp removed nothing: the test would prove nothing");
    let changed = dm.iter().filter(|d| d.abs().max_element() > 1e-3 * scale).count();
    assert!(
        changed > dm.len() / 4,
        "only {changed} of {} pixels corrected",
        dm.len()
    );
    for (i, (a, b)) in dm.iter().zip(&dh).enumerate() {
        let diff = (*a - *b).abs().max_element();
        assert!(
            diff <= 1e-4 * scale,
            "pixel {i}: MDLC's correction {a}, the hybrid's {b}"
        );
    }
}
