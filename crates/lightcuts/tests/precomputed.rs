//! Precomputed MDLC against from-scratch MDLC (and brute force) on the
//! built-in Cornell box with two sockets under the light (the paper's §3
//! test), with the same lights: the static set of the cache followed by the
//! dynamic set of the filling (`precomputed::filled_lights`).
//!
//! Run with `--nocapture` to see the figures.

mod common;

use common::relative_error;
use lightcuts::accel::{thread_pool, Accel};
use lightcuts::light_tree::LightTrees;
use lightcuts::math::{luminance, Vec3};
use lightcuts::precomputed::{self, PrecomputeParams};
use lightcuts::render::{render, Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box_with_sockets;
use lightcuts::scene::Scene;

fn params(size: u32, spp: u32, error: f32, max_cut: u32, indirect: u32) -> PrecomputeParams {
    let d = PrecomputeParams::default();
    PrecomputeParams {
        render: RenderParams {
            width: size,
            height: size,
            spp,
            error,
            max_cut,
            // Precomputed MDLC does not compensate the VPL clamp: the
            // from-scratch renders it is compared with leave it out too.
            clamp_compensation: lightcuts::compensation::CompensationParams {
                enabled: false,
                ..Default::default()
            },
            ..RenderParams::default()
        },
        lights: lightcuts::lights::LightParams {
            indirect,
            ..d.lights.clone()
        },
        tile_size: 16,
        ..d
    }
}

fn filled(scene: &Scene, choice: &[(&str, &str)]) -> Scene {
    let c: Vec<(String, String)> = choice.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
    scene.with_variants(&c).unwrap()
}

/// From-scratch `method` on the filled scene with Precomputed MDLC's lights.
fn scratch(scene: &Scene, accel: &Accel, p: &PrecomputeParams, method: Method) -> RenderOutput {
    let lights = precomputed::filled_lights(scene, accel, p).unwrap();
    let trees = LightTrees::build(&lights, &p.tree);
    let rp = RenderParams {
        method,
        ..p.render.clone()
    };
    render(scene, accel, &lights, &trees, &rp, &|_| {}).unwrap()
}

/// Precomputed MDLC of `base` filled with `choice` (from the cache at
/// `cache`) and MDLC from scratch of the filled scene: the pmdlc render, and
/// the (mean, p99) relative errors of both against brute force, printed
/// under `label`.
fn pmdlc_and_mdlc_against_brute(
    label: &str,
    base: &Scene,
    cache: &std::path::Path,
    p: &PrecomputeParams,
    choice: &[(&str, &str)],
) -> (precomputed::PmdlcOutput, (f64, f64), (f64, f64)) {
    let scene = filled(base, choice);
    let accel = Accel::build(&scene).unwrap();
    let out = precomputed::render(&scene, &accel, cache, p, &|_, _, _| {}).unwrap();
    let brute = scratch(&scene, &accel, p, Method::Brute);
    let mdlc = scratch(&scene, &accel, p, Method::Mdlc);
    let (pm, pp, _) = relative_error(&out.output, &brute);
    let (mm, mp, _) = relative_error(&mdlc, &brute);
    println!(
        "{label} vs brute: pmdlc mean {:.3}% p99 {:.3}%, MDLC mean {:.3}% p99 {:.3}%; {:?}",
        pm * 100.0,
        pp * 100.0,
        mm * 100.0,
        mp * 100.0,
        out.stats
    );
    (out, (pm, pp), (mm, mp))
}

const VARIANTS: [(&str, &[(&str, &str)]); 4] = [
    ("empty", &[]),
    ("two blocks", &[("short", "block"), ("tall", "block")]),
    ("boards", &[("short", "board"), ("tall", "board")]),
    ("lamp + block", &[("short", "lamp"), ("tall", "block")]),
];

#[test]
fn pmdlc_matches_mdlc_on_the_cornell_box_with_sockets() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    // ε 0.4%: since the cone-union fix (issue 10) cuts are no longer
    // over-refined at equal ε, and at 0.5% the boards' case sat at 1.02%.
    let p = params(64, 8, 0.004, 16_000, 20_000);
    let pre = precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    println!("precompute: {pre:?}");
    for (name, choice) in VARIANTS {
        let scene = filled(&base, choice);
        let accel = Accel::build(&scene).unwrap();
        let out = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
        let reference = scratch(&scene, &accel, &p, Method::Mdlc);
        let (mean, p99, _) = relative_error(&out.output, &reference);
        println!(
            "{name}: pmdlc vs MDLC (64x64, 8 spp, eps 0.4%): mean rel. error {:.3}%, p99 {:.3}%; {:?}",
            mean * 100.0,
            p99 * 100.0,
            out.stats
        );
        assert!(mean <= 0.01 && p99 <= 0.05, "{name}: mean {mean}, p99 {p99}");
        if choice.is_empty() {
            // Nothing in the sockets: every conditional cut holds.
            assert_eq!(out.stats.socket_pixel_count, 0, "{:?}", out.stats);
            assert_eq!(out.stats.conditional_kept_count, pre.socket_pixels);
        } else {
            assert!(out.stats.socket_pixel_count > 0, "{:?}", out.stats);
        }
    }
}

#[test]
fn pmdlc_and_mdlc_match_brute_force_at_small_size() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let p = params(24, 4, 0.005, 16_000, 3000);
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    for (name, choice) in [VARIANTS[1], VARIANTS[3]] {
        let label = format!("{name} (24x24, 4 spp, eps 0.5%)");
        let (_, (pm, pp), _) = pmdlc_and_mdlc_against_brute(&label, &base, &cache, &p, choice);
        assert!(pm <= 0.01 && pp <= 0.05, "{name}: pmdlc vs brute mean {pm}, p99 {pp}");
    }
}

#[test]
fn precompute_then_render_is_the_same_at_one_and_two_threads() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let p = params(32, 4, 0.02, 1000, 2000);
    let scene = filled(&base, &[("short", "lamp"), ("tall", "block")]);
    let mut images = Vec::new();
    for threads in [1, 2] {
        let cache = dir.path().join(format!("c{threads}.lcpc"));
        let pool = thread_pool(threads).unwrap();
        let img = pool.install(|| {
            precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
            let accel = Accel::build(&scene).unwrap();
            precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap()
        });
        images.push((std::fs::read(&cache).unwrap(), img.output.image.pixels));
    }
    assert!(images[0].0 == images[1].0, "the caches differ between 1 and 2 threads");
    assert!(images[0].1 == images[1].1, "the images differ between 1 and 2 threads");
}

/// A static material edit (the red wall's reflectance scaled by 0.8) renders
/// from the cache made before it: the pixels that see the wall are re-shaded,
/// and the image matches a render from a cache made after the edit (whose
/// particle paths differ after they reach the wall, so pixels differ by VPL
/// noise too) except for the light the wall reflects onto the room (still
/// the old red's). A
/// change of hue cuts those pixels again; a changed emitter is refused.
#[test]
fn a_static_material_edit_is_reshaded_from_the_old_cache() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let (old_cache, new_cache) = (dir.path().join("old.lcpc"), dir.path().join("new.lcpc"));
    let p = params(48, 4, 0.01, 8000, 10_000);
    precomputed::precompute(&base, &p, &old_cache, &|_, _, _| {}).unwrap();
    let red = base.materials.iter().find(|m| m.name == "red").unwrap().diffuse;
    let mut edited = base.clone();
    edited.set_diffuse("red", red * 0.8).unwrap();
    precomputed::precompute(&edited, &p, &new_cache, &|_, _, _| {}).unwrap();
    let scene = filled(&edited, VARIANTS[1].1);
    let accel = Accel::build(&scene).unwrap();
    let from_old = precomputed::render(&scene, &accel, &old_cache, &p, &|_, _, _| {}).unwrap();
    let from_new = precomputed::render(&scene, &accel, &new_cache, &p, &|_, _, _| {}).unwrap();
    let (mean, p99, _) = relative_error(&from_old.output, &from_new.output);
    let s = &from_old.stats;
    println!(
        "material edit (red x0.8): re-shaded {} pixels, cut again {}; vs a fresh precompute: mean {:.3}%, p99 {:.3}%",
        s.reshaded_pixel_count,
        s.material_recut_pixel_count,
        mean * 100.0,
        p99 * 100.0
    );
    assert_eq!(s.materials_edited, 1);
    assert!(s.reshaded_pixel_count > 100, "{s:?}");
    assert_eq!(from_new.stats.materials_edited, 0);
    let total = |o: &RenderOutput| o.image.pixels.iter().map(|&x| luminance(x) as f64).sum::<f64>();
    let ratio = total(&from_old.output) / total(&from_new.output);
    println!("material edit: image luminance ratio (old cache / new cache) {ratio:.4}");
    // The fresh cache traces other particle paths off the edited wall, so
    // pixels differ by VPL noise as well as by the stale indirect light.
    assert!((ratio - 1.0).abs() <= 0.01, "ratio {ratio}");
    assert!(mean <= 0.03 && p99 <= 0.12, "mean {mean}, p99 {p99}");

    // Another hue: the wall's pixels are cut again.
    let mut hue = base.clone();
    hue.set_diffuse("red", lightcuts::math::Vec3::new(0.05, 0.065, 0.63))
        .unwrap();
    let scene = filled(&hue, VARIANTS[1].1);
    let accel = Accel::build(&scene).unwrap();
    let out = precomputed::render(&scene, &accel, &old_cache, &p, &|_, _, _| {}).unwrap();
    assert!(
        out.stats.material_recut_pixel_count > 100 && out.stats.reshaded_pixel_count == 0,
        "{:?}",
        out.stats
    );

    // A changed emitter changes the lights: refused.
    let mut lamp = base.clone();
    lamp.materials.iter_mut().find(|m| m.name == "light").unwrap().emission *= 2.0;
    let scene = filled(&lamp, &[]);
    let accel = Accel::build(&scene).unwrap();
    let e = precomputed::render(&scene, &accel, &old_cache, &p, &|_, _, _| {}).unwrap_err();
    assert!(e.to_string().contains("emission of static material `light`"), "{e}");
}

/// Pixels cut from scratch start from regional cuts (Hybrid MDLC's seeding)
/// by default; from the roots with `socket_regions = (0, 0)`: both match.
#[test]
fn socket_pixels_seeded_by_regional_cuts_match_cuts_from_the_roots() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let p = params(48, 8, 0.005, 16_000, 10_000);
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    let scene = filled(&base, VARIANTS[2].1);
    let accel = Accel::build(&scene).unwrap();
    let seeded = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
    let roots = PrecomputeParams {
        socket_regions: None,
        ..p.clone()
    };
    let plain = precomputed::render(&scene, &accel, &cache, &roots, &|_, _, _| {}).unwrap();
    let (mean, p99, _) = relative_error(&seeded.output, &plain.output);
    println!(
        "socket pixels seeded vs from the roots: mean {:.3}%, p99 {:.3}%",
        mean * 100.0,
        p99 * 100.0
    );
    assert!(seeded.stats.socket_pixel_count + seeded.stats.recut_pixel_count > 100);
    assert!(mean <= 0.01 && p99 <= 0.05, "mean {mean}, p99 {p99}");
}

/// One opened cache renders a sequence of fillings, material edits and
/// strided previews keeping its gather points between renders: every image
/// is, bit for bit, the one a cache that keeps nothing renders, and the
/// strided ones are samples of it.
#[test]
fn kept_gather_points_give_the_images_of_a_cold_cache() {
    kept_points_match_a_cold_cache(cornell_box_with_sockets());
}

/// The same with a glossy white (floor, ceiling, back wall): camera paths
/// follow its sharp lobe and take next-event samples of the emitters, the
/// lamp variant's among them, so a warm cache must not keep one filling's
/// emission for another.
#[test]
fn kept_gather_points_of_glossy_surfaces_give_the_images_of_a_cold_cache() {
    let mut base = cornell_box_with_sockets();
    let white = base.materials.iter_mut().find(|m| m.name == "white").unwrap();
    white.specular = Vec3::splat(0.4);
    white.exponent = 400.0;
    kept_points_match_a_cold_cache(base);
}

/// Short board, tall block, the tall block's own material at half its diffuse colour.
fn darker_tall_block(base: &Scene) -> Scene {
    let mut s = filled(base, &[("short", "board"), ("tall", "block")]);
    let tall = s.sockets.iter().find(|k| k.name == "tall").unwrap();
    let m = tall.fill.as_ref().unwrap().materials_start;
    s.materials[m].diffuse *= 0.5;
    s
}

fn kept_points_match_a_cold_cache(base: Scene) {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let p = params(40, 2, 0.02, 1000, 2000);
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    let red = base.materials.iter().find(|m| m.name == "red").unwrap().diffuse;
    let mut edited = base.clone();
    edited.set_diffuse("red", red * 0.7).unwrap();
    let mut edited2 = base.clone();
    edited2.set_diffuse("red", red * 0.5).unwrap();
    let steps: Vec<(&str, Scene, u32)> = vec![
        ("two blocks, preview", filled(&base, VARIANTS[1].1), 3),
        ("two blocks", filled(&base, VARIANTS[1].1), 1),
        // One socket changes, the other keeps its block: pixels whose rays
        // that meet a box find the same keep their points.
        (
            "short board, tall block",
            filled(&base, &[("short", "board"), ("tall", "block")]),
            1,
        ),
        // The same geometry, the tall block's own material darker: pixels
        // whose rays hit it must not keep their points.
        ("short board, darker tall block", darker_tall_block(&base), 1),
        ("boards", filled(&base, VARIANTS[2].1), 1),
        (
            "short block, tall board",
            filled(&base, &[("short", "block"), ("tall", "board")]),
            1,
        ),
        ("edit, boards", filled(&edited, VARIANTS[2].1), 1),
        ("edit, lamp + block", filled(&edited, VARIANTS[3].1), 1),
        ("other edit, empty", filled(&edited2, VARIANTS[0].1), 1),
        ("first edit again, preview", filled(&edited, VARIANTS[1].1), 2),
        // The full render of a previewed request takes the preview's pixels.
        ("first edit again", filled(&edited, VARIANTS[1].1), 1),
        ("unedited, lamp + block", filled(&base, VARIANTS[3].1), 1),
        ("empty", filled(&base, VARIANTS[0].1), 1),
    ];
    let pool = thread_pool(2).unwrap();
    let mut reused = Vec::new();
    let mut before_edit = 0;
    let mut replayed = Vec::new();
    let mut static_kept = Vec::new();
    pool.install(|| {
        let warm = precomputed::OpenCache::open(&base, &cache, &p).unwrap();
        let ctl = lightcuts::control::Control::none();
        for (name, scene, stride) in &steps {
            let accel = Accel::build(scene).unwrap();
            let mut cold = precomputed::OpenCache::open(scene, &cache, &p).unwrap();
            cold.keep_points(false);
            let a = warm.render_strided(scene, &accel, &p, &ctl, *stride).unwrap();
            let b = cold.render_strided(scene, &accel, &p, &ctl, *stride).unwrap();
            let differ = (a.output.image.pixels.iter().zip(&b.output.image.pixels))
                .filter(|(x, y)| x != y)
                .count();
            assert_eq!(differ, 0, "{name}: pixels differ");
            assert_eq!(a.output.cut_size, b.output.cut_size, "{name}: cut sizes");
            // Shadow rays aside (a kept static cut of a socket pixel is not
            // traced again), the counters are the cold render's.
            let rays = |o: &precomputed::PmdlcOutput| lightcuts::render::RenderStats {
                shadow_rays: 0,
                ..o.output.stats.clone()
            };
            assert_eq!(rays(&a), rays(&b), "{name}: counters");
            assert!(
                a.output.stats.shadow_rays <= b.output.stats.shadow_rays,
                "{name}: shadow rays"
            );
            assert_eq!(
                b.stats.socket_static_cuts_kept_count, 0,
                "{name}: a cold cache keeps no cuts"
            );
            static_kept.push(a.stats.socket_static_cuts_kept_count);
            let (sa, sb) = (&a.stats, &b.stats);
            assert_eq!(
                (
                    sa.resolved_pixel_count,
                    sa.cut_pixel_count,
                    sa.unknown_pairs,
                    sa.reshaded_pixel_count
                ),
                (
                    sb.resolved_pixel_count,
                    sb.cut_pixel_count,
                    sb.unknown_pairs,
                    sb.reshaded_pixel_count
                ),
                "{name}: pmdlc counters"
            );
            assert_eq!(
                (sa.socket_pixel_count, sa.recut_pixel_count, sa.conditional_kept_count),
                (sb.socket_pixel_count, sb.recut_pixel_count, sb.conditional_kept_count),
                "{name}: pmdlc counters"
            );
            assert_eq!(sb.strided_pixels_reused, 0, "{name}: a cold cache keeps no pixels");
            reused.push((*name, sa.strided_pixels_reused));
            assert_eq!(sb.points_before_edit_count, 0, "{name}: a cold cache keeps no points");
            before_edit += sa.points_before_edit_count;
            assert_eq!(
                sb.conditional_points_kept_count, 0,
                "{name}: a cold cache keeps no points"
            );
            replayed.push(sa.conditional_points_kept_count);
        }
    });
    // Each full render that follows its preview takes the preview's pixels (40 × 40 at strides 3 and 2).
    let want: Vec<(&str, u64)> = steps
        .iter()
        .map(|(name, _, _)| {
            (
                *name,
                [("two blocks", 14 * 14), ("first edit again", 20 * 20)]
                    .iter()
                    .find(|(n, _)| n == name)
                    .map_or(0, |&(_, k)| k),
            )
        })
        .collect();
    assert_eq!(reused, want);
    // The edits change the red wall's diffuse colour: the pixels whose paths
    // never meet it take their points from before the edit.
    assert!(
        before_edit > 1000,
        "{before_edit} pixels took their points from before the edit"
    );
    // Pixels whose paths cross a socket box keep their points while the rays
    // that met a box find the same: in the full render after each preview,
    // and where one socket's content stays.
    println!("conditional pixels that kept their points, by step: {replayed:?}");
    assert!(replayed.iter().filter(|&&n| n > 0).count() >= 3, "{replayed:?}");
    // Socket pixels keep their static cut where their points and the content
    // they lie on stay: the tall block's pixels when only the short socket
    // changes ("short board, tall block" after "two blocks").
    println!("socket pixels that kept their static cut, by step: {static_kept:?}");
    assert!(static_kept[2] > 0, "{static_kept:?}");
}

/// A socket pixel whose static cut reached the cut size cap and which the
/// other socket's content shadows past `recut_drop` keeps its resolved
/// static cut, and so does a cached pixel whose precomputed cut reached it (a
/// cut from scratch would reach the cap too, with the dynamic lights inside
/// the same cap): the image is closer to brute force than a from-scratch
/// MDLC render at the same cap.
#[test]
fn capped_cuts_shadowed_past_the_drop_are_not_cut_again() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    // A small cap, so that cuts reach it.
    let p = params(32, 4, 0.01, 60, 3000);
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    let label = "two blocks, cap 60 (32x32, 4 spp, eps 1%)";
    let (out, (pm, pp), (mm, mp)) = pmdlc_and_mdlc_against_brute(label, &base, &cache, &p, VARIANTS[1].1);
    let s = &out.stats;
    assert!(
        s.socket_capped_resolved_count > 0 && s.capped_resolved_pixel_count > 0,
        "{s:?}"
    );
    // Measured: mean 4.73% and p99 33.1%; with capped cuts cut again from
    // scratch 7.29% and 54.0% (the socket pixels' rule alone 6.94%, 54.0%); MDLC from
    // scratch 7.24% and 48.1%.
    assert!(
        pm <= mm && pp <= mp,
        "pmdlc mean {pm} p99 {pp}, MDLC mean {mm} p99 {mp}"
    );
}

/// A socket pixel's cut is two cuts, the static one and the dynamic one on
/// top, each under the cap on its own: their sum may pass the cap while
/// neither part reaches it, and such a pixel is not counted as capped (its
/// two refinements stopped at the error bound). Every capped pixel has a
/// part, so a sum, at the cap.
#[test]
fn a_socket_pixel_is_capped_only_where_a_part_of_its_cut_is() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    // Measured at 32×32: capped pixels / pixels of cuts at the cap or more
    // 740/740 at cap 100, 298/318 at 200, 336/458 at 300 (222 socket pixels).
    let p = params(32, 4, 0.01, 300, 3000);
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    let scene = filled(&base, VARIANTS[1].1);
    let accel = Accel::build(&scene).unwrap();
    let out = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
    let cap = p.render.max_cut as f32;
    let at_cap = out.output.cut_size.iter().filter(|&&c| c >= cap).count() as u64;
    let capped = out.output.stats.cut_capped;
    println!("{capped} capped pixels, {at_cap} with cuts of the cap or more");
    assert!(capped > 0 && capped < at_cap, "{capped} capped, {at_cap} at the cap");
}
