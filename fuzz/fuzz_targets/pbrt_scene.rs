#![no_main]
use lightcuts::scene::load::fuzzing::Target;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = std::path::Path::new("/dev/shm").join(format!("lightcuts-fuzz-pbrt_scene-{}", std::process::id()));
    Target::PbrtScene.run(&dir, data);
});
