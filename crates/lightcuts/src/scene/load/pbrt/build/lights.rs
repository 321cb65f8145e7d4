//! Lights: `LightSource` point, spot, distant and `infinite` lights
//! (the environment map, with its orientation from the CTM), and the
//! emitted radiance of `AreaLightSource`.

use super::*;

impl Builder {
    /// Emitted radiance parameter `name` (default white, luminance 1) as RGB.
    pub(super) fn emitted(&mut self, p: &Params, name: &str, loc: &Loc) -> Result<Vec3> {
        Ok(match p.spectrum(name)? {
            None => Vec3::ONE,
            Some(SpecParam::Texture(_)) => {
                return Err(loc.err(format!("\"{name}\" cannot be a texture")));
            }
            Some(s) => {
                super::super::materials::spectrum_value(&s, Vec3::ONE, SpecKind::Illuminant, loc, &mut self.warnings)
            }
        })
    }

    pub(super) fn light(&mut self, d: &Directive, loc: &Loc) -> Result<()> {
        let ty = d.strings[0].as_str();
        let p = &d.params;
        let ctm = self.gs.ctm;
        let what = format!("LightSource \"{ty}\"");
        let linear = DMat3::from_mat4(ctm);
        let dir_of = |from: Vec3, to: Vec3| -> Result<Vec3> {
            let v = (linear * (to - from).as_dvec3()).normalize_or_zero().as_vec3();
            if v == Vec3::ZERO || !v.is_finite() {
                return Err(loc.err(format!("{what}: \"from\" and \"to\" must differ")));
            }
            Ok(v)
        };
        let check = |v: Vec3, key: &str| -> Result<Vec3> {
            if !v.is_finite() || v.min_element() < 0.0 {
                return Err(loc.err(format!("{what}: {key} must be finite and ≥ 0, not {v}")));
            }
            Ok(v)
        };
        match ty {
            "distant" => {
                let from = p.point3("from", Vec3::ZERO)?;
                let to = p.point3("to", Vec3::Z)?;
                let l = self.emitted(p, "L", loc)?;
                let mut scale = p.float("scale", 1.0)?;
                if let Some(e) = p.opt_float("illuminance")? {
                    scale *= e / spectrum::luminance(l).max(1e-12);
                }
                let light = SceneLight::Directional {
                    direction: dir_of(from, to)?,
                    irradiance: check(l * scale, "L·scale")?,
                };
                self.add_light(light);
            }
            "point" | "spot" => {
                let from = p.point3("from", Vec3::ZERO)?;
                let i = self.emitted(p, "I", loc)?;
                let mut scale = p.float("scale", 1.0)?;
                let position = ctm.transform_point3(from.as_dvec3()).as_vec3();
                let light = if ty == "point" {
                    if let Some(phi) = p.opt_float("power")? {
                        scale *= phi / (4.0 * std::f32::consts::PI * spectrum::luminance(i).max(1e-12));
                    }
                    SceneLight::Point {
                        position,
                        intensity: check(i * scale, "I·scale")?,
                    }
                } else {
                    let to = p.point3("to", Vec3::Z)?;
                    let cone = p.float("coneangle", 30.0)?;
                    let delta = p.float("conedelta", 5.0)?;
                    if !(cone > 0.0 && cone <= 180.0 && (0.0..=cone).contains(&delta)) {
                        return Err(loc.err(format!(
                            "{what}: \"coneangle\" must be in (0, 180] and \"conedelta\" in [0, coneangle]"
                        )));
                    }
                    let cos_outer = cone.to_radians().cos();
                    let cos_inner = (cone - delta).to_radians().cos();
                    if let Some(phi) = p.opt_float("power")? {
                        let k = 2.0 * std::f32::consts::PI * ((1.0 - cos_inner) + (cos_inner - cos_outer) / 2.0);
                        scale *= phi / (k * spectrum::luminance(i).max(1e-12));
                    }
                    SceneLight::Spot {
                        position,
                        direction: dir_of(from, to)?,
                        intensity: check(i * scale, "I·scale")?,
                        cos_inner,
                        cos_outer,
                    }
                };
                self.add_light(light);
            }
            "infinite" => {
                let scale = p.float("scale", 1.0)?;
                let file = p.string("filename")?;
                let l = if p.has("L") {
                    Some(self.emitted(p, "L", loc)?)
                } else {
                    None
                };
                if p.has("illuminance") {
                    p.find("illuminance");
                    self.warnings.once(
                        "infinite illuminance",
                        format!("{loc}: {what}: \"illuminance\" is not supported; \"scale\" is used as is"),
                    );
                }
                if p.find("portal").is_some() {
                    self.warnings.once(
                        "portal",
                        format!("{loc}: {what}: \"portal\" is not supported (the light is used without it)"),
                    );
                }
                let source = match (file, l) {
                    (Some(f), l) => {
                        if l.is_some() {
                            self.warnings.push(format!(
                                "{loc}: {what} gives both \"L\" and \"filename\"; the image is used"
                            ));
                        }
                        let dirs: Vec<PathBuf> = self.dirs(loc).into_iter().map(Path::to_path_buf).collect();
                        let refs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
                        PathOrConst::File(super::super::images::resolve_texture(&refs, &f), scale)
                    }
                    (None, l) => PathOrConst::Const(l.unwrap_or(Vec3::ONE) * scale),
                };
                if self.mode == Mode::Mesh {
                    self.ignored_lights += 1;
                } else if self.env.is_some() {
                    self.warnings.push(format!(
                        "{loc}: a second infinite light is ignored (one environment per scene)"
                    ));
                } else {
                    self.env = Some((source, ctm, loc.clone()));
                }
            }
            "goniometric" | "projection" => {
                self.warnings.once(
                    format!("light {ty}"),
                    format!("{loc}: {what} is not supported and was skipped"),
                );
                for q in &p.list {
                    p.find(&q.name);
                }
            }
            other => {
                return Err(loc.err(format!(
                    "unknown light \"{other}\" (supported: distant, infinite, point, spot)"
                )))
            }
        }
        self.report_unused(&what, p);
        Ok(())
    }

    pub(super) fn add_light(&mut self, light: SceneLight) {
        match self.mode {
            Mode::Scene => self.lights.push(light),
            Mode::Mesh => self.ignored_lights += 1,
        }
    }

    /// The environment light of an `infinite` light.
    pub(super) fn environment(&mut self, source: PathOrConst, ctm: DMat4, loc: &Loc) -> EnvOut {
        let env_from_world = rotation_part(DMat3::from_mat4(ctm)).inverse().as_mat3();
        let constant = |scale: Vec3| EnvOut {
            texture: None,
            mapping: EnvMapping::EqualAreaOctahedral,
            env_from_world,
            scale,
        };
        match source {
            PathOrConst::Const(l) => constant(l),
            PathOrConst::File(resolved, scale) => {
                let path = match resolved {
                    Resolved::Found(p) => p,
                    Resolved::Substitute(p) => {
                        self.warnings.push(format!(
                            "{loc}: environment image missing; using {} (same name, another format)",
                            p.display()
                        ));
                        p
                    }
                    Resolved::Missing(p) => {
                        self.warnings.asset(
                            format!("{loc}: environment image {} not found", p.display()),
                            format_args!("the environment is a constant {scale}"),
                        );
                        return constant(Vec3::splat(scale));
                    }
                };
                match crate::scene::load::texture::load(&path) {
                    Ok(t) => {
                        let mapping = if t.width == t.height {
                            EnvMapping::EqualAreaOctahedral
                        } else {
                            if t.width != 2 * t.height {
                                self.warnings.push(format!(
                                    "{loc}: environment image {} is {}×{}: neither square (octahedral) nor 2:1; \
                                     read as equirectangular",
                                    path.display(),
                                    t.width,
                                    t.height
                                ));
                            }
                            EnvMapping::Equirectangular
                        };
                        EnvOut {
                            texture: Some(t),
                            mapping,
                            env_from_world,
                            scale: Vec3::splat(scale),
                        }
                    }
                    Err(e) => {
                        self.warnings.asset(
                            format!("{loc}: cannot read environment image {}: {e}", path.display()),
                            format_args!("the environment is a constant {scale}"),
                        );
                        constant(Vec3::splat(scale))
                    }
                }
            }
        }
    }
}

/// The orthogonal factor of `m` (polar decomposition by Newton iteration):
/// its rotation (or rotation with reflection) without scale or shear.
fn rotation_part(m: DMat3) -> DMat3 {
    let mut q = m;
    if !q.is_finite() || q.determinant().abs() < 1e-300 {
        return DMat3::IDENTITY;
    }
    for _ in 0..30 {
        let next = (q + q.inverse().transpose()) * 0.5;
        let done = (next - q).to_cols_array().iter().map(|x| x.abs()).fold(0.0, f64::max) < 1e-12;
        q = next;
        if done {
            break;
        }
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    pub(super) fn rotation_part_strips_scale_and_keeps_reflection() {
        let r = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
        let m = r * DMat3::from_diagonal(DVec3::new(2.0, 2.0, 2.0));
        let q = rotation_part(m);
        assert!((q - r).to_cols_array().iter().all(|x| x.abs() < 1e-9));
        let mirror = DMat3::from_cols(DVec3::new(-1.0, 0.0, 0.0), DVec3::new(0.0, 0.0, -1.0), DVec3::Y) * 3.0;
        let q = rotation_part(mirror);
        assert!((q.determinant() + 1.0).abs() < 1e-9);
        assert!((q * DVec3::X - DVec3::new(-1.0, 0.0, 0.0)).length() < 1e-9);
    }
}
