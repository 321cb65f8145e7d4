//! Integration tests of primary rays and of ray robustness, through the public API.
//!
//! * `Camera::generate_ray`: the pinhole camera's orientation conventions (centre
//!   pixel looks at `look_at`, row 0 is the top, the Cornell camera has world +x
//!   on the image's left, the vertical field of view), and the thin lens (every
//!   lens sample of one film point passes through one point of the focus plane;
//!   origins lie on the lens disk).
//! * Ray-origin offsets (`offset_ray_origin` through `shade::shadow_segment`):
//!   in a closed box at unit and millimetre scale, points on the walls (many
//!   of them within a hair of an edge) see each other — no self-shadowing acne —
//!   and at an L-shaped corner a point next to the edge does not see a light
//!   behind the wall — no leak through the edge.

mod common;

use common::push_quad;
use lightcuts::accel::{offset_ray_origin, Accel, Segment};
use lightcuts::lights::{Light, LightKind};
use lightcuts::math::{Rng, Vec2, Vec3};
use lightcuts::scene::{cornell, Camera, Film, Material, MaterialId, Scene, TriangleMesh};
use lightcuts::shade::shadow_segment;

// ---------------------------------------------------------------------------
// Scene building helpers.

fn scene_of(mesh: TriangleMesh) -> Scene {
    Scene::new(
        "test",
        cornell::camera(),
        Film { width: 8, height: 8 },
        mesh,
        vec![Material::default()],
        vec![],
    )
}

/// One face of the box `[lo, hi]³`: its four corners and its inward normal.
fn box_faces(lo: f32, hi: f32) -> Vec<([Vec3; 4], Vec3)> {
    let mut faces = Vec::new();
    for axis in 0..3 {
        for (c, inward) in [(lo, 1.0f32), (hi, -1.0)] {
            // Corners in the plane `coord[axis] = c`.
            let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |u: f32, v: f32| {
                let mut p = [0.0f32; 3];
                p[axis] = c;
                p[a1] = u;
                p[a2] = v;
                Vec3::from(p)
            };
            let mut n = [0.0f32; 3];
            n[axis] = inward;
            faces.push((
                [corner(lo, lo), corner(hi, lo), corner(hi, hi), corner(lo, hi)],
                Vec3::from(n),
            ));
        }
    }
    faces
}

// ---------------------------------------------------------------------------
// Camera.

fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
    (a - b).length() <= tol
}

#[test]
fn pinhole_centre_pixel_looks_at_look_at_and_row_zero_is_the_top() {
    // Not axis-aligned, a non-orthogonal up vector and a non-square film.
    let cam = Camera {
        position: Vec3::new(1.0, 2.0, 3.0),
        look_at: Vec3::new(4.0, 0.5, -1.0),
        up: Vec3::new(0.1, 1.0, 0.2),
        fov_y_deg: 50.0,
        fov_axis: lightcuts::scene::FovAxis::Vertical,
        mirror_x: false,
        aperture_radius: 0.0,
        focus_distance: None,
    };
    let (w, h) = (40u32, 30u32);
    let forward = (cam.look_at - cam.position).normalize();
    let up = (cam.up - forward * cam.up.dot(forward)).normalize();
    let right = forward.cross(up);

    let centre = cam.generate_ray(Vec2::new(w as f32 / 2.0, h as f32 / 2.0), w, h, Vec2::splat(0.5));
    assert_eq!(centre.origin, cam.position, "a pinhole ray starts at the eye");
    assert!(
        close(centre.dir, forward, 1e-6),
        "centre ray {} vs {}",
        centre.dir,
        forward
    );
    assert!((centre.dir.length() - 1.0).abs() < 1e-6);

    // Top edge (film y = 0), centre column: tilted up by half the vertical fov.
    let top = cam.generate_ray(Vec2::new(w as f32 / 2.0, 0.0), w, h, Vec2::ZERO);
    assert!(top.dir.dot(up) > 0.0, "row 0 must be the top: {}", top.dir);
    let half = top.dir.dot(forward).clamp(-1.0, 1.0).acos().to_degrees();
    assert!((half - 25.0).abs() < 1e-3, "half vertical fov {half}");
    let bottom = cam.generate_ray(Vec2::new(w as f32 / 2.0, h as f32), w, h, Vec2::ZERO);
    assert!(bottom.dir.dot(up) < 0.0);
    assert!(
        close(bottom.dir, top.dir - 2.0 * top.dir.dot(up) * up, 1e-5),
        "top and bottom are mirror images"
    );
    // x grows along right = forward × up; the aspect ratio scales the horizontal extent.
    let right_edge = cam.generate_ray(Vec2::new(w as f32, h as f32 / 2.0), w, h, Vec2::ZERO);
    assert!(right_edge.dir.dot(right) > 0.0 && right_edge.dir.dot(up).abs() < 1e-6);
    let tan_h = right_edge.dir.dot(right) / right_edge.dir.dot(forward);
    let want = 25f32.to_radians().tan() * w as f32 / h as f32;
    assert!((tan_h - want).abs() < 1e-5, "horizontal extent {tan_h} vs {want}");
}

#[test]
fn cornell_camera_has_world_plus_x_on_the_image_left() {
    let cam = cornell::camera();
    let (w, h) = (64u32, 64u32);
    let left = cam.generate_ray(Vec2::new(0.5, 32.0), w, h, Vec2::ZERO);
    let right = cam.generate_ray(Vec2::new(63.5, 32.0), w, h, Vec2::ZERO);
    assert!(left.dir.x > 0.0, "left column ray {}", left.dir);
    assert!(right.dir.x < 0.0, "right column ray {}", right.dir);
    let top = cam.generate_ray(Vec2::new(32.0, 0.5), w, h, Vec2::ZERO);
    assert!(top.dir.y > 0.0, "top row ray {}", top.dir);
    // Through the left column the camera sees the red wall (x ≈ 550), through the right the green one (x = 0).
    let scene = cornell::cornell_box();
    let accel = Accel::build(&scene).unwrap();
    let at = |r: lightcuts::scene::camera::CameraRay| {
        let hit = accel.intersect(r.origin, r.dir, 0.0, f32::INFINITY).unwrap();
        scene.mesh.material[hit.prim as usize]
    };
    let mid_left = cam.generate_ray(Vec2::new(8.5, 36.0), w, h, Vec2::ZERO);
    let mid_right = cam.generate_ray(Vec2::new(55.5, 36.0), w, h, Vec2::ZERO);
    assert_eq!(at(mid_left), MaterialId(1), "red wall on the left");
    assert_eq!(at(mid_right), MaterialId(2), "green wall on the right");
}

#[test]
fn thin_lens_rays_of_one_film_point_meet_on_the_focus_plane() {
    let base = Camera {
        position: Vec3::new(-2.0, 1.0, 5.0),
        look_at: Vec3::new(1.0, 0.0, 0.0),
        up: Vec3::Y,
        fov_y_deg: 45.0,
        fov_axis: lightcuts::scene::FovAxis::Vertical,
        mirror_x: false,
        aperture_radius: 0.3,
        focus_distance: Some(7.5),
    };
    let (w, h) = (32u32, 24u32);
    // (camera, expected focus distance): explicit, and `None` = distance to look_at.
    let dist_look = (base.look_at - base.position).length();
    let cams = [
        (base, 7.5),
        (
            Camera {
                focus_distance: None,
                ..base
            },
            dist_look,
        ),
    ];
    for (cam, focus) in cams {
        let forward = (cam.look_at - cam.position).normalize();
        let pinhole = Camera {
            aperture_radius: 0.0,
            ..cam
        };
        for film in [
            Vec2::new(16.0, 12.0),
            Vec2::new(0.0, 0.0),
            Vec2::new(31.3, 2.7),
            Vec2::new(5.5, 23.9),
        ] {
            // The pinhole ray through this film point meets the focus plane at `target`.
            let pr = pinhole.generate_ray(film, w, h, Vec2::ZERO);
            let target = pr.origin + pr.dir * (focus / pr.dir.dot(forward));
            let mut origins = Vec::new();
            for i in 0..7 {
                for j in 0..7 {
                    let lens = Vec2::new((i as f32 + 0.5) / 7.0, (j as f32 + 0.5) / 7.0);
                    let r = cam.generate_ray(film, w, h, lens);
                    assert!((r.dir.length() - 1.0).abs() < 1e-5);
                    let off = r.origin - cam.position;
                    assert!(
                        off.length() <= cam.aperture_radius * (1.0 + 1e-5),
                        "origin {} off the lens (|off| = {})",
                        r.origin,
                        off.length()
                    );
                    assert!(off.dot(forward).abs() < 1e-5, "origin not in the lens plane");
                    // Where this ray crosses the focus plane (distance `focus` along forward).
                    let t = (focus - off.dot(forward)) / r.dir.dot(forward);
                    let p = r.origin + r.dir * t;
                    assert!(
                        close(p, target, 1e-4 * focus),
                        "film {film} lens {lens}: focus point {p} vs {target}"
                    );
                    origins.push(r.origin);
                }
            }
            // The lens really is sampled: the origins spread over most of the aperture.
            let spread = origins
                .iter()
                .map(|o| (*o - cam.position).length())
                .fold(0.0f32, f32::max);
            assert!(spread > 0.7 * cam.aperture_radius, "lens samples spread only {spread}");
        }
    }
}

// ---------------------------------------------------------------------------
// Robust offsets.

/// Points on the faces of the box: uniform ones, and ones within a hair of an edge or corner.
fn face_points(faces: &[([Vec3; 4], Vec3)], per_face: usize, rng: &mut Rng) -> Vec<(Vec3, Vec3)> {
    let mut pts = Vec::new();
    for (q, n) in faces {
        let (o, e1, e2) = (q[0], q[1] - q[0], q[3] - q[0]);
        for k in 0..per_face {
            let mut u = rng.next_f32();
            let mut v = rng.next_f32();
            // A third of the points hug an edge (and some a corner): 1e-6 .. 1e-3 of the side.
            let hair = |r: f32| 10f32.powf(-6.0 + 3.0 * r);
            match k % 6 {
                0 => u = hair(u),
                1 => v = 1.0 - hair(v),
                2 => {
                    u = hair(u);
                    v = 1.0 - hair(v);
                }
                _ => {}
            }
            pts.push((o + e1 * u + e2 * v, *n));
        }
    }
    pts
}

#[test]
fn points_on_closed_box_walls_see_each_other_at_unit_and_mm_scale() {
    for (lo, hi) in [(0.0f32, 1.0f32), (0.0, 1000.0), (-500.0, 500.0), (1000.0, 2000.0)] {
        let faces = box_faces(lo, hi);
        let mut mesh = TriangleMesh::default();
        let centre = Vec3::splat(0.5 * (lo + hi));
        for (q, n) in &faces {
            push_quad(&mut mesh, *q, *n, 0);
            assert!(n.dot(centre - q[0]) > 0.0, "face normal must point inwards");
        }
        let scene = scene_of(mesh);
        let accel = Accel::build(&scene).unwrap();
        let mut rng = Rng::new(11, 0, (hi - lo) as u64);
        let pts = face_points(&faces, 60, &mut rng);
        let mut segs = Vec::new();
        let mut blocked = 0usize;
        let mut first = None;
        for (i, &(p, np)) in pts.iter().enumerate() {
            for (j, &(q, nq)) in pts.iter().enumerate() {
                if i == j {
                    continue;
                }
                // An oriented light at q (a VPL or area-light sample lying on the wall).
                let light = Light::oriented(q, nq, Vec3::ONE, true);
                let seg = shadow_segment(p, np, &light, LightKind::Oriented);
                // Both end points are moved into the box, not through its walls.
                let inside = |x: Vec3| x.cmpgt(Vec3::splat(lo)).all() && x.cmplt(Vec3::splat(hi)).all();
                assert!(inside(seg.origin), "origin {} of {p} left the box", seg.origin);
                assert!(
                    inside(offset_ray_origin(q, nq)),
                    "offset light position {q} left the box"
                );
                if accel.occluded_segment(&seg) {
                    blocked += 1;
                    first.get_or_insert((p, q));
                }
                segs.push(seg);
            }
        }
        assert_eq!(
            blocked,
            0,
            "box [{lo}, {hi}]: {blocked} of {} segments self-shadowed, e.g. {:?}",
            segs.len(),
            first
        );
        // The stream API agrees.
        let mut out = Vec::new();
        accel.occluded_batch(&segs, false, &mut out);
        assert_eq!(out.len(), segs.len());
        assert!(
            out.iter().all(|&b| !b),
            "batch query found occlusion in box [{lo}, {hi}]"
        );
        // Positive control: the same segments made into unbounded rays hit a wall
        // (the box is closed, so "unoccluded" above was earned). Not all of them:
        // a ray through a corner of the box can slip between its triangles (see
        // `closed_box_is_watertight_for_rays_through_corners`).
        let far: Vec<Segment> = segs
            .iter()
            .map(|s| Segment {
                tfar: f32::INFINITY,
                ..*s
            })
            .collect();
        accel.occluded_batch(&far, false, &mut out);
        let hits = out.iter().filter(|&&b| b).count();
        assert!(
            hits as f64 >= 0.9999 * far.len() as f64,
            "only {hits} of {} rays hit the box",
            far.len()
        );
    }
}

/// The L-shaped corner: floor `y = 0` (facing +y) and wall `x = 0` (facing +x)
/// meeting along the z axis; outside the room, behind the wall, a third quad
/// `x = -0.5` facing the wall (+x), and below the floor a fourth, `y = -0.5`
/// facing up, which carry the oriented lights.
fn corner_scene(s: f32) -> Scene {
    let mut mesh = TriangleMesh::default();
    let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z) * s;
    push_quad(
        &mut mesh,
        [v(0., 0., 0.), v(1., 0., 0.), v(1., 0., 1.), v(0., 0., 1.)],
        Vec3::Y,
        0,
    );
    push_quad(
        &mut mesh,
        [v(0., 0., 0.), v(0., 1., 0.), v(0., 1., 1.), v(0., 0., 1.)],
        Vec3::X,
        0,
    );
    push_quad(
        &mut mesh,
        [v(-0.5, -0.5, 0.), v(-0.5, 1., 0.), v(-0.5, 1., 1.), v(-0.5, -0.5, 1.)],
        Vec3::X,
        0,
    );
    push_quad(
        &mut mesh,
        [v(-0.5, -0.5, 0.), v(1., -0.5, 0.), v(1., -0.5, 1.), v(-0.5, -0.5, 1.)],
        Vec3::Y,
        0,
    );
    scene_of(mesh)
}

#[test]
fn no_light_leaks_through_an_l_shaped_corner() {
    for s in [1.0f32, 1000.0] {
        let scene = corner_scene(s);
        let accel = Accel::build(&scene).unwrap();
        let mut checked = 0;
        // Points on the floor, a hair's breadth from the edge; a light behind the wall
        // (on the outside quad), low down, so the segment to it crosses the wall's plane
        // within a hair of the edge.
        for eps in [1e-7f32, 1e-6, 1e-5, 1e-4, 1e-3] {
            for (k, z) in [0.13f32, 0.5, 0.91].into_iter().enumerate() {
                for ly in [1e-4f32, 0.01, 0.2, 0.8] {
                    let p = Vec3::new(eps, 0.0, z) * s;
                    let lpos = Vec3::new(-0.5, ly, 0.5 + 0.1 * k as f32) * s;
                    let light = Light::oriented(lpos, Vec3::X, Vec3::ONE, false);
                    let seg = shadow_segment(p, Vec3::Y, &light, LightKind::Oriented);
                    assert!(
                        seg.origin.x > 0.0 && seg.origin.y > 0.0,
                        "origin {} of floor point {p} was pushed out of the room",
                        seg.origin
                    );
                    assert!(
                        accel.occluded_segment(&seg),
                        "s={s}: floor point {p} sees light {lpos} through the edge"
                    );
                    // Control: had the origin been pushed through the wall (x < 0) the light would be seen.
                    let pushed = Vec3::new(-1e-3 * s, seg.origin.y, seg.origin.z);
                    let leak = Segment::between(pushed, offset_ray_origin(lpos, Vec3::X));
                    assert!(
                        !accel.occluded_segment(&leak),
                        "control segment {pushed} -> {lpos} blocked"
                    );
                    // Mirror image: a point on the wall next to the edge, a light below the floor
                    // (on the front side of the wall's plane, so the offset goes into the room).
                    let pw = Vec3::new(0.0, eps, z) * s;
                    let below = Vec3::new(ly, -0.5, 0.5 + 0.1 * k as f32) * s;
                    let lb = Light::oriented(below, Vec3::Y, Vec3::ONE, false);
                    let sw = shadow_segment(pw, Vec3::X, &lb, LightKind::Oriented);
                    assert!(
                        sw.origin.x > 0.0 && sw.origin.y > 0.0,
                        "wall origin {} left the room",
                        sw.origin
                    );
                    assert!(
                        accel.occluded_segment(&sw),
                        "s={s}: wall point {pw} sees {below} through the edge"
                    );
                    let pushed = Vec3::new(sw.origin.x, -1e-3 * s, sw.origin.z);
                    let leak = Segment::between(pushed, offset_ray_origin(below, Vec3::Y));
                    assert!(
                        !accel.occluded_segment(&leak),
                        "control segment {pushed} -> {below} blocked"
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 60);
    }
}

/// Every ray from inside a closed box hits it: single rays, and both ray streams.
///
/// Regression: before `Accel::build` set `RTCSceneFlags::ROBUST`, 1–7 of the
/// 129,240 rays per box that leave within ~1e-5 of a corner got through
/// (box [0, 1]: a ray through the corner (0, 0, 1) escaped the coherent
/// stream; box [-500, 500]: a single ray escaped `rtcOccluded1`), because
/// Embree's default triangle test is not watertight at shared edges and vertices.
#[test]
fn closed_box_is_watertight_for_rays_through_corners() {
    let mut report = Vec::new();
    for (lo, hi) in [(0.0f32, 1.0f32), (0.0, 1000.0), (-500.0, 500.0), (1000.0, 2000.0)] {
        let faces = box_faces(lo, hi);
        let mut mesh = TriangleMesh::default();
        for (q, n) in &faces {
            push_quad(&mut mesh, *q, *n, 0);
        }
        let scene = scene_of(mesh);
        let accel = Accel::build(&scene).unwrap();
        let mut rng = Rng::new(11, 0, (hi - lo) as u64);
        let pts = face_points(&faces, 60, &mut rng);
        let mut rays = Vec::new();
        for (i, &(p, np)) in pts.iter().enumerate() {
            for (j, &(q, nq)) in pts.iter().enumerate() {
                if i != j {
                    let seg = shadow_segment(p, np, &Light::oriented(q, nq, Vec3::ONE, true), LightKind::Oriented);
                    rays.push(Segment {
                        tfar: f32::INFINITY,
                        ..seg
                    });
                }
            }
        }
        let single = rays.iter().filter(|r| !accel.occluded_segment(r)).count();
        let mut out = Vec::new();
        accel.occluded_batch(&rays, false, &mut out);
        let incoherent = out.iter().filter(|&&b| !b).count();
        accel.occluded_batch(&rays, true, &mut out);
        let coherent = out.iter().filter(|&&b| !b).count();
        let example = rays.iter().zip(&out).find(|(_, &b)| !b).map(|(s, _)| *s);
        if single + incoherent + coherent > 0 {
            report.push(format!(
                "box [{lo}, {hi}]: of {} rays {single} escape single, {incoherent} the incoherent stream, \
                 {coherent} the coherent stream (e.g. {example:?})",
                rays.len()
            ));
        }
    }
    assert!(report.is_empty(), "{}", report.join("\n"));
}

/// `Accel::occluded_by_content` asks the filled sockets' opaque content
/// alone: over random segments through the Cornell box with sockets, with
/// the whole scene built at once and as instances (`AccelParts`), it is
/// true exactly when the content blocks the segment (the segment blocked
/// in the filled scene but not in the empty one, or blocked by the content
/// alone), for no segment with the sockets empty, and for a scene without
/// sockets it is plain occlusion.
#[test]
fn occluded_by_content_sees_the_socket_content_alone() {
    use lightcuts::accel::{AccelParams, AccelParts};
    let base = cornell::cornell_box_with_sockets();
    let empty = base.with_variants(&[]).unwrap();
    let choice = [("short", "lamp"), ("tall", "block")].map(|(a, b)| (a.to_string(), b.to_string()));
    let filled = base.with_variants(&choice).unwrap();
    let static_accel = Accel::build(&empty).unwrap();
    let whole = Accel::build(&filled).unwrap();
    let mut parts = AccelParts::new(&filled, &AccelParams::default()).unwrap();
    let instanced = parts.accel(&filled).unwrap();
    let empty_instanced = parts.accel(&empty).unwrap();
    let plain = Accel::build(&cornell::cornell_box()).unwrap();
    let b = filled.mesh.bounds();
    let mut rng = Rng::new(7, 0, 0);
    let mut point = || {
        let u = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        b.min + (b.max - b.min) * u
    };
    let (mut by_content, mut by_static) = (0, 0);
    for _ in 0..20_000 {
        let (a, c) = (point(), point());
        let d = (c - a).length();
        if d < 1e-3 {
            continue;
        }
        let seg = Segment {
            origin: a,
            dir: (c - a) / d,
            tfar: d,
        };
        let in_static = static_accel.occluded_segment(&seg);
        let in_filled = whole.occluded_segment(&seg);
        let content = whole.occluded_by_content(&seg);
        assert_eq!(content, instanced.occluded_by_content(&seg), "{seg:?}");
        assert!(!empty_instanced.occluded_by_content(&seg), "{seg:?}");
        assert_eq!(plain.occluded_by_content(&seg), plain.occluded_segment(&seg), "{seg:?}");
        // Content blocks no segment the filled scene lets through...
        assert!(!content || in_filled, "{seg:?}");
        // ... and every segment the filled scene blocks but the static one does not.
        if in_filled && !in_static {
            assert!(content, "{seg:?}");
        }
        by_content += usize::from(content);
        by_static += usize::from(in_static && !content);
    }
    assert!(by_content > 500 && by_static > 20, "{by_content} {by_static}");
}
