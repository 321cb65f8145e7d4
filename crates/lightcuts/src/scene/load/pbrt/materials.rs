//! pbrt-v4 materials and textures mapped onto [`Material`] (the mapping is
//! written in `scene::material`): named and anonymous material definitions,
//! `imagemap`, `checkerboard`, `constant` and `scale` textures, and the image
//! slots that the loader fills in parallel at the end.
//!
//! Materials are converted after the whole file is read, as pbrt-v4 does, so
//! a `NamedMaterial` may name a material defined later; textures are looked up
//! by name at that time.

use super::diag::{Loc, Warnings};
use super::images::{resolve_texture, Images};
use super::parser::{FloatParam, Params, SpecParam};
use super::spectrum;
use crate::error::Result;
use crate::math::{Vec2, Vec3};
use crate::scene::load::texture::{self, Resolved};
use crate::scene::material::{coated_diffuse_factor, conductor_f0, dielectric_f0, Fresnel, MicrofacetLobe, Specular};
use crate::scene::microfacet::ALPHA_MIN;
use crate::scene::{Material, TextureId};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The material types the loader maps.
pub(super) const MATERIAL_TYPES: &[&str] = &[
    "diffuse",
    "coateddiffuse",
    "conductor",
    "dielectric",
    "thindielectric",
    "diffusetransmission",
    "coatedconductor",
    "mix",
    "interface",
    "none",
    "",
    "measured",
    "hair",
    "subsurface",
];

/// pbrt-v4's (u, v) → (s, t) texture mapping `s = su·u + du`, `t = sv·v + dv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct UvMap {
    /// `uscale`, `vscale`.
    pub scale: Vec2,
    /// `udelta`, `vdelta`.
    pub delta: Vec2,
}

impl UvMap {
    /// Map `uv`.
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        uv * self.scale + self.delta
    }
}

/// A named texture.
#[derive(Clone, Debug)]
pub(super) enum TexDef {
    /// `imagemap` whose file exists.
    Image {
        /// The file (possibly a same-stem substitute).
        path: PathBuf,
        /// `scale`.
        scale: f32,
        /// `invert`.
        invert: bool,
        /// The uv mapping.
        map: UvMap,
    },
    /// `checkerboard` with constant `tex1`, `tex2`.
    Checker {
        /// Colour of the squares where ⌊s⌋ + ⌊t⌋ is even.
        tex1: Vec3,
        /// The other squares.
        tex2: Vec3,
        /// The uv mapping.
        map: UvMap,
    },
    /// A constant value (also `constant` textures).
    Constant(Vec3),
    /// A texture the loader cannot use (missing file, unsupported type): materials use their constant.
    Unusable,
}

/// A material definition, converted at the end.
#[derive(Debug)]
pub(super) struct MatDef {
    /// pbrt type (`diffuse`, ...).
    pub ty: String,
    /// Its parameters.
    pub params: Params,
    /// Where it is defined.
    pub loc: Loc,
    /// Name for messages and [`Material::name`].
    pub name: String,
    /// The directories its file names (`normalmap`) are tried in.
    pub dirs: Vec<PathBuf>,
}

/// A material converted for the scene.
#[derive(Clone, Debug)]
pub(super) struct Converted {
    /// The material; `diffuse_texture`/`specular_texture` index [`Images::slots`].
    pub material: Material,
    /// The uv mapping of its texture, applied to the shapes' uvs.
    pub map: Option<UvMap>,
    /// pbrt's `interface` (or `none`): the shapes are not drawn.
    pub invisible: bool,
}

/// A spectrum-valued material input: a constant, or a texture times a factor.
struct Input {
    value: Vec3,
    texture: Option<(usize, UvMap)>,
}

/// The material definitions and textures of a scene.
#[derive(Debug, Default)]
pub(super) struct Materials {
    /// All definitions (named and anonymous).
    pub defs: Vec<MatDef>,
    /// Named definitions.
    pub named: HashMap<String, usize>,
    /// `Texture "x" "spectrum" ...`
    pub spectrum_textures: HashMap<String, (TexDef, Loc)>,
    /// `Texture "x" "float" ...`
    pub float_textures: HashMap<String, (TexDef, Loc)>,
}

/// α from pbrt roughness `r`: pbrt-v4's `RoughnessToAlpha` is √r when remapping.
fn alpha(r: f32, remap: bool) -> f32 {
    let r = r.max(0.0);
    if remap {
        r.sqrt()
    } else {
        r
    }
}

impl Materials {
    /// Define texture `name` of class `class` (`spectrum` or `float`) and type `ty`.
    /// `dirs` are the directories relative file names are tried in.
    #[allow(clippy::too_many_arguments)]
    pub fn define_texture(
        &mut self,
        name: &str,
        class: &str,
        ty: &str,
        params: &Params,
        loc: &Loc,
        dirs: &[&Path],
        warnings: &mut Warnings,
    ) -> Result<()> {
        let map = {
            let mapping = params.string("mapping")?.unwrap_or_else(|| "uv".into());
            if mapping != "uv" {
                warnings.once(
                    format!("texture mapping {mapping}"),
                    format!("{loc}: texture mapping \"{mapping}\" is not supported; using \"uv\""),
                );
            }
            UvMap {
                scale: Vec2::new(params.float("uscale", 1.0)?, params.float("vscale", 1.0)?),
                delta: Vec2::new(params.float("udelta", 0.0)?, params.float("vdelta", 0.0)?),
            }
        };
        let def = match ty {
            "imagemap" => {
                let file = params
                    .string("filename")?
                    .ok_or_else(|| loc.err(format!("Texture \"{name}\": an imagemap needs \"string filename\"")))?;
                let scale = params.float("scale", 1.0)?;
                let invert = params.bool("invert", false)?;
                // Filtering choices do not apply to bilinear lookups.
                params.find("filter");
                params.find("maxanisotropy");
                params.find("wrap");
                if let Some(enc) = params.string("encoding")? {
                    if enc != "sRGB" {
                        warnings.once(
                            format!("texture encoding {enc}"),
                            format!(
                                "{loc}: texture encoding \"{enc}\" is not supported; 8-bit images are decoded as sRGB"
                            ),
                        );
                    }
                }
                match resolve_texture(dirs, &file) {
                    Resolved::Found(path) => TexDef::Image {
                        path,
                        scale,
                        invert,
                        map,
                    },
                    Resolved::Substitute(path) => {
                        warnings.push(format!(
                            "{loc}: texture file {file} is missing; using {} (same name, another format)",
                            path.display()
                        ));
                        TexDef::Image {
                            path,
                            scale,
                            invert,
                            map,
                        }
                    }
                    Resolved::Missing(path) => {
                        warnings.asset(
                            format!("{loc}: texture \"{name}\": file {} not found", path.display()),
                            "materials use their constant colour",
                        );
                        TexDef::Unusable
                    }
                }
            }
            "checkerboard" => {
                let dim = params.int("dimension", 2)?;
                if dim != 2 {
                    warnings.once(
                        "3D checkerboard",
                        format!("{loc}: 3D checkerboards are not supported; using a 2D one"),
                    );
                }
                let tex1 = self.constant_input(params, "tex1", Vec3::ONE, class, loc, warnings)?;
                let tex2 = self.constant_input(params, "tex2", Vec3::ZERO, class, loc, warnings)?;
                TexDef::Checker { tex1, tex2, map }
            }
            "constant" => TexDef::Constant(self.constant_input(params, "value", Vec3::ONE, class, loc, warnings)?),
            "scale" => {
                let base = self.constant_input(params, "tex", Vec3::ONE, class, loc, warnings)?;
                let s = self.constant_input(params, "scale", Vec3::ONE, "float", loc, warnings)?;
                TexDef::Constant(base * s)
            }
            other => {
                warnings.once(
                    format!("texture type {other}"),
                    format!(
                        "{loc}: texture type \"{other}\" is not supported (imagemap, checkerboard, constant, scale); \
                         materials use their constant colour"
                    ),
                );
                for p in &params.list {
                    params.find(&p.name);
                }
                TexDef::Unusable
            }
        };
        if !matches!(ty, "imagemap" | "checkerboard" | "constant" | "scale") {
            // Already reported as a whole.
        } else {
            for p in params.unused() {
                warnings.once(
                    format!("Texture {ty} {}", p.name),
                    format!(
                        "{}:{}: Texture \"{ty}\": parameter \"{} {}\" is not supported and was ignored",
                        params.file.display(),
                        p.line,
                        p.ty,
                        p.name
                    ),
                );
            }
        }
        let table = if class == "float" {
            &mut self.float_textures
        } else {
            &mut self.spectrum_textures
        };
        if table.insert(name.to_string(), (def, loc.clone())).is_some() {
            warnings.push(format!(
                "{loc}: texture \"{name}\" is defined again; the new one replaces it"
            ));
        }
        Ok(())
    }

    /// A texture input that must be constant (checkerboard squares, scale factors).
    fn constant_input(
        &self,
        params: &Params,
        name: &str,
        default: Vec3,
        class: &str,
        loc: &Loc,
        warnings: &mut Warnings,
    ) -> Result<Vec3> {
        let v = match params.spectrum(name)? {
            None => return Ok(default),
            Some(SpecParam::Texture(t)) => {
                let table = if class == "float" {
                    &self.float_textures
                } else {
                    &self.spectrum_textures
                };
                match table.get(&t).or_else(|| self.float_textures.get(&t)) {
                    Some((TexDef::Constant(c), _)) => *c,
                    _ => {
                        warnings.once(
                            format!("nested texture {t}"),
                            format!("{loc}: texture \"{t}\" used inside another texture must be a constant; using {default}"),
                        );
                        default
                    }
                }
            }
            Some(s) => spectrum_value(&s, default, SpecKind::Reflectance, loc, warnings),
        };
        Ok(v)
    }

    /// Convert definition `def` (`None`: pbrt's default, diffuse 0.5).
    pub fn convert(&self, def: Option<&MatDef>, images: &mut Images, warnings: &mut Warnings) -> Result<Converted> {
        let Some(def) = def else {
            return Ok(Converted {
                material: Material {
                    name: "pbrt default (diffuse 0.5)".into(),
                    ..Material::default()
                },
                map: None,
                invisible: false,
            });
        };
        let p = &def.params;
        let loc = &def.loc;
        let mut m = Material {
            name: def.name.clone(),
            diffuse: Vec3::ZERO,
            ..Material::default()
        };
        let mut map = None;
        let mut invisible = false;
        let ty = def.ty.as_str();
        match ty {
            "diffuse" => {
                let r = self.input(p, "reflectance", Vec3::splat(0.5), loc, images, warnings)?;
                set_diffuse(&mut m, &mut map, &r, Vec3::ONE);
            }
            "coateddiffuse" => {
                let r = self.input(p, "reflectance", Vec3::splat(0.5), loc, images, warnings)?;
                let eta = self.eta(p, loc, warnings)?;
                let (au, av) = self.roughness_uv(p, "", loc, warnings)?;
                // The coat darkens the base (smooth-plastic model), channel by
                // channel and texel by texel: the inter-reflection term
                // 1/(1 − ρ·F_dr) lifts a saturated channel (ρ near 1) far more
                // than a dark one, so an orange base stays orange (a grey ρ
                // would lose 43% of its red). A textured base gets the term
                // baked into a copy of its image.
                match r.texture {
                    Some((slot, tmap)) => {
                        // The image gets 1/(1 − ρ·F_dr); the constant part is the factor at ρ = 0.
                        let fdr = crate::scene::material::diffuse_fresnel_reflectance(1.0 / eta);
                        let coated = images.coated(slot, r.value, fdr);
                        let outside = coated_diffuse_factor(eta, 0.0);
                        let r = Input {
                            value: r.value,
                            texture: Some((coated, tmap)),
                        };
                        set_diffuse(&mut m, &mut map, &r, Vec3::splat(outside));
                    }
                    None => {
                        let factor = Vec3::new(
                            coated_diffuse_factor(eta, r.value.x),
                            coated_diffuse_factor(eta, r.value.y),
                            coated_diffuse_factor(eta, r.value.z),
                        );
                        set_diffuse(&mut m, &mut map, &r, factor);
                    }
                }
                // The coat: a GGX lobe with the interface's Fresnel reflectance.
                m.microfacet = MicrofacetLobe::new(au, av, Fresnel::Dielectric { eta }, Vec3::ONE);
            }
            "conductor" | "coatedconductor" => {
                let prefix = if ty == "conductor" { "" } else { "conductor." };
                let (f0, fresnel) = if p.has(&format!("{prefix}reflectance")) {
                    let r = self.input(p, &format!("{prefix}reflectance"), Vec3::ONE, loc, images, warnings)?;
                    if let Some((slot, tmap)) = r.texture {
                        m.specular_texture = Some(TextureId(slot as u32));
                        map = Some(tmap);
                    }
                    // pbrt-v4: index 1 and the k that reflects `r` at normal incidence
                    // (with a texture, `r` is its scale and the texture tints the lobe).
                    (r.value, Fresnel::conductor_from_reflectance(r.value))
                } else {
                    let eta = self.conductor_spectrum(p, &format!("{prefix}eta"), "metal-Cu-eta", loc, warnings)?;
                    let k = self.conductor_spectrum(p, &format!("{prefix}k"), "metal-Cu-k", loc, warnings)?;
                    (conductor_f0(eta, k), Fresnel::Conductor { eta, k })
                };
                let (au, av) = self.roughness_uv(p, prefix, loc, warnings)?;
                if ty == "coatedconductor" {
                    // The coating's Fresnel reflection on top of the metal's: one GGX lobe
                    // with the metal's roughness and Schlick's Fresnel of the summed
                    // normal-incidence reflectance (it reflects most of the light).
                    let fc = dielectric_f0(self.eta_named(p, "interface.eta", loc, warnings)?);
                    self.roughness(p, "interface.", loc, warnings)?;
                    let ks = (Vec3::splat(fc) + (1.0 - fc) * f0).min(Vec3::ONE);
                    m.microfacet = MicrofacetLobe::new(au, av, Fresnel::Schlick { f0: ks }, Vec3::ONE);
                } else if au.max(av) < ALPHA_MIN && m.specular_texture.is_none() {
                    m.specular_kind = Specular::Mirror { reflectance: f0 };
                } else {
                    m.microfacet = MicrofacetLobe::new(au, av, fresnel, Vec3::ONE);
                }
            }
            "dielectric" | "thindielectric" => {
                let eta = self.eta(p, loc, warnings)?;
                if ty == "dielectric" && self.roughness(p, "", loc, warnings)? >= 1e-3 {
                    warnings.once(
                        "rough dielectric",
                        format!("{loc}: rough dielectrics are rendered as smooth glass"),
                    );
                }
                m.specular_kind = Specular::Dielectric { eta, tint: Vec3::ONE };
            }
            "diffusetransmission" => {
                let s = p.float("scale", 1.0)?;
                let r = self.input(p, "reflectance", Vec3::splat(0.25), loc, images, warnings)?;
                set_diffuse(&mut m, &mut map, &r, Vec3::splat(s));
                let t = self.input(p, "transmittance", Vec3::splat(0.25), loc, images, warnings)?;
                if t.texture.is_some() {
                    warnings.once(
                        "transmittance texture",
                        format!("{loc}: a textured \"transmittance\" is not supported; using its factor"),
                    );
                }
                m.transmission = t.value * s;
            }
            "interface" | "none" | "" => {
                warnings.once(
                    "interface material",
                    format!("{loc}: material \"{ty}\" (a medium boundary) is invisible: its shapes are skipped"),
                );
                invisible = true;
            }
            "measured" | "hair" | "subsurface" => {
                let default = if ty == "hair" {
                    Vec3::new(0.3, 0.2, 0.1)
                } else {
                    Vec3::splat(0.5)
                };
                let r = if p.has("reflectance") {
                    self.input(p, "reflectance", default, loc, images, warnings)?
                } else {
                    Input {
                        value: default,
                        texture: None,
                    }
                };
                warnings.once(
                    format!("material {ty}"),
                    format!(
                        "{loc}: material \"{ty}\" is not supported; it is rendered as diffuse {}",
                        r.value
                    ),
                );
                set_diffuse(&mut m, &mut map, &r, Vec3::ONE);
                for q in &p.list {
                    p.find(&q.name);
                }
            }
            // `mix` is resolved to one of its materials before conversion.
            other => return Err(loc.err(format!("material type \"{other}\" cannot be converted"))),
        }
        self.surface_maps(def, &mut m, &mut map, images, warnings)?;
        for q in p.unused() {
            warnings.once(
                format!("Material {ty} {}", q.name),
                format!(
                    "{}:{}: material \"{ty}\": parameter \"{} {}\" is not supported and was ignored",
                    p.file.display(),
                    q.line,
                    q.ty,
                    q.name
                ),
            );
        }
        Ok(Converted {
            material: m,
            map,
            invisible,
        })
    }

    /// The bump map (`displacement`) and normal map (`normalmap`) of `def`
    /// into `m.maps`. A bump map is a float texture (pbrt-v4's default
    /// encoding: linear, except for PNG files); a normal map is an image file
    /// read linear, as pbrt-v4 reads it. A normal map replaces a bump map
    /// (pbrt-v4 applies only the normal map when both are given). A map
    /// whose texture coordinates are mapped differently from the material's
    /// colour texture uses the colour texture's mapping (one mapping per
    /// material), with a warning.
    fn surface_maps(
        &self,
        def: &MatDef,
        m: &mut Material,
        map: &mut Option<UvMap>,
        images: &mut Images,
        warnings: &mut Warnings,
    ) -> Result<()> {
        let (p, loc) = (&def.params, &def.loc);
        let mut use_map = |tmap: UvMap, what: &str, warnings: &mut Warnings| match map {
            None => *map = Some(tmap),
            Some(existing) if *existing == tmap => {}
            Some(_) => warnings.once(
                format!("{what} mapping"),
                format!(
                    "{loc}: the {what}'s uv scale/offset differs from the colour texture's; using the colour texture's"
                ),
            ),
        };
        let dirs: Vec<&Path> = def.dirs.iter().map(PathBuf::as_path).collect();
        if let Some(file) = p.string("normalmap")? {
            if !file.is_empty() {
                match resolve_texture(&dirs, &file) {
                    Resolved::Found(path) | Resolved::Substitute(path) => {
                        let slot = images.file_encoded(&path, false, true, format!("{loc}: normal map"));
                        m.maps.normal_map = Some(TextureId(slot as u32));
                        use_map(
                            UvMap {
                                scale: Vec2::ONE,
                                delta: Vec2::ZERO,
                            },
                            "normal map",
                            warnings,
                        );
                    }
                    Resolved::Missing(path) => warnings.push(format!(
                        "{loc}: normal map {} not found; the surface is shaded without it",
                        path.display()
                    )),
                }
            }
        }
        match p.float_tex("displacement")? {
            None | Some(FloatParam::Const(_)) => {}
            Some(FloatParam::Texture(t)) => {
                match self.float_textures.get(&t).or_else(|| self.spectrum_textures.get(&t)) {
                    Some((
                        TexDef::Image {
                            path,
                            scale,
                            invert,
                            map: tmap,
                        },
                        tloc,
                    )) => {
                        if m.maps.normal_map.is_none() {
                            let png = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
                            let slot = images.file_encoded(path, *invert, !png, format!("{tloc}: texture \"{t}\""));
                            m.maps.displacement = Some(TextureId(slot as u32));
                            m.maps.displacement_scale = *scale;
                            use_map(*tmap, "bump map", warnings);
                        }
                    }
                    // A constant displacement has no slope; an unusable texture was reported where it was defined.
                    Some((TexDef::Constant(_) | TexDef::Unusable, _)) => {}
                    Some((TexDef::Checker { .. }, _)) => warnings.once(
                        "checker displacement",
                        format!("{loc}: a checkerboard \"displacement\" is not supported and was ignored"),
                    ),
                    None => warnings.once(
                        format!("undefined displacement {t}"),
                        format!(
                            "{loc}: \"displacement\" names texture \"{t}\", which is not defined; \
                             the surface is shaded without a bump map"
                        ),
                    ),
                }
            }
        }
        Ok(())
    }

    /// A spectrum input: rgb / spectrum / blackbody / float, or a spectrum texture.
    fn input(
        &self,
        p: &Params,
        name: &str,
        default: Vec3,
        loc: &Loc,
        images: &mut Images,
        warnings: &mut Warnings,
    ) -> Result<Input> {
        let konst = |value| Input { value, texture: None };
        let Some(s) = p.spectrum(name)? else {
            return Ok(konst(default));
        };
        let SpecParam::Texture(t) = s else {
            return Ok(konst(spectrum_value(&s, default, SpecKind::Reflectance, loc, warnings)));
        };
        let Some((def, tloc)) = self.spectrum_textures.get(&t).or_else(|| self.float_textures.get(&t)) else {
            let line = p.find(name).map_or(loc.line, |q| q.line);
            return Err(Loc {
                file: p.file.clone(),
                line,
            }
            .err(format!(
                "parameter \"{name}\" names texture \"{t}\", which is not defined"
            )));
        };
        Ok(match def {
            TexDef::Image {
                path,
                scale,
                invert,
                map,
            } => Input {
                value: Vec3::splat(*scale),
                texture: Some((images.file(path, *invert, format!("{tloc}: texture \"{t}\"")), *map)),
            },
            TexDef::Checker { tex1, tex2, map } => Input {
                value: Vec3::ONE,
                // The baked image holds 2×2 squares: halve (s, t).
                texture: Some((
                    images.checker(*tex1, *tex2),
                    UvMap {
                        scale: map.scale * 0.5,
                        delta: map.delta * 0.5,
                    },
                )),
            },
            TexDef::Constant(c) => konst(*c),
            TexDef::Unusable => konst(default),
        })
    }

    /// A float input that may be a texture; textures become a constant (their mean), with a warning.
    fn float_input(&self, p: &Params, name: &str, loc: &Loc, warnings: &mut Warnings) -> Result<Option<f32>> {
        Ok(match p.float_tex(name)? {
            None => None,
            Some(FloatParam::Const(x)) => Some(x),
            Some(FloatParam::Texture(t)) => {
                let value = match self.float_textures.get(&t).or_else(|| self.spectrum_textures.get(&t)) {
                    Some((TexDef::Constant(c), _)) => c.x,
                    Some((
                        TexDef::Image {
                            path, scale, invert, ..
                        },
                        _,
                    )) => match texture::load(path) {
                        Ok(tex) => {
                            let n = tex.texels.len().max(1) as f32;
                            let mean = tex.texels.iter().map(|c| (c.x + c.y + c.z) / 3.0).sum::<f32>() / n;
                            let v = if *invert { (1.0 - mean).max(0.0) } else { mean };
                            v * scale
                        }
                        Err(_) => 0.5,
                    },
                    Some((TexDef::Checker { tex1, tex2, .. }, _)) => 0.5 * (tex1.x + tex2.x),
                    _ => 0.5,
                };
                warnings.once(
                    format!("float texture {name}"),
                    format!("{loc}: a texture for \"{name}\" is not supported; using the constant {value} (its mean)"),
                );
                Some(value)
            }
        })
    }

    /// α of a microfacet material: `{prefix}uroughness`/`vroughness` (each defaulting to
    /// `{prefix}roughness`, default 0), averaged, remapped unless `remaproughness false`.
    fn roughness(&self, p: &Params, prefix: &str, loc: &Loc, warnings: &mut Warnings) -> Result<f32> {
        let (u, v) = self.roughness_uv(p, prefix, loc, warnings)?;
        Ok(0.5 * (u + v))
    }

    /// The GGX roughness `(αx, αy)` of `uroughness`/`vroughness` (each
    /// defaulting to `roughness`, then 0), through pbrt-v4's `remaproughness`
    /// (default true: `α = sqrt(roughness)`).
    fn roughness_uv(&self, p: &Params, prefix: &str, loc: &Loc, warnings: &mut Warnings) -> Result<(f32, f32)> {
        let r = self.float_input(p, &format!("{prefix}roughness"), loc, warnings)?;
        let u = self
            .float_input(p, &format!("{prefix}uroughness"), loc, warnings)?
            .or(r)
            .unwrap_or(0.0);
        let v = self
            .float_input(p, &format!("{prefix}vroughness"), loc, warnings)?
            .or(r)
            .unwrap_or(0.0);
        let remap = p.bool("remaproughness", true)?;
        Ok((alpha(u, remap), alpha(v, remap)))
    }

    /// `eta` of a dielectric or coating: a float or a named spectrum (default 1.5).
    fn eta(&self, p: &Params, loc: &Loc, warnings: &mut Warnings) -> Result<f32> {
        self.eta_named(p, "eta", loc, warnings)
    }

    fn eta_named(&self, p: &Params, name: &str, loc: &Loc, warnings: &mut Warnings) -> Result<f32> {
        let eta = match p.spectrum(name)? {
            None => 1.5,
            Some(SpecParam::Grey(x)) => x,
            Some(SpecParam::Named(s)) => match spectrum::named_glass_eta(&s) {
                Some(e) => {
                    warnings.once(
                        format!("glass {s}"),
                        format!("{loc}: spectral index \"{s}\" is approximated by its value at 587.6 nm, {e}"),
                    );
                    e
                }
                None => {
                    warnings.once(
                        format!("unknown eta {s}"),
                        format!("{loc}: unknown index-of-refraction spectrum \"{s}\"; using 1.5"),
                    );
                    1.5
                }
            },
            Some(SpecParam::Sampled(v)) => {
                let e = spectrum::sampled_unbounded_rgb(&v).y;
                warnings.once(
                    "sampled eta",
                    format!("{loc}: a spectral index of refraction is approximated by one value, {e}"),
                );
                e
            }
            Some(SpecParam::Rgb(c)) => c.y,
            Some(_) => {
                warnings.once(
                    format!("eta type {name}"),
                    format!("{loc}: \"{name}\" must be a float or a spectrum; using 1.5"),
                );
                1.5
            }
        };
        if !(eta > 0.0 && eta.is_finite()) {
            return Err(loc.err(format!("\"{name}\" must be a positive number, not {eta}")));
        }
        Ok(eta)
    }

    /// A conductor's `eta` or `k`: rgb, a named metal spectrum, or sampled.
    fn conductor_spectrum(
        &self,
        p: &Params,
        name: &str,
        default: &str,
        loc: &Loc,
        warnings: &mut Warnings,
    ) -> Result<Vec3> {
        let fallback = spectrum::named_metal(default).unwrap_or(Vec3::ONE);
        Ok(match p.spectrum(name)? {
            None => fallback,
            Some(SpecParam::Named(s)) => spectrum::named_metal(&s).unwrap_or_else(|| {
                warnings.once(
                    format!("metal {s}"),
                    format!("{loc}: unknown conductor spectrum \"{s}\"; using {default} (copper)"),
                );
                fallback
            }),
            Some(SpecParam::Texture(_)) => {
                warnings.once(
                    format!("metal texture {name}"),
                    format!("{loc}: a texture for \"{name}\" is not supported; using {default} (copper)"),
                );
                fallback
            }
            Some(s) => spectrum_value(&s, fallback, SpecKind::Unbounded, loc, warnings),
        })
    }
}

/// The diffuse term from input `r` times `factor`.
fn set_diffuse(m: &mut Material, map: &mut Option<UvMap>, r: &Input, factor: Vec3) {
    m.diffuse = r.value * factor;
    if let Some((slot, tmap)) = r.texture {
        m.diffuse_texture = Some(TextureId(slot as u32));
        *map = Some(tmap);
    }
}

/// What a spectrum describes, which decides how a spectral value becomes RGB.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum SpecKind {
    /// A reflectance or transmittance (bounded).
    Reflectance,
    /// An index of refraction or absorption (unbounded).
    Unbounded,
    /// Emitted radiance: normalised to luminance 1 as pbrt-v4 does.
    Illuminant,
}

/// A constant spectrum value as RGB (`rgb` as is; others converted, with a warning where approximate).
pub(super) fn spectrum_value(s: &SpecParam, default: Vec3, kind: SpecKind, loc: &Loc, warnings: &mut Warnings) -> Vec3 {
    match s {
        SpecParam::Rgb(c) => *c,
        SpecParam::Grey(x) => Vec3::splat(*x),
        SpecParam::Blackbody(t, scale) => spectrum::blackbody_rgb(*t) * *scale,
        SpecParam::Sampled(v) => match kind {
            SpecKind::Illuminant => spectrum::sampled_illuminant_rgb(v),
            _ => spectrum::sampled_unbounded_rgb(v),
        },
        SpecParam::Named(n) => {
            if kind == SpecKind::Illuminant {
                warnings.once(
                    format!("illuminant {n}"),
                    format!("{loc}: spectrum \"{n}\" is used as white (luminance 1)"),
                );
                Vec3::ONE
            } else if let Some(c) = spectrum::named_metal(n) {
                c
            } else {
                warnings.once(
                    format!("spectrum {n}"),
                    format!("{loc}: named spectrum \"{n}\" is not known here; using {default}"),
                );
                default
            }
        }
        SpecParam::Texture(t) => {
            warnings.once(
                format!("texture {t} as constant"),
                format!("{loc}: texture \"{t}\" cannot be used here; using {default}"),
            );
            default
        }
    }
}
