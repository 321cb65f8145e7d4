//! What the clamp's compensation costs and how noisy it is, for several
//! settings (`CompensationParams`), on the built-in Cornell box and, when
//! `../shared/scenes` is present, the Country Kitchen. A measurement, not a
//! check of a figure (speed is never asserted): run with
//! `cargo test --release -p lightcuts --test compensation_cost -- --ignored --nocapture`.
//!
//! For each seed the uncompensated MDLC render is made once; a setting's
//! correction at a pixel is its compensated render minus that one (same seed,
//! so the same gather points and cuts). Printed per setting: the render time
//! and shadow rays over the uncompensated ones, the mean correction (% of the
//! image mean: the settings are unbiased estimates of the same term, so they
//! should agree within their noise), and the correction's noise: per-pixel
//! standard deviation over the seeds, RMS over the pixels, % of the image mean.
//! `LC_COMP_CONFIGS="name:samples,depth,error,max_cut,roulette,clamp_direct,stratify[,joint];..."` replaces
//! the built-in list; `LC_COMP_SEEDS` (default 4) and `LC_COMP_SCENES`
//! (`cornell,kitchen`) choose the rest.

mod common;

use lightcuts::accel::{thread_pool, Accel};
use lightcuts::compensation::CompensationParams;
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightParams, LightSet};
use lightcuts::math::luminance;
use lightcuts::render::{render, Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box;
use lightcuts::scene::load::load;
use std::path::PathBuf;

/// User + system CPU seconds of this process so far (`/proc/self/stat`).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap();
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 of stat(5) (utime, stime), counted from the state (field 3).
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    ticks / 100.0
}

fn configs() -> Vec<(String, CompensationParams)> {
    let spec = std::env::var("LC_COMP_CONFIGS").unwrap_or_else(|_| {
        "old:8,2,0.1,100,0;default:8,2,0.1,100,1;cut30:8,2,0.1,30,1;depth1:8,1,0.1,100,1".to_string()
    });
    spec.split(';')
        .filter(|s| !s.is_empty())
        .map(|c| {
            let (name, v) = c.split_once(':').expect("name:values");
            let v: Vec<&str> = v.split(',').collect();
            (
                name.to_string(),
                CompensationParams {
                    enabled: true,
                    samples: v[0].parse().unwrap(),
                    max_depth: v[1].parse().unwrap(),
                    error: v[2].parse().unwrap(),
                    max_cut: v[3].parse().unwrap(),
                    roulette: v[4] == "1",
                    clamp_direct: v.get(5) == Some(&"1"),
                    stratify: v.get(6) == Some(&"1"),
                    joint: v.get(7).is_none_or(|s| *s == "1"),
                },
            )
        })
        .collect()
}

fn lum(o: &RenderOutput) -> Vec<f64> {
    o.image.pixels.iter().map(|&p| luminance(p) as f64).collect()
}

fn measure(name: &str, scene: &lightcuts::scene::Scene, lights: LightParams, width: u32, height: u32) {
    let accel = Accel::build(scene).unwrap();
    let lights = LightSet::generate(scene, &accel, &lights).unwrap();
    let trees = LightTrees::build(&lights, &TreeParams::default());
    let seeds: u64 = std::env::var("LC_COMP_SEEDS").map_or(4, |s| s.parse().unwrap());
    let pool = thread_pool(2).unwrap();
    // CPU time of this process (user + system), not wall time: the machine
    // is shared, and other processes' load does not count here.
    let go = |p: &RenderParams| {
        let t = cpu_seconds();
        let o = pool.install(|| render(scene, &accel, &lights, &trees, p, &|_| {}).unwrap());
        (o, cpu_seconds() - t)
    };
    let base = |seed, c: CompensationParams| RenderParams {
        method: Method::Mdlc,
        width,
        height,
        seed,
        clamp_compensation: c,
        ..RenderParams::default()
    };
    let off_params = CompensationParams {
        enabled: false,
        ..CompensationParams::default()
    };
    go(&base(1, CompensationParams::default())); // warm-up: first-render costs out of the timings
    let mut off = Vec::new();
    let (mut t_off, mut rays_off, mut img_mean) = (0.0, 0u64, 0.0);
    for seed in 1..=seeds {
        let (o, t) = go(&base(seed, off_params));
        t_off += t;
        rays_off += o.stats.shadow_rays;
        let l = lum(&o);
        img_mean += l.iter().sum::<f64>() / l.len() as f64;
        off.push(l);
    }
    img_mean /= seeds as f64;
    println!(
        "{name} {width}x{height}, {seeds} seeds: uncompensated {:.2} CPU s, {:.2} M shadow rays per render",
        t_off / seeds as f64,
        rays_off as f64 / seeds as f64 / 1e6
    );
    for (cname, c) in configs() {
        let (mut t_on, mut rays_on) = (0.0, 0u64);
        let mut corr: Vec<Vec<f64>> = Vec::new();
        for seed in 1..=seeds {
            let (o, t) = go(&base(seed, c));
            t_on += t;
            rays_on += o.stats.shadow_rays;
            corr.push(
                lum(&o)
                    .iter()
                    .zip(&off[seed as usize - 1])
                    .map(|(a, b)| a - b)
                    .collect(),
            );
        }
        let k = seeds as f64;
        let n = corr[0].len();
        let (mut vars, mut mean_corr) = (Vec::with_capacity(n), 0.0);
        for i in 0..n {
            let m = corr.iter().map(|c| c[i]).sum::<f64>() / k;
            mean_corr += m;
            vars.push(corr.iter().map(|c| (c[i] - m).powi(2)).sum::<f64>() / (k - 1.0));
        }
        let var_sum: f64 = vars.iter().sum();
        // The same without the 0.1% noisiest pixels (the heavy tail: speckles).
        vars.sort_by(f64::total_cmp);
        let kept = n - n / 1000;
        let trimmed = (vars[..kept].iter().sum::<f64>() / kept as f64).sqrt() / img_mean;
        println!(
            "{name} {cname:>10} (samples {}, depth {}, eps {}, max_cut {}, roulette {}, clamp direct {}, stratify {}): CPU time x{:.3}, rays x{:.3}, correction {:.3}%, noise {:.3}% ({:.3}% without the noisiest 0.1%)",
            c.samples,
            c.max_depth,
            c.error,
            c.max_cut,
            c.roulette,
            c.clamp_direct,
            c.stratify,
            t_on / t_off,
            rays_on as f64 / rays_off as f64,
            100.0 * mean_corr / n as f64 / img_mean,
            100.0 * (var_sum / n as f64).sqrt() / img_mean,
            100.0 * trimmed
        );
    }
}

#[test]
#[ignore]
fn compensation_cost_and_noise() {
    let scenes = std::env::var("LC_COMP_SCENES").unwrap_or_else(|_| "cornell,kitchen".to_string());
    if scenes.contains("cornell") {
        let lights = LightParams {
            indirect: 20_000,
            ..LightParams::default()
        };
        measure("cornell", &cornell_box(), lights, 64, 64);
    }
    if scenes.contains("kitchen") {
        let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        let file = root.join("../shared/scenes/country-kitchen/pbrt/scene-v4.pbrt");
        if !file.is_file() {
            println!("kitchen skipped: {} is absent (needs ../shared/scenes)", file.display());
            return;
        }
        let scene = load(&file).unwrap();
        measure("kitchen", &scene, LightParams::default(), 128, 72);
    }
}
