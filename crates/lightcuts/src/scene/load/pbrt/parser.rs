//! pbrt-v4 directives and parameter lists, one directive at a time.
//!
//! A directive is a bare word followed by its positional arguments (numbers
//! for transforms, quoted strings for names and types) and, for most, a
//! parameter list: `"type name" value` pairs where the value is `[ ... ]` or a
//! single number, string or `true`/`false`. Values are checked against the
//! declared type here (`"float fov" "abc"` is an error); which parameters a
//! directive uses is decided by the builder, which looks them up through
//! [`Params`] (marking them used, so that the rest can be reported).

use super::lexer::{describe, Lexer, Tok, Token};
use crate::error::{Error, Result};
use crate::math::{Vec2, Vec3};
use std::cell::Cell;
use std::path::PathBuf;
use std::sync::Arc;

/// The values of one parameter.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Value {
    /// Numbers (integer, float, point, vector, normal, rgb, blackbody, sampled spectrum).
    Nums(Vec<f64>),
    /// Quoted strings (string, texture, named spectrum).
    Strs(Vec<String>),
    /// Booleans.
    Bools(Vec<bool>),
}

/// One `"type name" value` parameter.
#[derive(Debug)]
pub(super) struct Param {
    /// Canonical type (`point` → `point3`, `vector` → `vector3`, `normal3` → `normal`, `color` → `rgb`).
    pub ty: &'static str,
    /// Parameter name.
    pub name: String,
    /// Its values, checked against `ty`.
    pub value: Value,
    /// Line of the declaration.
    pub line: usize,
    used: Cell<bool>,
}

/// The parameter list of one directive; lookups mark parameters used.
#[derive(Debug)]
pub(super) struct Params {
    /// The parameters in file order.
    pub list: Vec<Param>,
    /// The file they are in (for messages).
    pub file: Arc<PathBuf>,
}

/// A spectrum-valued parameter as written.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum SpecParam {
    /// `rgb` / `color`.
    Rgb(Vec3),
    /// A `float` given where a spectrum is expected (grey).
    Grey(f32),
    /// `blackbody` temperature in kelvin (and pbrt-v3's optional scale).
    Blackbody(f32, f32),
    /// `spectrum` given as (wavelength nm, value) pairs.
    Sampled(Vec<(f32, f32)>),
    /// `spectrum` given as a name (`metal-Cu-eta`, `stdillum-D65`, a file).
    Named(String),
    /// `texture`: the name of a texture.
    Texture(String),
}

/// A float-valued parameter that may be a texture.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum FloatParam {
    /// A number.
    Const(f32),
    /// The name of a float texture.
    Texture(String),
}

impl Params {
    /// An empty list for `file`.
    pub fn new(file: Arc<PathBuf>) -> Self {
        Params { list: Vec::new(), file }
    }

    fn err(&self, p: &Param, msg: impl std::fmt::Display) -> Error {
        Error::parse(
            self.file.as_path(),
            Some(p.line),
            format!("parameter \"{} {}\": {msg}", p.ty, p.name),
        )
    }

    /// The parameter called `name` (the last one if repeated), marking every one of that name used.
    pub fn find(&self, name: &str) -> Option<&Param> {
        let mut found = None;
        for p in self.list.iter().filter(|p| p.name == name) {
            p.used.set(true);
            found = Some(p);
        }
        found
    }

    /// True when a parameter `name` is present (does not mark it used).
    pub fn has(&self, name: &str) -> bool {
        self.list.iter().any(|p| p.name == name)
    }

    /// Parameters no lookup has asked for.
    pub fn unused(&self) -> impl Iterator<Item = &Param> {
        self.list.iter().filter(|p| !p.used.get())
    }

    /// The numbers of parameter `name`, which must have one of the types `tys`.
    pub fn nums(&self, name: &str, tys: &[&str]) -> Result<Option<&[f64]>> {
        let Some(p) = self.find(name) else { return Ok(None) };
        match (&p.value, tys.contains(&p.ty)) {
            (Value::Nums(v), true) => Ok(Some(v)),
            _ => Err(self.err(p, format!("the type must be {}", tys.join(" or ")))),
        }
    }

    /// The single number of parameter `name`, if present.
    fn one_num(&self, name: &str, tys: &[&str]) -> Result<Option<f64>> {
        let Some(v) = self.nums(name, tys)? else {
            return Ok(None);
        };
        match v {
            [x] => Ok(Some(*x)),
            _ => {
                let p = self.find(name).expect("just found");
                Err(self.err(p, format!("needs exactly one value, not {}", v.len())))
            }
        }
    }

    /// A `float` (an `integer` is accepted too).
    pub fn opt_float(&self, name: &str) -> Result<Option<f32>> {
        Ok(self.one_num(name, &["float", "integer"])?.map(|x| x as f32))
    }

    /// A `float` with a default.
    pub fn float(&self, name: &str, default: f32) -> Result<f32> {
        Ok(self.opt_float(name)?.unwrap_or(default))
    }

    /// An `integer` with a default.
    pub fn int(&self, name: &str, default: i64) -> Result<i64> {
        Ok(self.one_num(name, &["integer"])?.map_or(default, |x| x as i64))
    }

    /// A `bool` with a default.
    pub fn bool(&self, name: &str, default: bool) -> Result<bool> {
        let Some(p) = self.find(name) else { return Ok(default) };
        match &p.value {
            Value::Bools(v) if v.len() == 1 => Ok(v[0]),
            Value::Bools(v) => Err(self.err(p, format!("needs exactly one value, not {}", v.len()))),
            _ => Err(self.err(p, "the type must be bool")),
        }
    }

    /// A `string`.
    pub fn string(&self, name: &str) -> Result<Option<String>> {
        let Some(p) = self.find(name) else { return Ok(None) };
        match &p.value {
            Value::Strs(v) if p.ty == "string" && v.len() == 1 => Ok(Some(v[0].clone())),
            Value::Strs(v) if p.ty == "string" => Err(self.err(p, format!("needs exactly one value, not {}", v.len()))),
            _ => Err(self.err(p, "the type must be string")),
        }
    }

    /// All strings of a `string` parameter.
    pub fn strings(&self, name: &str) -> Result<Option<Vec<String>>> {
        let Some(p) = self.find(name) else { return Ok(None) };
        match &p.value {
            Value::Strs(v) if p.ty == "string" => Ok(Some(v.clone())),
            _ => Err(self.err(p, "the type must be string")),
        }
    }

    /// A single `point3` (or `vector3`/`normal`).
    pub fn point3(&self, name: &str, default: Vec3) -> Result<Vec3> {
        let Some(v) = self.nums(name, &["point3", "vector3", "normal"])? else {
            return Ok(default);
        };
        if v.len() != 3 {
            let p = self.find(name).expect("just found");
            return Err(self.err(p, format!("needs exactly 3 values, not {}", v.len())));
        }
        Ok(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
    }

    /// An array of 3-vectors of one of the types `tys`.
    pub fn vec3s(&self, name: &str, tys: &[&str]) -> Result<Option<Vec<Vec3>>> {
        Ok(self.nums(name, tys)?.map(|v| {
            v.chunks_exact(3)
                .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
                .collect()
        }))
    }

    /// An array of 2-vectors (`point2`/`vector2`, or pbrt-v3's `float uv`/`float st`).
    pub fn vec2s(&self, name: &str) -> Result<Option<Vec<Vec2>>> {
        let Some(p) = self.find(name) else { return Ok(None) };
        let v = self.nums(name, &["point2", "vector2", "float"])?.unwrap_or(&[]);
        if v.len() % 2 != 0 {
            return Err(self.err(p, format!("needs pairs of values, not {}", v.len())));
        }
        Ok(Some(
            v.chunks_exact(2).map(|c| Vec2::new(c[0] as f32, c[1] as f32)).collect(),
        ))
    }

    /// An `integer` array.
    pub fn ints(&self, name: &str) -> Result<Option<Vec<i64>>> {
        Ok(self
            .nums(name, &["integer"])?
            .map(|v| v.iter().map(|&x| x as i64).collect()))
    }

    /// A spectrum-valued parameter (rgb, blackbody, spectrum, float, texture).
    pub fn spectrum(&self, name: &str) -> Result<Option<SpecParam>> {
        let Some(p) = self.find(name) else { return Ok(None) };
        let one = |v: &Vec<f64>| -> Result<f64> {
            match v.as_slice() {
                [x] => Ok(*x),
                _ => Err(self.err(p, format!("needs exactly one value, not {}", v.len()))),
            }
        };
        Ok(Some(match (p.ty, &p.value) {
            ("rgb", Value::Nums(v)) => {
                if v.len() != 3 {
                    return Err(self.err(p, format!("needs exactly 3 values, not {}", v.len())));
                }
                SpecParam::Rgb(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
            }
            ("float", Value::Nums(v)) => SpecParam::Grey(one(v)? as f32),
            ("blackbody", Value::Nums(v)) => SpecParam::Blackbody(v[0] as f32, v.get(1).copied().unwrap_or(1.0) as f32),
            ("spectrum", Value::Nums(v)) => {
                SpecParam::Sampled(v.chunks_exact(2).map(|c| (c[0] as f32, c[1] as f32)).collect())
            }
            ("spectrum", Value::Strs(v)) | ("texture", Value::Strs(v)) => {
                let [s] = v.as_slice() else {
                    return Err(self.err(p, format!("needs exactly one value, not {}", v.len())));
                };
                if p.ty == "texture" {
                    SpecParam::Texture(s.clone())
                } else {
                    SpecParam::Named(s.clone())
                }
            }
            _ => return Err(self.err(p, "the type must be rgb, spectrum, blackbody or texture")),
        }))
    }

    /// A float-valued parameter that may be a texture.
    pub fn float_tex(&self, name: &str) -> Result<Option<FloatParam>> {
        let Some(p) = self.find(name) else { return Ok(None) };
        match (p.ty, &p.value) {
            ("texture", Value::Strs(v)) if v.len() == 1 => Ok(Some(FloatParam::Texture(v[0].clone()))),
            ("float" | "integer", Value::Nums(v)) if v.len() == 1 => Ok(Some(FloatParam::Const(v[0] as f32))),
            ("float" | "integer" | "texture", _) => Err(self.err(p, "needs exactly one value")),
            _ => Err(self.err(p, "the type must be float or texture")),
        }
    }
}

/// One directive: its name, positional arguments and parameters.
#[derive(Debug)]
pub(super) struct Directive<'a> {
    /// The directive name (`Shape`, `Translate`, ...).
    pub name: &'a str,
    /// Line of the name.
    pub line: usize,
    /// Quoted-string arguments (`Shape "disk"` → `["disk"]`).
    pub strings: Vec<String>,
    /// Numeric arguments (`Translate 1 2 3`, the 16 of `Transform`).
    pub nums: Vec<f64>,
    /// A bare-word argument (`ActiveTransform StartTime`).
    pub word: Option<&'a str>,
    /// The parameter list.
    pub params: Params,
}

/// The positional arguments a directive takes.
enum Sig {
    None,
    Nums(usize),
    Matrix,
    Strs(usize, bool),
    MediumInterface,
    Params,
    Word,
}

/// The directives pbrt-v4 knows (and pbrt-v3's `WorldEnd`).
fn signature(name: &str) -> Option<Sig> {
    Some(match name {
        "AttributeBegin" | "AttributeEnd" | "TransformBegin" | "TransformEnd" | "Identity" | "ReverseOrientation"
        | "WorldBegin" | "WorldEnd" | "ObjectEnd" => Sig::None,
        "Translate" | "Scale" => Sig::Nums(3),
        "Rotate" => Sig::Nums(4),
        "LookAt" => Sig::Nums(9),
        "TransformTimes" => Sig::Nums(2),
        "Transform" | "ConcatTransform" => Sig::Matrix,
        "Shape" | "Material" | "Camera" | "Film" | "Sampler" | "PixelFilter" | "Integrator" | "Accelerator"
        | "LightSource" | "AreaLightSource" | "MakeNamedMaterial" | "MakeNamedMedium" | "Attribute" => {
            Sig::Strs(1, true)
        }
        "Texture" => Sig::Strs(3, true),
        "NamedMaterial" | "Include" | "Import" | "ObjectBegin" | "ObjectInstance" | "CoordinateSystem"
        | "CoordSysTransform" | "ColorSpace" => Sig::Strs(1, false),
        "MediumInterface" => Sig::MediumInterface,
        "Option" => Sig::Params,
        "ActiveTransform" => Sig::Word,
        _ => return None,
    })
}

/// Parameter types and their canonical names.
fn canonical_type(ty: &str) -> Option<&'static str> {
    Some(match ty {
        "integer" => "integer",
        "float" => "float",
        "point2" => "point2",
        "vector2" => "vector2",
        "point3" | "point" => "point3",
        "vector3" | "vector" => "vector3",
        "normal" | "normal3" => "normal",
        "rgb" | "color" => "rgb",
        "spectrum" => "spectrum",
        "blackbody" => "blackbody",
        "bool" => "bool",
        "string" => "string",
        "texture" => "texture",
        _ => return None,
    })
}

/// A number as pbrt writes it (no `inf`/`nan` words).
fn number(w: &str) -> Option<f64> {
    let first = w.as_bytes().first()?;
    if !(first.is_ascii_digit() || matches!(first, b'-' | b'+' | b'.')) {
        return None;
    }
    w.parse::<f64>().ok().filter(|x| x.is_finite())
}

/// Reads the directives of one file.
pub(super) struct Parser<'a> {
    lex: Lexer<'a>,
    file: Arc<PathBuf>,
}

impl<'a> Parser<'a> {
    /// A parser over `src`, the text of `file`.
    pub fn new(src: &'a str, file: Arc<PathBuf>) -> Self {
        Parser {
            lex: Lexer::new(src),
            file,
        }
    }

    fn err(&self, line: usize, msg: impl Into<String>) -> Error {
        Error::parse(self.file.as_path(), Some(line), msg)
    }

    fn next(&mut self) -> Result<Option<Token<'a>>> {
        self.lex.next_token().map_err(|(line, msg)| self.err(line, msg))
    }

    fn peek(&mut self) -> Result<Option<&Token<'a>>> {
        let file = &self.file;
        self.lex
            .peek()
            .map_err(|(line, msg)| Error::parse(file.as_path(), Some(line), msg))
    }

    /// The line of `tok`, or the last line when the file ended.
    fn line_of(&self, tok: &Option<Token<'_>>) -> usize {
        tok.as_ref().map_or(self.lex.line(), |t| t.line)
    }

    /// The next directive, or `None` at the end of the file.
    pub fn next_directive(&mut self) -> Result<Option<Directive<'a>>> {
        let Some(tok) = self.next()? else { return Ok(None) };
        let line = tok.line;
        let name = match tok.tok {
            Tok::Word(w) => w,
            other => {
                return Err(self.err(line, format!("expected a directive, found {}", describe(Some(&other)))));
            }
        };
        let sig = signature(name).ok_or_else(|| self.err(line, format!("unknown directive `{name}`")))?;
        let mut d = Directive {
            name,
            line,
            strings: Vec::new(),
            nums: Vec::new(),
            word: None,
            params: Params::new(self.file.clone()),
        };
        match sig {
            Sig::None => {}
            Sig::Nums(n) => {
                for _ in 0..n {
                    let x = self.number_arg(name, n)?;
                    d.nums.push(x);
                }
            }
            Sig::Matrix => {
                let bracket = matches!(self.peek()?, Some(Token { tok: Tok::Open, .. }));
                if bracket {
                    self.next()?;
                }
                for _ in 0..16 {
                    let x = self.number_arg(name, 16)?;
                    d.nums.push(x);
                }
                if bracket {
                    let t = self.next()?;
                    if !matches!(t, Some(Token { tok: Tok::Close, .. })) {
                        let at = self.line_of(&t);
                        return Err(self.err(
                            at,
                            format!(
                                "expected `]` after the 16 numbers of {name}, found {}",
                                describe(t.as_ref().map(|t| &t.tok))
                            ),
                        ));
                    }
                }
            }
            Sig::Strs(n, params) => {
                for _ in 0..n {
                    let s = self.string_arg(name)?;
                    d.strings.push(s);
                }
                if params {
                    d.params = self.params()?;
                }
            }
            Sig::MediumInterface => {
                let s = self.string_arg(name)?;
                d.strings.push(s);
                if matches!(self.peek()?, Some(Token { tok: Tok::Str(_), .. })) {
                    let s = self.string_arg(name)?;
                    d.strings.push(s);
                }
            }
            Sig::Params => d.params = self.params()?,
            Sig::Word => {
                let t = self.next()?;
                match t {
                    Some(Token { tok: Tok::Word(w), .. }) => d.word = Some(w),
                    other => {
                        let at = self.line_of(&other);
                        return Err(self.err(
                            at,
                            format!(
                                "expected a word after {name}, found {}",
                                describe(other.as_ref().map(|t| &t.tok))
                            ),
                        ));
                    }
                }
            }
        }
        Ok(Some(d))
    }

    fn number_arg(&mut self, name: &str, n: usize) -> Result<f64> {
        let t = self.next()?;
        if let Some(Token { tok: Tok::Word(w), .. }) = &t {
            if let Some(x) = number(w) {
                return Ok(x);
            }
        }
        let at = self.line_of(&t);
        Err(self.err(
            at,
            format!(
                "{name} expects {n} numbers, found {}",
                describe(t.as_ref().map(|t| &t.tok))
            ),
        ))
    }

    fn string_arg(&mut self, name: &str) -> Result<String> {
        let t = self.next()?;
        match t {
            Some(Token { tok: Tok::Str(s), .. }) => Ok(s.into_owned()),
            other => {
                let at = self.line_of(&other);
                Err(self.err(
                    at,
                    format!(
                        "expected a quoted string after {name}, found {}",
                        describe(other.as_ref().map(|t| &t.tok))
                    ),
                ))
            }
        }
    }

    /// A parameter list: `"type name" value` pairs until the next bare word.
    fn params(&mut self) -> Result<Params> {
        let mut params = Params::new(self.file.clone());
        loop {
            let decl = match self.peek()? {
                Some(Token { tok: Tok::Str(_), .. }) => self.next()?.expect("peeked"),
                _ => return Ok(params),
            };
            let line = decl.line;
            let Tok::Str(text) = decl.tok else {
                unreachable!("peeked a string")
            };
            let parts: Vec<&str> = text.split_whitespace().collect();
            let [ty, name] = parts.as_slice() else {
                return Err(self.err(
                    line,
                    format!("parameter declaration \"{text}\" must be \"type name\" (e.g. \"float fov\")"),
                ));
            };
            let ty = canonical_type(ty).ok_or_else(|| {
                self.err(
                    line,
                    format!(
                        "parameter \"{text}\": unknown type `{ty}` (expected integer, float, point2, vector2, point3, \
                         vector3, normal, rgb, spectrum, blackbody, bool, string or texture)"
                    ),
                )
            })?;
            let value = self.value(ty, &text, line)?;
            params.list.push(Param {
                ty,
                name: name.to_string(),
                value,
                line,
                used: Cell::new(false),
            });
        }
    }

    /// The value of parameter `decl` of type `ty`: `[ ... ]` or one token.
    fn value(&mut self, ty: &'static str, decl: &str, line: usize) -> Result<Value> {
        let first = self.next()?;
        let Some(first) = first else {
            return Err(self.err(line, format!("parameter \"{decl}\" has no value (the file ends)")));
        };
        let mut nums = Vec::new();
        let mut strs = Vec::new();
        let mut bools = Vec::new();
        let mut add = |p: &Self, t: Token<'a>| -> Result<()> {
            let at = t.line;
            match (ty, t.tok) {
                ("bool", Tok::Word(w)) if w == "true" || w == "false" => bools.push(w == "true"),
                ("bool", Tok::Str(s)) if s == "true" || s == "false" => bools.push(s == "true"),
                ("bool", other) => {
                    return Err(p.err(
                        at,
                        format!(
                            "parameter \"{decl}\" expects true or false, found {}",
                            describe(Some(&other))
                        ),
                    ))
                }
                ("string" | "texture", Tok::Str(s)) => strs.push(s.into_owned()),
                ("string" | "texture", other) => {
                    return Err(p.err(
                        at,
                        format!(
                            "parameter \"{decl}\" expects quoted strings, found {}",
                            describe(Some(&other))
                        ),
                    ))
                }
                ("spectrum", Tok::Str(s)) => strs.push(s.into_owned()),
                (_, Tok::Word(w)) => {
                    let x = number(w)
                        .ok_or_else(|| p.err(at, format!("parameter \"{decl}\" expects numbers, found `{w}`")))?;
                    if ty == "integer" && x.fract() != 0.0 {
                        return Err(p.err(at, format!("parameter \"{decl}\" expects integers, found `{w}`")));
                    }
                    nums.push(x);
                }
                (_, other) => {
                    return Err(p.err(
                        at,
                        format!("parameter \"{decl}\" expects numbers, found {}", describe(Some(&other))),
                    ))
                }
            }
            Ok(())
        };
        match first.tok {
            Tok::Open => loop {
                let t = self.next()?;
                match t {
                    None => {
                        return Err(self.err(first.line, format!("the `[` of parameter \"{decl}\" is never closed")))
                    }
                    Some(Token { tok: Tok::Close, .. }) => break,
                    Some(t @ Token { tok: Tok::Open, .. }) => {
                        return Err(self.err(t.line, format!("unexpected `[` inside the values of \"{decl}\"")))
                    }
                    Some(t) => add(self, t)?,
                }
            },
            Tok::Close => return Err(self.err(first.line, format!("unexpected `]` after \"{decl}\""))),
            _ => add(self, first)?,
        }
        let value = if ty == "spectrum" {
            match (nums.is_empty(), strs.len()) {
                (true, 1) => Value::Strs(strs),
                (false, 0) => Value::Nums(nums),
                _ => {
                    return Err(self.err(
                        line,
                        format!("parameter \"{decl}\" needs (wavelength, value) numbers or one quoted spectrum name"),
                    ))
                }
            }
        } else if ty == "bool" {
            Value::Bools(bools)
        } else if ty == "string" || ty == "texture" {
            Value::Strs(strs)
        } else {
            Value::Nums(nums)
        };
        // Counts that the type fixes.
        if let Value::Nums(v) = &value {
            let n = v.len();
            let bad = match ty {
                "point3" | "vector3" | "normal" | "rgb" => (n % 3 != 0).then_some("a multiple of 3"),
                "point2" | "vector2" => (n % 2 != 0).then_some("a multiple of 2"),
                "spectrum" => (n % 2 != 0).then_some("(wavelength, value) pairs, an even number"),
                "blackbody" => (!(1..=2).contains(&n)).then_some("one (a temperature in kelvin)"),
                _ => None,
            };
            if let Some(want) = bad {
                return Err(self.err(line, format!("parameter \"{decl}\" needs {want} values, not {n}")));
            }
        }
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Name, string arguments, numbers and parameter count of each directive.
    type Parsed = Vec<(String, Vec<String>, Vec<f64>, usize)>;

    fn parse_all(src: &str) -> Result<Parsed> {
        let mut p = Parser::new(src, Arc::new(PathBuf::from("t.pbrt")));
        let mut out = Vec::new();
        while let Some(d) = p.next_directive()? {
            out.push((d.name.to_string(), d.strings, d.nums, d.params.list.len()));
        }
        Ok(out)
    }

    #[test]
    fn directives_arguments_and_parameters() {
        let v = parse_all(
            "Translate 1 2 3\nTransform [1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1]\n\
             Shape \"sphere\" \"float radius\" 2 \"bool x\" \"true\"\nMediumInterface \"a\" \"\"\nWorldBegin",
        )
        .unwrap();
        assert_eq!(v[0], ("Translate".into(), vec![], vec![1.0, 2.0, 3.0], 0));
        assert_eq!(v[1].2.len(), 16);
        assert_eq!(v[2], ("Shape".into(), vec!["sphere".into()], vec![], 2));
        assert_eq!(v[3].1, vec!["a".to_string(), String::new()]);
        assert_eq!(v[4].0, "WorldBegin");
    }

    #[test]
    fn parameter_lookups_check_types_and_counts() {
        let mut p = Parser::new(
            "Camera \"perspective\" \"float fov\" [ 45 ] \"rgb L\" [1 2 3] \"spectrum eta\" \"metal-Cu-eta\" \
             \"integer n\" 3 \"string s\" \"x\" \"texture t\" \"tex\"",
            Arc::new(PathBuf::from("t.pbrt")),
        );
        let d = p.next_directive().unwrap().unwrap();
        let ps = &d.params;
        assert_eq!(ps.float("fov", 90.0).unwrap(), 45.0);
        assert_eq!(ps.float("missing", 90.0).unwrap(), 90.0);
        assert_eq!(
            ps.spectrum("L").unwrap(),
            Some(SpecParam::Rgb(Vec3::new(1.0, 2.0, 3.0)))
        );
        assert_eq!(
            ps.spectrum("eta").unwrap(),
            Some(SpecParam::Named("metal-Cu-eta".into()))
        );
        assert_eq!(ps.spectrum("t").unwrap(), Some(SpecParam::Texture("tex".into())));
        assert_eq!(ps.int("n", 0).unwrap(), 3);
        assert!(ps.float("L", 0.0).is_err(), "an rgb is not a float");
        assert!(ps.string("n").is_err());
        assert_eq!(ps.unused().count(), 1, "only `s` was not looked up");
    }

    #[test]
    fn syntax_errors_name_the_line_and_what_was_expected() {
        let cases = [
            ("WorldBegin\n\nShape 3", 3, "expected a quoted string after Shape"),
            (
                "Translate 1 2\nWorldBegin",
                2,
                "Translate expects 3 numbers, found `WorldBegin`",
            ),
            (
                "Camera \"perspective\"\n \"float fov\" \"abc\"",
                2,
                "expects numbers, found the string \"abc\"",
            ),
            ("Frobnicate 1", 1, "unknown directive `Frobnicate`"),
            ("Shape \"x\" \"fov\" 1", 1, "must be \"type name\""),
            ("Shape \"x\" \"quaternion q\" 1", 1, "unknown type `quaternion`"),
            ("Shape \"x\" \"integer n\" 1.5", 1, "expects integers"),
            ("Shape \"x\" \"rgb L\" [1 2]", 1, "a multiple of 3"),
            ("Shape \"x\"\n\"point3 P\" [1 2 3", 2, "never closed"),
            ("\"float fov\" 3", 1, "expected a directive, found the string"),
            ("Shape \"x\" \"bool b\" 1", 1, "expects true or false"),
            ("Transform [1 2 3]", 1, "Transform expects 16 numbers, found `]`"),
        ];
        for (src, line, want) in cases {
            let e = parse_all(src).unwrap_err();
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("t.pbrt:{line}:")), "{src:?}: {msg}");
            assert!(msg.contains(want), "{src:?}: {msg}");
        }
    }
}
