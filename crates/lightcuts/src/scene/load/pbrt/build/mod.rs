//! The pbrt-v4 graphics state machine: runs the directives of a file (and
//! its includes) against the current transform, attribute stack, material and
//! area light, records shapes, lights, camera and film, and at the end loads
//! the PLY meshes and images in parallel, converts the materials and puts
//! every triangle into one world-space [`MeshData`].

use super::diag::{Loc, Warnings};
use super::images::{Images, Slot};
use super::materials::{Converted, MatDef, Materials, SpecKind, TexDef, UvMap, MATERIAL_TYPES};
use super::parser::{Directive, FloatParam, Params, Parser, SpecParam};
use super::shapes::{self, ObjMesh, Rule};
use super::spectrum;
use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::scene::load::texture::Resolved;
use crate::scene::load::MeshData;
use crate::scene::{Camera, EnvMapping, Film, FovAxis, Material, SceneLight, Texture, TextureId};
use glam::{DMat3, DMat4, DVec3, Mat3};
use std::collections::HashMap;

use std::path::{Path, PathBuf};
use std::sync::Arc;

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
    /// The shape's `alpha` (a cut-out mask), when given.
    alpha: Option<FloatParam>,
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
        let bytes = match crate::scene::load::input::read(path) {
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
                let dirs = self.dirs(loc).into_iter().map(Path::to_path_buf).collect();
                self.mats.defs.push(MatDef {
                    ty,
                    params: d.params,
                    loc: loc.clone(),
                    name: name.clone(),
                    dirs,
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
}

mod finish;
mod lights;
