//! Bump maps, normal maps and alpha masks end to end: the shading normal a
//! ray hit gets (which gather points, the cut's material bounds and particle
//! scattering all read from `SurfacePoint`), the rendered shading it gives,
//! and masked surfaces skipped by camera rays, particle paths and shadow rays.

mod common;

use common::{push_floor, push_quad, run, setup};
use lightcuts::accel::Accel;
use lightcuts::math::{luminance, Vec2, Vec3};
use lightcuts::render::{Method, RenderOutput, RenderParams};
use lightcuts::scene::material::SurfaceMaps;
use lightcuts::scene::surface::SurfacePoint;
use lightcuts::scene::{Camera, Film, FovAxis, Material, Scene, SceneLight, Texture, TextureId, TriangleMesh};
use std::f32::consts::FRAC_1_SQRT_2;

fn camera(position: Vec3, look_at: Vec3) -> Camera {
    Camera {
        position,
        look_at,
        up: Vec3::Y,
        fov_y_deg: 30.0,
        fov_axis: FovAxis::Vertical,
        mirror_x: false,
        aperture_radius: 0.0,
        focus_distance: None,
    }
}

fn diffuse(name: &str, kd: f32, maps: SurfaceMaps) -> Material {
    Material {
        name: name.into(),
        diffuse: Vec3::splat(kd),
        maps,
        ..Material::default()
    }
}

/// The floor y = 0, x and z in [-1, 1], with u = (x + 1)/2 and v = (z + 1)/2,
/// seen from above, lit by a directional light arriving from `towards_light`.
fn floor_scene(maps: SurfaceMaps, textures: Vec<Texture>, towards_light: Vec3) -> Scene {
    let v = Vec3::new;
    let mut mesh = TriangleMesh::default();
    push_floor(&mut mesh, 1.0, 0);
    for i in 0..mesh.positions.len() {
        let p = mesh.positions[i];
        mesh.uvs[i] = Vec2::new((p.x + 1.0) / 2.0, (p.z + 1.0) / 2.0);
    }
    let mut s = Scene::new(
        "floor",
        camera(v(0.0, 3.0, -1.0), v(0.0, 0.0, 0.0)),
        Film { width: 24, height: 24 },
        mesh,
        vec![diffuse("floor", 0.5, maps)],
        vec![SceneLight::Directional {
            direction: -towards_light.normalize(),
            irradiance: Vec3::ONE,
        }],
    );
    s.textures = textures;
    s
}

/// A `w`×1 texture whose texel `i` is `f(i)` in every channel.
fn row_texture(w: u32, f: impl Fn(u32) -> f32) -> Texture {
    Texture {
        path: "<test>".into(),
        width: w,
        height: 1,
        texels: (0..w).map(|i| Vec3::splat(f(i))).collect(),
    }
}

/// The shading normal where a ray from above meets the floor at (x, z).
fn shading_normal(s: &Scene, x: f32, z: f32) -> Vec3 {
    let accel = Accel::build(s).unwrap();
    let hit = accel
        .intersect(Vec3::new(x, 1.0, z), -Vec3::Y, 0.0, f32::INFINITY)
        .expect("the floor");
    SurfacePoint::from_hit(s, &hit).ns
}

fn brute(s: &Scene) -> RenderOutput {
    let p = RenderParams {
        method: Method::Brute,
        width: s.film.width,
        height: s.film.height,
        spp: 1,
        ..RenderParams::default()
    };
    run(&setup(s.clone(), 0), &p)
}

/// Mean luminance of the image's central 8×8 pixels (the floor around its middle).
fn centre(img: &RenderOutput) -> f64 {
    let w = img.image.width as usize;
    let mut sum = 0.0;
    for y in 8..16 {
        for x in 8..16 {
            sum += luminance(img.image.pixels[y * w + x]) as f64;
        }
    }
    sum / 64.0
}

/// A displacement rising by `k` per unit of u: d = k·u.
fn ramp_bump(k: f32) -> (SurfaceMaps, Vec<Texture>) {
    let w = 64;
    let maps = SurfaceMaps {
        displacement: Some(TextureId(0)),
        ..SurfaceMaps::default()
    };
    (maps, vec![row_texture(w, |i| k * (i as f32 + 0.5) / w as f32)])
}

#[test]
fn a_bump_map_tilts_the_shading_normal_and_the_shading_as_its_slope_says() {
    // u runs over 2 world units of x, so d = 2u rises by 1 per unit of x: the
    // bumped surface has slope 1, its normal (-1, 1, 0)/√2.
    let (maps, tex) = ramp_bump(2.0);
    let light = Vec3::new(-1.0, 1.0, 0.0);
    let bumped = floor_scene(maps.clone(), tex.clone(), light);
    for (x, z) in [(0.0, 0.0), (-0.4, 0.3), (0.5, -0.5)] {
        let n = shading_normal(&bumped, x, z);
        let want = Vec3::new(-FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0);
        assert!((n - want).length() < 1e-4, "at ({x}, {z}): {n} vs {want}");
    }
    let flat = floor_scene(SurfaceMaps::default(), vec![], light);
    assert!((shading_normal(&flat, 0.1, 0.2) - Vec3::Y).length() < 1e-6);
    // Lit from (-1, 1, 0): cos 1 on the bumped floor, 1/√2 on the flat one.
    let ratio = centre(&brute(&bumped)) / centre(&brute(&flat));
    assert!((ratio - 2f64.sqrt()).abs() < 2e-3, "bumped / flat = {ratio}");
    // Lit from (1, 1, 0): the bumped normal is perpendicular to the light.
    let away = centre(&brute(&floor_scene(maps, tex, Vec3::new(1.0, 1.0, 0.0))));
    assert!(away < 1e-3 * centre(&brute(&flat)), "{away}");
}

#[test]
fn a_flat_normal_map_changes_nothing_and_a_tilted_one_tilts_along_the_tangent() {
    let light = Vec3::new(-0.3, 1.0, 0.2);
    let flat_texel = Texture {
        path: "<flat normal map>".into(),
        width: 2,
        height: 2,
        texels: vec![Vec3::new(0.5, 0.5, 1.0); 4],
    };
    let maps = SurfaceMaps {
        normal_map: Some(TextureId(0)),
        ..SurfaceMaps::default()
    };
    let mapped = floor_scene(maps.clone(), vec![flat_texel], light);
    let plain = floor_scene(SurfaceMaps::default(), vec![], light);
    assert!((shading_normal(&mapped, 0.2, -0.3) - Vec3::Y).length() < 1e-6);
    let (a, b) = (brute(&mapped), brute(&plain));
    for (p, q) in a.image.pixels.iter().zip(&b.image.pixels) {
        assert!(
            (*p - *q).abs().max_element() <= 1e-6 * (1.0 + q.max_element()),
            "{p} vs {q}"
        );
    }
    // Tangent space (sin 30°, 0, cos 30°): x is ∂p/∂u (+x in the world), z the normal.
    let (s, c) = (0.5f32, 0.75f32.sqrt());
    let tilted = Texture {
        path: "<tilted normal map>".into(),
        width: 1,
        height: 1,
        texels: vec![Vec3::new(0.5 + 0.5 * s, 0.5, 0.5 + 0.5 * c)],
    };
    let n = shading_normal(&floor_scene(maps, vec![tilted], light), 0.0, 0.0);
    assert!((n - Vec3::new(s, c, 0.0)).length() < 1e-5, "{n}");
}

/// A room: floor y = 0 and ceiling y = 2 (x, z in [-1, 1]), a point light at
/// (-0.5, 1.5, 0) and, unless `sheet` is `None`, a sheet of that material at
/// y = 0.5 over x in [-1, 0], between the light and the floor, seen by the
/// camera from above.
fn sheet_room(sheet: Option<Material>, textures: Vec<Texture>) -> Scene {
    let v = Vec3::new;
    let mut mesh = TriangleMesh::default();
    push_floor(&mut mesh, 1.0, 0);
    push_quad(
        &mut mesh,
        [v(-1., 2., -1.), v(1., 2., -1.), v(1., 2., 1.), v(-1., 2., 1.)],
        -Vec3::Y,
        0,
    );
    let mut materials = vec![diffuse("walls", 0.6, SurfaceMaps::default())];
    if let Some(m) = sheet {
        push_quad(
            &mut mesh,
            [v(-1., 0.5, -1.), v(0., 0.5, -1.), v(0., 0.5, 1.), v(-1., 0.5, 1.)],
            Vec3::Y,
            1,
        );
        let n = mesh.positions.len();
        for i in n - 6..n {
            let p = mesh.positions[i];
            mesh.uvs[i] = Vec2::new(p.x + 1.0, (p.z + 1.0) / 2.0);
        }
        materials.push(m);
    }
    let mut s = Scene::new(
        "sheet room",
        camera(v(0.0, 1.8, -1.6), v(0.0, 0.0, 0.2)),
        Film { width: 32, height: 24 },
        mesh,
        materials,
        vec![SceneLight::Point {
            position: v(-0.5, 1.5, 0.0),
            intensity: Vec3::splat(2.0),
        }],
    );
    s.textures = textures;
    s
}

/// Brute force with 500 VPLs from particle paths (which bounce off the sheet unless it is masked).
fn with_particles(s: Scene) -> RenderOutput {
    let p = RenderParams {
        method: Method::Brute,
        width: s.film.width,
        height: s.film.height,
        spp: 2,
        ..RenderParams::default()
    };
    run(&setup(s, 500), &p)
}

fn assert_same(a: &RenderOutput, b: &RenderOutput, what: &str) {
    let lum = |img: &RenderOutput| img.image.pixels.iter().map(|&p| luminance(p) as f64).sum::<f64>();
    assert!(lum(b) > 0.0, "{what}: the reference is black");
    for (i, (p, q)) in a.image.pixels.iter().zip(&b.image.pixels).enumerate() {
        assert!(
            (*p - *q).abs().max_element() <= 1e-5 * (1.0 + q.max_element()),
            "{what}: pixel {i}: {p} vs {q}"
        );
    }
}

#[test]
fn an_alpha_zero_sheet_is_invisible_casts_no_shadow_and_scatters_no_particle() {
    let masked = diffuse(
        "cut-out",
        0.9,
        SurfaceMaps {
            alpha: 0.0,
            ..SurfaceMaps::default()
        },
    );
    let bare = with_particles(sheet_room(None, vec![]));
    let gone = with_particles(sheet_room(Some(masked), vec![]));
    assert_same(&gone, &bare, "alpha 0 vs no sheet");
    // The opaque sheet does change the image (it is seen, and it shadows the floor).
    let opaque = with_particles(sheet_room(Some(diffuse("sheet", 0.9, SurfaceMaps::default())), vec![]));
    let diff: f32 = opaque
        .image
        .pixels
        .iter()
        .zip(&bare.image.pixels)
        .map(|(p, q)| (*p - *q).abs().max_element())
        .sum();
    assert!(diff > 1.0, "the opaque sheet changes nothing: {diff}");
}

#[test]
fn an_alpha_texture_of_ones_behaves_as_the_opaque_sheet_and_a_half_mask_shadows_half() {
    let ones = Texture {
        path: "<ones>".into(),
        width: 2,
        height: 2,
        texels: vec![Vec3::ONE; 4],
    };
    let mask = |alpha_texture| SurfaceMaps {
        alpha_texture,
        ..SurfaceMaps::default()
    };
    let opaque = with_particles(sheet_room(Some(diffuse("sheet", 0.9, SurfaceMaps::default())), vec![]));
    let ones_img = with_particles(sheet_room(
        Some(diffuse("sheet", 0.9, mask(Some(TextureId(0))))),
        vec![ones],
    ));
    assert_same(&ones_img, &opaque, "an all-ones alpha texture vs no mask");

    // Half mask: the sheet's u runs 0..1 over x in [-1, 0]; texels are 0 for
    // u < 0.5 (x < -0.5) and 1 beyond. Shadow rays from the floor under the
    // light's side pass or stop accordingly.
    let half = Texture {
        path: "<half>".into(),
        width: 64,
        height: 1,
        texels: (0..64).map(|i| Vec3::splat(if i < 32 { 0.0 } else { 1.0 })).collect(),
    };
    let s = sheet_room(Some(diffuse("sheet", 0.9, mask(Some(TextureId(0))))), vec![half]);
    let accel = Accel::build(&s).unwrap();
    let light = Vec3::new(-0.5, 1.5, 0.0);
    // From the floor straight below the sheet's masked part to the light: the
    // segment crosses y = 0.5 at x ≈ -0.7 (masked) or x ≈ -0.1 (opaque).
    let blocked = |from: Vec3| {
        let d = light - from;
        accel.occluded(from + Vec3::Y * 1e-4, d.normalize(), d.length() * 0.999)
    };
    assert!(!blocked(Vec3::new(-0.8, 0.0, 0.0)), "the masked half casts a shadow");
    assert!(blocked(Vec3::new(0.1, 0.0, 0.0)), "the opaque half casts none");
    // Closest-hit rays pass the masked half and stop on the opaque one.
    let down = |x: f32| {
        accel
            .intersect(Vec3::new(x, 1.0, 0.0), -Vec3::Y, 0.0, f32::INFINITY)
            .unwrap()
            .t
    };
    assert!((down(-0.8) - 1.0).abs() < 1e-4, "{}", down(-0.8));
    assert!((down(-0.2) - 0.5).abs() < 1e-4, "{}", down(-0.2));
}
