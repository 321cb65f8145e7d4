//! Entry points for the fuzz targets (`fuzz/`, cargo-fuzz) and the
//! corpus-replay test: each takes arbitrary bytes and runs one parser of user
//! files over them. They must return (an error is fine) and never panic,
//! hang or allocate without bound, whatever the bytes.
//!
//! Parsers that read files (includes, MTL files, buffers) get theirs from a
//! scratch directory the caller owns; each entry point writes its input
//! there under a fixed name first.
//!
//! Not a stable interface: hidden from the docs.

use crate::precomputed::cache::{CacheKey, CacheReader};
use std::path::{Path, PathBuf};

/// The parsers, one per fuzz target; `name` is the target's and the corpus
/// directory's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// pbrt-v4 tokenizer.
    PbrtLex,
    /// pbrt-v4 directive parser.
    PbrtParse,
    /// pbrt-v4 scene builder (the whole `.pbrt` load).
    PbrtScene,
    /// TOML scene files.
    TomlScene,
    /// OBJ with its MTL file (the input split at the first line `#MTL`).
    Obj,
    /// PLY, ASCII and binary.
    Ply,
    /// glTF 2.0 JSON or GLB (told by the magic bytes).
    Gltf,
    /// Image files: PFM, OpenEXR and what `image` decodes (the first byte
    /// picks the file's extension, the rest is the file).
    Texture,
    /// The Precomputed MDLC cache reader (every tile and blob read).
    Cache,
}

impl Target {
    /// Every target.
    pub const ALL: [Target; 9] = [
        Target::PbrtLex,
        Target::PbrtParse,
        Target::PbrtScene,
        Target::TomlScene,
        Target::Obj,
        Target::Ply,
        Target::Gltf,
        Target::Texture,
        Target::Cache,
    ];

    /// The target's name (as in `fuzz/fuzz_targets/` and `fuzz/corpus/`).
    pub fn name(self) -> &'static str {
        match self {
            Target::PbrtLex => "pbrt_lex",
            Target::PbrtParse => "pbrt_parse",
            Target::PbrtScene => "pbrt_scene",
            Target::TomlScene => "toml_scene",
            Target::Obj => "obj",
            Target::Ply => "ply",
            Target::Gltf => "gltf",
            Target::Texture => "texture",
            Target::Cache => "cache",
        }
    }

    /// Run the target's parser on `data`, with `dir` as the scratch directory
    /// (created if missing). Returns whether the parser accepted the input.
    pub fn run(self, dir: &Path, data: &[u8]) -> bool {
        let _ = std::fs::create_dir_all(dir);
        match self {
            Target::PbrtLex => super::pbrt::fuzz_lex(&String::from_utf8_lossy(data)) > 0,
            Target::PbrtParse => super::pbrt::fuzz_parse(&String::from_utf8_lossy(data), Path::new("fuzz.pbrt")) > 0,
            Target::PbrtScene => write(dir, "scene.pbrt", data).is_some_and(|p| super::pbrt::load(&p).is_ok()),
            Target::TomlScene => {
                fixtures(dir);
                super::load_toml_str(&dir.join("scene.toml"), &String::from_utf8_lossy(data)).is_ok()
            }
            Target::Obj => {
                let (obj, mtl) = split_at_line(data, b"#MTL");
                write(dir, "m.mtl", mtl);
                write(dir, "mesh.obj", obj).is_some_and(|p| super::obj::load(&p, true).is_ok())
            }
            Target::Ply => write(dir, "mesh.ply", data).is_some_and(|p| super::ply::load(&p).is_ok()),
            Target::Gltf => {
                let name = if data.starts_with(b"glTF") {
                    "scene.glb"
                } else {
                    "scene.gltf"
                };
                fixtures(dir);
                write(dir, name, data).is_some_and(|p| super::gltf::read(&p).is_ok())
            }
            Target::Texture => {
                let Some((&pick, rest)) = data.split_first() else {
                    return false;
                };
                let ext = ["png", "jpg", "tga", "pfm", "exr"][usize::from(pick) % 5];
                write(dir, &format!("texture.{ext}"), rest).is_some_and(|p| super::texture::load(&p).is_ok())
            }
            Target::Cache => write(dir, "scene.lcc", data).is_some_and(|p| cache(&p)),
        }
    }
}

/// Open a cache against an empty key and read everything it holds.
fn cache(path: &Path) -> bool {
    let Ok((reader, _)) = CacheReader::open_allowing(path, &CacheKey::new(), &[]) else {
        return false;
    };
    let tiles_ok = (0..reader.tile_count()).all(|i| reader.read_tile(i).is_ok());
    let names: Vec<String> = reader.blob_names().map(str::to_string).collect();
    let blobs_ok = names.iter().all(|n| reader.blob(n).is_ok());
    tiles_ok && blobs_ok
}

/// Write `data` to `dir/name`; `None` if the write failed.
fn write(dir: &Path, name: &str, data: &[u8]) -> Option<PathBuf> {
    let p = dir.join(name);
    std::fs::write(&p, data).ok().map(|_| p)
}

/// Small files a scene may name (`tri.obj`, `tri.ply`,
/// `buffer.bin`), written once.
fn fixtures(dir: &Path) {
    let files: [(&str, &[u8]); 3] = [
        ("tri.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        (
            "tri.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
              element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        ),
        ("buffer.bin", &[0u8; 64]),
    ];
    for (name, bytes) in files {
        let p = dir.join(name);
        if !p.exists() {
            let _ = std::fs::write(p, bytes);
        }
    }
}

/// `data` split before its first line equal to `sep`: (before, after the line).
fn split_at_line<'a>(data: &'a [u8], sep: &[u8]) -> (&'a [u8], &'a [u8]) {
    let mut start = 0;
    for line in data.split(|&b| b == b'\n') {
        if line == sep {
            let after = (start + line.len() + 1).min(data.len());
            return (&data[..start], &data[after..]);
        }
        start += line.len() + 1;
    }
    (data, &[])
}
