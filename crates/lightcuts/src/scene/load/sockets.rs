//! `[[socket]]` tables: each socket's box and variants (loaded like
//! `[[mesh]]` tables into the socket, not the scene's mesh), and the checks
//! that variants stay in their boxes and static triangles out of them.

use super::*;

/// One `[[socket]]`: its box checked, each variant's meshes loaded (in world
/// space) and checked to lie inside the box.
pub(super) fn load_socket(
    scene: &mut Scene,
    entry: &Spanned<SocketDesc>,
    base: &Path,
    path: &Path,
    src: &str,
) -> Result<()> {
    let err = |span: std::ops::Range<usize>, msg: String| Error::parse(path, Some(line_of(src, span.start)), msg);
    let d = entry.get_ref();
    let name = d.name.get_ref().clone();
    if name.is_empty() {
        return Err(err(d.name.span(), "[[socket]] `name` must not be empty".into()));
    }
    if let Some(other) = scene.sockets.iter().find(|s| s.name == name) {
        return Err(err(
            d.name.span(),
            format!(
                "[[socket]] `{}`: the name is already used by another socket",
                other.name
            ),
        ));
    }
    let (min, max) = (Vec3::from(*d.min.get_ref()), Vec3::from(*d.max.get_ref()));
    if !min.is_finite() || !max.is_finite() {
        return Err(err(
            d.min.span(),
            format!("[[socket]] `{name}`: `min` and `max` must be finite"),
        ));
    }
    if !min.cmplt(max).all() {
        return Err(err(
            d.max.span(),
            format!("[[socket]] `{name}`: `min` must be less than `max` on every axis (min {min}, max {max})"),
        ));
    }
    let mut socket = Socket::new(name.clone(), crate::math::Aabb { min, max });
    if let Some(t) = &d.tolerance {
        let tol = *t.get_ref();
        if !(tol > 0.0 && tol.is_finite()) {
            return Err(err(
                t.span(),
                format!("[[socket]] `{name}`: `tolerance` must be a finite number > 0, not {tol}"),
            ));
        }
        socket.abs_tolerance = Some(tol);
    }
    for ventry in &d.variants {
        let v = ventry.get_ref();
        let vname = v.name.get_ref().clone();
        if vname.is_empty() {
            return Err(err(
                v.name.span(),
                format!("[[socket.variant]] of socket `{name}`: `name` must not be empty"),
            ));
        }
        if socket.variant(&vname).is_some() {
            let why = if vname == crate::scene::socket::EMPTY_VARIANT {
                "`empty` is reserved (the empty variant always exists)"
            } else {
                "the name is already used in this socket"
            };
            return Err(err(v.name.span(), format!("socket `{name}` variant `{vname}`: {why}")));
        }
        // Load into a scratch scene, then keep its content.
        let mut part = Scene::new(
            scene.name.clone(),
            scene.camera,
            scene.film,
            TriangleMesh::default(),
            Vec::new(),
            Vec::new(),
        );
        for m in &v.meshes {
            let (first_vertex, first_light) = (part.mesh.positions.len(), part.lights.len());
            load_mesh_entry(&mut part, m, base, path, src, "[[socket.variant.mesh]]")?;
            let file_path = base.join(m.get_ref().file.get_ref());
            let outside_vertex = part.mesh.positions[first_vertex..]
                .iter()
                .find(|&&p| !socket.contains(p))
                .copied();
            let outside_light = part.lights[first_light..].iter().find_map(|l| match *l {
                SceneLight::Point { position, .. } | SceneLight::Spot { position, .. }
                    if !socket.contains(position) =>
                {
                    Some(position)
                }
                _ => None,
            });
            if let Some((what, p)) = outside_vertex
                .map(|p| ("a vertex", p))
                .or(outside_light.map(|p| ("a light", p)))
            {
                return Err(err(
                    m.span(),
                    format!(
                        "socket `{name}` variant `{vname}`: mesh {} has {what} at {p} outside the socket's box \
                         (min {min}, max {max})",
                        file_path.display()
                    ),
                ));
            }
        }
        for w in part.warnings {
            if !scene.warnings.contains(&w) {
                scene.warnings.push(w);
            }
        }
        for w in part.missing_assets {
            if !scene.missing_assets.contains(&w) {
                scene.missing_assets.push(w);
            }
        }
        scene.skipped_degenerate += part.skipped_degenerate;
        socket.variants.push(Variant {
            name: vname,
            mesh: part.mesh,
            materials: part.materials,
            textures: part.textures,
            lights: part.lights,
        });
    }
    if let Some(t) = &d.take_static {
        let tname = t.get_ref();
        if tname.is_empty() {
            return Err(err(
                t.span(),
                format!("[[socket]] `{name}`: `take_static` must not be empty"),
            ));
        }
        if socket.variant(tname).is_some() {
            let why = if tname == crate::scene::socket::EMPTY_VARIANT {
                "`empty` is reserved (the empty variant always exists)"
            } else {
                "a [[socket.variant]] of this socket has that name"
            };
            return Err(err(
                t.span(),
                format!("socket `{name}`: `take_static = \"{tname}\"`: {why}"),
            ));
        }
    }
    scene.sockets.push(socket);
    Ok(())
}

/// Socket boxes must not overlap, and no static triangle may cross a box's interior.
pub(super) fn check_sockets(
    scene: &Scene,
    descs: &[Spanned<SocketDesc>],
    static_meshes: &[(std::path::PathBuf, std::ops::Range<usize>, usize, &str)],
    path: &Path,
    src: &str,
) -> Result<()> {
    for (i, (a, da)) in scene.sockets.iter().zip(descs).enumerate() {
        let line = Some(line_of(src, da.span().start));
        if let Some(b) = scene.sockets[..i].iter().find(|b| b.overlaps(a)) {
            return Err(Error::parse(
                path,
                line,
                format!("socket `{}`: its box overlaps the box of socket `{}`", a.name, b.name),
            ));
        }
        // With `take_static`, triangles wholly inside the box are taken, not errors.
        let takes = da.get_ref().take_static.is_some();
        let crosses = |t: usize| {
            let c = scene.mesh.corners(t);
            a.triangle_enters(c) && !(takes && c.iter().all(|&p| a.contains(p)))
        };
        for (file, range, mesh_line, table) in static_meshes {
            if let Some(t) = range.clone().find(|&t| crosses(t)) {
                let hint = if takes {
                    " and crosses its boundary (`take_static` takes only triangles wholly inside)"
                } else {
                    ""
                };
                return Err(Error::parse(
                    path,
                    line,
                    format!(
                        "socket `{}`: static geometry enters its box{hint}: triangle {} of mesh {} ({table} at line {mesh_line})",
                        a.name,
                        t - range.start,
                        file.display()
                    ),
                ));
            }
        }
    }
    Ok(())
}
