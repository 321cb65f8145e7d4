//! Light tree build time (algorithms.md §2): 1,000,000 random oriented lights
//! and 1,000,000 random omni lights, fixed seeds, on a 2-thread rayon pool.
//!
//! `cargo bench -p lightcuts --bench light_tree_build`

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use lightcuts::light_tree::{LightTree, TreeParams};
use lightcuts::lights::{Light, LightKind};
use lightcuts::math::{sample_uniform_sphere, Rng, Vec2, Vec3};
use std::time::Duration;

const LIGHTS: usize = 1_000_000;
const THREADS: usize = 2;

/// Lights spread over a 100-unit box, a third of them in small clusters (like VPLs on walls).
fn random_lights(n: usize, kind: LightKind, seed: u64) -> Vec<Light> {
    let mut rng = Rng::new(seed, 0, 0);
    let mut u = move || rng.next_f32();
    let centres: Vec<Vec3> = (0..64).map(|_| Vec3::new(u(), u(), u()) * 100.0).collect();
    (0..n)
        .map(|_| {
            let p = if u() < 0.33 {
                centres[((u() * 64.0) as usize).min(63)] + (Vec3::new(u(), u(), u()) - 0.5)
            } else {
                Vec3::new(u(), u(), u()) * 100.0
            };
            let intensity = Vec3::new(u(), u(), u());
            match kind {
                LightKind::Oriented => Light::oriented(p, sample_uniform_sphere(Vec2::new(u(), u())), intensity, true),
                _ => Light::omni(p, intensity),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()
        .expect("thread pool");
    let params = TreeParams::default();
    let mut group = c.benchmark_group("light_tree_build");
    group.sample_size(10).measurement_time(Duration::from_secs(10));
    for (name, kind) in [("oriented_1M", LightKind::Oriented), ("omni_1M", LightKind::Omni)] {
        let lights = random_lights(LIGHTS, kind, 1);
        group.bench_function(name, |b| {
            b.iter(|| pool.install(|| LightTree::build(black_box(&lights), kind, &params)));
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
