//! Sockets: axis-aligned boxes of a scene whose content is chosen after
//! loading, among named *variants* (the paper's semi-dynamic scenes, §3).
//!
//! A [`Socket`] holds its box and its variants; variant 0 is always the
//! reserved `"empty"` variant (no content), the default. A [`Variant`] holds
//! its content already in world space: triangles, the materials and textures
//! they refer to, and the lights of its glTF files. The scene file rules
//! (checked by [`crate::scene::load`]): a variant's geometry and point/spot
//! lights lie inside the socket's box (tolerance 1e-4 × the box diagonal, or
//! the socket's own [`Socket::abs_tolerance`]), static triangles do not cross
//! a box's interior (touching its boundary is allowed), and socket boxes do
//! not overlap.
//!
//! [`Scene::take_static`] turns static content into a variant: the static
//! triangles lying wholly inside a box leave [`Scene::mesh`] and become a
//! named variant with copies of their materials and textures (the scene
//! file's `take_static` key, for a scene whose own furniture stands in a box).
//!
//! [`Scene::with_variants`] fills the sockets: the chosen variants' content is
//! appended after the static part of the scene (static triangles first, then
//! each socket's in socket order), and [`Socket::fill`] records the ranges so
//! that [`Scene::socket_triangles`] can tell a triangle's socket and a later
//! fill can replace the content.

use super::{Material, MaterialId, Scene, SceneLight, Texture, TextureId, TriangleMesh};
use crate::error::{Error, Result};
use crate::math::{Aabb, Vec3};
use std::ops::Range;

/// The name of the variant every socket has: no content.
pub const EMPTY_VARIANT: &str = "empty";

/// One choice of content for a socket, in world space.
#[derive(Clone, Debug, Default)]
pub struct Variant {
    /// Name, unique within its socket.
    pub name: String,
    /// Triangles; their [`MaterialId`]s index [`Variant::materials`].
    pub mesh: TriangleMesh,
    /// Materials of the variant; texture ids index [`Variant::textures`].
    pub materials: Vec<Material>,
    /// Textures of the variant.
    pub textures: Vec<Texture>,
    /// Explicit lights of the variant (from its glTF files).
    pub lights: Vec<SceneLight>,
}

impl Variant {
    /// The empty variant.
    pub fn empty() -> Variant {
        Variant {
            name: EMPTY_VARIANT.into(),
            ..Variant::default()
        }
    }
    /// True if the variant emits light (a light or an emissive triangle).
    pub fn has_light(&self) -> bool {
        !self.lights.is_empty()
            || self
                .mesh
                .material
                .iter()
                .any(|m| self.materials.get(m.0 as usize).is_some_and(Material::is_emissive))
    }
}

/// Where a filled socket's content lies in the scene (see [`Scene::with_variants`]).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct SocketFill {
    /// Index of the chosen variant in [`Socket::variants`].
    pub variant: usize,
    /// The socket's triangles in [`Scene::mesh`].
    pub triangles: Range<usize>,
    /// First of the socket's vertices in [`Scene::mesh`].
    pub vertices_start: usize,
    /// First of the socket's materials in [`Scene::materials`].
    pub materials_start: usize,
    /// First of the socket's textures in [`Scene::textures`].
    pub textures_start: usize,
    /// First of the socket's lights in [`Scene::lights`].
    pub lights_start: usize,
}

/// A box whose content is one of its variants.
#[derive(Clone, Debug)]
pub struct Socket {
    /// Name, unique in the scene.
    pub name: String,
    /// The box (min < max on every axis).
    pub bounds: Aabb,
    /// The variants; index 0 is the empty variant.
    pub variants: Vec<Variant>,
    /// Where the chosen variant's content is, once [`Scene::with_variants`] has filled the scene.
    pub fill: Option<SocketFill>,
    /// The tolerance of the inside tests in scene units, when the scene gives
    /// one; `None` means 1e-4 × the box diagonal (see [`Socket::tolerance`]).
    pub abs_tolerance: Option<f32>,
}

impl Socket {
    /// A socket with only its empty variant.
    pub fn new(name: impl Into<String>, bounds: Aabb) -> Socket {
        Socket {
            name: name.into(),
            bounds,
            variants: vec![Variant::empty()],
            fill: None,
            abs_tolerance: None,
        }
    }
    /// Index of the variant called `name`.
    pub fn variant(&self, name: &str) -> Option<usize> {
        self.variants.iter().position(|v| v.name == name)
    }
    /// The variants' names, comma separated (for messages).
    pub fn variant_names(&self) -> String {
        self.variants
            .iter()
            .map(|v| v.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }
    /// The tolerance of the inside tests: [`Socket::abs_tolerance`] if set,
    /// else 1e-4 × the box diagonal.
    pub fn tolerance(&self) -> f32 {
        self.abs_tolerance.unwrap_or(1e-4 * self.bounds.diagonal())
    }
    /// True if `p` is inside the box grown by [`Socket::tolerance`].
    pub fn contains(&self, p: Vec3) -> bool {
        let t = Vec3::splat(self.tolerance());
        p.cmpge(self.bounds.min - t).all() && p.cmple(self.bounds.max + t).all()
    }
    /// True if the triangle crosses the interior of the box (shrunk by
    /// [`Socket::tolerance`], so that touching the boundary does not count).
    pub fn triangle_enters(&self, tri: [Vec3; 3]) -> bool {
        let t = Vec3::splat(self.tolerance());
        triangle_overlaps_box(tri, self.bounds.min + t, self.bounds.max - t)
    }
    /// True if the interiors of the two boxes overlap (touching faces do not count).
    pub fn overlaps(&self, other: &Socket) -> bool {
        let (a, b) = (&self.bounds, &other.bounds);
        a.min.cmplt(b.max).all() && b.min.cmplt(a.max).all()
    }
}

/// Separating-axis test: true unless some axis strictly separates the
/// triangle from the box `[lo, hi]` (the 3 box normals, the triangle normal
/// and the 9 edge cross products).
pub fn triangle_overlaps_box(tri: [Vec3; 3], lo: Vec3, hi: Vec3) -> bool {
    let c = (lo + hi) * 0.5;
    let h = (hi - lo) * 0.5;
    if h.min_element() < 0.0 {
        return false;
    }
    let v = tri.map(|p| p - c);
    let separated = |axis: Vec3| -> bool {
        if axis.length_squared() <= 1e-30 {
            return false;
        }
        let p = v.map(|q| q.dot(axis));
        let r = h.x * axis.x.abs() + h.y * axis.y.abs() + h.z * axis.z.abs();
        let (mn, mx) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
        mn >= r || mx <= -r
    };
    let edges = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let axes = [Vec3::X, Vec3::Y, Vec3::Z];
    if axes.iter().any(|&a| separated(a)) || separated(edges[0].cross(edges[1])) {
        return false;
    }
    !axes.iter().any(|&a| edges.iter().any(|&e| separated(a.cross(e))))
}

/// How long the static prefix of each of a scene's arrays is: socket content
/// ([`Scene::with_variants`]) follows it in every array.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StaticPart {
    /// Triangles (and their material ids).
    pub triangles: usize,
    /// Vertices (positions, normals, uvs).
    pub vertices: usize,
    /// Materials.
    pub materials: usize,
    /// Textures.
    pub textures: usize,
    /// Explicit lights.
    pub lights: usize,
}

impl Scene {
    /// The static part's extent in each array: everything before the first
    /// socket's content (the whole scene when nothing is filled).
    pub fn static_part(&self) -> StaticPart {
        match self
            .sockets
            .iter()
            .filter_map(|s| s.fill.as_ref())
            .min_by_key(|f| f.triangles.start)
        {
            Some(f) => StaticPart {
                triangles: f.triangles.start,
                vertices: f.vertices_start,
                materials: f.materials_start,
                textures: f.textures_start,
                lights: f.lights_start,
            },
            None => StaticPart {
                triangles: self.mesh.len(),
                vertices: self.mesh.positions.len(),
                materials: self.materials.len(),
                textures: self.textures.len(),
                lights: self.lights.len(),
            },
        }
    }

    /// Number of static triangles: those before the first socket's content.
    pub fn static_triangles(&self) -> usize {
        self.static_part().triangles
    }

    /// Move the static triangles lying wholly inside the box of socket
    /// `socket` (all three corners pass [`Socket::contains`], so triangles in
    /// the box's faces count, within the tolerance) out of [`Scene::mesh`]
    /// into a new variant `name` of that socket, placed right after the empty
    /// variant. The variant gets copies of the materials the triangles use and
    /// of those materials' textures; the static part keeps its materials and
    /// textures (indices unchanged) and drops the vertices no triangle uses
    /// any more. Triangles keep their order. Returns the number of triangles
    /// moved (0 leaves the scene unchanged and adds no variant).
    ///
    /// Only for a scene whose sockets are not filled (the static part is the
    /// whole mesh). A bad socket index, a filled socket, or a `name` that is
    /// empty or already a variant of the socket (`"empty"` included) is
    /// [`Error::InvalidParam`].
    pub fn take_static(&mut self, socket: usize, name: &str) -> Result<usize> {
        let Some(s) = self.sockets.get(socket) else {
            return Err(Error::InvalidParam(format!(
                "take_static: no socket {socket} (the scene has {})",
                self.sockets.len()
            )));
        };
        if self.sockets.iter().any(|s| s.fill.is_some()) {
            return Err(Error::InvalidParam(
                "take_static: the scene's sockets are filled; take static content before filling".into(),
            ));
        }
        if name.is_empty() {
            return Err(Error::InvalidParam(format!(
                "take_static: socket `{}`: the variant name must not be empty",
                s.name
            )));
        }
        if s.variant(name).is_some() {
            return Err(Error::InvalidParam(format!(
                "take_static: socket `{}` already has a variant `{name}` (variants: {})",
                s.name,
                s.variant_names()
            )));
        }
        let mesh = &self.mesh;
        let taken: Vec<bool> = (0..mesh.len())
            .map(|t| mesh.corners(t).iter().all(|&p| s.contains(p)))
            .collect();
        let count = taken.iter().filter(|&&x| x).count();
        if count == 0 {
            return Ok(0);
        }

        let mut variant = Variant {
            name: name.into(),
            ..Variant::default()
        };
        let mut kept = TriangleMesh::default();
        let none = u32::MAX;
        let mut vmap_taken = vec![none; mesh.positions.len()];
        let mut vmap_kept = vec![none; mesh.positions.len()];
        let mut mmap = vec![none; self.materials.len()];
        let mut tmap = vec![none; self.textures.len()];
        let push_vertex = |out: &mut TriangleMesh, map: &mut [u32], i: u32| -> u32 {
            let i = i as usize;
            if map[i] == none {
                map[i] = out.positions.len() as u32;
                out.positions.push(mesh.positions[i]);
                out.normals.push(mesh.normals.get(i).copied().unwrap_or(Vec3::ZERO));
                out.uvs.push(mesh.uvs.get(i).copied().unwrap_or_default());
            }
            map[i]
        };
        for (t, &take) in taken.iter().enumerate() {
            let tri = mesh.indices[t];
            let m = mesh.material[t];
            if !take {
                let out = tri.map(|i| push_vertex(&mut kept, &mut vmap_kept, i));
                kept.indices.push(out);
                kept.material.push(m);
                continue;
            }
            let out = tri.map(|i| push_vertex(&mut variant.mesh, &mut vmap_taken, i));
            variant.mesh.indices.push(out);
            let mi = m.0 as usize;
            if mmap[mi] == none {
                mmap[mi] = variant.materials.len() as u32;
                let mut copy = self.materials[mi].clone();
                for tex in copy.texture_refs_mut() {
                    if let Some(id) = *tex {
                        let ti = id.0 as usize;
                        if tmap[ti] == none {
                            tmap[ti] = variant.textures.len() as u32;
                            variant.textures.push(self.textures[ti].clone());
                        }
                        *tex = Some(TextureId(tmap[ti]));
                    }
                }
                variant.materials.push(copy);
            }
            variant.mesh.material.push(MaterialId(mmap[mi]));
        }
        self.mesh = kept;
        self.sockets[socket].variants.insert(1, variant);
        Ok(count)
    }

    /// Each filled socket's index in [`Scene::sockets`] and its triangle range in [`Scene::mesh`].
    pub fn socket_triangles(&self) -> Vec<(usize, Range<usize>)> {
        self.sockets
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.fill.as_ref().map(|f| (i, f.triangles.clone())))
            .collect()
    }

    /// The scene with each socket filled: `choice` gives `(socket, variant)`
    /// names; a socket not named gets its empty variant. Content of an earlier
    /// fill is replaced. An unknown socket or variant (or a socket named twice)
    /// is [`Error::InvalidParam`] listing the valid names; a filled scene with
    /// no light is [`Error::InvalidScene`].
    pub fn with_variants(&self, choice: &[(String, String)]) -> Result<Scene> {
        let mut out = self.clone();
        out.fill_sockets(choice)?;
        Ok(out)
    }

    /// [`Scene::with_variants`] in place: the content of an earlier fill is
    /// dropped (truncating the arrays to the static part) and the chosen
    /// variants appended, so nothing of the static part is copied. The same
    /// scene as `with_variants` gives. On an error in the choice the scene is
    /// unchanged; on [`Error::InvalidScene`] (no light) it holds the filling.
    pub fn fill_sockets(&mut self, choice: &[(String, String)]) -> Result<()> {
        let mut chosen = vec![None; self.sockets.len()];
        for (s, v) in choice {
            let Some(i) = self.sockets.iter().position(|x| &x.name == s) else {
                let names = self.sockets.iter().map(|x| x.name.as_str()).collect::<Vec<_>>();
                return Err(Error::InvalidParam(if names.is_empty() {
                    format!("unknown socket `{s}`: the scene has no sockets")
                } else {
                    format!("unknown socket `{s}` (sockets: {})", names.join(", "))
                }));
            };
            let socket = &self.sockets[i];
            let Some(j) = socket.variant(v) else {
                return Err(Error::InvalidParam(format!(
                    "socket `{s}` has no variant `{v}` (variants: {})",
                    socket.variant_names()
                )));
            };
            if chosen[i].replace(j).is_some() {
                return Err(Error::InvalidParam(format!("socket `{s}` is given more than once")));
            }
        }

        let out = self;
        // Drop the content of an earlier fill: it all follows the static part.
        let part = out.static_part();
        let m = &mut out.mesh;
        m.indices.truncate(part.triangles);
        m.material.truncate(part.triangles);
        m.positions.truncate(part.vertices);
        m.normals.truncate(part.vertices);
        m.uvs.truncate(part.vertices);
        out.materials.truncate(part.materials);
        out.textures.truncate(part.textures);
        out.lights.truncate(part.lights);

        for (socket, choice) in out.sockets.iter_mut().zip(chosen) {
            let variant = choice.unwrap_or(0);
            let v = &socket.variants[variant];
            let mesh = &mut out.mesh;
            let fill = SocketFill {
                variant,
                triangles: mesh.len()..mesh.len() + v.mesh.len(),
                vertices_start: mesh.positions.len(),
                materials_start: out.materials.len(),
                textures_start: out.textures.len(),
                lights_start: out.lights.len(),
            };
            let vbase = fill.vertices_start as u32;
            let mbase = fill.materials_start as u32;
            let tbase = fill.textures_start as u32;
            mesh.positions.extend_from_slice(&v.mesh.positions);
            mesh.normals.extend_from_slice(&v.mesh.normals);
            mesh.uvs.extend_from_slice(&v.mesh.uvs);
            mesh.indices.extend(v.mesh.indices.iter().map(|t| t.map(|i| i + vbase)));
            mesh.material
                .extend(v.mesh.material.iter().map(|m| MaterialId(m.0 + mbase)));
            out.materials.extend(v.materials.iter().map(|m| {
                let mut m = m.clone();
                for tex in m.texture_refs_mut() {
                    *tex = tex.map(|t| TextureId(t.0 + tbase));
                }
                m
            }));
            out.textures.extend(v.textures.iter().cloned());
            out.lights.extend_from_slice(&v.lights);
            socket.fill = Some(fill);
        }
        if !out.has_light() {
            return Err(Error::InvalidScene {
                path: out.name.clone().into(),
                msg: "with the chosen socket variants the scene has no light".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> Socket {
        Socket::new(
            "s",
            Aabb {
                min: Vec3::ZERO,
                max: Vec3::ONE,
            },
        )
    }

    #[test]
    fn triangle_box_overlap_separates_and_touches() {
        let s = unit_box();
        // Through the middle.
        assert!(s.triangle_enters([
            Vec3::new(-1.0, 0.5, -1.0),
            Vec3::new(2.0, 0.5, -1.0),
            Vec3::new(0.5, 0.5, 2.0)
        ]));
        // Lying on the box's floor: touching only.
        assert!(!s.triangle_enters([
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(3.0, 0.0, -1.0),
            Vec3::new(0.5, 0.0, 3.0)
        ]));
        // Past an edge of the box: every axis projection overlaps, only the triangle's normal separates.
        assert!(!s.triangle_enters([
            Vec3::new(2.5, -1.0, 0.0),
            Vec3::new(0.0, -1.0, 2.5),
            Vec3::new(1.25, 3.0, 1.25)
        ]));
        // The same plane moved to cut the corner enters.
        assert!(s.triangle_enters([
            Vec3::new(1.8, -1.0, 0.0),
            Vec3::new(0.0, -1.0, 1.8),
            Vec3::new(0.9, 3.0, 0.9)
        ]));
        // Far away.
        assert!(!s.triangle_enters([Vec3::splat(5.0), Vec3::new(6.0, 5.0, 5.0), Vec3::new(5.0, 6.0, 5.0)]));
        // Fully inside.
        assert!(s.triangle_enters([Vec3::splat(0.2), Vec3::new(0.8, 0.2, 0.2), Vec3::new(0.2, 0.8, 0.2)]));
    }

    #[test]
    fn boxes_touching_do_not_overlap() {
        let a = unit_box();
        let mut b = unit_box();
        b.bounds.min.x = 1.0;
        b.bounds.max.x = 2.0;
        assert!(!a.overlaps(&b));
        b.bounds.min.x = 0.9;
        assert!(a.overlaps(&b) && b.overlaps(&a));
        assert!(a.contains(Vec3::new(1.00005, 0.5, 0.5)));
        assert!(!a.contains(Vec3::new(1.01, 0.5, 0.5)));
    }

    use crate::scene::load::load;

    const CAMERA: &str = "[camera]\nposition = [0, 2, 6]\nlook_at = [0, 0, 0]\nfov_y = 40\n";
    const LIGHT: &str = "[[light]]\ntype = \"point\"\nposition = [0, 3, 0]\nintensity = 10\n";
    /// A 4×4 floor at y = 0 (two triangles), and a unit tetrahedron (4 triangles) at the origin.
    const FLOOR_OBJ: &str = "v -2 0 -2\nv 2 0 -2\nv 2 0 2\nv -2 0 2\nf 1 3 2\nf 1 4 3\n";
    const TET_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    const SOCKETS: &str = "[[socket]]\nname = \"a\"\nmin = [-1, 0, -1]\nmax = [0, 1, 0]\n\
        [[socket.variant]]\nname = \"cube\"\n[[socket.variant.mesh]]\nfile = \"tet.obj\"\n\
        transform = { scale = 0.5, translate = [-0.75, 0, -0.75] }\nmaterial = { kd = [0.9, 0.1, 0.1] }\n\
        [[socket.variant]]\nname = \"lamp\"\n[[socket.variant.mesh]]\nfile = \"tet.obj\"\n\
        transform = { scale = 0.5, translate = [-0.75, 0, -0.75] }\nmaterial = { kd = 0, ke = 5 }\n\
        [[socket]]\nname = \"b\"\nmin = [0.2, 0, 0.2]\nmax = [1, 1, 1]\n\
        [[socket.variant]]\nname = \"cube\"\n[[socket.variant.mesh]]\nfile = \"tet.obj\"\n\
        transform = { scale = 0.7, translate = [0.25, 0, 0.25] }\n";

    /// Write the meshes and `scene.toml` = camera + `body`; return its path.
    fn scene(dir: &tempfile::TempDir, body: &str) -> std::path::PathBuf {
        std::fs::write(dir.path().join("floor.obj"), FLOOR_OBJ).unwrap();
        std::fs::write(dir.path().join("tet.obj"), TET_OBJ).unwrap();
        let p = dir.path().join("scene.toml");
        std::fs::write(&p, format!("{CAMERA}{body}")).unwrap();
        p
    }

    fn floor() -> String {
        "[[mesh]]\nfile = \"floor.obj\"\n".into()
    }

    /// The error of loading `body`, its message and line.
    fn load_err(body: &str) -> (String, Option<usize>) {
        let dir = tempfile::tempdir().unwrap();
        let p = scene(&dir, body);
        match load(&p) {
            Ok(_) => panic!("loaded but should not have:\n{body}"),
            Err(e) => {
                let line = match &e {
                    Error::Parse { line, .. } => *line,
                    _ => None,
                };
                (e.to_string(), line)
            }
        }
    }

    /// 1-based line (in camera + `body`) of the first line containing `needle` at or after line `after`.
    fn line_in(body: &str, needle: &str, after: usize) -> usize {
        let text = format!("{CAMERA}{body}");
        text.lines()
            .enumerate()
            .skip(after.saturating_sub(1))
            .find(|(_, l)| l.contains(needle))
            .map(|(i, _)| i + 1)
            .unwrap()
    }

    fn assert_err(body: &str, needles: &[&str], line: usize) {
        let (msg, got) = load_err(body);
        for n in needles {
            assert!(msg.contains(n), "`{msg}` does not name `{n}`");
        }
        assert!(msg.contains("scene.toml"), "{msg}");
        assert_eq!(got, Some(line), "{msg}");
    }

    #[test]
    fn sockets_are_parsed_with_their_variants() {
        let dir = tempfile::tempdir().unwrap();
        let s = load(&scene(&dir, &format!("{LIGHT}{}{SOCKETS}", floor()))).unwrap();
        assert_eq!(s.mesh.len(), 2, "only the floor is static");
        assert_eq!(s.sockets.len(), 2);
        let a = &s.sockets[0];
        assert_eq!(a.name, "a");
        assert_eq!(a.bounds.min, Vec3::new(-1.0, 0.0, -1.0));
        assert_eq!(a.bounds.max, Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(a.variant_names(), "empty, cube, lamp");
        assert!(a.fill.is_none());
        let cube = &a.variants[1];
        assert_eq!(cube.mesh.len(), 4);
        assert!(cube.mesh.positions.iter().all(|&p| a.contains(p)));
        assert!(cube
            .mesh
            .positions
            .iter()
            .any(|&p| (p - Vec3::new(-0.25, 0.0, -0.75)).length() < 1e-6));
        assert!(!cube.has_light() && a.variants[2].has_light() && !a.variants[0].has_light());
        assert_eq!(s.sockets[1].variant_names(), "empty, cube");
    }

    #[test]
    fn with_variants_merges_the_chosen_content() {
        let dir = tempfile::tempdir().unwrap();
        let s = load(&scene(&dir, &format!("{LIGHT}{}{SOCKETS}", floor()))).unwrap();
        let static_materials = s.materials.len();
        let choice = [("a".to_string(), "lamp".to_string()), ("b".into(), "cube".into())];
        let f = s.with_variants(&choice).unwrap();
        assert_eq!(f.mesh.len(), 2 + 4 + 4);
        assert_eq!(f.mesh.positions.len(), f.mesh.normals.len());
        assert_eq!(f.mesh.positions.len(), f.mesh.uvs.len());
        assert_eq!(f.static_triangles(), 2);
        assert_eq!(f.socket_triangles(), vec![(0, 2..6), (1, 6..10)]);
        // Socket a's triangles use the lamp material, socket b's its own; all vertices in their boxes.
        for (i, r) in f.socket_triangles() {
            for t in r {
                let m = &f.materials[f.mesh.material[t].0 as usize];
                assert_eq!(m.is_emissive(), i == 0, "triangle {t}");
                assert!(f.mesh.corners(t).iter().all(|&p| f.sockets[i].contains(p)));
            }
        }
        assert_eq!(f.materials.len(), static_materials + 2);
        assert_eq!(f.sockets[0].fill.as_ref().unwrap().variant, 2);
        // Refilling replaces the content; the default is empty.
        let e = f.with_variants(&[("b".into(), "cube".into())]).unwrap();
        assert_eq!(e.mesh.len(), 2 + 4);
        assert_eq!(e.socket_triangles(), vec![(0, 2..2), (1, 2..6)]);
        assert_eq!(e.materials.len(), static_materials + 1);
        assert!(e.mesh.material.iter().all(|m| (m.0 as usize) < e.materials.len()));
        let empty = s.with_variants(&[]).unwrap();
        assert_eq!(empty.mesh.len(), 2);
        assert_eq!(empty.mesh.positions.len(), s.mesh.positions.len());
    }

    #[test]
    fn bad_choices_list_the_valid_names() {
        let dir = tempfile::tempdir().unwrap();
        let s = load(&scene(&dir, &format!("{LIGHT}{}{SOCKETS}", floor()))).unwrap();
        let e = s.with_variants(&[("c".into(), "cube".into())]).unwrap_err();
        assert!(
            matches!(&e, Error::InvalidParam(m) if m.contains("`c`") && m.contains("a, b")),
            "{e}"
        );
        let e = s.with_variants(&[("b".into(), "lamp".into())]).unwrap_err();
        assert!(
            matches!(&e, Error::InvalidParam(m) if m.contains("`lamp`") && m.contains("empty, cube")),
            "{e}"
        );
        let twice = [("b".to_string(), "cube".to_string()), ("b".into(), "empty".into())];
        assert!(matches!(s.with_variants(&twice), Err(Error::InvalidParam(_))));
        let plain = Scene::new(
            "x",
            s.camera,
            s.film,
            s.mesh.clone(),
            s.materials.clone(),
            s.lights.clone(),
        );
        assert!(plain.sockets.is_empty());
        let e = plain.with_variants(&[("a".into(), "cube".into())]).unwrap_err();
        assert!(e.to_string().contains("no sockets"), "{e}");
    }

    #[test]
    fn an_emitting_variant_is_the_scenes_light() {
        let dir = tempfile::tempdir().unwrap();
        // No [[light]] and no static emitter: loads because a variant emits.
        let s = load(&scene(&dir, &format!("{}{SOCKETS}", floor()))).unwrap();
        assert!(!s.has_light());
        assert!(matches!(s.with_variants(&[]), Err(Error::InvalidScene { .. })));
        let lit = s.with_variants(&[("a".into(), "lamp".into())]).unwrap();
        assert!(lit.has_light());
        // Without any emitting variant it is still an error.
        let body = format!("{}{}", floor(), SOCKETS.replace("ke = 5", "ke = 0"));
        let (msg, _) = load_err(&body);
        assert!(msg.contains("no light"), "{msg}");
    }

    #[test]
    fn content_outside_its_box_is_an_error_with_the_line() {
        let body = format!(
            "{LIGHT}{}{}",
            floor(),
            SOCKETS.replace(
                "scale = 0.7, translate = [0.25, 0, 0.25]",
                "scale = 0.9, translate = [0.25, 0, 0.25]"
            )
        );
        let variant_mesh = line_in(&body, "[[socket.variant.mesh]]", line_in(&body, "name = \"b\"", 1));
        assert_err(
            &body,
            &["socket `b`", "variant `cube`", "tet.obj", "outside"],
            variant_mesh,
        );
        // Within the tolerance is fine.
        let ok = format!(
            "{LIGHT}{}{}",
            floor(),
            SOCKETS.replace("translate = [0.25, 0, 0.25]", "translate = [0.30005, 0, 0.25]")
        );
        let dir = tempfile::tempdir().unwrap();
        load(&scene(&dir, &ok)).unwrap();
    }

    #[test]
    fn static_geometry_in_a_box_is_an_error() {
        // The floor raised to y = 0.5 cuts both boxes.
        let body =
            format!("{LIGHT}[[mesh]]\nfile = \"floor.obj\"\ntransform = {{ translate = [0, 0.5, 0] }}\n{SOCKETS}");
        let socket = line_in(&body, "[[socket]]", 1);
        assert_err(&body, &["socket `a`", "floor.obj", "static geometry"], socket);
        // Below the boxes (or touching them, as in the other tests) is fine.
        let dir = tempfile::tempdir().unwrap();
        let ok =
            format!("{LIGHT}[[mesh]]\nfile = \"floor.obj\"\ntransform = {{ translate = [0, -0.5, 0] }}\n{SOCKETS}");
        load(&scene(&dir, &ok)).unwrap();
    }

    #[test]
    fn socket_table_errors_name_the_line() {
        let base = format!("{LIGHT}{}", floor());
        let one = |extra: &str| format!("{base}[[socket]]\nname = \"s\"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\n{extra}");
        // Overlapping boxes.
        let body = format!(
            "{}[[socket]]\nname = \"t\"\nmin = [0.5, 0.5, 0.5]\nmax = [2, 2, 2]\n",
            one("")
        );
        assert_err(
            &body,
            &["`t`", "overlaps", "`s`"],
            line_in(&body, "name = \"t\"", 1) - 1,
        );
        // Touching boxes are fine.
        let dir = tempfile::tempdir().unwrap();
        let ok = format!(
            "{}[[socket]]\nname = \"t\"\nmin = [1, 0, 0]\nmax = [2, 1, 1]\n",
            one("")
        );
        assert_eq!(load(&scene(&dir, &ok)).unwrap().sockets.len(), 2);
        // Duplicate and empty names.
        let body = format!(
            "{}[[socket]]\nname = \"s\"\nmin = [3, 0, 0]\nmax = [4, 1, 1]\n",
            one("")
        );
        let first = line_in(&body, "name = \"s\"", 1);
        assert_err(
            &body,
            &["`s`", "already used"],
            line_in(&body, "name = \"s\"", first + 1),
        );
        let body = format!("{base}[[socket]]\nname = \"\"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\n");
        assert_err(&body, &["must not be empty"], line_in(&body, "name = \"\"", 1));
        // Bad boxes.
        let body = format!("{base}[[socket]]\nname = \"s\"\nmin = [0, 0, 0]\nmax = [1, 0, 1]\n");
        assert_err(&body, &["`s`", "less than"], line_in(&body, "max = [1, 0, 1]", 1));
        let body = format!("{base}[[socket]]\nname = \"s\"\nmin = [0, -inf, 0]\nmax = [1, 1, 1]\n");
        assert_err(&body, &["`s`", "finite"], line_in(&body, "-inf", 1));
        // Variant names.
        let body = one("[[socket.variant]]\nname = \"empty\"\n");
        assert_err(&body, &["`empty`", "reserved"], line_in(&body, "name = \"empty\"", 1));
        let body = one("[[socket.variant]]\nname = \"v\"\n[[socket.variant]]\nname = \"v\"\n");
        let first = line_in(&body, "name = \"v\"", 1);
        assert_err(
            &body,
            &["variant `v`", "already used"],
            line_in(&body, "name = \"v\"", first + 1),
        );
        let body = one("[[socket.variant]]\nname = \"\"\n");
        assert_err(
            &body,
            &["socket `s`", "must not be empty"],
            line_in(&body, "name = \"\"", 1),
        );
        // Unknown keys in each table.
        let body = one("colour = 1\n");
        assert_err(&body, &["unknown key `colour`"], line_in(&body, "colour", 1));
        let body = one("[[socket.variant]]\nname = \"v\"\nweight = 2\n");
        assert_err(&body, &["unknown key `weight`"], line_in(&body, "weight", 1));
        let body = one("[[socket.variant]]\nname = \"v\"\n[[socket.variant.mesh]]\nfile = \"tet.obj\"\nscale = 2\n");
        assert_err(&body, &["unknown key `scale`"], line_in(&body, "scale = 2", 1));
        // A missing key and a bad transform in a variant mesh.
        let body = format!("{base}[[socket]]\nname = \"s\"\nmin = [0, 0, 0]\n");
        let (msg, line) = load_err(&body);
        assert!(msg.contains("missing key `max`") && line.is_some(), "{msg}");
        let body = one("[[socket.variant]]\nname = \"v\"\n[[socket.variant.mesh]]\nfile = \"tet.obj\"\ntransform = { scale = 0 }\n");
        assert_err(
            &body,
            &["[[socket.variant.mesh]] transform"],
            line_in(&body, "scale = 0", 1),
        );
    }

    /// A unit cube (12 triangles) with corners (0.1, 0, 0.1) and (0.6, 0.5, 0.6), red.
    const CUBE_OBJ: &str = "mtllib cube.mtl\nusemtl red\n\
        v 0.1 0 0.1\nv 0.6 0 0.1\nv 0.6 0.5 0.1\nv 0.1 0.5 0.1\n\
        v 0.1 0 0.6\nv 0.6 0 0.6\nv 0.6 0.5 0.6\nv 0.1 0.5 0.6\n\
        f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n\
        f 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n";
    const CUBE_MTL: &str = "newmtl red\nKd 0.8 0.1 0.1\n";
    const TAKE: &str = "[[socket]]\nname = \"s\"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\ntake_static = \"original\"\n\
        [[socket.variant]]\nname = \"tet\"\n[[socket.variant.mesh]]\nfile = \"tet.obj\"\n";

    fn take_scene(dir: &tempfile::TempDir, body: &str) -> std::path::PathBuf {
        std::fs::write(dir.path().join("cube.obj"), CUBE_OBJ).unwrap();
        std::fs::write(dir.path().join("cube.mtl"), CUBE_MTL).unwrap();
        scene(dir, body)
    }

    #[test]
    fn take_static_moves_a_cube_into_a_variant() {
        let dir = tempfile::tempdir().unwrap();
        let body = format!("{LIGHT}{}[[mesh]]\nfile = \"cube.obj\"\n{TAKE}", floor());
        let s = load(&take_scene(&dir, &body)).unwrap();
        // The floor (touching the box's bottom face, reaching outside) stays; the cube is taken.
        assert_eq!(s.mesh.len(), 2);
        assert_eq!(s.mesh.positions.len(), 4, "the cube's vertices leave the static mesh");
        let sock = &s.sockets[0];
        assert_eq!(sock.variant_names(), "empty, original, tet");
        let original = &sock.variants[1];
        assert_eq!(original.mesh.len(), 12);
        assert_eq!(original.mesh.positions.len(), 8);
        assert_eq!(original.materials.len(), 1);
        assert_eq!(original.materials[0].name, "red");
        assert!((original.materials[0].diffuse - Vec3::new(0.8, 0.1, 0.1)).length() < 1e-6);
        assert!(original.mesh.positions.iter().all(|&p| sock.contains(p)));
        // Filling with the original gives the plain scene's triangles back.
        let f = s.with_variants(&[("s".into(), "original".into())]).unwrap();
        assert_eq!(f.mesh.len(), 14);
        assert_eq!(f.socket_triangles(), vec![(0, 2..14)]);
        assert!(f.mesh.material[2..]
            .iter()
            .all(|m| f.materials[m.0 as usize].name == "red"));
        let plain = format!("{LIGHT}{}[[mesh]]\nfile = \"cube.obj\"\n", floor());
        let p = load(&take_scene(&dir, &plain)).unwrap();
        let area = |m: &TriangleMesh| (0..m.len()).map(|t| m.area(t)).sum::<f32>();
        assert!((area(&f.mesh) - area(&p.mesh)).abs() < 1e-5);
        assert_eq!(s.with_variants(&[]).unwrap().mesh.len(), 2);
        // Directly: nothing left to take, and name checks.
        let mut again = s.clone();
        assert_eq!(again.take_static(0, "more").unwrap(), 0);
        assert!(matches!(again.take_static(0, "original"), Err(Error::InvalidParam(_))));
        assert!(matches!(again.take_static(0, "empty"), Err(Error::InvalidParam(_))));
        assert!(matches!(again.take_static(3, "x"), Err(Error::InvalidParam(_))));
        assert!(matches!(f.clone().take_static(0, "x"), Err(Error::InvalidParam(_))));
    }

    #[test]
    fn take_static_keeps_crossing_triangles_an_error() {
        // The cube moved to stick out of the box's +x face: it crosses the boundary.
        let body = format!(
            "{LIGHT}{}[[mesh]]\nfile = \"cube.obj\"\ntransform = {{ translate = [0.7, 0, 0] }}\n{TAKE}",
            floor()
        );
        let dir = tempfile::tempdir().unwrap();
        let p = take_scene(&dir, &body);
        let e = load(&p).unwrap_err();
        let msg = e.to_string();
        let socket = line_in(&body, "[[socket]]", 1);
        assert!(
            matches!(&e, Error::Parse { line: Some(l), .. } if *l == socket),
            "{msg}"
        );
        for n in ["socket `s`", "cube.obj", "static geometry", "take_static", "scene.toml"] {
            assert!(msg.contains(n), "`{msg}` does not name `{n}`");
        }
        // Nothing inside to take, a reserved or used name, a bad tolerance.
        let body = format!("{LIGHT}{}{TAKE}", floor());
        assert_err(
            &body,
            &["`take_static", "no static triangle"],
            line_in(&body, "take_static", 1),
        );
        let cube = format!("{LIGHT}{}[[mesh]]\nfile = \"cube.obj\"\n", floor());
        let load_body = |b: &str| {
            let dir = tempfile::tempdir().unwrap();
            let p = take_scene(&dir, b);
            load(&p).map(|_| ()).unwrap_err()
        };
        let body = format!(
            "{cube}{}",
            TAKE.replace("take_static = \"original\"", "take_static = \"empty\"")
        );
        let e = load_body(&body);
        assert!(e.to_string().contains("reserved"), "{e}");
        let body = format!("{cube}{}", TAKE.replace("name = \"tet\"", "name = \"original\""));
        let e = load_body(&body);
        assert!(e.to_string().contains("has that name"), "{e}");
        let body = format!("{cube}{}", TAKE.replace("take_static", "tolerance = -1\ntake_static"));
        let e = load_body(&body);
        assert!(e.to_string().contains("`tolerance`"), "{e}");
    }

    #[test]
    fn a_socket_tolerance_widens_the_inside_tests() {
        // The cube (y -0.004 .. 0.496 after the shift) sinks 0.008 below the box's floor at y = 0.004.
        let dir = tempfile::tempdir().unwrap();
        let shifted = format!(
            "{LIGHT}[[mesh]]\nfile = \"floor.obj\"\ntransform = {{ translate = [0, -0.1, 0] }}\n\
             [[mesh]]\nfile = \"cube.obj\"\ntransform = {{ translate = [0, -0.004, 0] }}\n"
        );
        let body = format!("{shifted}{}", TAKE.replace("min = [0, 0, 0]", "min = [0, 0.004, 0]"));
        assert!(
            load(&take_scene(&dir, &body)).is_err(),
            "the default tolerance is 1.7e-4"
        );
        let wide = body.replace("take_static", "tolerance = 0.01\ntake_static");
        let s = load(&take_scene(&dir, &wide)).unwrap();
        assert_eq!(s.sockets[0].tolerance(), 0.01);
        assert_eq!(s.sockets[0].variants[1].mesh.len(), 12);
    }
}
