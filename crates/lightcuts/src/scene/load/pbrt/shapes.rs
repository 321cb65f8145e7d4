//! pbrt-v4 shapes as object-space triangles (`trianglemesh` and
//! `bilinearmesh` checked, `disk` and `sphere` tessellated), and their
//! placement in the world-space mesh with pbrt's face orientation.
//!
//! Orientation: pbrt's geometric normal of a triangle (the side an area light
//! emits from, the outside of a dielectric) is `cross(p0 − p2, p1 − p2)`, the
//! same as our counter-clockwise `cross(p1 − p0, p2 − p0)`, computed from the
//! world-space positions and then
//! * for meshes with normals `N`: flipped to agree with the (interpolated)
//!   shading normal, which is `N` transformed and negated under `ReverseOrientation`;
//! * for meshes without normals: flipped when `ReverseOrientation` XOR the
//!   transform swaps handedness;
//! * for quadrics (disk, sphere), whose normal pbrt computes in object space
//!   as ∂p/∂u × ∂p/∂v and flips when `ReverseOrientation` XOR handedness swap:
//!   the tessellation is wound counter-clockwise about that normal, so the
//!   world-space winding needs flipping exactly under `ReverseOrientation`.
//!
//! Each triangle's indices are ordered so that our CCW normal is pbrt's.

use super::materials::UvMap;
use super::parser::Params;
use crate::error::Error;
use crate::math::{Vec2, Vec3};
use crate::scene::load::MeshData;
use glam::{Mat3, Mat4};
use std::f32::consts::PI;

/// Segments around a full disk or sphere.
pub(super) const SEGMENTS: usize = 64;
/// Rings from pole to pole of a full sphere.
pub(super) const SPHERE_RINGS: usize = 32;

/// How a shape's face orientation is decided (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Rule {
    /// Triangle and bilinear meshes, PLY files.
    Mesh,
    /// Tessellated disks and spheres.
    Quadric,
}

/// Object-space triangles; `normals` and `uvs` are empty or one per position.
#[derive(Debug, Default)]
pub(super) struct ObjMesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub indices: Vec<[u32; 3]>,
}

impl ObjMesh {
    /// A PLY file's mesh (zero normals mean none).
    pub fn from_mesh_data(d: MeshData) -> ObjMesh {
        let n = d.positions.len();
        let normals = if d.normals.len() == n && d.normals.iter().any(|v| *v != Vec3::ZERO) {
            d.normals
        } else {
            Vec::new()
        };
        let uvs = if d.uvs.len() == n { d.uvs } else { Vec::new() };
        ObjMesh {
            positions: d.positions,
            normals,
            uvs,
            indices: d.indices,
        }
    }
}

/// A shape problem: at a parameter's line, or already an error.
#[derive(Debug)]
pub(super) enum ShapeError {
    /// Line and message.
    At(usize, String),
    /// An error from a parameter lookup.
    Other(Error),
}

impl From<Error> for ShapeError {
    fn from(e: Error) -> Self {
        ShapeError::Other(e)
    }
}

/// The line of parameter `name` (or `fallback`).
fn line(p: &Params, name: &str, fallback: usize) -> usize {
    p.list.iter().find(|q| q.name == name).map_or(fallback, |q| q.line)
}

/// Common checks of `P`, `N`, `uv` and the index list of a mesh with `per` indices per face.
fn mesh_arrays(p: &Params, per: usize, kind: &str) -> Result<(ObjMesh, Vec<i64>), ShapeError> {
    let first = p.list.first().map_or(0, |q| q.line);
    let positions = p
        .vec3s("P", &["point3"])?
        .ok_or_else(|| ShapeError::At(first, format!("a {kind} needs \"point3 P\"")))?;
    let nv = positions.len();
    let indices = match p.ints("indices")? {
        Some(v) => v,
        None if nv == per => (0..per as i64).collect(),
        None => {
            return Err(ShapeError::At(
                line(p, "P", first),
                format!("a {kind} with {nv} vertices needs \"integer indices\""),
            ))
        }
    };
    let at = line(p, "indices", first);
    if indices.len() % per != 0 {
        return Err(ShapeError::At(
            at,
            format!("\"indices\" has {} entries, not a multiple of {per}", indices.len()),
        ));
    }
    if let Some((k, &i)) = indices
        .iter()
        .enumerate()
        .find(|(_, &i)| i < 0 || i as u64 >= nv as u64)
    {
        return Err(ShapeError::At(
            at,
            format!("index {i} (entry {k} of \"indices\") is out of range: there are {nv} vertices"),
        ));
    }
    let normals = p.vec3s("N", &["normal"])?.unwrap_or_default();
    if !normals.is_empty() && normals.len() != nv {
        return Err(ShapeError::At(
            line(p, "N", first),
            format!("\"N\" has {} normals for {nv} vertices", normals.len()),
        ));
    }
    let uvs = match p.vec2s("uv")? {
        Some(v) => Some(v),
        None => p.vec2s("st")?,
    }
    .unwrap_or_default();
    if !uvs.is_empty() && uvs.len() != nv {
        return Err(ShapeError::At(
            line(p, if p.has("uv") { "uv" } else { "st" }, first),
            format!("\"uv\" has {} entries for {nv} vertices", uvs.len()),
        ));
    }
    if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
        return Err(ShapeError::At(
            line(p, "P", first),
            format!("vertex {i} is NaN or infinite"),
        ));
    }
    // Tangents and face indices do not matter here.
    p.find("S");
    p.find("faceIndices");
    Ok((
        ObjMesh {
            positions,
            normals,
            uvs,
            indices: Vec::new(),
        },
        indices,
    ))
}

/// `Shape "trianglemesh"`.
pub(super) fn triangle_mesh(p: &Params) -> Result<ObjMesh, ShapeError> {
    let (mut m, idx) = mesh_arrays(p, 3, "trianglemesh")?;
    m.indices = idx
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect();
    Ok(m)
}

/// `Shape "bilinearmesh"`: each patch (p00, p10, p01, p11) as triangles (p00, p10, p11), (p00, p11, p01).
pub(super) fn bilinear_mesh(p: &Params) -> Result<ObjMesh, ShapeError> {
    let (mut m, idx) = mesh_arrays(p, 4, "bilinearmesh")?;
    for c in idx.chunks_exact(4) {
        let [a, b, c, d] = [c[0], c[1], c[2], c[3]].map(|i| i as u32);
        m.indices.push([a, b, d]);
        m.indices.push([a, d, c]);
    }
    Ok(m)
}

/// Number of segments for an arc of `phimax` degrees.
fn segments(phimax: f32) -> usize {
    ((SEGMENTS as f32 * phimax / 360.0).ceil() as usize).max(3)
}

/// `Shape "disk"` in the plane z = `height`, facing +z: a fan (or a ring with `innerradius`).
pub(super) fn disk(p: &Params) -> Result<ObjMesh, String> {
    let err = |e: Error| e.to_string();
    let r = p.float("radius", 1.0).map_err(err)?;
    let h = p.float("height", 0.0).map_err(err)?;
    let ri = p.float("innerradius", 0.0).map_err(err)?;
    let phimax = p.float("phimax", 360.0).map_err(err)?.clamp(0.0, 360.0);
    if !(r > 0.0 && r.is_finite() && ri >= 0.0 && ri < r && h.is_finite() && phimax > 0.0) {
        return Err(format!(
            "needs 0 ≤ innerradius < radius, a finite height and phimax > 0 (radius {r}, innerradius {ri}, phimax {phimax})"
        ));
    }
    let n = segments(phimax);
    let phi = |i: usize| phimax.to_radians() * i as f32 / n as f32;
    let mut m = ObjMesh::default();
    let ring = |m: &mut ObjMesh, rr: f32| {
        for i in 0..=n {
            let (s, c) = phi(i).sin_cos();
            m.positions.push(Vec3::new(rr * c, rr * s, h));
            m.normals.push(Vec3::Z);
            m.uvs.push(Vec2::new(i as f32 / n as f32, (r - rr) / (r - ri)));
        }
    };
    ring(&mut m, r);
    if ri == 0.0 {
        let c = m.positions.len() as u32;
        m.positions.push(Vec3::new(0.0, 0.0, h));
        m.normals.push(Vec3::Z);
        m.uvs.push(Vec2::new(0.0, 1.0));
        for i in 0..n as u32 {
            m.indices.push([c, i, i + 1]);
        }
    } else {
        let inner = m.positions.len() as u32;
        ring(&mut m, ri);
        for i in 0..n as u32 {
            let (o0, o1, i0, i1) = (i, i + 1, inner + i, inner + i + 1);
            m.indices.push([i0, o0, o1]);
            m.indices.push([i0, o1, i1]);
        }
    }
    Ok(m)
}

/// `Shape "sphere"` (with `zmin`, `zmax`, `phimax`), outward facing.
pub(super) fn sphere(p: &Params) -> Result<ObjMesh, String> {
    let err = |e: Error| e.to_string();
    let r = p.float("radius", 1.0).map_err(err)?;
    let zmin = p.float("zmin", -r).map_err(err)?;
    let zmax = p.float("zmax", r).map_err(err)?;
    let phimax = p.float("phimax", 360.0).map_err(err)?.clamp(0.0, 360.0);
    if !(r > 0.0 && r.is_finite()) || phimax <= 0.0 {
        return Err(format!("needs radius > 0 and phimax > 0 (radius {r}, phimax {phimax})"));
    }
    let (lo, hi) = (zmin.min(zmax).clamp(-r, r), zmin.max(zmax).clamp(-r, r));
    // θ from +z: θ_top at zmax, θ_bottom at zmin.
    let (t_top, t_bot) = ((hi / r).acos(), (lo / r).acos());
    if t_bot - t_top <= 0.0 {
        return Err(format!("zmin {zmin} and zmax {zmax} leave nothing of the sphere"));
    }
    let rings = ((SPHERE_RINGS as f32 * (t_bot - t_top) / PI).ceil() as usize).max(1);
    let n = segments(phimax);
    let mut m = ObjMesh::default();
    for j in 0..=rings {
        let theta = t_top + (t_bot - t_top) * j as f32 / rings as f32;
        let (st, ct) = theta.sin_cos();
        for i in 0..=n {
            let phi = phimax.to_radians() * i as f32 / n as f32;
            let (sp, cp) = phi.sin_cos();
            let dir = Vec3::new(st * cp, st * sp, ct);
            m.positions.push(dir * r);
            m.normals.push(dir);
            // pbrt: v = (θ − θ(zmin)) / (θ(zmax) − θ(zmin)), 0 at zmin.
            m.uvs
                .push(Vec2::new(i as f32 / n as f32, (theta - t_bot) / (t_top - t_bot)));
        }
    }
    let at = |j: usize, i: usize| (j * (n + 1) + i) as u32;
    let pole = |j: usize| {
        let theta = t_top + (t_bot - t_top) * j as f32 / rings as f32;
        theta.sin().abs() < 1e-6
    };
    for j in 0..rings {
        for i in 0..n {
            // (j, i) → south (j+1, i) → east: counter-clockwise seen from outside.
            if !pole(j + 1) {
                m.indices.push([at(j, i), at(j + 1, i), at(j + 1, i + 1)]);
            }
            if !pole(j) {
                m.indices.push([at(j, i), at(j + 1, i + 1), at(j, i + 1)]);
            }
        }
    }
    Ok(m)
}

/// Append `mesh` under transform `m` with pbrt's orientation (see the module
/// docs), material `material` and uv mapping `map`. The error is a message.
pub(super) fn append(
    out: &mut MeshData,
    mesh: &ObjMesh,
    m: Mat4,
    reverse: bool,
    rule: Rule,
    material: u32,
    map: Option<UvMap>,
) -> Result<(), String> {
    let linear = Mat3::from_mat4(m);
    let swaps = linear.determinant() < 0.0;
    let normal_matrix = linear.inverse().transpose();
    let base = out.positions.len();
    if base + mesh.positions.len() > u32::MAX as usize {
        return Err("too many vertices (more than 2^32)".into());
    }
    let has_n = mesh.normals.len() == mesh.positions.len() && !mesh.normals.is_empty();
    let has_uv = mesh.uvs.len() == mesh.positions.len() && !mesh.uvs.is_empty();
    let n_flip = match rule {
        Rule::Mesh => reverse,
        Rule::Quadric => reverse ^ swaps,
    };
    out.positions.reserve(mesh.positions.len());
    out.normals.reserve(mesh.positions.len());
    out.uvs.reserve(mesh.positions.len());
    for (i, &p) in mesh.positions.iter().enumerate() {
        let q = m.transform_point3(p);
        if !q.is_finite() {
            return Err(format!("vertex {i} is NaN or infinite after the transform"));
        }
        out.positions.push(q);
        let n = if has_n {
            let n = (normal_matrix * mesh.normals[i]).normalize_or_zero();
            if n_flip {
                -n
            } else {
                n
            }
        } else {
            Vec3::ZERO
        };
        out.normals.push(n);
        out.uvs.push(match (has_uv, map) {
            (true, Some(map)) => map.apply(mesh.uvs[i]),
            (true, None) => mesh.uvs[i],
            (false, _) => Vec2::ZERO,
        });
    }
    let nv = mesh.positions.len() as u32;
    out.indices.reserve(mesh.indices.len());
    out.material.reserve(mesh.indices.len());
    for (t, tri) in mesh.indices.iter().enumerate() {
        if tri.iter().any(|&i| i >= nv) {
            return Err(format!("triangle {t} refers to a vertex that does not exist"));
        }
        let [a, b, c] = tri.map(|i| base + i as usize);
        let (pa, pb, pc) = (out.positions[a], out.positions[b], out.positions[c]);
        let cross = (pb - pa).cross(pc - pa);
        let flip = match rule {
            Rule::Mesh => {
                let d = if has_n {
                    cross.dot(out.normals[a] + out.normals[b] + out.normals[c])
                } else {
                    0.0
                };
                if d != 0.0 && d.is_finite() {
                    d < 0.0
                } else {
                    reverse ^ swaps
                }
            }
            Rule::Quadric => reverse,
        };
        let (a, b, c) = (a as u32, b as u32, c as u32);
        out.indices.push(if flip { [a, c, b] } else { [a, b, c] });
        out.material.push(material);
    }
    Ok(())
}
