//! Fixtures shared by the integration tests (each test binary uses a part).
#![allow(dead_code)]

use lightcuts::accel::Accel;
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightParams, LightSet};
use lightcuts::math::Vec3;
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
