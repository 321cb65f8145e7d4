//! The pbrt-v4 graphics state machine: runs the directives of a file (and
//! its includes) against the current transform, attribute stack, material and
//! area light, records shapes, lights, camera and film, and at the end loads
//! the PLY meshes and images in parallel, converts the materials and puts
//! every triangle into one world-space [`MeshData`].

use super::materials::{Converted, Images, MatDef, Materials, Slot, SpecKind, MATERIAL_TYPES};
use super::parser::{Directive, Params, Parser, SpecParam};
use super::shapes::{self, ObjMesh, Rule};
use super::spectrum;
use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::scene::load::texture::Resolved;
use crate::scene::load::MeshData;
use crate::scene::{Camera, EnvMapping, Film, FovAxis, Material, SceneLight, Texture};
use glam::{DMat3, DMat4, DVec3, Mat3};
use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A place in a scene file.
#[derive(Clone, Debug)]
pub(crate) struct Loc {
    /// The file.
    pub file: Arc<PathBuf>,
    /// 1-based line.
    pub line: usize,
}

impl Loc {
    /// An [`Error::Parse`] at this place.
    pub fn err(&self, msg: impl Into<String>) -> Error {
        Error::parse(self.file.as_path(), Some(self.line), msg)
    }
}

impl fmt::Display for Loc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// Warnings, each distinct message (or key) once.
#[derive(Debug, Default)]
pub(crate) struct Warnings {
    /// The messages in order.
    pub list: Vec<String>,
    seen: HashSet<String>,
}

impl Warnings {
    /// Add `msg` unless it was added before.
    pub fn push(&mut self, msg: String) {
        if self.seen.insert(msg.clone()) {
            self.list.push(msg);
        }
    }
    /// Add `msg` unless a warning with the same `key` was added before.
    pub fn once(&mut self, key: impl Into<String>, msg: String) {
        if self.seen.insert(format!("\u{0}{}", key.into())) {
            self.list.push(msg);
        }
    }
}

/// What the caller wants of the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Mode {
    /// A whole scene: camera, film, lights, environment.
    Scene,
    /// Only the triangles and materials (a TOML `[[mesh]]`): lights other than
    /// area lights are ignored and no environment image is read.
    Mesh,
}

/// The environment light as loaded.
#[derive(Debug)]
pub(crate) struct EnvOut {
    /// The image (already read), or `None` for a constant.
    pub texture: Option<Texture>,
    /// Its layout.
    pub mapping: EnvMapping,
    /// World → map directions.
    pub env_from_world: Mat3,
    /// Radiance scale (the radiance itself for a constant).
    pub scale: Vec3,
}

/// Everything a pbrt file gives.
#[derive(Debug)]
pub(crate) struct Output {
    /// The camera.
    pub camera: Camera,
    /// The film size.
    pub film: Film,
    /// All triangles, in world space, with their materials and textures.
    pub data: MeshData,
    /// Point, spot and distant lights.
    pub lights: Vec<SceneLight>,
    /// The `infinite` light.
    pub environment: Option<EnvOut>,
}

/// Which material a shape uses.
#[derive(Clone, Debug)]
enum MatRef {
    /// None set: pbrt's default diffuse 0.5.
    Default,
    /// An anonymous `Material`.
    Def(usize),
    /// `NamedMaterial`, resolved at the end.
    Named(String, Loc),
}

/// An `AreaLightSource "diffuse"`.
#[derive(Clone, Copy, Debug)]
struct AreaLight {
    emission: Vec3,
    two_sided: bool,
}

/// Where a shape's geometry comes from.
#[derive(Clone, Debug)]
enum Geom {
    Ply(PathBuf),
    Mesh(Arc<ObjMesh>),
}

/// A shape to be put into the mesh at the end.
#[derive(Clone, Debug)]
struct ShapeJob {
    geom: Geom,
    rule: Rule,
    ctm: DMat4,
    reverse: bool,
    material: MatRef,
    area: Option<usize>,
    loc: Loc,
    what: String,
}

/// The attribute state.
#[derive(Clone, Debug)]
struct GState {
    ctm: DMat4,
    reverse: bool,
    material: MatRef,
    area: Option<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Frame {
    Attribute,
    Transform,
    Object,
}

impl Frame {
    fn begin(self) -> &'static str {
        match self {
            Frame::Attribute => "AttributeBegin",
            Frame::Transform => "TransformBegin",
            Frame::Object => "ObjectBegin",
        }
    }
}

/// The camera as given.
struct CameraDef {
    camera_from_world: DMat4,
    fov: f32,
    lens_radius: f32,
    focal_distance: f32,
    loc: Loc,
}

/// The supported shape types, for messages.
const SHAPE_TYPES: &str = "trianglemesh, plymesh, bilinearmesh, disk, sphere";

struct Builder {
    mode: Mode,
    main_file: PathBuf,
    main_dir: PathBuf,
    include_stack: Vec<PathBuf>,
    gs: GState,
    stack: Vec<(Frame, GState, Loc)>,
    coord_systems: HashMap<String, DMat4>,
    world: Option<Loc>,
    active_start: bool,
    camera: Option<CameraDef>,
    film: Option<Film>,
    mats: Materials,
    area_lights: Vec<AreaLight>,
    shapes: Vec<ShapeJob>,
    objects: HashMap<String, Vec<ShapeJob>>,
    object: Option<(String, Vec<ShapeJob>)>,
    lights: Vec<SceneLight>,
    env: Option<(PathOrConst, DMat4, Loc)>,
    ignored_lights: usize,
    warnings: Warnings,
}

/// An infinite light's radiance source.
enum PathOrConst {
    File(Resolved, f32),
    Const(Vec3),
}

/// Read the pbrt-v4 file `path` (and its includes).
pub(crate) fn build(path: &Path, mode: Mode) -> Result<Output> {
    let main_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut b = Builder {
        mode,
        main_file: path.to_path_buf(),
        main_dir,
        include_stack: Vec::new(),
        gs: GState {
            ctm: DMat4::IDENTITY,
            reverse: false,
            material: MatRef::Default,
            area: None,
        },
        stack: Vec::new(),
        coord_systems: HashMap::new(),
        world: None,
        active_start: true,
        camera: None,
        film: None,
        mats: Materials::default(),
        area_lights: Vec::new(),
        shapes: Vec::new(),
        objects: HashMap::new(),
        object: None,
        lights: Vec::new(),
        env: None,
        ignored_lights: 0,
        warnings: Warnings::default(),
    };
    b.run_file(path, None)?;
    if let Some((frame, _, loc)) = b.stack.last() {
        let end = match frame {
            Frame::Attribute => "AttributeEnd",
            Frame::Transform => "TransformEnd",
            Frame::Object => "ObjectEnd",
        };
        let more = match b.stack.len() {
            1 => String::new(),
            n => format!(" ({} blocks are open in all)", n),
        };
        return Err(loc.err(format!(
            "this {} is never closed: the file ends without its {end}{more}",
            frame.begin()
        )));
    }
    b.finish()
}

/// `CTM` as an f32 matrix.
fn f32_mat(m: DMat4) -> glam::Mat4 {
    m.as_mat4()
}

impl Builder {
    /// Run the directives of `path`; `from` is the `Include` that names it.
    fn run_file(&mut self, path: &Path, from: Option<&Loc>) -> Result<()> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => {
                return Err(match from {
                    None => Error::io(path, e),
                    Some(loc) => loc.err(format!("cannot read included file {}: {e}", path.display())),
                })
            }
        };
        let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        if self.include_stack.contains(&canonical) {
            let loc = from.expect("only an include can revisit a file");
            return Err(loc.err(format!(
                "include cycle: {} is already being read (it includes itself, directly or through other files)",
                path.display()
            )));
        }
        if self.include_stack.len() >= 64 {
            let loc = from.expect("nested");
            return Err(loc.err("includes are nested more than 64 deep"));
        }
        self.include_stack.push(canonical);
        let src = String::from_utf8_lossy(&bytes);
        let file = Arc::new(path.to_path_buf());
        let mut parser = Parser::new(&src, file.clone());
        while let Some(d) = parser.next_directive()? {
            let loc = Loc {
                file: file.clone(),
                line: d.line,
            };
            self.directive(d, &loc)?;
        }
        self.include_stack.pop();
        Ok(())
    }

    /// Directories a relative path is looked up in: the main file's (pbrt-v4's
    /// search directory), then the including file's.
    fn dirs<'a>(&'a self, loc: &'a Loc) -> Vec<&'a Path> {
        let mut v = vec![self.main_dir.as_path()];
        if let Some(d) = loc.file.parent() {
            if d != self.main_dir {
                v.push(d);
            }
        }
        v
    }

    /// A file named in the scene, relative to [`Builder::dirs`].
    fn resolve(&self, name: &str, loc: &Loc) -> PathBuf {
        let p = Path::new(name);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        let dirs = self.dirs(loc);
        dirs.iter()
            .map(|d| d.join(p))
            .find(|c| c.exists())
            .unwrap_or_else(|| dirs[0].join(p))
    }

    /// Report the parameters of `what` that nothing looked up.
    fn report_unused(&mut self, what: &str, params: &Params) {
        for p in params.unused() {
            self.warnings.once(
                format!("{what} {} {}", p.ty, p.name),
                format!(
                    "{}:{}: {what}: parameter \"{} {}\" is not supported and was ignored",
                    params.file.display(),
                    p.line,
                    p.ty,
                    p.name
                ),
            );
        }
    }

    fn need_world(&self, d: &Directive, loc: &Loc) -> Result<()> {
        if self.world.is_none() {
            return Err(loc.err(format!("{} must come after WorldBegin", d.name)));
        }
        Ok(())
    }

    fn need_options(&self, d: &Directive, loc: &Loc) -> Result<()> {
        if let Some(w) = &self.world {
            return Err(loc.err(format!("{} must come before WorldBegin (at {w})", d.name)));
        }
        Ok(())
    }

    /// Apply `t` to the CTM (`CTM = CTM · t`).
    fn concat(&mut self, t: DMat4) {
        if self.active_start {
            self.gs.ctm *= t;
        }
    }

    fn directive(&mut self, d: Directive, loc: &Loc) -> Result<()> {
        let n = &d.nums;
        match d.name {
            // Transforms.
            "Identity" => {
                if self.active_start {
                    self.gs.ctm = DMat4::IDENTITY;
                }
            }
            "Translate" => self.concat(DMat4::from_translation(DVec3::new(n[0], n[1], n[2]))),
            "Scale" => self.concat(DMat4::from_scale(DVec3::new(n[0], n[1], n[2]))),
            "Rotate" => {
                let axis = DVec3::new(n[1], n[2], n[3]);
                if axis.length_squared() == 0.0 {
                    return Err(loc.err("Rotate needs a non-zero axis"));
                }
                self.concat(DMat4::from_axis_angle(axis.normalize(), n[0].to_radians()));
            }
            "LookAt" => {
                let eye = DVec3::new(n[0], n[1], n[2]);
                let look = DVec3::new(n[3], n[4], n[5]);
                let up = DVec3::new(n[6], n[7], n[8]);
                let dir = (look - eye).normalize_or_zero();
                let right = up.normalize_or_zero().cross(dir);
                if dir == DVec3::ZERO || right.length() < 1e-12 {
                    return Err(loc.err(
                        "LookAt: the eye and the point looked at must differ and the up vector must not be \
                         parallel to the view direction",
                    ));
                }
                let right = right.normalize();
                let new_up = dir.cross(right);
                let world_from_camera =
                    DMat4::from_cols(right.extend(0.0), new_up.extend(0.0), dir.extend(0.0), eye.extend(1.0));
                self.concat(world_from_camera.inverse());
            }
            "Transform" | "ConcatTransform" => {
                let arr: [f64; 16] = n.as_slice().try_into().expect("parser reads 16");
                let m = DMat4::from_cols_array(&arr);
                if d.name == "Transform" {
                    if self.active_start {
                        self.gs.ctm = m;
                    }
                } else {
                    self.concat(m);
                }
            }
            "CoordinateSystem" => {
                self.coord_systems.insert(d.strings[0].clone(), self.gs.ctm);
            }
            "CoordSysTransform" => match self.coord_systems.get(&d.strings[0]) {
                Some(m) => self.gs.ctm = *m,
                None => self.warnings.push(format!(
                    "{loc}: CoordSysTransform: unknown coordinate system \"{}\" (ignored)",
                    d.strings[0]
                )),
            },
            "ActiveTransform" => match d.word {
                Some("StartTime") | Some("All") => self.active_start = true,
                Some("EndTime") => {
                    self.active_start = false;
                    self.warnings.once(
                        "motion blur",
                        format!("{loc}: motion blur is not supported: end-time transforms are ignored"),
                    );
                }
                other => {
                    return Err(loc.err(format!(
                        "ActiveTransform takes StartTime, EndTime or All, not `{}`",
                        other.unwrap_or("")
                    )))
                }
            },
            "TransformTimes" => {}
            "ReverseOrientation" => self.gs.reverse = !self.gs.reverse,

            // Blocks.
            "AttributeBegin" | "TransformBegin" => {
                let frame = if d.name == "AttributeBegin" {
                    Frame::Attribute
                } else {
                    Frame::Transform
                };
                self.stack.push((frame, self.gs.clone(), loc.clone()));
            }
            "AttributeEnd" | "TransformEnd" | "ObjectEnd" => {
                let want = match d.name {
                    "AttributeEnd" => Frame::Attribute,
                    "TransformEnd" => Frame::Transform,
                    _ => Frame::Object,
                };
                let Some((frame, saved, begin)) = self.stack.pop() else {
                    return Err(loc.err(format!("{} without a matching {}", d.name, want.begin())));
                };
                if frame != want {
                    return Err(loc.err(format!(
                        "{} does not match the open {} at {begin}",
                        d.name,
                        frame.begin()
                    )));
                }
                match frame {
                    Frame::Transform => self.gs.ctm = saved.ctm,
                    Frame::Attribute => self.gs = saved,
                    Frame::Object => {
                        self.gs = saved;
                        let (name, jobs) = self.object.take().expect("an Object frame has an object");
                        self.objects.insert(name, jobs);
                    }
                }
            }
            "WorldBegin" => {
                if let Some(w) = &self.world {
                    return Err(loc.err(format!("a second WorldBegin (the first is at {w})")));
                }
                self.world = Some(loc.clone());
                self.gs.ctm = DMat4::IDENTITY;
                self.coord_systems.insert("world".into(), DMat4::IDENTITY);
            }
            "WorldEnd" => {}
            "Include" | "Import" => {
                let path = self.resolve(&d.strings[0], loc);
                self.run_file(&path, Some(loc))?;
            }

            // Rendering options: only the camera and film matter here.
            "Integrator" | "Sampler" | "PixelFilter" | "Accelerator" => self.need_options(&d, loc)?,
            "Option" => {}
            "ColorSpace" => {
                if d.strings[0] != "srgb" {
                    self.warnings.once(
                        "colorspace",
                        format!(
                            "{loc}: colour space \"{}\" is not supported: RGB values are taken as linear sRGB",
                            d.strings[0]
                        ),
                    );
                }
            }
            "Camera" => {
                self.need_options(&d, loc)?;
                let ty = d.strings[0].as_str();
                if ty != "perspective" {
                    return Err(loc.err(format!(
                        "unsupported camera \"{ty}\" (only \"perspective\" is supported)"
                    )));
                }
                let p = &d.params;
                let fov = p.float("fov", 90.0)?;
                if !(fov > 0.0 && fov < 180.0) {
                    return Err(loc.err(format!("Camera: \"fov\" must be in (0, 180) degrees, not {fov}")));
                }
                let lens_radius = p.float("lensradius", 0.0)?;
                let focal_distance = p.float("focaldistance", 1e6)?;
                if !(lens_radius >= 0.0 && lens_radius.is_finite() && focal_distance > 0.0) {
                    return Err(loc.err("Camera: \"lensradius\" must be ≥ 0 and \"focaldistance\" > 0"));
                }
                let camera_from_world = self.gs.ctm;
                self.coord_systems.insert("camera".into(), camera_from_world.inverse());
                self.camera = Some(CameraDef {
                    camera_from_world,
                    fov,
                    lens_radius,
                    focal_distance,
                    loc: loc.clone(),
                });
                self.report_unused("Camera \"perspective\"", p);
            }
            "Film" => {
                self.need_options(&d, loc)?;
                let p = &d.params;
                let w = p.int("xresolution", 1280)?;
                let h = p.int("yresolution", 720)?;
                let dim = |v: i64, key: &str| {
                    u32::try_from(v)
                        .ok()
                        .filter(|&x| x > 0)
                        .ok_or_else(|| loc.err(format!("Film: \"{key}\" must be a positive integer, not {v}")))
                };
                self.film = Some(Film {
                    width: dim(w, "xresolution")?,
                    height: dim(h, "yresolution")?,
                });
                p.find("filename");
                self.report_unused(&format!("Film \"{}\"", d.strings[0]), p);
            }
            "MakeNamedMedium" | "MediumInterface" => {
                self.warnings.once(
                    "media",
                    format!(
                        "{loc}: participating media ({}) are not supported and were ignored",
                        d.name
                    ),
                );
            }
            "Attribute" => {
                self.warnings.once(
                    "Attribute",
                    format!("{loc}: the Attribute directive (parameter defaults) is not supported and was ignored"),
                );
            }

            // Materials and textures.
            "Texture" => {
                self.need_world(&d, loc)?;
                let (name, class, ty) = (&d.strings[0], &d.strings[1], &d.strings[2]);
                let class = match class.as_str() {
                    "spectrum" | "color" => "spectrum",
                    "float" => "float",
                    other => {
                        return Err(loc.err(format!(
                            "Texture \"{name}\": the class must be \"spectrum\" or \"float\", not \"{other}\""
                        )))
                    }
                };
                let dirs: Vec<PathBuf> = self.dirs(loc).into_iter().map(Path::to_path_buf).collect();
                let dir_refs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
                self.mats
                    .define_texture(name, class, ty, &d.params, loc, &dir_refs, &mut self.warnings)?;
            }
            "Material" | "MakeNamedMaterial" => {
                self.need_world(&d, loc)?;
                let named = d.name == "MakeNamedMaterial";
                let ty = if named {
                    d.params.string("type")?.ok_or_else(|| {
                        loc.err(format!("MakeNamedMaterial \"{}\" needs \"string type\"", d.strings[0]))
                    })?
                } else {
                    d.strings[0].clone()
                };
                if !MATERIAL_TYPES.contains(&ty.as_str()) {
                    return Err(loc.err(format!(
                        "unknown material type \"{ty}\" (supported: diffuse, coateddiffuse, conductor, dielectric, \
                         thindielectric, diffusetransmission, coatedconductor, mix, interface; measured, hair and \
                         subsurface fall back to diffuse)"
                    )));
                }
                let name = if named {
                    d.strings[0].clone()
                } else {
                    format!("{ty} ({loc})")
                };
                let idx = self.mats.defs.len();
                self.mats.defs.push(MatDef {
                    ty,
                    params: d.params,
                    loc: loc.clone(),
                    name: name.clone(),
                });
                if named {
                    if self.mats.named.insert(name.clone(), idx).is_some() {
                        self.warnings.push(format!(
                            "{loc}: named material \"{name}\" is defined again; the new one is used"
                        ));
                    }
                } else {
                    self.gs.material = MatRef::Def(idx);
                }
            }
            "NamedMaterial" => {
                self.need_world(&d, loc)?;
                self.gs.material = MatRef::Named(d.strings[0].clone(), loc.clone());
            }

            // Lights.
            "AreaLightSource" => {
                self.need_world(&d, loc)?;
                if d.strings[0] != "diffuse" {
                    return Err(loc.err(format!(
                        "unknown area light \"{}\" (only \"diffuse\" is supported)",
                        d.strings[0]
                    )));
                }
                let p = &d.params;
                let l = self.emitted(p, "L", loc)?;
                let scale = p.float("scale", 1.0)?;
                let two_sided = p.bool("twosided", false)?;
                let emission = l * scale;
                if !emission.is_finite() || emission.min_element() < 0.0 {
                    return Err(loc.err(format!(
                        "AreaLightSource: L·scale must be finite and ≥ 0, not {emission}"
                    )));
                }
                self.area_lights.push(AreaLight { emission, two_sided });
                self.gs.area = Some(self.area_lights.len() - 1);
                self.report_unused("AreaLightSource \"diffuse\"", p);
            }
            "LightSource" => {
                self.need_world(&d, loc)?;
                self.light(&d, loc)?;
            }

            // Geometry.
            "Shape" => {
                self.need_world(&d, loc)?;
                self.shape(&d, loc)?;
            }
            "ObjectBegin" => {
                self.need_world(&d, loc)?;
                if let Some((name, _)) = &self.object {
                    return Err(loc.err(format!(
                        "ObjectBegin \"{}\" inside the definition of object \"{name}\"",
                        d.strings[0]
                    )));
                }
                self.stack.push((Frame::Object, self.gs.clone(), loc.clone()));
                self.object = Some((d.strings[0].clone(), Vec::new()));
            }
            "ObjectInstance" => {
                self.need_world(&d, loc)?;
                if self.object.is_some() {
                    return Err(loc.err("ObjectInstance inside an object definition"));
                }
                let Some(jobs) = self.objects.get(&d.strings[0]) else {
                    return Err(loc.err(format!("ObjectInstance: object \"{}\" is not defined", d.strings[0])));
                };
                let ctm = self.gs.ctm;
                let instanced: Vec<ShapeJob> = jobs
                    .iter()
                    .map(|j| ShapeJob {
                        ctm: ctm * j.ctm,
                        ..j.clone()
                    })
                    .collect();
                self.shapes.extend(instanced);
            }
            other => return Err(loc.err(format!("unknown directive `{other}`"))),
        }
        Ok(())
    }

    /// Emitted radiance parameter `name` (default white, luminance 1) as RGB.
    fn emitted(&mut self, p: &Params, name: &str, loc: &Loc) -> Result<Vec3> {
        Ok(match p.spectrum(name)? {
            None => Vec3::ONE,
            Some(SpecParam::Texture(_)) => {
                return Err(loc.err(format!("\"{name}\" cannot be a texture")));
            }
            Some(s) => super::materials::spectrum_value(&s, Vec3::ONE, SpecKind::Illuminant, loc, &mut self.warnings),
        })
    }

    fn light(&mut self, d: &Directive, loc: &Loc) -> Result<()> {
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
                        PathOrConst::File(super::materials::resolve_texture(&refs, &f), scale)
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

    fn add_light(&mut self, light: SceneLight) {
        match self.mode {
            Mode::Scene => self.lights.push(light),
            Mode::Mesh => self.ignored_lights += 1,
        }
    }

    fn shape(&mut self, d: &Directive, loc: &Loc) -> Result<()> {
        let ty = d.strings[0].as_str();
        let p = &d.params;
        let what = format!("Shape \"{ty}\"");
        let err = |msg: String| loc.err(format!("{what}: {msg}"));
        let (geom, rule, label) = match ty {
            "plymesh" => {
                let f = p
                    .string("filename")?
                    .ok_or_else(|| err("needs \"string filename\"".into()))?;
                let path = self.resolve(&f, loc);
                (Geom::Ply(path), Rule::Mesh, format!("{what} \"{f}\""))
            }
            "trianglemesh" => (
                Geom::Mesh(Arc::new(shapes::triangle_mesh(p).map_err(|e| {
                    match e {
                        shapes::ShapeError::At(line, msg) => Loc {
                            file: loc.file.clone(),
                            line,
                        }
                        .err(format!("{what}: {msg}")),
                        shapes::ShapeError::Other(e) => e,
                    }
                })?)),
                Rule::Mesh,
                what.clone(),
            ),
            "bilinearmesh" => (
                Geom::Mesh(Arc::new(shapes::bilinear_mesh(p).map_err(|e| {
                    match e {
                        shapes::ShapeError::At(line, msg) => Loc {
                            file: loc.file.clone(),
                            line,
                        }
                        .err(format!("{what}: {msg}")),
                        shapes::ShapeError::Other(e) => e,
                    }
                })?)),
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
        if p.find("alpha").is_some() {
            self.warnings.once(
                "alpha",
                format!("{loc}: {what}: \"alpha\" (cut-outs) is not supported; the shape is opaque"),
            );
        }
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

    /// The material definition a reference ends at (`mix` followed to one of its materials).
    fn resolve_material(&mut self, r: &MatRef) -> Result<Option<usize>> {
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
                Some(super::parser::FloatParam::Const(a)) => a,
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
    fn build_camera(&self) -> Result<Camera> {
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

    fn finish(mut self) -> Result<Output> {
        let camera = self.build_camera()?;
        let film = self.film.unwrap_or(Film {
            width: 1280,
            height: 720,
        });

        // Materials of the shapes: (definition, area light) → local material.
        let mut images = Images::default();
        let mut converted: HashMap<Option<usize>, Converted> = HashMap::new();
        let mut local: HashMap<(Option<usize>, Option<usize>), u32> = HashMap::new();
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
            let key = (def, job.area);
            let id = match local.get(&key) {
                Some(&id) => id,
                None => {
                    let mut m = c.material.clone();
                    if let Some(a) = job.area {
                        let light = self.area_lights[a];
                        m.emission = light.emission;
                        m.two_sided = light.two_sided;
                        m.name = format!("{} (emitter)", m.name);
                    }
                    materials.push(m);
                    maps.push(c.map);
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
                Slot::Pending { .. } => unreachable!("every image was loaded"),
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
        Ok(Output {
            camera,
            film,
            data,
            lights: self.lights,
            environment,
        })
    }

    /// The environment light of an `infinite` light.
    fn environment(&mut self, source: PathOrConst, ctm: DMat4, loc: &Loc) -> EnvOut {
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
                        self.warnings.push(format!(
                            "{loc}: environment image {} not found; the environment is a constant {scale}",
                            p.display()
                        ));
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
                        self.warnings.push(format!(
                            "{loc}: cannot read environment image {}: {e}; the environment is a constant {scale}",
                            path.display()
                        ));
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
    fn rotation_part_strips_scale_and_keeps_reflection() {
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
