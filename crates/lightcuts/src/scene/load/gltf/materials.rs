//! Materials and images: the metallic-roughness material mapped onto
//! [`Material`], base-colour textures decoded once per image.

use super::*;

impl Reader<'_> {
    /// Decode an image once (by file, or by index for embedded data); `None` after a warning.
    pub(super) fn image(&mut self, img: &::gltf::Image) -> Option<(ImageKey, Rc<image::RgbImage>)> {
        let (key, bytes) = match img.source() {
            ::gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => {
                let file = uri.strip_prefix("file://").unwrap_or(uri);
                let p = self
                    .dir
                    .join(String::from_utf8_lossy(&percent_decode(file)).into_owned());
                let key = ImageKey::File(p);
                if let Some(hit) = self.images.get(&key) {
                    return hit.clone().map(|i| (key, i));
                }
                (key, read_uri(&self.dir, uri))
            }
            src => {
                let key = ImageKey::Embedded(img.index());
                if let Some(hit) = self.images.get(&key) {
                    return hit.clone().map(|i| (key, i));
                }
                let bytes = match src {
                    ::gltf::image::Source::Uri { uri, .. } => read_uri(&self.dir, uri),
                    ::gltf::image::Source::View { view, .. } => self
                        .view_bytes(&view, &format!("image {}", img.index()))
                        .map(<[u8]>::to_vec)
                        .map_err(|e| UriError::Bad(e.to_string())),
                };
                (key, bytes)
            }
        };
        let decoded = match bytes {
            Ok(b) => decode_image(&b),
            Err(UriError::Io(p, e)) => Err(format!("{}: {e}", p.display())),
            Err(UriError::Bad(m)) => Err(m),
        };
        let result = match decoded {
            Ok(i) => Some(Rc::new(i)),
            Err(e) => {
                let problem = format!("{}: image {} could not be read ({e})", self.path.display(), img.index());
                self.missing_asset(problem, "using the material's factor alone");
                None
            }
        };
        self.images.insert(key.clone(), result.clone());
        result.map(|i| (key, i))
    }

    /// The sRGB colour texture of `info`, as an index into `out.textures` (made once per image).
    pub(super) fn colour_texture(&mut self, info: &::gltf::texture::Info) -> Option<u32> {
        self.check_tex_coord(info.tex_coord());
        let (key, img) = self.image(&info.texture().source())?;
        if let Some(&t) = self.colour_textures.get(&key) {
            return Some(t);
        }
        let table: [f32; 256] = std::array::from_fn(|i| srgb_to_linear(i as u8));
        let texels = img
            .pixels()
            .map(|p| Vec3::new(table[p[0] as usize], table[p[1] as usize], table[p[2] as usize]))
            .collect();
        let path = match &key {
            ImageKey::File(p) => p.display().to_string(),
            ImageKey::Embedded(i) => format!("{} (image {i})", self.path.display()),
        };
        let t = self.out.textures.len() as u32;
        self.out.textures.push(Texture {
            path,
            width: img.width(),
            height: img.height(),
            texels,
        });
        self.colour_textures.insert(key, t);
        Some(t)
    }

    /// The mean of an image: linear values of the raw codes (`srgb = false`) or sRGB-decoded.
    pub(super) fn image_mean(&mut self, info: &::gltf::texture::Info, srgb: bool) -> Option<Vec3> {
        self.check_tex_coord(info.tex_coord());
        let (_, img) = self.image(&info.texture().source())?;
        let table: [f64; 256] = std::array::from_fn(|i| {
            if srgb {
                srgb_to_linear(i as u8) as f64
            } else {
                i as f64 / 255.0
            }
        });
        let mut sum = [0.0f64; 3];
        for p in img.pixels() {
            for c in 0..3 {
                sum[c] += table[p[c] as usize];
            }
        }
        let n = (img.width() as f64 * img.height() as f64).max(1.0);
        Some(Vec3::new((sum[0] / n) as f32, (sum[1] / n) as f32, (sum[2] / n) as f32))
    }

    pub(super) fn check_tex_coord(&mut self, set: u32) {
        if set != 0 {
            let msg = format!(
                "{}: a texture uses TEXCOORD_{set}; only TEXCOORD_0 is read, so it is used instead",
                self.path.display()
            );
            self.warn_once("texcoord", msg);
        }
    }

    /// The index in `out.materials` of a primitive's material (made once).
    pub(super) fn material(&mut self, m: ::gltf::Material) -> Result<u32> {
        if let Some(&i) = self.materials.get(&m.index()) {
            return Ok(i);
        }
        let file = self
            .path
            .file_name()
            .map_or("glTF".into(), |f| f.to_string_lossy().into_owned());
        let name = match (m.index(), m.name()) {
            (_, Some(n)) => n.to_string(),
            (Some(i), None) => format!("{file} material {i}"),
            (None, None) => format!("{file} default material"),
        };
        if matches!(
            m.alpha_mode(),
            ::gltf::material::AlphaMode::Blend | ::gltf::material::AlphaMode::Mask
        ) {
            let msg = format!(
                "{}: alphaMode BLEND/MASK is drawn opaque (first: material `{name}`)",
                self.path.display()
            );
            self.warn_once("alpha", msg);
        }
        let pbr = m.pbr_metallic_roughness();
        let [r, g, b, _] = pbr.base_color_factor();
        let mut base = Vec3::new(r, g, b);
        let mut metallic = pbr.metallic_factor();
        let mut roughness = pbr.roughness_factor();
        if let Some(info) = pbr.metallic_roughness_texture() {
            if let Some(mean) = self.image_mean(&info, false) {
                roughness *= mean.y;
                metallic *= mean.z;
            }
        }
        let check = |v: f32| v.is_finite().then_some(v.clamp(0.0, 1.0));
        let (Some(metallic), Some(roughness)) = (check(metallic), check(roughness)) else {
            return Err(self.err(format!("material `{name}`: non-finite metallic or roughness")));
        };
        if !base.is_finite() {
            return Err(self.err(format!("material `{name}`: non-finite baseColorFactor")));
        }
        base = base.clamp(Vec3::ZERO, Vec3::ONE);
        let texture = pbr.base_color_texture().and_then(|info| self.colour_texture(&info));

        let ior = m.ior().filter(|x| x.is_finite() && *x >= 1.0);
        let f0 = ior.map_or(0.04, dielectric_f0);
        let mut material = Material {
            name,
            diffuse: base * (1.0 - metallic),
            diffuse_texture: texture.filter(|_| metallic < 1.0).map(TextureId),
            specular_texture: None,
            // glTF's metal/rough specular term: GGX of α = roughness², Schlick's Fresnel.
            microfacet: MicrofacetLobe::new(
                roughness * roughness,
                roughness * roughness,
                Fresnel::Schlick {
                    f0: Vec3::splat(f0 * (1.0 - metallic)) + base * metallic,
                },
                Vec3::ONE,
            ),
            two_sided: m.double_sided(),
            ..Material::default()
        };
        if let Some(t) = texture {
            if metallic >= 0.5 {
                material.specular_texture = Some(TextureId(t));
            } else if metallic > 0.0 {
                let mean = texture_mean(&self.out.textures[t as usize]);
                material.microfacet.fresnel = Fresnel::Schlick {
                    f0: Vec3::splat(f0 * (1.0 - metallic)) + base * mean * metallic,
                };
            }
        }

        // Emission.
        let strength = m.emissive_strength().unwrap_or(1.0);
        let mut emission = Vec3::from(m.emissive_factor()) * strength;
        if let Some(info) = m.emissive_texture() {
            let msg = format!(
                "{}: emissive textures are averaged over the image (first: material `{}`)",
                self.path.display(),
                material.name
            );
            self.warn_once("emissive", msg);
            if let Some(mean) = self.image_mean(&info, true) {
                emission *= mean;
            }
        }
        if !emission.is_finite() || emission.min_element() < 0.0 {
            return Err(self.err(format!(
                "material `{}`: emission must be finite and not negative",
                material.name
            )));
        }
        material.emission = emission;

        // Transmission: a smooth dielectric.
        let transmission = m.transmission().map_or(0.0, |t| t.transmission_factor());
        if transmission * (1.0 - metallic) > 0.5 {
            material.specular_kind = Specular::Dielectric {
                eta: ior.unwrap_or(1.5),
                tint: base,
            };
        }
        let i = self.out.materials.len() as u32;
        self.out.materials.push(material);
        self.materials.insert(m.index(), i);
        Ok(i)
    }
}

/// Mean texel of a texture.
pub(super) fn texture_mean(t: &Texture) -> Vec3 {
    let sum = t.texels.iter().fold(glam::DVec3::ZERO, |s, &x| s + x.as_dvec3());
    (sum / t.texels.len().max(1) as f64).as_vec3()
}

/// Decode an image file's bytes (PNG, JPEG, TGA; format from the content).
pub(super) fn decode_image(bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .decode()
        .map_err(|e| e.to_string())?
        .to_rgb8();
    if img.width() == 0 || img.height() == 0 {
        return Err("the image is empty".into());
    }
    Ok(img)
}
