//! Shapes and the end of the file: `Shape` records a job under the current
//! transform, material and area light; [`Builder::finish`] resolves the
//! materials, loads the PLY meshes and images in parallel and puts every
//! triangle into one world-space mesh.

use super::*;

impl Builder {
    pub(super) fn shape(&mut self, d: &Directive, loc: &Loc) -> Result<()> {
        let ty = d.strings[0].as_str();
        let p = &d.params;
        let what = format!("Shape \"{ty}\"");
        let err = |msg: String| loc.err(format!("{what}: {msg}"));
        // A mesh builder's error at a line of the file, or as it is.
        let shape_err = |e| match e {
            shapes::ShapeError::At(line, msg) => Loc {
                file: loc.file.clone(),
                line,
            }
            .err(format!("{what}: {msg}")),
            shapes::ShapeError::Other(e) => e,
        };
        let (geom, rule, label) = match ty {
            "plymesh" => {
                let f = p
                    .string("filename")?
                    .ok_or_else(|| err("needs \"string filename\"".into()))?;
                let path = self.resolve(&f, loc);
                (Geom::Ply(path), Rule::Mesh, format!("{what} \"{f}\""))
            }
            "trianglemesh" => (
                Geom::Mesh(Arc::new(shapes::triangle_mesh(p).map_err(shape_err)?)),
                Rule::Mesh,
                what.clone(),
            ),
            "bilinearmesh" => (
                Geom::Mesh(Arc::new(shapes::bilinear_mesh(p).map_err(shape_err)?)),
                Rule::Mesh,
                what.clone(),
            ),
            "disk" => (
                Geom::Mesh(Arc::new(shapes::disk(p).map_err(&err)?)),
                Rule::Quadric,
                what.clone(),
            ),
            "sphere" => (
                Geom::Mesh(Arc::new(shapes::sphere(p).map_err(&err)?)),
                Rule::Quadric,
                what.clone(),
            ),
            other => {
                return Err(loc.err(format!("unknown shape \"{other}\" (supported: {SHAPE_TYPES})")));
            }
        };
        let alpha = p.float_tex("alpha")?.filter(|a| *a != FloatParam::Const(1.0));
        p.find("emission");
        self.report_unused(&what, p);
        let mut job = ShapeJob {
            geom,
            rule,
            ctm: self.gs.ctm,
            reverse: self.gs.reverse,
            material: self.gs.material.clone(),
            area: self.gs.area,
            loc: loc.clone(),
            what: label,
            alpha,
        };
        if let Some((_, jobs)) = &mut self.object {
            if job.area.is_some() {
                self.warnings.once(
                    "instanced area light",
                    format!("{loc}: area lights inside object instances are not supported (as in pbrt-v4): the shape does not emit"),
                );
                job.area = None;
            }
            jobs.push(job);
        } else {
            self.shapes.push(job);
        }
        Ok(())
    }

    /// A shape's `alpha` into `m.maps` (pbrt-v4: a float or a float texture;
    /// the texture is read with pbrt's default encoding, linear except for
    /// PNG files). The texture's uv mapping applies when the material has no
    /// colour texture of its own; otherwise the colour texture's (one mapping
    /// per material), with a warning when they differ.
    fn alpha_mask(
        &mut self,
        a: &FloatParam,
        m: &mut Material,
        map: &mut Option<UvMap>,
        loc: &Loc,
        what: &str,
        images: &mut Images,
    ) -> Result<()> {
        match a {
            FloatParam::Const(x) => {
                if !(x.is_finite()) {
                    return Err(loc.err(format!("{what}: \"alpha\" must be a number in [0, 1], not {x}")));
                }
                m.maps.alpha = x.clamp(0.0, 1.0);
            }
            FloatParam::Texture(t) => {
                let Some((def, tloc)) = self
                    .mats
                    .float_textures
                    .get(t)
                    .or_else(|| self.mats.spectrum_textures.get(t))
                else {
                    return Err(loc.err(format!("{what}: \"alpha\" names texture \"{t}\", which is not defined")));
                };
                let tmap = match def {
                    TexDef::Image {
                        path,
                        scale,
                        invert,
                        map: tmap,
                    } => {
                        let png = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
                        let slot = images.file_encoded(path, *invert, !png, format!("{tloc}: texture \"{t}\""));
                        m.maps.alpha = *scale;
                        m.maps.alpha_texture = Some(TextureId(slot as u32));
                        Some(*tmap)
                    }
                    TexDef::Checker { tex1, tex2, map: tmap } => {
                        m.maps.alpha = 1.0;
                        m.maps.alpha_texture = Some(TextureId(images.checker(*tex1, *tex2) as u32));
                        Some(UvMap {
                            scale: tmap.scale * 0.5,
                            delta: tmap.delta * 0.5,
                        })
                    }
                    TexDef::Constant(c) => {
                        m.maps.alpha = ((c.x + c.y + c.z) / 3.0).clamp(0.0, 1.0);
                        None
                    }
                    // Reported where the texture was defined.
                    TexDef::Unusable => None,
                };
                if let Some(tmap) = tmap {
                    match map {
                        None => *map = Some(tmap),
                        Some(existing) if *existing == tmap => {}
                        Some(_) => self.warnings.once(
                            "alpha mapping",
                            format!("{loc}: {what}: the alpha texture's uv scale/offset differs from the material's colour texture; using the colour texture's"),
                        ),
                    }
                }
            }
        }
        m.name = format!("{} (alpha-masked)", m.name);
        Ok(())
    }

    /// The material definition a reference ends at (`mix` followed to one of its materials).
    pub(super) fn resolve_material(&mut self, r: &MatRef) -> Result<Option<usize>> {
        let mut idx = match r {
            MatRef::Default => return Ok(None),
            MatRef::Def(i) => *i,
            MatRef::Named(name, loc) => *self
                .mats
                .named
                .get(name)
                .ok_or_else(|| loc.err(format!("NamedMaterial \"{name}\" is not defined")))?,
        };
        for _ in 0..32 {
            let def = &self.mats.defs[idx];
            if def.ty != "mix" {
                return Ok(Some(idx));
            }
            let loc = def.loc.clone();
            let names = def
                .params
                .strings("materials")?
                .filter(|v| v.len() == 2)
                .ok_or_else(|| loc.err("a mix material needs \"string materials\" with two names"))?;
            let amount = match def.params.float_tex("amount")? {
                Some(super::super::parser::FloatParam::Const(a)) => a,
                Some(_) => {
                    self.warnings.once(
                        "mix amount texture",
                        format!("{loc}: a textured mix \"amount\" is taken as 0.5"),
                    );
                    0.5
                }
                None => 0.5,
            };
            let pick = usize::from(amount > 0.5);
            self.warnings.once(
                format!("mix {}", def.name),
                format!(
                    "{loc}: mix material \"{}\" is rendered as its {} material \"{}\" (amount {amount})",
                    def.name,
                    if pick == 0 { "first" } else { "second" },
                    names[pick]
                ),
            );
            idx = *self
                .mats
                .named
                .get(&names[pick])
                .ok_or_else(|| loc.err(format!("mix: material \"{}\" is not defined", names[pick])))?;
        }
        Err(self.mats.defs[idx]
            .loc
            .err("mix materials refer to each other in a cycle"))
    }

    /// The camera from the recorded definition (pbrt's default when there is none).
    pub(super) fn build_camera(&self) -> Result<Camera> {
        let (cfw, fov, lens, focal, loc) = match &self.camera {
            Some(c) => (
                c.camera_from_world,
                c.fov,
                c.lens_radius,
                c.focal_distance,
                Some(&c.loc),
            ),
            None => (DMat4::IDENTITY, 90.0, 0.0, 1e6, None),
        };
        let singular = || match loc {
            Some(l) => l.err("Camera: the camera transform is singular"),
            None => Error::parse(PathBuf::from("<pbrt camera>"), None, "the camera transform is singular"),
        };
        if !cfw.is_finite() || cfw.determinant().abs() < 1e-300 {
            return Err(singular());
        }
        let wfc = cfw.inverse();
        let position = wfc.transform_point3(DVec3::ZERO);
        let forward = wfc.transform_vector3(DVec3::Z).normalize_or_zero();
        let up = wfc.transform_vector3(DVec3::Y);
        let right = wfc.transform_vector3(DVec3::X);
        if forward == DVec3::ZERO || forward.cross(up).length() < 1e-9 * up.length() || !position.is_finite() {
            return Err(singular());
        }
        // Image +x is camera +x; our camera's unmirrored right is forward × up.
        let mirror_x = right.dot(up.cross(forward)) > 0.0;
        Ok(Camera {
            position: position.as_vec3(),
            look_at: (position + forward).as_vec3(),
            up: up.normalize().as_vec3(),
            fov_y_deg: fov,
            fov_axis: FovAxis::Shorter,
            mirror_x,
            aperture_radius: lens,
            focus_distance: (lens > 0.0).then_some(focal),
        })
    }

    pub(super) fn finish(mut self) -> Result<Output> {
        let camera = self.build_camera()?;
        let film = self.film.unwrap_or(Film {
            width: 1280,
            height: 720,
        });

        // Materials of the shapes: (definition, area light, alpha) → local material.
        let mut images = Images::default();
        let mut converted: HashMap<Option<usize>, Converted> = HashMap::new();
        // (definition, area light, alpha mask) → local material.
        type LocalKey = (Option<usize>, Option<usize>, Option<String>);
        let mut local: HashMap<LocalKey, u32> = HashMap::new();
        let mut materials: Vec<Material> = Vec::new();
        let mut maps = Vec::new();
        let shapes = std::mem::take(&mut self.shapes);
        let mut jobs: Vec<(ShapeJob, u32)> = Vec::with_capacity(shapes.len());
        for job in shapes {
            let def = self.resolve_material(&job.material)?;
            if let std::collections::hash_map::Entry::Vacant(e) = converted.entry(def) {
                let c = self
                    .mats
                    .convert(def.map(|i| &self.mats.defs[i]), &mut images, &mut self.warnings)?;
                e.insert(c);
            }
            let c = &converted[&def];
            if c.invisible {
                continue;
            }
            let key = (def, job.area, job.alpha.as_ref().map(|a| format!("{a:?}")));
            let id = match local.get(&key) {
                Some(&id) => id,
                None => {
                    let mut m = c.material.clone();
                    let mut map = c.map;
                    if let Some(a) = &job.alpha {
                        self.alpha_mask(a, &mut m, &mut map, &job.loc, &job.what, &mut images)?;
                    }
                    if let Some(a) = job.area {
                        let light = self.area_lights[a];
                        m.emission = light.emission;
                        m.two_sided = light.two_sided;
                        m.name = format!("{} (emitter)", m.name);
                    }
                    materials.push(m);
                    maps.push(map);
                    let id = (materials.len() - 1) as u32;
                    local.insert(key, id);
                    id
                }
            };
            jobs.push((job, id));
        }

        // PLY files (each once) and images, in parallel.
        let mut ply_paths: Vec<PathBuf> = Vec::new();
        let mut ply_index: HashMap<PathBuf, usize> = HashMap::new();
        for (job, _) in &jobs {
            if let Geom::Ply(p) = &job.geom {
                if !ply_index.contains_key(p) {
                    ply_index.insert(p.clone(), ply_paths.len());
                    ply_paths.push(p.clone());
                }
            }
        }
        let mut warnings = std::mem::take(&mut self.warnings);
        let (plys, ()) = rayon::join(
            || crate::scene::load::ply::load_many(&ply_paths),
            || images.load_all(&mut warnings),
        );
        self.warnings = warnings;
        let mut meshes: Vec<Option<(Arc<ObjMesh>, usize)>> = Vec::with_capacity(plys.len());
        let mut ply_results = plys.into_iter();
        for (i, path) in ply_paths.iter().enumerate() {
            let r = ply_results.next().expect("one result per path");
            match r {
                Ok(data) => {
                    for w in data.warnings.iter() {
                        self.warnings.push(w.clone());
                    }
                    let skipped = data.skipped_degenerate;
                    meshes.push(Some((Arc::new(ObjMesh::from_mesh_data(data)), skipped)));
                }
                Err(e) => {
                    let (job, _) = jobs
                        .iter()
                        .find(|(j, _)| matches!(&j.geom, Geom::Ply(p) if p == path))
                        .expect("a job names it");
                    let _ = i;
                    return Err(job.loc.err(format!("{}: {e}", job.what)));
                }
            }
        }

        // Every triangle into one mesh.
        let mut data = MeshData::default();
        for (job, id) in &jobs {
            let (mesh, skipped) = match &job.geom {
                Geom::Ply(p) => {
                    let (m, s) = meshes[ply_index[p]].as_ref().expect("loaded");
                    (m.clone(), *s)
                }
                Geom::Mesh(m) => (m.clone(), 0),
            };
            data.skipped_degenerate += skipped;
            let m = f32_mat(job.ctm);
            let det = glam::Mat3::from_mat4(m).determinant();
            if !m.is_finite() || !det.is_finite() || det == 0.0 {
                self.warnings.push(format!(
                    "{}: {}: its transform is singular (a zero scale); the shape is skipped",
                    job.loc, job.what
                ));
                data.skipped_degenerate += mesh.indices.len();
                continue;
            }
            shapes::append(&mut data, &mesh, m, job.reverse, job.rule, *id, maps[*id as usize])
                .map_err(|msg| job.loc.err(format!("{}: {msg}", job.what)))?;
        }
        data.materials = materials;
        data.textures = images
            .slots
            .into_iter()
            .map(|s| match s {
                Slot::Ready(t) => t,
                Slot::Pending { .. } | Slot::Coated { .. } => unreachable!("every image was loaded"),
            })
            .collect();
        if self.mode == Mode::Mesh && self.ignored_lights > 0 {
            self.warnings.push(format!(
                "{}: its {} light source(s) other than area lights (and its camera) are ignored when it is used as a mesh",
                self.main_file.display(),
                self.ignored_lights
            ));
        }

        // The environment.
        let env = self.env.take();
        let environment = env.map(|(source, ctm, loc)| self.environment(source, ctm, &loc));
        data.warnings = self.warnings.list;
        data.missing_assets = self.warnings.assets;
        Ok(Output {
            camera,
            film,
            data,
            lights: self.lights,
            environment,
        })
    }
}
