//! The built-in classic Cornell box, built in code: the Cornell Program of
//! Computer Graphics' measured "Cornell Box Data" (millimetres, +y up), exactly
//! as `shared/scenes/cornell-box/make_cornell_box.py` writes it to OBJ.
//!
//! Every quad of the data is split into the two triangles `(q0, q1, q2)` and
//! `(q0, q2, q3)`; each triangle is re-ordered where needed so that its
//! counter-clockwise winding (seen from the side the normal points to) gives
//! a normal into the room: walls towards the room's centre, block faces away
//! from their block's centre, the light straight down. The light quad is
//! lowered from the data's y = 548.8 to 548.7 so it does not z-fight with the
//! ceiling; it emits one-sided, downwards, with radiance (17, 12, 4).
//!
//! Each triangle has its own three vertices, with the flat face normal as the
//! per-vertex normal (as the OBJ file has them), so the built-in box and
//! `scenes/cornell-box.toml` load to the same data.
//!
//! ```
//! let scene = lightcuts::scene::cornell::cornell_box();
//! assert_eq!(scene.mesh.len(), 32);
//! ```

use super::{Camera, Film, Material, MaterialId, Scene, Socket, TriangleMesh, Variant};
use crate::math::{Aabb, Vec3};

/// Scene name of the built-in box, used in messages.
pub const NAME: &str = "<built-in cornell box>";

/// y of the (lowered) light quad, mm.
pub const LIGHT_Y: f32 = 548.7;

/// Emitted radiance of the light, W·sr⁻¹·m⁻² per linear RGB channel.
pub const LIGHT_RADIANCE: Vec3 = Vec3::new(17.0, 12.0, 4.0);

/// How a part's triangle normals must point.
#[derive(Clone, Copy)]
enum Facing {
    /// Towards the room's centre.
    Wall,
    /// Away from the part's own centroid.
    Block,
    /// Straight down (-y).
    Down,
}

type Quad = [[f32; 3]; 4];

/// The parts of the box: name, material index (white 0, red 1, green 2, light 3), facing, quads.
fn parts() -> Vec<(&'static str, u32, Facing, Vec<Quad>)> {
    use Facing::*;
    let ly = LIGHT_Y;
    vec![
        (
            "floor",
            0,
            Wall,
            vec![[
                [552.8, 0.0, 0.0],
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 559.2],
                [549.6, 0.0, 559.2],
            ]],
        ),
        (
            "ceiling",
            0,
            Wall,
            vec![[
                [556.0, 548.8, 0.0],
                [556.0, 548.8, 559.2],
                [0.0, 548.8, 559.2],
                [0.0, 548.8, 0.0],
            ]],
        ),
        (
            "back_wall",
            0,
            Wall,
            vec![[
                [549.6, 0.0, 559.2],
                [0.0, 0.0, 559.2],
                [0.0, 548.8, 559.2],
                [556.0, 548.8, 559.2],
            ]],
        ),
        (
            "right_wall_green",
            2,
            Wall,
            vec![[
                [0.0, 0.0, 559.2],
                [0.0, 0.0, 0.0],
                [0.0, 548.8, 0.0],
                [0.0, 548.8, 559.2],
            ]],
        ),
        (
            "left_wall_red",
            1,
            Wall,
            vec![[
                [552.8, 0.0, 0.0],
                [549.6, 0.0, 559.2],
                [556.0, 548.8, 559.2],
                [556.0, 548.8, 0.0],
            ]],
        ),
        (
            "short_block",
            0,
            Block,
            vec![
                [
                    [130.0, 165.0, 65.0],
                    [82.0, 165.0, 225.0],
                    [240.0, 165.0, 272.0],
                    [290.0, 165.0, 114.0],
                ],
                [
                    [290.0, 0.0, 114.0],
                    [290.0, 165.0, 114.0],
                    [240.0, 165.0, 272.0],
                    [240.0, 0.0, 272.0],
                ],
                [
                    [130.0, 0.0, 65.0],
                    [130.0, 165.0, 65.0],
                    [290.0, 165.0, 114.0],
                    [290.0, 0.0, 114.0],
                ],
                [
                    [82.0, 0.0, 225.0],
                    [82.0, 165.0, 225.0],
                    [130.0, 165.0, 65.0],
                    [130.0, 0.0, 65.0],
                ],
                [
                    [240.0, 0.0, 272.0],
                    [240.0, 165.0, 272.0],
                    [82.0, 165.0, 225.0],
                    [82.0, 0.0, 225.0],
                ],
            ],
        ),
        (
            "tall_block",
            0,
            Block,
            vec![
                [
                    [423.0, 330.0, 247.0],
                    [265.0, 330.0, 296.0],
                    [314.0, 330.0, 456.0],
                    [472.0, 330.0, 406.0],
                ],
                [
                    [423.0, 0.0, 247.0],
                    [423.0, 330.0, 247.0],
                    [472.0, 330.0, 406.0],
                    [472.0, 0.0, 406.0],
                ],
                [
                    [472.0, 0.0, 406.0],
                    [472.0, 330.0, 406.0],
                    [314.0, 330.0, 456.0],
                    [314.0, 0.0, 456.0],
                ],
                [
                    [314.0, 0.0, 456.0],
                    [314.0, 330.0, 456.0],
                    [265.0, 330.0, 296.0],
                    [265.0, 0.0, 296.0],
                ],
                [
                    [265.0, 0.0, 296.0],
                    [265.0, 330.0, 296.0],
                    [423.0, 330.0, 247.0],
                    [423.0, 0.0, 247.0],
                ],
            ],
        ),
        (
            "light",
            3,
            Down,
            vec![[
                [343.0, ly, 227.0],
                [343.0, ly, 332.0],
                [213.0, ly, 332.0],
                [213.0, ly, 227.0],
            ]],
        ),
    ]
}

/// The four materials, in the order of the MTL file: white, red, green, light.
pub fn materials() -> Vec<Material> {
    let diffuse = |name: &str, kd: Vec3| Material {
        name: name.into(),
        diffuse: kd,
        ..Material::default()
    };
    vec![
        diffuse("white", Vec3::new(0.725, 0.71, 0.68)),
        diffuse("red", Vec3::new(0.63, 0.065, 0.05)),
        diffuse("green", Vec3::new(0.14, 0.45, 0.091)),
        Material {
            name: "light".into(),
            diffuse: Vec3::ZERO,
            emission: LIGHT_RADIANCE,
            ..Material::default()
        },
    ]
}

/// The camera of the data: at (278, 273, -800) looking along +z, +y up, a
/// 35 mm lens on 25 mm film (vertical field of view 2·atan(12.5/35) ≈ 39.3076°).
pub fn camera() -> Camera {
    let fov_y_deg = (2.0 * (12.5f64 / 35.0).atan()).to_degrees() as f32;
    Camera {
        position: Vec3::new(278.0, 273.0, -800.0),
        look_at: Vec3::new(278.0, 273.0, 0.0),
        up: Vec3::Y,
        fov_y_deg,
        fov_axis: crate::scene::FovAxis::Vertical,
        mirror_x: false,
        aperture_radius: 0.0,
        focus_distance: None,
    }
}

/// The 32 triangles of the box, each with its own three vertices and flat normals.
pub fn mesh() -> TriangleMesh {
    let mut mesh = TriangleMesh::default();
    push_parts(&mut mesh, |_| true, Vec3::ZERO);
    mesh
}

/// Append the triangles of the parts whose name passes `keep`, moved by
/// `shift`, with the parts' own material indices (white 0, red 1, green 2, light 3).
fn push_parts(mesh: &mut TriangleMesh, keep: impl Fn(&str) -> bool, shift: Vec3) {
    let room_centre = Vec3::new(278.0, 274.4, 279.6);
    for (name, mat, facing, quads) in parts() {
        if !keep(name) {
            continue;
        }
        let pts: Vec<Vec3> = quads.iter().flatten().map(|&p| Vec3::from(p) + shift).collect();
        let part_centre = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
        for q in &quads {
            let q = q.map(|p| Vec3::from(p) + shift);
            for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                // Make the CCW normal point the way this part must face.
                let c = (tri[0] + tri[1] + tri[2]) / 3.0;
                let want = match facing {
                    Facing::Wall => room_centre - c,
                    Facing::Block => c - part_centre,
                    Facing::Down => -Vec3::Y,
                };
                mesh.push_triangle_facing(tri, want, MaterialId(mat));
            }
        }
    }
}

/// The built-in Cornell box: 32 triangles, materials white/red/green/light,
/// the data's camera, a 512 × 512 film.
pub fn cornell_box() -> Scene {
    Scene::new(
        NAME,
        camera(),
        Film {
            width: 512,
            height: 512,
        },
        mesh(),
        materials(),
        Vec::new(),
    )
}

/// Scene name of the built-in box with sockets, used in messages.
pub const SOCKETS_NAME: &str = "<built-in cornell box with sockets>";

/// Area of the light quad, mm² (130 × 105).
pub const LIGHT_AREA: f32 = 130.0 * 105.0;

/// How far the short block of [`cornell_box_with_sockets`] is moved from its
/// place in the data, mm: the axis-aligned bounds of the two classic blocks
/// overlap (x 265–290, z 247–272, y 0–165), so no two disjoint boxes can hold
/// them where the data puts them; 30 mm towards the green wall (−x) separates them.
pub const SHORT_BLOCK_SHIFT: Vec3 = Vec3::new(-30.0, 0.0, 0.0);

/// Box of socket `short` of [`cornell_box_with_sockets`], mm: around the
/// moved short block (x 52–260, z 65–272, y 0–165), from the floor up to 200.
pub const SHORT_SOCKET: Aabb = Aabb {
    min: Vec3::new(42.0, 0.0, 55.0),
    max: Vec3::new(262.5, 200.0, 282.0),
};

/// Box of socket `tall` of [`cornell_box_with_sockets`], mm: around the tall
/// block (x 265–472, z 247–456, y 0–330), from the floor up to 350. It touches
/// [`SHORT_SOCKET`] at x = 262.5 without overlapping it.
pub const TALL_SOCKET: Aabb = Aabb {
    min: Vec3::new(262.5, 0.0, 237.0),
    max: Vec3::new(482.0, 350.0, 466.0),
};

/// Edge of the lamp cube of socket `short`, mm.
pub const LAMP_SIZE: f32 = 80.0;

/// Append the cuboid `[lo, hi]` as axis-aligned quads facing outwards; the
/// faces at `y = lo.y` and `y = hi.y` only where `bottom` / `top` say so.
fn push_cuboid(mesh: &mut TriangleMesh, lo: Vec3, hi: Vec3, material: MaterialId, bottom: bool, top: bool) {
    for a in 0..3 {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        for (side, sign) in [(lo, -1.0f32), (hi, 1.0)] {
            if a == 1 && ((sign < 0.0 && !bottom) || (sign > 0.0 && !top)) {
                continue;
            }
            let corner = |u: f32, v: f32| {
                let mut p = Vec3::ZERO;
                p[a] = side[a];
                p[b] = u;
                p[c] = v;
                p
            };
            let q = [
                corner(lo[b], lo[c]),
                corner(hi[b], lo[c]),
                corner(hi[b], hi[c]),
                corner(lo[b], hi[c]),
            ];
            let mut facing = Vec3::ZERO;
            facing[a] = sign;
            mesh.push_quad_facing(q, facing, material);
        }
    }
}

/// A white board: a 10 mm thick plate whose top is at `height`, 5 mm inside
/// the footprint of `bounds`, on four 10 × 10 mm legs standing on `bounds.min.y`.
fn board(bounds: &Aabb, height: f32) -> Variant {
    let mut mesh = TriangleMesh::default();
    let white = MaterialId(0);
    let (inset, thick, leg) = (5.0, 10.0, 10.0);
    let lo = Vec3::new(bounds.min.x + inset, height - thick, bounds.min.z + inset);
    let hi = Vec3::new(bounds.max.x - inset, height, bounds.max.z - inset);
    push_cuboid(&mut mesh, lo, hi, white, true, true);
    for (x, z) in [
        (lo.x + inset, lo.z + inset),
        (hi.x - inset - leg, lo.z + inset),
        (lo.x + inset, hi.z - inset - leg),
        (hi.x - inset - leg, hi.z - inset - leg),
    ] {
        push_cuboid(
            &mut mesh,
            Vec3::new(x, bounds.min.y, z),
            Vec3::new(x + leg, lo.y, z + leg),
            white,
            false,
            false,
        );
    }
    Variant {
        name: "board".into(),
        mesh,
        materials: vec![materials()[0].clone()],
        ..Variant::default()
    }
}

/// The classic block `part` (`"short_block"` or `"tall_block"`) moved by `shift`, white.
fn block(part: &str, shift: Vec3) -> Variant {
    let mut mesh = TriangleMesh::default();
    push_parts(&mut mesh, |n| n == part, shift);
    Variant {
        name: "block".into(),
        mesh,
        materials: vec![materials()[0].clone()],
        ..Variant::default()
    }
}

/// The built-in Cornell box as a semi-dynamic scene (the paper's §3 Cornell
/// test, two sockets under the light), as the TOML loader would build it.
///
/// Static part: the room without its blocks (walls, floor, ceiling, light;
/// 12 triangles, the four [`materials`]), the data's camera, a 512 × 512 film.
/// Two sockets, each with variant 0 the empty one:
/// - `short` ([`SHORT_SOCKET`]): `block`, the classic short block moved by
///   [`SHORT_BLOCK_SHIFT`] (−30 mm in x, so that the two boxes can be
///   disjoint); `lamp`, an [`LAMP_SIZE`] mm cube on the floor in the middle of
///   the box, diffuse 0.5, whose five visible faces emit together a quarter of
///   the ceiling light's power (radiance [`LIGHT_RADIANCE`] × [`LIGHT_AREA`] /
///   (4 · 5 · size²)); `board`, a white 10 mm plate with its top at 150 mm,
///   5 mm inside the box's footprint, on four 10 mm legs.
/// - `tall` ([`TALL_SOCKET`]): `block`, the classic tall block (where the data
///   puts it); `board`, as above with its top at 300 mm.
///
/// Variant materials are the variant's own (white of [`materials`], or the
/// lamp's). With both `block`s chosen, [`Scene::with_variants`] gives the
/// triangles of [`cornell_box`] with the short block moved.
///
/// ```
/// let s = lightcuts::scene::cornell::cornell_box_with_sockets();
/// assert_eq!(s.mesh.len(), 12);
/// let f = s.with_variants(&[("short".into(), "lamp".into()), ("tall".into(), "block".into())]).unwrap();
/// assert_eq!(f.mesh.len(), 12 + 10 + 10);
/// ```
pub fn cornell_box_with_sockets() -> Scene {
    let mut mesh = TriangleMesh::default();
    push_parts(&mut mesh, |n| !n.ends_with("_block"), Vec3::ZERO);
    let mut scene = Scene::new(
        SOCKETS_NAME,
        camera(),
        Film {
            width: 512,
            height: 512,
        },
        mesh,
        materials(),
        Vec::new(),
    );

    let mut short = Socket::new("short", SHORT_SOCKET);
    short.variants.push(block("short_block", SHORT_BLOCK_SHIFT));
    let mut lamp = TriangleMesh::default();
    let (cx, cz) = (
        0.5 * (SHORT_SOCKET.min.x + SHORT_SOCKET.max.x),
        0.5 * (SHORT_SOCKET.min.z + SHORT_SOCKET.max.z),
    );
    let h = 0.5 * LAMP_SIZE;
    push_cuboid(
        &mut lamp,
        Vec3::new(cx - h, 0.0, cz - h),
        Vec3::new(cx + h, LAMP_SIZE, cz + h),
        MaterialId(0),
        false,
        true,
    );
    short.variants.push(Variant {
        name: "lamp".into(),
        mesh: lamp,
        materials: vec![Material {
            name: "lamp".into(),
            diffuse: Vec3::splat(0.5),
            emission: LIGHT_RADIANCE * (LIGHT_AREA / (4.0 * 5.0 * LAMP_SIZE * LAMP_SIZE)),
            ..Material::default()
        }],
        ..Variant::default()
    });
    short.variants.push(board(&SHORT_SOCKET, 150.0));

    let mut tall = Socket::new("tall", TALL_SOCKET);
    tall.variants.push(block("tall_block", Vec3::ZERO));
    tall.variants.push(board(&TALL_SOCKET, 300.0));

    scene.sockets = vec![short, tall];
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_has_32_triangles_and_the_light_is_13650_mm2_facing_down() {
        let s = cornell_box();
        assert_eq!(s.mesh.len(), 32);
        assert_eq!(s.mesh.positions.len(), s.mesh.normals.len());
        assert_eq!(s.mesh.positions.len(), s.mesh.uvs.len());
        assert_eq!(s.mesh.material.len(), 32);
        assert!(s.has_light());
        let light: Vec<usize> = (0..s.mesh.len())
            .filter(|&t| s.mesh.material[t] == MaterialId(3))
            .collect();
        assert_eq!(light.len(), 2);
        let area: f32 = light.iter().map(|&t| s.mesh.area(t)).sum();
        assert!((area - 13650.0).abs() < 0.05, "light area {area}");
        for &t in &light {
            let n = s.mesh.cross(t).normalize();
            assert!((n - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-5, "light normal {n}");
            for p in s.mesh.corners(t) {
                assert_eq!(p.y, LIGHT_Y);
                assert!((213.0..=343.0).contains(&p.x) && (227.0..=332.0).contains(&p.z));
            }
        }
        assert!(s.materials[3].is_emissive() && s.materials[3].diffuse == Vec3::ZERO);
        assert_eq!(s.materials.iter().filter(|m| m.is_emissive()).count(), 1);
        assert!((s.camera.fov_y_deg - 39.3076).abs() < 1e-4);
        assert_eq!(
            s.film,
            Film {
                width: 512,
                height: 512
            }
        );
    }

    #[test]
    fn every_normal_points_into_the_room() {
        let s = cornell_box();
        let centre = Vec3::new(278.0, 274.4, 279.6);
        let (short, tall) = (Vec3::new(186.0, 82.5, 169.0), Vec3::new(368.5, 165.0, 351.25));
        for t in 0..s.mesh.len() {
            let n = s.mesh.cross(t).normalize();
            let [a, b, c] = s.mesh.corners(t);
            let c = (a + b + c) / 3.0;
            // Faces of the blocks point away from their block, all others towards the room's centre.
            let want = if (10..20).contains(&t) {
                c - short
            } else if (20..30).contains(&t) {
                c - tall
            } else {
                centre - c
            };
            assert!(n.dot(want) > 0.0, "triangle {t} normal {n} faces away");
            // Shading normal agrees with the CCW geometric normal.
            let [i, _, _] = s.mesh.indices[t];
            assert!((s.mesh.normals[i as usize] - n).length() < 1e-5);
            // Everything inside the room's bounds.
            assert!(c.x > -1.0 && c.x < 557.0 && c.y > -1.0 && c.y < 549.0 && c.z > -1.0 && c.z < 560.0);
        }
    }

    /// Every triangle of `s` as (corners rotated to start at the smallest, so
    /// the winding is kept; its material).
    fn keyed(s: &Scene) -> Vec<([[u32; 3]; 3], Material)> {
        (0..s.mesh.len())
            .map(|t| {
                let c = s.mesh.corners(t).map(|p| p.to_array().map(f32::to_bits));
                let first = (0..3)
                    .min_by(|&i, &j| c[i].map(f32::from_bits).partial_cmp(&c[j].map(f32::from_bits)).unwrap())
                    .unwrap();
                let key = [c[first], c[(first + 1) % 3], c[(first + 2) % 3]];
                (key, s.materials[s.mesh.material[t].0 as usize].clone())
            })
            .collect()
    }

    fn choice(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs.iter().map(|&(a, b)| (a.to_string(), b.to_string())).collect()
    }

    #[test]
    fn socket_box_static_part_and_variants_follow_the_loader_rules() {
        let s = cornell_box_with_sockets();
        assert_eq!(s.mesh.len(), 32 - 20);
        assert_eq!(s.materials, materials());
        assert!(s.has_light());
        assert_eq!(s.camera, camera());
        assert_eq!(s.sockets.len(), 2);
        let names: Vec<String> = s.sockets.iter().map(|k| k.variant_names()).collect();
        assert_eq!(names, ["empty, block, lamp, board", "empty, block, board"]);
        assert_eq!(
            (s.sockets[0].name.as_str(), s.sockets[1].name.as_str()),
            ("short", "tall")
        );
        assert!(!s.sockets[0].overlaps(&s.sockets[1]) && !s.sockets[1].overlaps(&s.sockets[0]));
        let room = Aabb {
            min: Vec3::ZERO,
            max: Vec3::new(549.6, 548.8, 559.2),
        };
        for k in &s.sockets {
            assert!(k.fill.is_none());
            assert!(k.bounds.min.cmplt(k.bounds.max).all());
            assert!(
                k.bounds.min.cmpge(room.min).all() && k.bounds.max.cmple(room.max).all(),
                "{}",
                k.name
            );
            assert_eq!(k.variants[0].name, crate::scene::socket::EMPTY_VARIANT);
            assert!(k.variants[0].mesh.is_empty() && k.variants[0].materials.is_empty());
            for t in 0..s.mesh.len() {
                assert!(
                    !k.triangle_enters(s.mesh.corners(t)),
                    "static triangle {t} enters `{}`",
                    k.name
                );
            }
            for v in &k.variants {
                let m = &v.mesh;
                assert!(m.positions.iter().all(|&p| k.contains(p)), "`{}` `{}`", k.name, v.name);
                assert_eq!(m.positions.len(), m.normals.len());
                assert_eq!(m.positions.len(), m.uvs.len());
                assert!(m.material.iter().all(|id| (id.0 as usize) < v.materials.len()));
                assert!((0..m.len()).all(|t| m.area(t) > 0.0));
                assert!(v.lights.is_empty() && v.textures.is_empty());
                assert_eq!(v.has_light(), v.name == "lamp", "`{}` `{}`", k.name, v.name);
            }
        }
        // Every combination fills.
        for a in s.sockets[0].variants.iter().map(|v| v.name.as_str()) {
            for b in s.sockets[1].variants.iter().map(|v| v.name.as_str()) {
                let f = s.with_variants(&choice(&[("short", a), ("tall", b)])).unwrap();
                assert_eq!(f.static_triangles(), 12);
                assert!(f.has_light());
            }
        }
    }

    #[test]
    fn both_blocks_give_the_built_in_box() {
        let s = cornell_box_with_sockets();
        let f = s
            .with_variants(&choice(&[("short", "block"), ("tall", "block")]))
            .unwrap();
        let mut want = cornell_box();
        for t in 10..20 {
            for i in want.mesh.indices[t] {
                want.mesh.positions[i as usize] += SHORT_BLOCK_SHIFT;
            }
        }
        assert_eq!(f.mesh.len(), 32);
        let mut got = keyed(&f);
        for (key, m) in keyed(&want) {
            let i = got
                .iter()
                .position(|(k, g)| *k == key && *g == m)
                .unwrap_or_else(|| panic!("no triangle {key:?} of {}", m.name));
            got.swap_remove(i);
        }
        assert!(got.is_empty());
        // Shading normals are the flat ones, as in the built-in box.
        for t in 0..f.mesh.len() {
            let n = f.mesh.cross(t).normalize();
            assert!(f.mesh.indices[t]
                .iter()
                .all(|&i| (f.mesh.normals[i as usize] - n).length() < 1e-5));
        }
        // Static triangles first, then each socket in order.
        assert_eq!(f.socket_triangles(), vec![(0, 12..22), (1, 22..32)]);
    }

    #[test]
    fn lamp_emits_a_quarter_of_the_ceiling_light_and_boards_cover_the_floor() {
        let s = cornell_box_with_sockets();
        let short = &s.sockets[0];
        let lamp = &short.variants[short.variant("lamp").unwrap()];
        assert!(lamp.has_light());
        let power = |m: &TriangleMesh, mats: &[Material]| -> Vec3 {
            (0..m.len())
                .map(|t| mats[m.material[t].0 as usize].emission * m.area(t) * std::f32::consts::PI)
                .sum()
        };
        let ceiling = power(&s.mesh, &s.materials);
        let p = power(&lamp.mesh, &lamp.materials);
        assert!(
            ((p / ceiling) - Vec3::splat(0.25)).abs().max_element() < 1e-4,
            "{p} vs {ceiling}"
        );
        assert_eq!(lamp.materials[0].diffuse, Vec3::splat(0.5));
        let b = lamp.mesh.bounds();
        assert_eq!(b.min.y, 0.0);
        // Faces point away from the cube's centre.
        let centre = (b.min + b.max) * 0.5;
        for t in 0..lamp.mesh.len() {
            let [x, y, z] = lamp.mesh.corners(t);
            assert!(lamp.mesh.cross(t).dot((x + y + z) / 3.0 - centre) > 0.0);
        }
        for (k, height) in [(&s.sockets[0], 150.0), (&s.sockets[1], 300.0)] {
            let v = &k.variants[k.variant("board").unwrap()];
            let b = v.mesh.bounds();
            assert_eq!((b.min.y, b.max.y), (0.0, height));
            let (fb, kb) = (b.max - b.min, k.bounds.max - k.bounds.min);
            assert!(
                fb.x * fb.z > 0.9 * kb.x * kb.z,
                "board of `{}` covers too little",
                k.name
            );
            // The top face is up there, facing up.
            let up: f32 = (0..v.mesh.len())
                .filter(|&t| v.mesh.cross(t).normalize().y > 0.99)
                .map(|t| v.mesh.area(t))
                .sum();
            assert!(up > 0.9 * kb.x * kb.z);
        }
    }
}
