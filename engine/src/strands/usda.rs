//! USD text (`.usda`): `BasisCurves` prims.
//!
//! # What is written
//!
//! One `def BasisCurves` prim at the root of the layer, which is also the layer's
//! `defaultPrim`; the layer says `upAxis = "Y"` (grsh is y-up) and `metersPerUnit = 1`
//! (grsh scene units carry no unit, so one is declared a metre; scale on import if the
//! scene used another). The prim has `uniform token type = "linear"`, `uniform token wrap =
//! "nonperiodic"`, `int[] curveVertexCounts`, `point3f[] points`, `float[] widths` with
//! `interpolation = "vertex"` (diameters, 2 × radius), `color3f[] primvars:displayColor`
//! (`vertex` interpolation from [`CurveSet::point_colours`] when present, else `uniform`,
//! one per strand), `float[] primvars:displayOpacity` (`uniform`, the strands' alpha) when
//! any strand is not opaque, and `float3[] extent` (the points' bounds grown by their
//! radii).
//!
//! # What is read
//!
//! Every `def BasisCurves` prim in the file, at any depth, in file order, into one curve
//! set. A minimal tokenizer and parser for the text format reads the layer; prims of other
//! types are walked for their children and transforms, and every attribute, metadata entry,
//! relationship and statement that is not listed here is skipped after being checked for
//! balanced brackets. Malformed syntax is an error with the line.
//!
//! - `type`: `"linear"` or `"cubic"` (the schema's fallback when unauthored: `"cubic"`).
//! - `basis` (cubic only): `"bezier"` (the fallback), `"bspline"` or `"catmullRom"`. Each
//!   cubic span is evaluated at [`SAMPLES_PER_CUBIC_SPAN`] evenly spaced parameters and
//!   becomes that many straight segments (so a curve of `k` spans gives `8k + 1` points).
//!   `"hermite"` and `"power"` are refused.
//! - `wrap`: `"nonperiodic"` (the fallback) or `"pinned"` (bspline and catmullRom curves
//!   get the phantom end points `2P₀ − P₁` and `2Pₙ − Pₙ₋₁`, so they reach their ends);
//!   `"periodic"` is refused.
//! - `curveVertexCounts` and `points` (any three-number array type): counts must add up to
//!   the points, each at least 2 (linear, pinned bspline/catmullRom) or 4 (other cubics),
//!   and `4 + 3k` for bezier.
//! - `widths` (or `primvars:widths`, which wins) with `constant`, `uniform`, `varying`
//!   (`faceVarying` alike) or `vertex` interpolation; vertex widths of cubic curves are
//!   evaluated with the curve's basis (and clamped at 0). Radius = width / 2, scaled like
//!   points (below). Without widths every point gets the reader's default radius, unscaled.
//! - `primvars:displayColor` (per-point or per-strand colour) and `primvars:displayOpacity`
//!   (the strand's alpha: its value, or the mean over the strand), with the same
//!   interpolations, and `:indices` for all three primvars.
//! - Interpolation metadata, when unauthored, is inferred from the number of values (1:
//!   constant, one per point: vertex, one per curve: uniform, one per span end: varying);
//!   authored interpolation must match the count. `elementSize` other than 1 is refused.
//! - Transforms: `xformOpOrder` with `xformOp:translate`, `scale`, `rotateX`/`Y`/`Z`, the
//!   six three-axis rotations (`rotateXYZ` …), `orient` and `transform`, op suffixes
//!   (`xformOp:translate:pivot`), `!invert!` and `!resetXformStack!`, composed from the
//!   root down and applied to points; radii are scaled by the mean scale `|det|^(1/3)`, as
//!   the writers do. Time-sampled values (`.timeSamples`, `.spline`) of these attributes
//!   and of the curve attributes are refused; `.connect` is skipped.
//! - Prims with `active = false` are skipped, with their children; so are `over` and
//!   `class` prims and everything inside them.
//!
//! Not read, and not refused: composition (sublayers, references, payloads, inherits,
//! variant sets — only what this file defines is read), `upAxis` and `metersPerUnit`
//! (points are returned as authored, after transforms), `normals`, and any other primvar.
//! Binary USD (`usdc`, `.usd`) is refused with a hint to convert it with `usdcat`.

use std::fmt::Write as _;
use std::io::{self, Write};
use std::path::Path;

use glam::{DMat3, DMat4, DQuat, DVec3, Vec3};

use super::{
    file_error, line_error, strand_colour, strand_offset, strands_to_write, Placement, StrandBuilder, TextSink,
};
use crate::error::{EngineError, Result};
use crate::geometry::CurveSet;

/// How many straight segments each cubic span of a USD curve becomes.
pub const SAMPLES_PER_CUBIC_SPAN: usize = 8;

// ---------------------------------------------------------------------------------------
// Writing.

/// Writes a `.usda` layer with one `BasisCurves` prim (see the module documentation), with
/// the placement and number rules of [`crate::strands`]. `prim_name` becomes the prim's
/// name with every character other than ASCII letters, digits and `_` replaced by `_` (and
/// a leading `_` where it would start with a digit or be empty).
pub fn write_usda_to(
    curves: &CurveSet,
    world_from_object: DMat4,
    prim_name: &str,
    out: &mut dyn Write,
) -> io::Result<()> {
    let placement = Placement::new(world_from_object);
    let kept = strands_to_write(curves, &placement)?;
    let name = prim_identifier(prim_name);
    let point_count: usize = kept.iter().map(|&s| curves.strand(s).len()).sum();
    let mut sink = TextSink::new(out);
    sink.push("#usda 1.0\n(\n");
    let _ = writeln!(sink, "    defaultPrim = \"{name}\"");
    let _ = writeln!(sink, "    doc = \"grsh strands: {} curves, {point_count} points\"", kept.len());
    sink.push("    metersPerUnit = 1\n    upAxis = \"Y\"\n)\n\n");
    let _ = writeln!(sink, "def BasisCurves \"{name}\"\n{{");
    sink.push("    uniform token type = \"linear\"\n    uniform token wrap = \"nonperiodic\"\n");

    sink.push("    int[] curveVertexCounts = [");
    for (k, &s) in kept.iter().enumerate() {
        let _ = write!(sink, "{}{}", if k > 0 { ", " } else { "" }, curves.strand(s).len());
        sink.flush_if_full()?;
    }
    sink.push("]\n");

    let mut bounds: Option<(Vec3, Vec3)> = None;
    sink.push("    point3f[] points = [");
    let mut first = true;
    for &s in &kept {
        for &(p, r) in curves.strand(s) {
            let w = placement.point(p);
            let pad = Vec3::splat(placement.radius(r));
            bounds = Some(match bounds {
                Some((lo, hi)) => (lo.min(w - pad), hi.max(w + pad)),
                None => (w - pad, w + pad),
            });
            let _ = write!(sink, "{}({}, {}, {})", if first { "" } else { ", " }, w.x, w.y, w.z);
            first = false;
            sink.flush_if_full()?;
        }
    }
    sink.push("]\n");

    sink.push("    float[] widths = [");
    let mut first = true;
    for &s in &kept {
        for &(_, r) in curves.strand(s) {
            let _ = write!(sink, "{}{}", if first { "" } else { ", " }, 2.0 * placement.radius(r));
            first = false;
            sink.flush_if_full()?;
        }
    }
    sink.push("] (\n        interpolation = \"vertex\"\n    )\n");

    sink.push("    color3f[] primvars:displayColor = [");
    let mut first = true;
    let mut colour = |sink: &mut TextSink<'_>, c: [f32; 3]| {
        let _ = write!(sink, "{}({}, {}, {})", if first { "" } else { ", " }, c[0], c[1], c[2]);
        first = false;
    };
    let per_point = !curves.point_colours.is_empty();
    for &s in &kept {
        if per_point {
            let start = strand_offset(curves, s);
            for k in 0..curves.strand(s).len() {
                colour(&mut sink, curves.point_colours[start + k]);
                sink.flush_if_full()?;
            }
        } else {
            let c = strand_colour(curves, s);
            colour(&mut sink, [c[0], c[1], c[2]]);
            sink.flush_if_full()?;
        }
    }
    let _ = write!(sink, "] (\n        interpolation = \"{}\"\n    )\n", if per_point { "vertex" } else { "uniform" });

    if kept.iter().any(|&s| strand_colour(curves, s)[3] != 1.0) {
        sink.push("    float[] primvars:displayOpacity = [");
        for (k, &s) in kept.iter().enumerate() {
            let _ = write!(sink, "{}{}", if k > 0 { ", " } else { "" }, strand_colour(curves, s)[3]);
            sink.flush_if_full()?;
        }
        sink.push("] (\n        interpolation = \"uniform\"\n    )\n");
    }
    if let Some((lo, hi)) = bounds {
        let _ =
            writeln!(sink, "    float3[] extent = [({}, {}, {}), ({}, {}, {})]", lo.x, lo.y, lo.z, hi.x, hi.y, hi.z);
    }
    sink.push("}\n");
    sink.finish()
}

/// `name` as a USD prim identifier.
fn prim_identifier(name: &str) -> String {
    let mut id: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    if id.is_empty() || id.starts_with(|c: char| c.is_ascii_digit()) {
        id.insert(0, '_');
    }
    id
}

// ---------------------------------------------------------------------------------------
// Reading: tokens.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Ident,
    Number,
    Str,
    Asset,
    PathRef,
    Punct(u8),
    Newline,
    Eof,
}

#[derive(Clone, Copy, Debug)]
struct Tok<'a> {
    kind: Kind,
    /// The token's text as written (strings with their quotes).
    text: &'a str,
    line: usize,
}

impl Tok<'_> {
    fn is(&self, c: char) -> bool {
        self.kind == Kind::Punct(c as u8)
    }

    /// The token in words, for messages.
    fn describe(&self) -> String {
        match self.kind {
            Kind::Newline => "the end of the line".into(),
            Kind::Eof => "the end of the file".into(),
            Kind::Str => format!("the string {}", self.text),
            _ => format!("`{}`", self.text),
        }
    }

    /// A string token's contents, with the common escapes resolved.
    fn unquoted(&self) -> String {
        let t = self.text;
        let q = if t.starts_with("\"\"\"") || t.starts_with("'''") { 3 } else { 1 };
        let inner = t.get(q..t.len().saturating_sub(q)).unwrap_or("");
        let mut out = String::with_capacity(inner.len());
        let mut chars = inner.chars();
        while let Some(c) = chars.next() {
            if c != '\\' {
                out.push(c);
                continue;
            }
            match chars.next() {
                Some('n') => out.push('\n'),
                Some('t') => out.push('\t'),
                Some(other) => out.push(other),
                None => {}
            }
        }
        out
    }
}

struct Lexer<'a> {
    src: &'a str,
    pos: usize,
    line: usize,
    peeked: Option<Tok<'a>>,
    name: &'a Path,
}

impl<'a> Lexer<'a> {
    fn new(src: &'a str, name: &'a Path) -> Lexer<'a> {
        Lexer { src, pos: 0, line: 1, peeked: None, name }
    }

    fn peek(&mut self) -> Result<Tok<'a>> {
        if let Some(t) = self.peeked {
            return Ok(t);
        }
        let t = self.lex()?;
        self.peeked = Some(t);
        Ok(t)
    }

    fn next(&mut self) -> Result<Tok<'a>> {
        match self.peeked.take() {
            Some(t) => Ok(t),
            None => self.lex(),
        }
    }

    fn fail(&self, line: usize, message: impl Into<String>) -> EngineError {
        line_error(self.name, line, message)
    }

    fn lex(&mut self) -> Result<Tok<'a>> {
        let b = self.src.as_bytes();
        while self.pos < b.len() && matches!(b[self.pos], b' ' | b'\t' | b'\r') {
            self.pos += 1;
        }
        if self.pos < b.len() && b[self.pos] == b'#' {
            while self.pos < b.len() && b[self.pos] != b'\n' {
                self.pos += 1;
            }
        }
        let (start, line) = (self.pos, self.line);
        let Some(&c) = b.get(start) else {
            return Ok(Tok { kind: Kind::Eof, text: "", line });
        };
        let ident_char = |c: u8| c.is_ascii_alphanumeric() || matches!(c, b'_' | b':' | b'.');
        let kind = match c {
            b'\n' => {
                self.pos += 1;
                self.line += 1;
                Kind::Newline
            }
            b'"' | b'\'' => {
                self.lex_string(c)?;
                Kind::Str
            }
            b'@' => {
                let close = if self.src[start..].starts_with("@@@") { "@@@" } else { "@" };
                let body = start + close.len();
                let end = self.src[body..].find(close).map(|i| body + i).filter(|&e| !self.src[body..e].contains('\n'));
                let Some(end) = end else {
                    return Err(
                        self.fail(line, format!("an asset path opened with `{close}` is not closed on its line"))
                    );
                };
                self.pos = end + close.len();
                Kind::Asset
            }
            b'<' => {
                let end = self.src[start..].find(['>', '\n']).map(|i| start + i);
                match end {
                    Some(e) if b[e] == b'>' => self.pos = e + 1,
                    _ => return Err(self.fail(line, "a path opened with `<` is not closed with `>` on its line")),
                }
                Kind::PathRef
            }
            b'0'..=b'9' | b'-' | b'+' | b'.' => {
                self.pos += 1;
                if matches!(c, b'-' | b'+') && b.get(self.pos).is_some_and(|c| c.is_ascii_alphabetic()) {
                    while self.pos < b.len() && b[self.pos].is_ascii_alphabetic() {
                        self.pos += 1;
                    }
                } else {
                    while self.pos < b.len()
                        && (b[self.pos].is_ascii_alphanumeric() || matches!(b[self.pos], b'.' | b'-' | b'+'))
                    {
                        self.pos += 1;
                    }
                }
                Kind::Number
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                while self.pos < b.len() && ident_char(b[self.pos]) {
                    self.pos += 1;
                }
                Kind::Ident
            }
            b'(' | b')' | b'[' | b']' | b'{' | b'}' | b'=' | b',' | b';' | b':' => {
                self.pos += 1;
                Kind::Punct(c)
            }
            _ => {
                let ch = self.src[start..].chars().next().unwrap_or('?');
                return Err(self.fail(line, format!("unexpected character `{ch}`")));
            }
        };
        Ok(Tok { kind, text: &self.src[start..self.pos], line })
    }

    /// Moves past a string starting at `self.pos` (quote `q`, single or tripled).
    fn lex_string(&mut self, q: u8) -> Result<()> {
        let b = self.src.as_bytes();
        let line = self.line;
        let triple = b.get(self.pos..self.pos + 3).is_some_and(|t| t.iter().all(|&c| c == q));
        let mut i = self.pos + if triple { 3 } else { 1 };
        while i < b.len() {
            match b[i] {
                b'\\' => i += 2,
                b'\n' if !triple => break,
                b'\n' => {
                    self.line += 1;
                    i += 1;
                }
                c if c == q => {
                    if !triple {
                        self.pos = i + 1;
                        return Ok(());
                    }
                    if b.get(i..i + 3).is_some_and(|t| t.iter().all(|&c| c == q)) {
                        self.pos = i + 3;
                        return Ok(());
                    }
                    i += 1;
                }
                _ => i += 1,
            }
        }
        Err(self.fail(line, "a string is not closed (a quote is missing)"))
    }
}

// ---------------------------------------------------------------------------------------
// Reading: the layer's structure.

/// How deeply prims may nest.
const MAX_PRIM_DEPTH: usize = 128;

/// An attribute value with where it was written.
struct At<T> {
    value: T,
    line: usize,
}

/// A primvar-like attribute: values and their interpolation.
struct Primvar<T> {
    values: Vec<T>,
    line: usize,
    interpolation: Option<At<String>>,
}

enum XformValue {
    /// An op of a kind the reader does not compose (an error only when it is used).
    Unsupported,
    Scalar(f64),
    Vec3([f64; 3]),
    Quat([f64; 4]),
    Matrix([[f64; 4]; 4]),
}

#[derive(Default)]
struct Props {
    curve_type: Option<At<String>>,
    basis: Option<At<String>>,
    wrap: Option<At<String>>,
    counts: Option<At<Vec<i64>>>,
    points: Option<At<Vec<[f64; 3]>>>,
    widths: Option<Primvar<f64>>,
    primvar_widths: Option<Primvar<f64>>,
    colours: Option<Primvar<[f64; 3]>>,
    opacity: Option<Primvar<f64>>,
    widths_indices: Option<At<Vec<i64>>>,
    colour_indices: Option<At<Vec<i64>>>,
    opacity_indices: Option<At<Vec<i64>>>,
    xform_order: Option<At<Vec<String>>>,
    xform_ops: Vec<(String, At<XformValue>)>,
}

struct Prim {
    specifier: String,
    type_name: Option<String>,
    name: String,
    line: usize,
    active: bool,
    props: Props,
    children: Vec<Prim>,
}

/// The attributes the reader takes values from.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Wanted {
    CurveType,
    Basis,
    Wrap,
    Counts,
    Points,
    Widths,
    PrimvarWidths,
    Colours,
    Opacity,
    WidthsIndices,
    ColourIndices,
    OpacityIndices,
    XformOpOrder,
    XformOp,
}

fn wanted(attribute: &str, curves: bool) -> Option<Wanted> {
    let w = match attribute {
        "xformOpOrder" => Wanted::XformOpOrder,
        a if a.starts_with("xformOp:") => Wanted::XformOp,
        _ if !curves => return None,
        "type" => Wanted::CurveType,
        "basis" => Wanted::Basis,
        "wrap" => Wanted::Wrap,
        "curveVertexCounts" => Wanted::Counts,
        "points" => Wanted::Points,
        "widths" => Wanted::Widths,
        "primvars:widths" => Wanted::PrimvarWidths,
        "primvars:displayColor" => Wanted::Colours,
        "primvars:displayOpacity" => Wanted::Opacity,
        "widths:indices" | "primvars:widths:indices" => Wanted::WidthsIndices,
        "primvars:displayColor:indices" => Wanted::ColourIndices,
        "primvars:displayOpacity:indices" => Wanted::OpacityIndices,
        _ => return None,
    };
    Some(w)
}

struct Parser<'a> {
    lx: Lexer<'a>,
    name: &'a Path,
}

impl<'a> Parser<'a> {
    fn fail(&self, line: usize, message: impl Into<String>) -> EngineError {
        line_error(self.name, line, message)
    }

    fn unexpected(&self, t: Tok<'_>, expected: &str) -> EngineError {
        self.fail(t.line, format!("expected {expected}, found {}", t.describe()))
    }

    /// The next token, skipping line ends (inside brackets, where they do not matter).
    fn next_inside(&mut self) -> Result<Tok<'a>> {
        loop {
            let t = self.lx.next()?;
            if t.kind != Kind::Newline {
                return Ok(t);
            }
        }
    }

    fn peek_inside(&mut self) -> Result<Tok<'a>> {
        loop {
            let t = self.lx.peek()?;
            if t.kind != Kind::Newline {
                return Ok(t);
            }
            self.lx.next()?;
        }
    }

    fn expect_inside(&mut self, c: u8, context: &str) -> Result<Tok<'a>> {
        let t = self.next_inside()?;
        if t.is(c as char) {
            Ok(t)
        } else {
            Err(self.unexpected(t, &format!("`{}` {context}", c as char)))
        }
    }

    /// Skips to the bracket that closes `open` (already read), across lines.
    fn skip_balanced(&mut self, open: Tok<'a>) -> Result<()> {
        let mut stack = vec![open];
        while let Some(&top) = stack.last() {
            let t = self.lx.next()?;
            match t.kind {
                Kind::Punct(b'(' | b'[' | b'{') => stack.push(t),
                Kind::Punct(c @ (b')' | b']' | b'}')) => {
                    let expected = match top.text {
                        "(" => b')',
                        "[" => b']',
                        _ => b'}',
                    };
                    if c != expected {
                        return Err(self.fail(
                            t.line,
                            format!("`{}` does not close the `{}` opened on line {}", c as char, top.text, top.line),
                        ));
                    }
                    stack.pop();
                }
                Kind::Eof => {
                    return Err(self.fail(
                        top.line,
                        format!("the `{}` opened on this line is never closed (the file ends first)", top.text),
                    ))
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Skips one value: a bracketed group or a single token.
    fn skip_value(&mut self) -> Result<()> {
        let t = self.next_inside()?;
        match t.kind {
            Kind::Punct(b'(' | b'[' | b'{') => self.skip_balanced(t),
            Kind::Ident | Kind::Number | Kind::Str | Kind::Asset | Kind::PathRef => Ok(()),
            _ => Err(self.unexpected(t, "a value")),
        }
    }

    /// Skips the rest of a statement: to the end of its line (or `;`) outside brackets,
    /// stopping before a `}` or `)` that closes what holds it.
    fn skip_statement(&mut self) -> Result<()> {
        loop {
            let t = self.lx.peek()?;
            match t.kind {
                Kind::Eof | Kind::Punct(b'}' | b')') => return Ok(()),
                Kind::Newline | Kind::Punct(b';') => {
                    self.lx.next()?;
                    return Ok(());
                }
                Kind::Punct(b'(' | b'[' | b'{') => {
                    self.lx.next()?;
                    self.skip_balanced(t)?;
                }
                _ => {
                    self.lx.next()?;
                }
            }
        }
    }

    fn parse_layer(&mut self) -> Result<Vec<Prim>> {
        let mut prims = Vec::new();
        let mut first = true;
        loop {
            let t = self.lx.next()?;
            match t.kind {
                Kind::Newline | Kind::Punct(b';') => continue,
                Kind::Eof => return Ok(prims),
                Kind::Punct(b'(') if first => self.skip_balanced(t)?,
                Kind::Ident if matches!(t.text, "def" | "over" | "class") => prims.push(self.parse_prim(t, 0)?),
                _ => return Err(self.unexpected(t, "a prim (`def`, `over` or `class`)")),
            }
            first = false;
        }
    }

    fn parse_prim(&mut self, specifier: Tok<'a>, depth: usize) -> Result<Prim> {
        if depth >= MAX_PRIM_DEPTH {
            return Err(self.fail(specifier.line, format!("prims nest more than {MAX_PRIM_DEPTH} deep")));
        }
        let mut t = self.lx.next()?;
        let mut type_name = None;
        if t.kind == Kind::Ident {
            type_name = Some(t.text.to_string());
            t = self.lx.next()?;
        }
        if t.kind != Kind::Str {
            return Err(self.unexpected(t, &format!("the prim's name in quotes after `{}`", specifier.text)));
        }
        let mut prim = Prim {
            specifier: specifier.text.to_string(),
            type_name,
            name: t.unquoted(),
            line: specifier.line,
            active: true,
            props: Props::default(),
            children: Vec::new(),
        };
        let mut open = self.peek_inside()?;
        if open.is('(') {
            self.lx.next()?;
            prim.active = self.parse_prim_metadata()?;
            open = self.peek_inside()?;
        }
        if !open.is('{') {
            return Err(self.unexpected(open, &format!("`{{` to open prim `{}`", prim.name)));
        }
        self.lx.next()?;
        let curves = prim.type_name.as_deref() == Some("BasisCurves");
        loop {
            let t = self.lx.next()?;
            match t.kind {
                Kind::Newline | Kind::Punct(b';') => {}
                Kind::Punct(b'}') => return Ok(prim),
                Kind::Eof => {
                    return Err(self.fail(
                        open.line,
                        format!("prim `{}` opened on this line is never closed with `}}`", prim.name),
                    ))
                }
                Kind::Ident => match t.text {
                    "def" | "over" | "class" => {
                        let child = self.parse_prim(t, depth + 1)?;
                        prim.children.push(child);
                    }
                    "rel" | "reorder" | "variantSet" | "variantSets" | "prepend" | "append" | "add" | "delete" => {
                        self.skip_statement()?
                    }
                    _ => self.parse_property(t, &mut prim.props, curves)?,
                },
                _ => return Err(self.unexpected(t, &format!("a property or a prim inside prim `{}`", prim.name))),
            }
        }
    }

    /// Prim metadata after its `(`: returns `active`.
    fn parse_prim_metadata(&mut self) -> Result<bool> {
        let mut active = true;
        loop {
            let t = self.next_inside()?;
            match t.kind {
                Kind::Punct(b')') => return Ok(active),
                Kind::Punct(b';') | Kind::Str => {}
                Kind::Ident if t.text == "active" => {
                    self.expect_inside(b'=', "after `active`")?;
                    let v = self.next_inside()?;
                    active = match v.text {
                        "true" | "1" => true,
                        "false" | "0" => false,
                        _ => return Err(self.unexpected(v, "`true` or `false` for `active`")),
                    };
                }
                Kind::Eof => return Err(self.fail(t.line, "the file ends inside prim metadata `( … )`")),
                Kind::Punct(b'(' | b'[' | b'{') => self.skip_balanced(t)?,
                _ => self.skip_statement()?,
            }
        }
    }

    /// An attribute (or a declaration) starting with `first`, up to the end of its line.
    fn parse_property(&mut self, first: Tok<'a>, props: &mut Props, curves: bool) -> Result<()> {
        let mut t = first;
        while matches!(t.text, "custom" | "uniform" | "varying" | "config") {
            t = self.lx.next()?;
        }
        if t.kind != Kind::Ident {
            return Err(self.unexpected(t, "an attribute type"));
        }
        let type_name = t.text;
        let mut n = self.lx.next()?;
        if n.is('[') {
            let close = self.lx.next()?;
            if !close.is(']') {
                return Err(self.unexpected(close, &format!("`]` after `{type_name}[`")));
            }
            n = self.lx.next()?;
        }
        if n.kind != Kind::Ident {
            return Err(self.unexpected(n, &format!("an attribute name after the type `{type_name}`")));
        }
        let (attribute, suffix) = match n.text.rsplit_once('.') {
            Some((a, s @ ("connect" | "timeSamples" | "spline"))) => (a, Some(s)),
            _ => (n.text, None),
        };
        let want = wanted(attribute, curves);
        let line = n.line;
        let next = self.lx.peek()?;
        let mut value: Option<Value> = None;
        if next.is('=') {
            self.lx.next()?;
            match (want, suffix) {
                (Some(_), Some("timeSamples" | "spline")) => {
                    return Err(self.fail(
                        line,
                        format!("`{attribute}` is time-sampled: only default values (`{attribute} = …`) are read"),
                    ));
                }
                (Some(w), None) => {
                    if self.peek_inside()?.text == "None" {
                        self.lx.next()?;
                    } else {
                        value = Some(self.parse_value(w, attribute)?);
                    }
                }
                _ => self.skip_value()?,
            }
        } else if !matches!(next.kind, Kind::Newline | Kind::Eof | Kind::Punct(b'(' | b';' | b'}')) {
            return Err(self.unexpected(next, &format!("`=` or the end of the line after attribute `{attribute}`")));
        }
        let mut interpolation = None;
        if self.lx.peek()?.is('(') {
            self.lx.next()?;
            interpolation = self.parse_attribute_metadata(attribute, want.is_some())?;
        }
        let end = self.lx.peek()?;
        match end.kind {
            Kind::Newline | Kind::Punct(b';') => {
                self.lx.next()?;
            }
            Kind::Eof | Kind::Punct(b'}') => {}
            _ => return Err(self.unexpected(end, &format!("the end of the line after attribute `{attribute}`"))),
        }
        if let (Some(w), Some(v)) = (want, value) {
            store(props, w, attribute, v, line, interpolation);
        }
        Ok(())
    }

    /// Attribute metadata after its `(`: returns `interpolation`, refusing an
    /// `elementSize` other than 1 on attributes the reader uses.
    fn parse_attribute_metadata(&mut self, attribute: &str, used: bool) -> Result<Option<At<String>>> {
        let mut interpolation = None;
        loop {
            let t = self.next_inside()?;
            match t.kind {
                Kind::Punct(b')') => return Ok(interpolation),
                Kind::Punct(b';') | Kind::Str => {}
                Kind::Ident if t.text == "interpolation" => {
                    self.expect_inside(b'=', "after `interpolation`")?;
                    let v = self.next_inside()?;
                    if v.kind != Kind::Str {
                        return Err(self.unexpected(v, "a quoted interpolation such as \"vertex\""));
                    }
                    interpolation = Some(At { value: v.unquoted(), line: v.line });
                }
                Kind::Ident if t.text == "elementSize" && used => {
                    self.expect_inside(b'=', "after `elementSize`")?;
                    let v = self.next_inside()?;
                    if v.text != "1" {
                        return Err(self.fail(
                            v.line,
                            format!("`{attribute}` has elementSize {}: only one value per element is read", v.text),
                        ));
                    }
                }
                Kind::Eof => return Err(self.fail(t.line, "the file ends inside attribute metadata `( … )`")),
                Kind::Punct(b'(' | b'[' | b'{') => self.skip_balanced(t)?,
                _ => self.skip_statement()?,
            }
        }
    }

    fn parse_value(&mut self, want: Wanted, attribute: &str) -> Result<Value> {
        Ok(match want {
            Wanted::CurveType | Wanted::Basis | Wanted::Wrap => {
                let t = self.next_inside()?;
                if t.kind != Kind::Str {
                    return Err(self.unexpected(t, &format!("a quoted token for `{attribute}`")));
                }
                Value::Token(t.unquoted())
            }
            Wanted::Counts | Wanted::WidthsIndices | Wanted::ColourIndices | Wanted::OpacityIndices => {
                Value::Ints(self.array(|p| p.int())?)
            }
            Wanted::Points | Wanted::Colours => Value::Vec3s(self.array(|p| p.tuple::<3>())?),
            Wanted::Widths | Wanted::PrimvarWidths | Wanted::Opacity => {
                Value::Floats(self.array(|p| p.number().map(|(v, _)| v))?)
            }
            Wanted::XformOpOrder => Value::Tokens(self.array(|p| {
                let t = p.next_inside()?;
                if t.kind == Kind::Str {
                    Ok(t.unquoted())
                } else {
                    Err(p.unexpected(t, "a quoted op name in `xformOpOrder`"))
                }
            })?),
            Wanted::XformOp => {
                let kind = attribute.split(':').nth(1).unwrap_or("");
                let x = match kind {
                    "rotateX" | "rotateY" | "rotateZ" => XformValue::Scalar(self.number()?.0),
                    "orient" => XformValue::Quat(self.tuple::<4>()?),
                    "transform" => {
                        self.expect_inside(b'(', "to open the matrix of `xformOp:transform`")?;
                        let mut rows = [[0.0; 4]; 4];
                        for (i, row) in rows.iter_mut().enumerate() {
                            if i > 0 {
                                self.expect_inside(b',', "between the matrix's rows")?;
                            }
                            *row = self.tuple::<4>()?;
                        }
                        self.expect_inside(b')', "to close the matrix (four rows of four numbers)")?;
                        XformValue::Matrix(rows)
                    }
                    "scale" if !self.peek_inside()?.is('(') => XformValue::Scalar(self.number()?.0),
                    "translate" | "scale" => XformValue::Vec3(self.tuple::<3>()?),
                    k if three_axis(k).is_some() => XformValue::Vec3(self.tuple::<3>()?),
                    _ => {
                        self.skip_value()?;
                        XformValue::Unsupported
                    }
                };
                Value::Xform(x)
            }
        })
    }

    fn number(&mut self) -> Result<(f64, usize)> {
        let t = self.next_inside()?;
        let ok = matches!(t.kind, Kind::Number) || (t.kind == Kind::Ident && matches!(t.text, "inf" | "nan"));
        match t.text.parse::<f64>() {
            Ok(v) if ok => Ok((v, t.line)),
            _ => Err(self.unexpected(t, "a number")),
        }
    }

    fn int(&mut self) -> Result<i64> {
        let t = self.next_inside()?;
        match t.text.parse::<i64>() {
            Ok(v) if t.kind == Kind::Number => Ok(v),
            _ => Err(self.unexpected(t, "a whole number")),
        }
    }

    fn tuple<const N: usize>(&mut self) -> Result<[f64; N]> {
        let open = self.expect_inside(b'(', &format!("to open a tuple of {N} numbers"))?;
        let short = |p: &Self, t: Tok<'_>, expected: &str| {
            p.fail(
                t.line,
                format!(
                    "the tuple opened on line {} should hold {N} numbers: expected {expected}, found {}",
                    open.line,
                    t.describe()
                ),
            )
        };
        let mut v = [0.0; N];
        for (i, x) in v.iter_mut().enumerate() {
            if i > 0 {
                let t = self.next_inside()?;
                if !t.is(',') {
                    return Err(short(self, t, "`,`"));
                }
            }
            *x = self.number()?.0;
        }
        let close = self.next_inside()?;
        if !close.is(')') {
            return Err(short(self, close, "`)`"));
        }
        Ok(v)
    }

    fn array<T>(&mut self, mut element: impl FnMut(&mut Self) -> Result<T>) -> Result<Vec<T>> {
        let open = self.expect_inside(b'[', "to open an array")?;
        let mut values = Vec::new();
        if self.peek_inside()?.is(']') {
            self.lx.next()?;
            return Ok(values);
        }
        loop {
            values.push(element(self)?);
            let t = self.next_inside()?;
            if t.is(']') {
                return Ok(values);
            }
            if !t.is(',') {
                return Err(self.fail(
                    t.line,
                    format!("expected `,` or `]` in the array opened on line {}, found {}", open.line, t.describe()),
                ));
            }
            if self.peek_inside()?.is(']') {
                self.lx.next()?;
                return Ok(values);
            }
        }
    }
}

enum Value {
    Token(String),
    Tokens(Vec<String>),
    Ints(Vec<i64>),
    Floats(Vec<f64>),
    Vec3s(Vec<[f64; 3]>),
    Xform(XformValue),
}

fn store(
    props: &mut Props,
    want: Wanted,
    attribute: &str,
    value: Value,
    line: usize,
    interpolation: Option<At<String>>,
) {
    let at = |v| At { value: v, line };
    match (want, value) {
        (Wanted::CurveType, Value::Token(v)) => props.curve_type = Some(at(v)),
        (Wanted::Basis, Value::Token(v)) => props.basis = Some(at(v)),
        (Wanted::Wrap, Value::Token(v)) => props.wrap = Some(at(v)),
        (Wanted::Counts, Value::Ints(v)) => props.counts = Some(At { value: v, line }),
        (Wanted::WidthsIndices, Value::Ints(v)) => props.widths_indices = Some(At { value: v, line }),
        (Wanted::ColourIndices, Value::Ints(v)) => props.colour_indices = Some(At { value: v, line }),
        (Wanted::OpacityIndices, Value::Ints(v)) => props.opacity_indices = Some(At { value: v, line }),
        (Wanted::Points, Value::Vec3s(v)) => props.points = Some(At { value: v, line }),
        (Wanted::Colours, Value::Vec3s(values)) => props.colours = Some(Primvar { values, line, interpolation }),
        (Wanted::Widths, Value::Floats(values)) => props.widths = Some(Primvar { values, line, interpolation }),
        (Wanted::PrimvarWidths, Value::Floats(values)) => {
            props.primvar_widths = Some(Primvar { values, line, interpolation })
        }
        (Wanted::Opacity, Value::Floats(values)) => props.opacity = Some(Primvar { values, line, interpolation }),
        (Wanted::XformOpOrder, Value::Tokens(v)) => props.xform_order = Some(At { value: v, line }),
        (Wanted::XformOp, Value::Xform(x)) => props.xform_ops.push((attribute.to_string(), At { value: x, line })),
        _ => {}
    }
}

// ---------------------------------------------------------------------------------------
// Reading: from prims to strands.

/// Reads the `BasisCurves` prims of a `.usda` file into one curve set (see the module
/// documentation for exactly what is read and what is refused). Points without widths get
/// `default_radius`. A file with no `BasisCurves` prim is an error. `name` is only used in
/// messages.
pub fn read_usda_from(bytes: &[u8], name: &Path, default_radius: f32) -> Result<CurveSet> {
    if bytes.starts_with(b"PXR-USDC") {
        return Err(file_error(
            name,
            "this is binary USD (usdc), not the text form: convert it with `usdcat -o hair.usda FILE`",
        ));
    }
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
        line_error(name, line, "the file is not UTF-8 text")
    })?;
    if !text.starts_with("#usda") {
        return Err(line_error(name, 1, "not a USD text file: its first line must be `#usda 1.0`"));
    }
    let mut parser = Parser { lx: Lexer::new(text, name), name };
    let prims = parser.parse_layer()?;
    let mut reader = Reader { name, default_radius, built: StrandBuilder::default(), found: 0 };
    for prim in &prims {
        reader.walk(prim, DMat4::IDENTITY)?;
    }
    if reader.found == 0 {
        return Err(file_error(name, "the file defines no BasisCurves prim (`def BasisCurves \"name\" { … }`)"));
    }
    Ok(reader.built.finish())
}

struct Reader<'a> {
    name: &'a Path,
    default_radius: f32,
    built: StrandBuilder,
    found: usize,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Interp {
    Constant,
    Uniform,
    Varying,
    Vertex,
}

impl Interp {
    fn name(self) -> &'static str {
        match self {
            Interp::Constant => "constant",
            Interp::Uniform => "uniform",
            Interp::Varying => "varying",
            Interp::Vertex => "vertex",
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Basis {
    Linear,
    Bezier,
    BSpline,
    CatmullRom,
}

/// A primvar resolved to one value per element of its interpolation.
struct Resolved<T> {
    interp: Interp,
    values: Vec<T>,
}

impl Reader<'_> {
    fn fail(&self, line: usize, message: impl Into<String>) -> EngineError {
        line_error(self.name, line, message)
    }

    fn walk(&mut self, prim: &Prim, parent: DMat4) -> Result<()> {
        if prim.specifier != "def" || !prim.active {
            return Ok(());
        }
        let (local, reset) = self.local_transform(prim)?;
        let world = if reset { local } else { parent * local };
        if prim.type_name.as_deref() == Some("BasisCurves") {
            self.found += 1;
            self.add_curves(prim, world)?;
        }
        for child in &prim.children {
            self.walk(child, world)?;
        }
        Ok(())
    }

    /// The prim's own transform from its `xformOpOrder`, and whether it resets the stack.
    fn local_transform(&self, prim: &Prim) -> Result<(DMat4, bool)> {
        let Some(order) = &prim.props.xform_order else {
            return Ok((DMat4::IDENTITY, false));
        };
        let mut m = DMat4::IDENTITY;
        let mut reset = false;
        for (i, entry) in order.value.iter().enumerate() {
            if entry == "!resetXformStack!" {
                if i != 0 {
                    return Err(self.fail(order.line, "`!resetXformStack!` must come first in `xformOpOrder`"));
                }
                reset = true;
                continue;
            }
            let (invert, op) = match entry.strip_prefix("!invert!") {
                Some(op) => (true, op),
                None => (false, entry.as_str()),
            };
            let Some((_, value)) = prim.props.xform_ops.iter().rev().find(|(n, _)| n == op) else {
                return Err(self.fail(
                    order.line,
                    format!("`xformOpOrder` names `{op}`, which prim `{}` does not define", prim.name),
                ));
            };
            let mut om = self.op_matrix(op, value)?;
            if invert {
                if om.determinant() == 0.0 {
                    return Err(self.fail(value.line, format!("`{op}` cannot be inverted: it is singular")));
                }
                om = om.inverse();
            }
            m *= om;
        }
        Ok((m, reset))
    }

    fn op_matrix(&self, op: &str, value: &At<XformValue>) -> Result<DMat4> {
        let kind = op.split(':').nth(1).unwrap_or("");
        let shape = |what: &str| Err(self.fail(value.line, format!("`{op}` needs {what}")));
        let v = &value.value;
        let m = match kind {
            "translate" => match v {
                XformValue::Vec3(v) => DMat4::from_translation(DVec3::from_array(*v)),
                _ => return shape("three numbers `(x, y, z)`"),
            },
            "scale" => match v {
                XformValue::Vec3(v) => DMat4::from_scale(DVec3::from_array(*v)),
                XformValue::Scalar(s) => DMat4::from_scale(DVec3::splat(*s)),
                _ => return shape("three numbers `(x, y, z)`"),
            },
            "rotateX" | "rotateY" | "rotateZ" => match v {
                XformValue::Scalar(d) => match kind {
                    "rotateX" => DMat4::from_rotation_x(d.to_radians()),
                    "rotateY" => DMat4::from_rotation_y(d.to_radians()),
                    _ => DMat4::from_rotation_z(d.to_radians()),
                },
                _ => return shape("one angle in degrees"),
            },
            "orient" => match v {
                XformValue::Quat([w, x, y, z]) => {
                    let q = DQuat::from_xyzw(*x, *y, *z, *w);
                    if !q.is_finite() || q.length() == 0.0 {
                        return Err(self.fail(value.line, format!("`{op}` is not a rotation: its quaternion is zero")));
                    }
                    DMat4::from_quat(q.normalize())
                }
                _ => return shape("a quaternion `(w, x, y, z)`"),
            },
            "transform" => match v {
                // USD writes matrices for row vectors: its rows are glam's columns.
                XformValue::Matrix(rows) => DMat4::from_cols_array_2d(rows),
                _ => return shape("a matrix of four rows of four numbers"),
            },
            k if three_axis(k).is_some() => match v {
                XformValue::Vec3(angles) => {
                    // rotateXYZ turns about X first, then Y, then Z; the angles are for x, y, z.
                    let mut m = DMat4::IDENTITY;
                    for axis in three_axis(k).unwrap_or_default() {
                        let a = angles[axis].to_radians();
                        let r = [DMat4::from_rotation_x(a), DMat4::from_rotation_y(a), DMat4::from_rotation_z(a)];
                        m = r[axis] * m;
                    }
                    m
                }
                _ => return shape("three angles in degrees `(x, y, z)`"),
            },
            _ => {
                return Err(self.fail(
                    value.line,
                    format!(
                        "`{op}` is not a transform op grsh reads (translate, scale, rotateX/Y/Z, rotateXYZ and \
                         the other axis orders, orient, transform)"
                    ),
                ))
            }
        };
        if !m.is_finite() {
            return Err(self.fail(value.line, format!("`{op}` is not finite")));
        }
        Ok(m)
    }

    fn add_curves(&mut self, prim: &Prim, world: DMat4) -> Result<()> {
        let p = &prim.props;
        let token = |a: &Option<At<String>>, fallback: &str| -> (String, usize) {
            a.as_ref().map_or((fallback.to_string(), prim.line), |a| (a.value.clone(), a.line))
        };
        let (curve_type, type_line) = token(&p.curve_type, "cubic");
        let (basis_name, basis_line) = token(&p.basis, "bezier");
        let (wrap, wrap_line) = token(&p.wrap, "nonperiodic");
        let basis = match curve_type.as_str() {
            "linear" => Basis::Linear,
            "cubic" => match basis_name.as_str() {
                "bezier" => Basis::Bezier,
                "bspline" => Basis::BSpline,
                "catmullRom" => Basis::CatmullRom,
                other => {
                    return Err(self.fail(
                        basis_line,
                        format!(
                            "the curve basis `{other}` is not read: only \"bezier\", \"bspline\" and \"catmullRom\""
                        ),
                    ))
                }
            },
            other => {
                return Err(
                    self.fail(type_line, format!("the curve type `{other}` is neither \"linear\" nor \"cubic\""))
                )
            }
        };
        let pinned = match wrap.as_str() {
            "nonperiodic" => false,
            "pinned" => true,
            "periodic" => {
                return Err(self.fail(
                    wrap_line,
                    format!("periodic curves are not read (prim `{}`): only \"nonperiodic\" and \"pinned\"", prim.name),
                ))
            }
            other => return Err(self.fail(wrap_line, format!("the wrap `{other}` is not one USD defines"))),
        };
        let phantoms = pinned && matches!(basis, Basis::BSpline | Basis::CatmullRom);
        let (counts, points) = match (&p.counts, &p.points) {
            (None, None) => return Ok(()),
            (Some(c), Some(pts)) => (c, pts),
            (None, Some(pts)) => {
                return Err(self.fail(pts.line, format!("prim `{}` has points but no `curveVertexCounts`", prim.name)))
            }
            (Some(c), None) => {
                return Err(self.fail(c.line, format!("prim `{}` has `curveVertexCounts` but no points", prim.name)))
            }
        };
        // Curve sizes: vertices and spans.
        let minimum = match basis {
            Basis::Linear => 2,
            _ if phantoms => 2,
            _ => 4,
        };
        let mut spans = Vec::with_capacity(counts.value.len());
        let mut total: u64 = 0;
        for (c, &n) in counts.value.iter().enumerate() {
            if n < minimum || (basis == Basis::Bezier && (n - 4) % 3 != 0) {
                let need = if basis == Basis::Bezier { "4 + 3k".to_string() } else { format!("at least {minimum}") };
                return Err(self.fail(
                    counts.line,
                    format!("curve {c} has {n} vertices; {} curves need {need}", basis_label(basis, pinned)),
                ));
            }
            total = total.saturating_add(n as u64);
            let n = n as usize;
            spans.push(match basis {
                Basis::Linear => n - 1,
                Basis::Bezier => (n - 1) / 3,
                _ if phantoms => n - 1,
                _ => n - 3,
            });
        }
        if total != points.value.len() as u64 {
            return Err(self.fail(
                counts.line,
                format!(
                    "`curveVertexCounts` add up to {total} vertices, but `points` (line {}) has {}",
                    points.line,
                    points.value.len()
                ),
            ));
        }
        let curve_count = counts.value.len();
        let vertex_count = points.value.len();
        let varying_count: usize = spans.iter().map(|s| s + 1).sum();
        let sizes = Sizes { curves: curve_count, vertices: vertex_count, varying: varying_count };
        let widths_source = p.primvar_widths.as_ref().or(p.widths.as_ref());
        let widths = widths_source
            .map(|w| self.resolve(w, p.widths_indices.as_ref(), sizes, Interp::Vertex, "widths"))
            .transpose()?;
        let colours = p
            .colours
            .as_ref()
            .map(|c| self.resolve(c, p.colour_indices.as_ref(), sizes, Interp::Constant, "primvars:displayColor"))
            .transpose()?;
        let opacity = p
            .opacity
            .as_ref()
            .map(|o| self.resolve(o, p.opacity_indices.as_ref(), sizes, Interp::Constant, "primvars:displayOpacity"))
            .transpose()?;
        if let (Some(w), Some(src)) = (&widths, widths_source) {
            // Values are kept in single precision: 1e39 is finite as read and infinite as kept.
            if let Some(bad) = w.values.iter().find(|v| !((**v as f32).is_finite() && **v >= 0.0)) {
                return Err(self.fail(
                    src.line,
                    format!("the width {bad} is not a non-negative number that single precision holds"),
                ));
            }
        }
        if let (Some(c), Some(src)) = (&colours, &p.colours) {
            if c.values.iter().flatten().any(|v| !(*v as f32).is_finite()) {
                return Err(
                    self.fail(src.line, "a colour in `primvars:displayColor` is not finite (in single precision)")
                );
            }
        }
        if let (Some(o), Some(src)) = (&opacity, &p.opacity) {
            if o.values.iter().any(|v| !(*v as f32).is_finite()) {
                return Err(
                    self.fail(src.line, "a value of `primvars:displayOpacity` is not finite (in single precision)")
                );
            }
        }
        let scale = DMat3::from_mat4(world).determinant().abs().cbrt();
        let mut first_vertex = 0usize;
        let mut first_varying = 0usize;
        let mut out_points: Vec<(Vec3, f32)> = Vec::new();
        let mut out_colours: Vec<[f32; 3]> = Vec::new();
        for (c, &n) in counts.value.iter().enumerate() {
            let n = n as usize;
            let span_count = spans[c];
            let vertices = first_vertex..first_vertex + n;
            // Control values for this curve, with phantom ends where pinned.
            let controls = |values: &[[f64; 3]]| extend(&values[vertices.clone()], phantoms);
            let cps = controls(&points.value);
            let width_cps = widths.as_ref().filter(|w| w.interp == Interp::Vertex).map(|w| {
                let v: Vec<[f64; 3]> = w.values[vertices.clone()].iter().map(|&x| [x, 0.0, 0.0]).collect();
                extend(&v, phantoms)
            });
            let colour_cps = colours.as_ref().filter(|w| w.interp == Interp::Vertex).map(|w| controls(&w.values));
            let opacity_cps = opacity.as_ref().filter(|w| w.interp == Interp::Vertex).map(|w| {
                let v: Vec<[f64; 3]> = w.values[vertices.clone()].iter().map(|&x| [x, 0.0, 0.0]).collect();
                extend(&v, phantoms)
            });
            out_points.clear();
            out_colours.clear();
            let mut opacity_sum = 0.0f64;
            let samples = if basis == Basis::Linear { 1 } else { SAMPLES_PER_CUBIC_SPAN };
            for span in 0..span_count {
                let last = span + 1 == span_count;
                for k in 0..samples + usize::from(last) {
                    let t = k as f64 / samples as f64;
                    let (base, weights, used) = span_weights(basis, span, t);
                    let eval = |cps: &[[f64; 3]]| -> [f64; 3] {
                        let mut v = [0.0; 3];
                        for (i, w) in weights[..used].iter().enumerate() {
                            for (a, x) in v.iter_mut().zip(cps[base + i]) {
                                *a += w * x;
                            }
                        }
                        v
                    };
                    let varying = |values: &[f64]| -> f64 {
                        let (a, b) = (values[first_varying + span], values[first_varying + span + 1]);
                        a + (b - a) * t
                    };
                    let varying3 = |values: &[[f64; 3]]| -> [f64; 3] {
                        let (a, b) = (values[first_varying + span], values[first_varying + span + 1]);
                        [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
                    };
                    let position = DVec3::from_array(eval(&cps));
                    let width = widths.as_ref().map(|w| match w.interp {
                        Interp::Constant => w.values[0],
                        Interp::Uniform => w.values[c],
                        Interp::Varying => varying(&w.values),
                        Interp::Vertex => eval(width_cps.as_deref().unwrap_or(&[]))[0].max(0.0),
                    });
                    if let Some(cv) = &colours {
                        let rgb = match cv.interp {
                            Interp::Constant | Interp::Uniform => None,
                            Interp::Varying => Some(varying3(&cv.values)),
                            Interp::Vertex => Some(eval(colour_cps.as_deref().unwrap_or(&[]))),
                        };
                        if let Some(rgb) = rgb {
                            out_colours.push(rgb.map(|x| x as f32));
                        }
                    }
                    if let Some(o) = &opacity {
                        opacity_sum += match o.interp {
                            Interp::Constant => o.values[0],
                            Interp::Uniform => o.values[c],
                            Interp::Varying => varying(&o.values),
                            Interp::Vertex => eval(opacity_cps.as_deref().unwrap_or(&[]))[0],
                        };
                    }
                    let w = world.transform_point3(position).as_vec3();
                    if !w.is_finite() {
                        return Err(self.fail(
                            points.line,
                            format!("curve {c} of prim `{}` has a point that is not finite: {w:?}", prim.name),
                        ));
                    }
                    let radius = width.map_or(self.default_radius, |w| (w * 0.5 * scale) as f32);
                    if !radius.is_finite() {
                        return Err(self.fail(points.line, format!("curve {c} has a radius that is not finite")));
                    }
                    out_points.push((w, radius));
                }
            }
            let rgb = match &colours {
                Some(cv) if cv.interp == Interp::Constant => cv.values[0].map(|x| x as f32),
                Some(cv) if cv.interp == Interp::Uniform => cv.values[c].map(|x| x as f32),
                _ => [1.0; 3],
            };
            let alpha = match &opacity {
                Some(o) if o.interp == Interp::Constant => o.values[0].clamp(0.0, 1.0) as f32,
                Some(o) if o.interp == Interp::Uniform => o.values[c].clamp(0.0, 1.0) as f32,
                Some(_) => (opacity_sum / out_points.len() as f64).clamp(0.0, 1.0) as f32,
                None => 1.0,
            };
            let per_point = (!out_colours.is_empty()).then_some(&out_colours[..]);
            self.built
                .push_strand(out_points.drain(..), [rgb[0], rgb[1], rgb[2], alpha], per_point)
                .map_err(|m| self.fail(points.line, m))?;
            first_vertex += n;
            first_varying += span_count + 1;
        }
        Ok(())
    }

    /// A primvar's values, indices applied, checked against its interpolation's count.
    fn resolve<T: Copy>(
        &self,
        primvar: &Primvar<T>,
        indices: Option<&At<Vec<i64>>>,
        sizes: Sizes,
        fallback: Interp,
        attribute: &str,
    ) -> Result<Resolved<T>> {
        let values = match indices {
            None => primvar.values.clone(),
            Some(ix) => {
                let mut v = Vec::with_capacity(ix.value.len().min(sizes.vertices.max(sizes.varying) + 1));
                for &i in &ix.value {
                    let value = usize::try_from(i).ok().and_then(|i| primvar.values.get(i)).ok_or_else(|| {
                        self.fail(
                            ix.line,
                            format!(
                                "`{attribute}:indices` has index {i}, but `{attribute}` has {} values",
                                primvar.values.len()
                            ),
                        )
                    })?;
                    v.push(*value);
                }
                v
            }
        };
        let expected = |i: Interp| match i {
            Interp::Constant => 1,
            Interp::Uniform => sizes.curves,
            Interp::Varying => sizes.varying,
            Interp::Vertex => sizes.vertices,
        };
        let interp = match &primvar.interpolation {
            Some(i) => {
                let interp = match i.value.as_str() {
                    "constant" => Interp::Constant,
                    "uniform" => Interp::Uniform,
                    "varying" | "faceVarying" => Interp::Varying,
                    "vertex" => Interp::Vertex,
                    other => {
                        return Err(self.fail(
                            i.line,
                            format!("the interpolation `{other}` of `{attribute}` is not one curves have"),
                        ))
                    }
                };
                if values.len() != expected(interp) {
                    return Err(self.fail(
                        primvar.line,
                        format!(
                            "`{attribute}` has {} values, but {} interpolation needs {}",
                            values.len(),
                            interp.name(),
                            expected(interp)
                        ),
                    ));
                }
                interp
            }
            None => {
                let order = [fallback, Interp::Constant, Interp::Vertex, Interp::Uniform, Interp::Varying];
                match order.into_iter().find(|&i| values.len() == expected(i)) {
                    Some(i) => i,
                    None => {
                        return Err(self.fail(
                            primvar.line,
                            format!(
                                "`{attribute}` has {} values, which fits no interpolation: 1 (constant), {} \
                                 (uniform, one per curve), {} (vertex) or {} (varying)",
                                values.len(),
                                sizes.curves,
                                sizes.vertices,
                                sizes.varying
                            ),
                        ))
                    }
                }
            }
        };
        Ok(Resolved { interp, values })
    }
}

/// For `rotateXYZ` and the other orders: the axes (0 x, 1 y, 2 z) in the order applied.
fn three_axis(kind: &str) -> Option<[usize; 3]> {
    let axes = kind.strip_prefix("rotate")?.as_bytes();
    let mut order = [0usize; 3];
    if axes.len() != 3 {
        return None;
    }
    for (o, a) in order.iter_mut().zip(axes) {
        *o = match a {
            b'X' => 0,
            b'Y' => 1,
            b'Z' => 2,
            _ => return None,
        };
    }
    let mut sorted = order;
    sorted.sort_unstable();
    (sorted == [0, 1, 2]).then_some(order)
}

#[derive(Clone, Copy)]
struct Sizes {
    curves: usize,
    vertices: usize,
    varying: usize,
}

fn basis_label(basis: Basis, pinned: bool) -> String {
    let b = match basis {
        Basis::Linear => "linear",
        Basis::Bezier => "cubic bezier",
        Basis::BSpline => "cubic bspline",
        Basis::CatmullRom => "cubic catmullRom",
    };
    format!("{b}{}", if pinned { " pinned" } else { "" })
}

/// A curve's control values, with the phantom end values `2v₀ − v₁` and `2vₙ − vₙ₋₁` when
/// `phantoms` is set.
fn extend(values: &[[f64; 3]], phantoms: bool) -> Vec<[f64; 3]> {
    if !phantoms || values.len() < 2 {
        return values.to_vec();
    }
    let n = values.len();
    let reflect = |a: [f64; 3], b: [f64; 3]| [0, 1, 2].map(|i| 2.0 * a[i] - b[i]);
    let mut v = Vec::with_capacity(n + 2);
    v.push(reflect(values[0], values[1]));
    v.extend_from_slice(values);
    v.push(reflect(values[n - 1], values[n - 2]));
    v
}

/// Span `span` at `t`: the index of its first control value, the weights of its control
/// values, and how many there are (2 for linear curves, else 4).
fn span_weights(basis: Basis, span: usize, t: f64) -> (usize, [f64; 4], usize) {
    let (t2, t3) = (t * t, t * t * t);
    let s = 1.0 - t;
    match basis {
        Basis::Linear => (span, [s, t, 0.0, 0.0], 2),
        Basis::Bezier => (3 * span, [s * s * s, 3.0 * t * s * s, 3.0 * t2 * s, t3], 4),
        Basis::BSpline => (
            span,
            [
                s * s * s / 6.0,
                (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
                (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
                t3 / 6.0,
            ],
            4,
        ),
        Basis::CatmullRom => (
            span,
            [
                0.5 * (-t3 + 2.0 * t2 - t),
                0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
                0.5 * (-3.0 * t3 + 4.0 * t2 + t),
                0.5 * (t3 - t2),
            ],
            4,
        ),
    }
}
