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

use super::{Camera, Film, Material, MaterialId, Scene, TriangleMesh};
use crate::math::Vec3;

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
    let room_centre = Vec3::new(278.0, 274.4, 279.6);
    let mut mesh = TriangleMesh::default();
    for (_name, mat, facing, quads) in parts() {
        let pts: Vec<Vec3> = quads.iter().flatten().map(|&p| Vec3::from(p)).collect();
        let part_centre = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
        for q in &quads {
            let q = q.map(Vec3::from);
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
    mesh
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
}
