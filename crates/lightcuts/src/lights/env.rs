//! The environment light becomes directional lights (algorithms.md §1; Walter
//! et al. 2005 §4: "environment maps … importance-sampled into directional
//! lights"): [`environment_lights`] partitions the map into `count` regions and
//! gives each light one region's power at its mean direction
//! ([`Environment::sample_directions`](crate::scene::Environment::sample_directions)
//! documents the construction). A light's intensity is the irradiance (W/m²)
//! on a surface facing it, so `G = 1` in `M·G·V·I`, as for the sun.

use super::Light;
use crate::scene::Scene;

/// Directional lights standing in for `scene.environment`: `count` of them
/// (none without an environment, or when it is black), together carrying the
/// environment's `∫ L dω`. Deterministic for `seed`.
pub fn environment_lights(scene: &Scene, count: u32, seed: u64) -> Vec<Light> {
    let Some(env) = &scene.environment else {
        return Vec::new();
    };
    env.sample_directions(&scene.textures, count, seed)
        .into_iter()
        .map(|(towards_light, irradiance)| Light::directional(towards_light, irradiance))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;
    use crate::scene::{cornell, EnvMapping, Environment, Texture, TextureId};
    use glam::Mat3;

    #[test]
    fn environment_becomes_directional_lights_carrying_its_power() {
        let mut scene = cornell::cornell_box();
        assert!(environment_lights(&scene, 100, 1).is_empty());

        // A sky that is bright above the horizon (map +z, world +y) and dark below.
        let (w, h) = (32u32, 16u32);
        scene.textures.push(Texture {
            path: "sky".into(),
            width: w,
            height: h,
            texels: (0..w * h)
                .map(|i| if i / w < h / 2 { Vec3::new(0.5, 0.7, 1.0) } else { Vec3::ZERO })
                .collect(),
        });
        let env = Environment {
            texture: Some(TextureId(scene.textures.len() as u32 - 1)),
            mapping: EnvMapping::Equirectangular,
            env_from_world: Mat3::from_rotation_x(std::f32::consts::FRAC_PI_2), // world +y → map +z
            scale: Vec3::splat(3.0),
        };
        scene.environment = Some(env.clone());
        let lights = environment_lights(&scene, 200, 9);
        assert_eq!(lights.len(), 200);
        assert_eq!(lights, environment_lights(&scene, 200, 9));
        let mut sum = Vec3::ZERO;
        for l in &lights {
            assert!((l.position.length() - 1.0).abs() < 1e-5);
            assert!(l.position.y > 0.0, "a light below the horizon: {}", l.position);
            assert!(!l.is_vpl && l.intensity.min_element() > 0.0);
            sum += l.intensity;
        }
        // The upper hemisphere of radiance 3·(0.5, 0.7, 1): 2π·L in all.
        let expect = Vec3::new(0.5, 0.7, 1.0) * (3.0 * 2.0 * std::f32::consts::PI);
        assert!((sum - expect).abs().max_element() < 1e-3 * expect.max_element(), "{sum} vs {expect}");
        assert!((sum - env.radiance_integral(&scene.textures)).length() < 1e-3);
        // Horizontal ground: irradiance π·L from the upper hemisphere.
        let ground: Vec3 = lights.iter().map(|l| l.intensity * l.position.y.max(0.0)).sum();
        let exact = Vec3::new(0.5, 0.7, 1.0) * (3.0 * std::f32::consts::PI);
        assert!(((ground - exact).abs() / exact).max_element() < 0.01, "{ground} vs {exact}");
    }
}
