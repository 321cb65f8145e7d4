//! The scene's image slots: each distinct (file, invert) pair or baked
//! checkerboard once, read in parallel after the whole file is converted, and
//! how a pbrt texture file name is found on disk.

use super::diag::Warnings;
use crate::math::Vec3;
use crate::scene::load::texture::{self, Resolved};
use crate::scene::Texture;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One image of the scene's texture list.
#[derive(Debug)]
pub(super) enum Slot {
    /// To be read from this file (inverted if `invert`); `used_at` names the texture for messages.
    Pending {
        /// The file.
        path: PathBuf,
        /// `invert` of the imagemap.
        invert: bool,
        /// Texture name and location, for a warning if decoding fails.
        used_at: String,
        /// 8-bit codes are linear (pbrt's `linear` encoding), not sRGB.
        linear: bool,
    },
    /// Slot `source` as the diffuse base under a dielectric coat: each texel
    /// `t` becomes `t / (1 − (scale ⊙ t) · fdr)`, the smooth-plastic model's
    /// inter-reflection between the base (albedo `scale ⊙ t`) and the coat
    /// (`fdr`: its hemispherical reflectance from inside), texel by texel.
    /// Made after every other slot is ready (`source` is never such a slot).
    Coated {
        /// The base image's slot.
        source: usize,
        /// The reflectance's scale (pbrt's `scale` texture, or 1).
        scale: Vec3,
        /// `F_dr` of the coat from inside.
        fdr: f32,
    },
    /// Ready.
    Ready(Texture),
}

/// Image slots, each distinct (file, invert) or checkerboard once.
#[derive(Debug, Default)]
pub(super) struct Images {
    /// The slots, in `TextureId` order.
    pub slots: Vec<Slot>,
    files: HashMap<(PathBuf, bool, bool), usize>,
    checkers: HashMap<[u32; 6], usize>,
    coated: HashMap<(usize, [u32; 4]), usize>,
}

/// Texels per checkerboard square in a baked checkerboard (bilinear lookups
/// blur only the outer half texel of each square).
const CHECKER_TEXELS: u32 = 16;

impl Images {
    pub(super) fn file(&mut self, path: &Path, invert: bool, used_at: String) -> usize {
        self.file_encoded(path, invert, false, used_at)
    }

    /// [`Images::file`], read with pbrt's `linear` encoding when `linear`
    /// (bump, normal and alpha maps).
    pub(super) fn file_encoded(&mut self, path: &Path, invert: bool, linear: bool, used_at: String) -> usize {
        let key = (path.to_path_buf(), invert, linear);
        if let Some(&i) = self.files.get(&key) {
            return i;
        }
        self.slots.push(Slot::Pending {
            path: path.to_path_buf(),
            invert,
            used_at,
            linear,
        });
        self.files.insert(key, self.slots.len() - 1);
        self.slots.len() - 1
    }

    /// A 2×2-square checkerboard image for (s, t) / 2: square (i, j) (from the
    /// bottom-left) is `tex1` when i + j is even, as pbrt-v4's checkerboard.
    pub(super) fn checker(&mut self, tex1: Vec3, tex2: Vec3) -> usize {
        let key = [tex1.x, tex1.y, tex1.z, tex2.x, tex2.y, tex2.z].map(f32::to_bits);
        if let Some(&i) = self.checkers.get(&key) {
            return i;
        }
        let n = 2 * CHECKER_TEXELS;
        let mut texels = Vec::with_capacity((n * n) as usize);
        for row in 0..n {
            for col in 0..n {
                // Texel centre in (u, v), v = 0 at the bottom row.
                let u = (col as f32 + 0.5) / n as f32;
                let v = 1.0 - (row as f32 + 0.5) / n as f32;
                let parity = ((2.0 * u).floor() as i64 + (2.0 * v).floor() as i64) & 1;
                texels.push(if parity == 0 { tex1 } else { tex2 });
            }
        }
        self.slots.push(Slot::Ready(Texture {
            path: format!("<checkerboard {tex1} / {tex2}>"),
            width: n,
            height: n,
            texels,
        }));
        self.checkers.insert(key, self.slots.len() - 1);
        self.slots.len() - 1
    }

    /// The slot of `source` under a coat (see [`Slot::Coated`]), made once
    /// per (source, scale, fdr).
    pub(super) fn coated(&mut self, source: usize, scale: Vec3, fdr: f32) -> usize {
        let key = (source, [scale.x, scale.y, scale.z, fdr].map(f32::to_bits));
        if let Some(&i) = self.coated.get(&key) {
            return i;
        }
        self.slots.push(Slot::Coated { source, scale, fdr });
        self.coated.insert(key, self.slots.len() - 1);
        self.slots.len() - 1
    }

    /// Decode every pending image in parallel. An image that cannot be decoded
    /// becomes a 1×1 texture of 0.5 (pbrt's default reflectance), with a warning.
    pub fn load_all(&mut self, warnings: &mut Warnings) {
        use rayon::prelude::*;
        let loaded: Vec<Option<std::result::Result<Texture, String>>> = self
            .slots
            .par_iter()
            .map(|s| match s {
                Slot::Pending {
                    path, invert, linear, ..
                } => Some(texture::load_encoded(path, !*linear).map(|mut t| {
                    if *invert {
                        for c in &mut t.texels {
                            *c = (Vec3::ONE - *c).max(Vec3::ZERO);
                        }
                    }
                    t
                })),
                Slot::Ready(_) | Slot::Coated { .. } => None,
            })
            .collect();
        for (slot, r) in self.slots.iter_mut().zip(loaded) {
            let Some(r) = r else { continue };
            let Slot::Pending { path, used_at, .. } = slot else {
                continue;
            };
            *slot = Slot::Ready(match r {
                Ok(t) => t,
                Err(e) => {
                    warnings.asset(
                        format!("{used_at}: cannot read texture {}: {e}", path.display()),
                        "using a constant 0.5",
                    );
                    Texture {
                        path: path.display().to_string(),
                        width: 1,
                        height: 1,
                        texels: vec![Vec3::splat(0.5)],
                    }
                }
            });
        }
        for i in 0..self.slots.len() {
            let Slot::Coated { source, scale, fdr } = self.slots[i] else {
                continue;
            };
            let Slot::Ready(base) = &self.slots[source] else {
                unreachable!("a coated slot's source is an image or a checkerboard, ready by now");
            };
            let mut t = base.clone();
            for c in &mut t.texels {
                let rho = (scale * *c).clamp(Vec3::ZERO, Vec3::ONE);
                *c /= Vec3::ONE - rho * fdr;
            }
            self.slots[i] = Slot::Ready(t);
        }
    }
}

/// Find texture file `name` in the first of `dirs` that has it, or else a
/// same-stem image beside where it should be. pbrt names are exact: unlike an
/// MTL statement, a name with spaces is not split into options.
pub(super) fn resolve_texture(dirs: &[&Path], name: &str) -> Resolved {
    let name = name.replace('\\', "/");
    let first = dirs.first().copied().unwrap_or(Path::new(""));
    for d in dirs {
        let p = d.join(&name);
        if p.is_file() {
            return Resolved::Found(p);
        }
    }
    for d in dirs {
        let want = d.join(&name);
        if let Resolved::Substitute(s) = texture::resolve(d, &name) {
            if s.parent() == want.parent() && s.file_stem() == want.file_stem() {
                return Resolved::Substitute(s);
            }
        }
    }
    Resolved::Missing(first.join(&name))
}
