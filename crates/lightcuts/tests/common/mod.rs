//! Fixtures shared by the integration tests (each test binary uses a part).
#![allow(dead_code)]

use lightcuts::accel::Accel;
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightParams, LightSet};
use lightcuts::math::{luminance, Vec3};
use lightcuts::render::{render, RenderOutput, RenderParams};
use lightcuts::scene::{MaterialId, Scene, TriangleMesh};

/// A scene with its BVH, lights (default light parameters but `indirect`) and trees.
pub struct Setup {
    pub scene: Scene,
    pub accel: Accel,
    pub lights: LightSet,
    pub trees: LightTrees,
}

pub fn setup(scene: Scene, indirect: u32) -> Setup {
    let accel = Accel::build(&scene).unwrap();
    let params = LightParams {
        indirect,
        ..LightParams::default()
    };
    let lights = LightSet::generate(&scene, &accel, &params).unwrap();
    let trees = LightTrees::build(&lights, &TreeParams::default());
    Setup {
        scene,
        accel,
        lights,
        trees,
    }
}

pub fn run(s: &Setup, p: &RenderParams) -> RenderOutput {
    render(&s.scene, &s.accel, &s.lights, &s.trees, p, &|_| {}).unwrap()
}

/// Append the quad `q` as two triangles whose CCW normals point along `facing`.
pub fn push_quad(mesh: &mut TriangleMesh, q: [Vec3; 4], facing: Vec3, mat: u32) {
    mesh.push_quad_facing(q, facing, MaterialId(mat));
}

/// Append the floor `y = 0`, `x, z ∈ [-half, half]`, facing +y, of material `mat`.
pub fn push_floor(mesh: &mut TriangleMesh, half: f32, mat: u32) {
    let (v, h) = (Vec3::new, half);
    push_quad(
        mesh,
        [v(-h, 0., -h), v(h, 0., -h), v(h, 0., h), v(-h, 0., h)],
        Vec3::Y,
        mat,
    );
}

/// Mean and 99th percentile of the relative luminance error of `test` against
/// `reference` over the pixels brighter than 1% of the reference's mean, and
/// how many pixels that is.
pub fn relative_error(test: &RenderOutput, reference: &RenderOutput) -> (f64, f64, usize) {
    let lum: Vec<f64> = reference.image.pixels.iter().map(|&p| luminance(p) as f64).collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let mut errs: Vec<f64> = test
        .image
        .pixels
        .iter()
        .zip(&lum)
        .filter(|(_, &r)| r > 0.01 * mean)
        .map(|(&t, &r)| (luminance(t) as f64 - r).abs() / r)
        .collect();
    errs.sort_by(f64::total_cmp);
    let m = errs.iter().sum::<f64>() / errs.len() as f64;
    let p99 = errs[((errs.len() as f64 * 0.99) as usize).min(errs.len() - 1)];
    (m, p99, errs.len())
}
