//! Hostile inputs a fuzzer will not think of: each is refused with exit
//! status 2 and one line naming the file and the problem (never a panic,
//! exit 101, or an abort, exit 134), promptly and without a large allocation.

mod common;

use common::Dir;
use std::time::{Duration, Instant};

/// A TOML scene: a camera, a point light and the mesh `mesh`.
fn toml_scene(mesh: &str) -> String {
    format!(
        "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[film]\nwidth = 16\nheight = 12\n\
         [[mesh]]\nfile = \"{mesh}\"\n[[light]]\ntype = \"point\"\nposition = [0, 2, 2]\nintensity = 1\n"
    )
}

const RENDER: [&str; 6] = ["render", "scene.toml", "--indirect", "100", "--quiet", "-o"];

fn render_args(scene: &str) -> Vec<&str> {
    let mut v = RENDER.to_vec();
    v[1] = scene;
    v.push("out.png");
    v
}

#[test]
fn a_ply_claiming_two_billion_vertices_in_a_hundred_bytes() {
    let dir = Dir::new();
    let ply = "ply\nformat binary_little_endian 1.0\nelement vertex 2147483648\nproperty float x\n\
               property float y\nproperty float z\nend_header\n\0\0\0\0";
    assert!(ply.len() <= 128, "{}", ply.len());
    dir.write("big.ply", ply);
    dir.write("scene.toml", toml_scene("big.ply"));
    dir.assert_fails(&render_args("scene.toml"), &["big.ply"]);
    // The same as ASCII.
    dir.write("big.ply", ply.replace("binary_little_endian", "ascii"));
    dir.assert_fails(&render_args("scene.toml"), &["big.ply"]);
}

#[test]
fn a_pbrt_include_cycle() {
    let dir = Dir::new();
    dir.write(
        "a.pbrt",
        "LookAt 0 0 5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" 40\nWorldBegin\nInclude \"b.pbrt\"\n",
    );
    dir.write("b.pbrt", "Include \"c.pbrt\"\n");
    dir.write("c.pbrt", "Include \"a.pbrt\"\n");
    dir.assert_fails(&render_args("a.pbrt"), &["c.pbrt:1", "include cycle", "a.pbrt"]);
    // A file that includes itself.
    dir.write("self.pbrt", "WorldBegin\nInclude \"self.pbrt\"\n");
    dir.assert_fails(&render_args("self.pbrt"), &["self.pbrt:2", "include cycle"]);
}

#[test]
fn an_obj_face_index_far_out_of_range() {
    let dir = Dir::new();
    dir.write("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 98765432109876\n");
    dir.write("scene.toml", toml_scene("m.obj"));
    dir.assert_fails(&render_args("scene.toml"), &["m.obj", "5"]);
    dir.write("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4000000000\n");
    dir.assert_fails(&render_args("scene.toml"), &["m.obj"]);
}

#[test]
fn a_gltf_buffer_uri_outside_its_folder_is_refused() {
    let dir = Dir::new();
    for uri in [
        "../../etc/passwd",
        "/etc/passwd",
        "sub/../../x.bin",
        "file:///etc/passwd",
        "%2e%2e/%2e%2e/etc/passwd",
    ] {
        let gltf = serde_json::json!({
            "asset": {"version": "2.0"},
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
            "buffers": [{"byteLength": 36, "uri": uri}],
            "bufferViews": [{"buffer": 0, "byteLength": 36}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                           "min": [0, 0, 0], "max": [1, 1, 0]}],
        });
        dir.write("model.gltf", gltf.to_string());
        dir.assert_fails(
            &render_args("model.gltf"),
            &["model.gltf", "outside the glTF file's folder"],
        );
    }
}

#[cfg(unix)]
#[test]
fn a_scene_file_that_is_a_fifo_or_dev_zero() {
    let dir = Dir::new();
    let fifo = dir.path("scene.toml");
    let status = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(status.success());
    dir.assert_fails(
        &render_args("scene.toml"),
        &["scene.toml", "not a regular file (a FIFO)"],
    );
    // A mesh that is a FIFO.
    let fifo_mesh = dir.path("m.obj");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo_mesh)
        .status()
        .unwrap()
        .success());
    dir.write("mesh.toml", toml_scene("m.obj"));
    dir.assert_fails(&render_args("mesh.toml"), &["m.obj", "not a regular file (a FIFO)"]);
    // /dev/zero, through links with each scene extension, and as a mesh.
    for ext in ["toml", "pbrt", "gltf", "glb"] {
        let link = dir.path(&format!("zero.{ext}"));
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let name = format!("zero.{ext}");
        dir.assert_fails(&render_args(&name), &[&name, "not a regular file (a character device)"]);
    }
    std::os::unix::fs::symlink("/dev/zero", dir.path("zero.ply")).unwrap();
    dir.write("zero-mesh.toml", toml_scene("zero.ply"));
    dir.assert_fails(&render_args("zero-mesh.toml"), &["zero.ply", "not a regular file"]);
    dir.assert_fails(&render_args("/dev/zero"), &["/dev/zero"]);
}

#[test]
fn a_cache_whose_header_claims_an_overflowing_tile_count() {
    let dir = Dir::new();
    std::fs::create_dir(dir.path("cache")).unwrap();
    // The prefix of a cache of this build's format: magic, version, reserved, total length,
    // header length, fingerprint, then width, height, tile size 1 (4 billion
    // tiles of a 65536 x 65536 image) and a tile count of u32::MAX.
    let mut b = b"LCPMDLC\0".to_vec();
    b.extend(lightcuts::precomputed::cache::FORMAT_VERSION.to_le_bytes());
    b.extend(0u32.to_le_bytes());
    let total = 200u64;
    b.extend(total.to_le_bytes());
    b.extend(120u64.to_le_bytes());
    b.extend([0u8; 32]);
    for v in [65536u32, 65536, 1, 0, u32::MAX, 0] {
        b.extend(v.to_le_bytes());
    }
    b.resize(total as usize, 0);
    let path = dir.path("cache/precomputed.lcpc");
    std::fs::write(&path, &b).unwrap();
    let args = [
        "render",
        "builtin:cornell-sockets",
        "--cache",
        "cache",
        "--width",
        "16",
        "--height",
        "12",
        "--quiet",
        "-o",
        "out.png",
    ];
    dir.assert_fails(&args, &["precomputed.lcpc", "corrupt cache"]);
    // Header length and total length at the maximum.
    b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
    b[24..32].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&path, &b).unwrap();
    dir.assert_fails(&args, &["precomputed.lcpc", "truncated cache"]);
}

/// A PNG header of `w × h` pixels (IHDR only, no data).
fn png_header(w: u32, h: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut b = b"\x89PNG\r\n\x1a\n".to_vec();
    b.extend(13u32.to_be_bytes());
    b.extend(&ihdr);
    b.extend(crc32(&ihdr).to_be_bytes());
    b
}

/// CRC-32 (IEEE), bit by bit.
fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0xEDB8_8320 } else { c >> 1 };
        }
    }
    !c
}

/// A texture whose header claims 100,000 × 100,000 pixels is refused before
/// anything is allocated: exit 2 and one line naming the file and the size
/// (an unreadable asset is an error by default). With
/// `--allow-missing-assets` the render goes on with the plain colour, one
/// warning naming the file.
#[test]
fn a_texture_of_ten_billion_pixels_in_its_header() {
    let dir = Dir::new();
    dir.write("big.png", png_header(100_000, 100_000));
    let mut pfm = b"PF\n100000 100000\n-1.0\n".to_vec();
    pfm.extend([0u8; 64]);
    dir.write("big.pfm", pfm);
    for tex in ["big.png", "big.pfm"] {
        dir.write("m.mtl", format!("newmtl t\nKd 1 1 1\nmap_Kd {tex}\n"));
        dir.write("m.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl t\nf 1 2 3\n");
        dir.write("scene.toml", toml_scene("m.obj"));
        let msg = dir.assert_fails(&render_args("scene.toml"), &[tex, "100000"]);
        assert!(msg.contains("--allow-missing-assets"), "{msg}");

        let t = Instant::now();
        let out = dir.run(&[
            "render",
            "scene.toml",
            "--indirect",
            "100",
            "--spp",
            "1",
            "--allow-missing-assets",
            "-o",
            "out.png",
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        let warnings: Vec<&str> = stderr.lines().filter(|l| l.starts_with("lightcuts: warning")).collect();
        assert_eq!(warnings.len(), 1, "{stderr}");
        assert!(warnings[0].contains(tex), "{stderr}");
        assert!(t.elapsed() < Duration::from_secs(30));
        std::fs::remove_file(dir.path("out.png")).unwrap();
    }
}
