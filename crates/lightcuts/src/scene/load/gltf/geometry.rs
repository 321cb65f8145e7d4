//! Walking the node hierarchy: world transforms, cameras, punctual lights,
//! and each mesh primitive's accessors decoded into positions, normals, uvs
//! and triangles.

use super::*;

/// Bytes per component.
pub(super) fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

/// One component (`b` holds exactly its bytes), normalised to [0, 1] / [−1, 1] if asked.
pub(super) fn component(b: &[u8], t: DataType, normalized: bool) -> f64 {
    let (v, max) = match t {
        DataType::I8 => (b[0] as i8 as f64, 127.0),
        DataType::U8 => (b[0] as f64, 255.0),
        DataType::I16 => (i16::from_le_bytes([b[0], b[1]]) as f64, 32767.0),
        DataType::U16 => (u16::from_le_bytes([b[0], b[1]]) as f64, 65535.0),
        DataType::U32 => (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64, 4294967295.0),
        DataType::F32 => return f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    };
    if normalized {
        (v / max).max(-1.0)
    } else {
        v
    }
}

impl Reader<'_> {
    /// Add a warning unless the same text was given already.
    pub(super) fn warn(&mut self, msg: String) {
        if !self.out.warnings.contains(&msg) {
            self.out.warnings.push(msg);
        }
    }
    /// Add a missing or unreadable asset: `problem` (for the error when
    /// missing assets are refused) and the warning `problem; fallback`.
    pub(super) fn missing_asset(&mut self, problem: String, fallback: &str) {
        self.warn(format!("{problem}; {fallback}"));
        if !self.out.missing_assets.contains(&problem) {
            self.out.missing_assets.push(problem);
        }
    }
    /// Add a warning for `topic` only the first time.
    pub(super) fn warn_once(&mut self, topic: &'static str, msg: String) {
        if !self.warned.contains(&topic) {
            self.warned.push(topic);
            self.warn(msg);
        }
    }
    pub(super) fn err(&self, msg: String) -> Error {
        Error::parse(self.path, None, msg)
    }

    /// One node: its mesh, light and camera under world transform `world`.
    pub(super) fn node(&mut self, node: &::gltf::Node, world: Mat4) -> Result<()> {
        if let Some(mesh) = node.mesh() {
            if node.skin().is_some() {
                let msg = format!(
                    "{}: skinning is ignored (meshes are drawn in their bind pose)",
                    self.path.display()
                );
                self.warn_once("skin", msg);
            }
            self.mesh(&mesh, world)?;
        }
        if let Some(light) = node.light() {
            self.light(&light, node.index(), world);
        }
        if let Some(camera) = node.camera() {
            self.cameras_seen += 1;
            if self.camera.is_none() {
                self.camera(&camera, node.index(), world);
            }
        }
        Ok(())
    }

    pub(super) fn camera(&mut self, camera: &::gltf::Camera, node: usize, world: Mat4) {
        let p = match camera.projection() {
            ::gltf::camera::Projection::Perspective(p) => p,
            ::gltf::camera::Projection::Orthographic(_) => {
                let msg = format!(
                    "{}: orthographic camera {} (node {node}) is not supported; skipped",
                    self.path.display(),
                    camera.index()
                );
                self.warn(msg);
                return;
            }
        };
        let yfov = p.yfov();
        let position = world.transform_point3(Vec3::ZERO);
        let forward = world.transform_vector3(-Vec3::Z).normalize_or_zero();
        let up = world.transform_vector3(Vec3::Y);
        let aspect = p.aspect_ratio();
        let usable = yfov > 0.0
            && yfov < std::f32::consts::PI
            && position.is_finite()
            && forward != Vec3::ZERO
            && forward.cross(up).length() > 1e-6 * up.length()
            && aspect.is_none_or(|a| a.is_finite() && a > 0.0);
        if !usable {
            let msg = format!(
                "{}: camera {} (node {node}) has a degenerate transform, yfov or aspect ratio; skipped",
                self.path.display(),
                camera.index()
            );
            self.warn(msg);
            return;
        }
        let film = match aspect {
            Some(a) => Film {
                width: ((720.0 * a).round() as u32).clamp(1, 16384),
                height: 720,
            },
            None => Film {
                width: 1280,
                height: 720,
            },
        };
        let cam = Camera {
            position,
            look_at: position + forward,
            up,
            fov_y_deg: yfov.to_degrees(),
            fov_axis: FovAxis::Vertical,
            // A mirroring transform maps the camera's +x to −(forward × up).
            mirror_x: Mat3::from_mat4(world).determinant() < 0.0,
            aperture_radius: 0.0,
            focus_distance: None,
        };
        self.camera = Some((cam, film));
    }

    pub(super) fn light(&mut self, light: &::gltf::khr_lights_punctual::Light, node: usize, world: Mat4) {
        use ::gltf::khr_lights_punctual::Kind;
        let power = Vec3::from(light.color()) * light.intensity();
        let position = world.transform_point3(Vec3::ZERO);
        let direction = world.transform_vector3(-Vec3::Z).normalize_or_zero();
        let skip = |r: &mut Self, why: &str| {
            let msg = format!(
                "{}: light {} (node {node}) {why}; skipped",
                r.path.display(),
                light.index()
            );
            r.warn(msg);
        };
        if !power.is_finite() || power.min_element() < 0.0 {
            return skip(self, "has a negative or non-finite intensity or colour");
        }
        let needs_direction = !matches!(light.kind(), Kind::Point);
        if !position.is_finite() || (needs_direction && (direction == Vec3::ZERO || !direction.is_finite())) {
            return skip(self, "has a degenerate transform");
        }
        let l = match light.kind() {
            Kind::Point => SceneLight::Point {
                position,
                intensity: power,
            },
            Kind::Directional => SceneLight::Directional {
                direction,
                irradiance: power,
            },
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let outer = outer_cone_angle.clamp(1e-4, std::f32::consts::FRAC_PI_2);
                let inner = inner_cone_angle.clamp(0.0, outer);
                if !(outer_cone_angle.is_finite() && inner_cone_angle.is_finite()) {
                    return skip(self, "has non-finite cone angles");
                }
                SceneLight::Spot {
                    position,
                    direction,
                    intensity: power,
                    cos_inner: inner.cos(),
                    cos_outer: outer.cos(),
                }
            }
        };
        self.lights.push(l);
    }

    /// Append every triangle primitive of `mesh` under `world`.
    pub(super) fn mesh(&mut self, mesh: &::gltf::Mesh, world: Mat4) -> Result<()> {
        let linear = Mat3::from_mat4(world);
        let normal_matrix = linear.inverse().transpose();
        let flip = linear.determinant() < 0.0;
        let mesh_name = match mesh.name() {
            Some(n) => format!("mesh {} `{n}`", mesh.index()),
            None => format!("mesh {}", mesh.index()),
        };
        for prim in mesh.primitives() {
            let what = format!("{mesh_name} primitive {}", prim.index());
            let mode = prim.mode();
            if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
                let msg = format!(
                    "{}: point and line primitives are skipped (first: {what}, mode {mode:?})",
                    self.path.display()
                );
                self.warn_once("mode", msg);
                continue;
            }
            if prim.morph_targets().len() > 0 {
                let msg = format!(
                    "{}: morph targets are ignored (the base shape is drawn)",
                    self.path.display()
                );
                self.warn_once("morph", msg);
            }
            let Some(pos_acc) = prim.get(&::gltf::Semantic::Positions) else {
                let msg = format!("{}: {what} has no POSITION; skipped", self.path.display());
                self.warn(msg);
                continue;
            };
            let positions = self.vectors::<3>(&pos_acc, &format!("POSITION of {what}"))?;
            let n = positions.len();
            let normals = match prim.get(&::gltf::Semantic::Normals) {
                Some(a) => Some(self.vectors::<3>(&a, &format!("NORMAL of {what}"))?),
                None => None,
            };
            let uvs = match prim.get(&::gltf::Semantic::TexCoords(0)) {
                Some(a) => Some(self.vectors::<2>(&a, &format!("TEXCOORD_0 of {what}"))?),
                None => None,
            };
            for (name, len) in [
                ("NORMAL", normals.as_ref().map(Vec::len)),
                ("TEXCOORD_0", uvs.as_ref().map(Vec::len)),
            ] {
                if let Some(len) = len.filter(|&l| l != n) {
                    return Err(self.err(format!("{what}: {name} has {len} entries but POSITION has {n}")));
                }
            }
            let indices: Vec<u32> = match prim.indices() {
                Some(a) => self.indices(&a, &format!("indices of {what}"), n)?,
                None => (0..n as u32).collect(),
            };
            let triangles = triangulate(mode, &indices);
            let material = self.material(prim.material())?;

            let base = self.out.positions.len();
            if base + n > u32::MAX as usize {
                return Err(self.err("too many vertices (more than 2^32)".into()));
            }
            let base = base as u32;
            self.out
                .positions
                .extend(positions.iter().map(|&p| world.transform_point3(Vec3::from(p))));
            match normals {
                Some(ns) => self
                    .out
                    .normals
                    .extend(ns.iter().map(|&v| (normal_matrix * Vec3::from(v)).normalize_or_zero())),
                None => self.out.normals.extend(std::iter::repeat_n(Vec3::ZERO, n)),
            }
            match uvs {
                Some(uv) => self.out.uvs.extend(uv.iter().map(|&[u, v]| Vec2::new(u, 1.0 - v))),
                None => self.out.uvs.extend(std::iter::repeat_n(Vec2::ZERO, n)),
            }
            for t in triangles {
                let [a, b, c] = t.map(|i| i + base);
                self.out.indices.push(if flip { [a, c, b] } else { [a, b, c] });
                self.out.material.push(material);
            }
        }
        Ok(())
    }

    /// The bytes of buffer view `view`, checked against its buffer.
    pub(super) fn view_bytes(&self, view: &::gltf::buffer::View, what: &str) -> Result<&[u8]> {
        let b = view.buffer().index();
        let buf = self.buffers.get(b).map(Vec::as_slice).unwrap_or(&[]);
        let start = view.offset();
        let end = start.checked_add(view.length());
        end.and_then(|end| buf.get(start..end)).ok_or_else(|| {
            self.err(format!(
                "{what}: bufferView {} (bytes {start}..{}) lies outside buffer {b} ({} bytes)",
                view.index(),
                start.saturating_add(view.length()),
                buf.len()
            ))
        })
    }

    /// An accessor's elements as `count × dims` numbers (normalised integers
    /// mapped to [0, 1] / [−1, 1]), sparse substitutions applied.
    pub(super) fn accessor(&self, acc: &::gltf::Accessor, what: &str) -> Result<(usize, Vec<f64>)> {
        let what = format!("accessor {} ({what})", acc.index());
        let dims = match acc.dimensions() {
            Dimensions::Scalar => 1,
            Dimensions::Vec2 => 2,
            Dimensions::Vec3 => 3,
            Dimensions::Vec4 => 4,
            d => return Err(self.err(format!("{what}: a {d:?} accessor is not vertex data"))),
        };
        let ty = acc.data_type();
        let cs = component_size(ty);
        let elem = cs * dims;
        let count = acc.count();
        let norm = acc.normalized();
        let beyond = |v: usize| {
            self.err(format!(
                "{what}: its {count} elements reach beyond the end of bufferView {v}"
            ))
        };
        let mut out = Vec::new();
        match acc.view() {
            Some(view) => {
                let bytes = self.view_bytes(&view, &what)?;
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(self.err(format!(
                        "{what}: bufferView {} has byteStride {stride}, less than the element size {elem}",
                        view.index()
                    )));
                }
                if count > 0 {
                    let needed = stride
                        .checked_mul(count - 1)
                        .and_then(|x| x.checked_add(elem))
                        .and_then(|x| x.checked_add(acc.offset()));
                    if needed.is_none_or(|x| x > bytes.len()) {
                        return Err(beyond(view.index()));
                    }
                }
                out.reserve(count * dims);
                for i in 0..count {
                    let at = acc.offset() + i * stride;
                    let e = bytes.get(at..at + elem).ok_or_else(|| beyond(view.index()))?;
                    out.extend(e.chunks_exact(cs).map(|c| component(c, ty, norm)));
                }
            }
            None => {
                if count > 1 << 22 {
                    return Err(self.err(format!("{what}: {count} elements without a bufferView is too many")));
                }
                out = vec![0.0; count * dims];
            }
        }
        if let Some(sparse) = acc.sparse() {
            let k = sparse.count();
            let idx = sparse.indices();
            let isz = match idx.index_type() {
                ::gltf::accessor::sparse::IndexType::U8 => 1,
                ::gltf::accessor::sparse::IndexType::U16 => 2,
                ::gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let ity = match isz {
                1 => DataType::U8,
                2 => DataType::U16,
                _ => DataType::U32,
            };
            let iview = idx.view();
            let ibytes = self.view_bytes(&iview, &what)?;
            let ib = k
                .checked_mul(isz)
                .and_then(|n| n.checked_add(idx.offset()))
                .and_then(|end| ibytes.get(idx.offset()..end))
                .ok_or_else(|| beyond(iview.index()))?;
            let vals = sparse.values();
            let vview = vals.view();
            let vbytes = self.view_bytes(&vview, &what)?;
            let vb = k
                .checked_mul(elem)
                .and_then(|n| n.checked_add(vals.offset()))
                .and_then(|end| vbytes.get(vals.offset()..end))
                .ok_or_else(|| beyond(vview.index()))?;
            for (ic, vc) in ib.chunks_exact(isz).zip(vb.chunks_exact(elem)) {
                let i = component(ic, ity, false) as usize;
                if i >= count {
                    return Err(self.err(format!("{what}: sparse index {i} is not below the count {count}")));
                }
                for (j, c) in vc.chunks_exact(cs).enumerate() {
                    out[i * dims + j] = component(c, ty, norm);
                }
            }
        }
        Ok((dims, out))
    }

    /// A `VECn` float attribute.
    pub(super) fn vectors<const N: usize>(&self, acc: &::gltf::Accessor, what: &str) -> Result<Vec<[f32; N]>> {
        let (dims, v) = self.accessor(acc, what)?;
        if dims != N {
            return Err(self.err(format!(
                "accessor {} ({what}) has {dims} components per element, not {N}",
                acc.index()
            )));
        }
        Ok(v.chunks_exact(N)
            .map(|c| std::array::from_fn(|i| c[i] as f32))
            .collect())
    }

    /// Vertex indices, each checked against the vertex count `n`.
    pub(super) fn indices(&self, acc: &::gltf::Accessor, what: &str, n: usize) -> Result<Vec<u32>> {
        if !matches!(acc.data_type(), DataType::U8 | DataType::U16 | DataType::U32) || acc.normalized() {
            return Err(self.err(format!(
                "accessor {} ({what}) must hold unsigned integers, not {:?}",
                acc.index(),
                acc.data_type()
            )));
        }
        let (dims, v) = self.accessor(acc, what)?;
        if dims != 1 {
            return Err(self.err(format!("accessor {} ({what}) must be SCALAR", acc.index())));
        }
        v.into_iter()
            .map(|x| {
                let i = x as u32;
                if (i as usize) < n {
                    Ok(i)
                } else {
                    Err(self.err(format!(
                        "accessor {} ({what}): vertex index {i} is out of range (the primitive has {n} vertices)",
                        acc.index()
                    )))
                }
            })
            .collect()
    }
}

/// Triangles of a primitive's index list (strips and fans as the glTF spec orders them).
pub(super) fn triangulate(mode: Mode, v: &[u32]) -> Vec<[u32; 3]> {
    let n = v.len();
    match mode {
        Mode::TriangleStrip => (0..n.saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [v[i], v[i + 1], v[i + 2]]
                } else {
                    [v[i], v[i + 2], v[i + 1]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..n.saturating_sub(1)).map(|i| [v[i], v[i + 1], v[0]]).collect(),
        _ => v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}
