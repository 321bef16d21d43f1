//! PLY files of the Gaussian map and of point clouds (SPEC, File formats), read and written
//! through the maintained `ply-rs-bw` crate (a fork of ply-rs): no hand-written PLY parsing.
//!
//! **Gaussian map** ([`write_gaussians_ply`], [`read_gaussians_ply`]): the INRIA 3DGS layout,
//! one `vertex` element per Gaussian whose properties are, all `float` and in this order,
//!
//! ```text
//! x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 .. f_rest_{3(K-1)-1}
//! opacity scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3 motion_prob
//! ```
//!
//! - `x y z`: the mean; `nx ny nz`: zeros (3DGS writes them; readers ignore them);
//! - `f_dc_c`: SH coefficient 0 (DC) of colour channel c; `f_rest_j`: coefficient k ≥ 1 of
//!   channel c at `j = c·(K − 1) + (k − 1)` (channel-major, INRIA's order), K = (degree + 1)²,
//!   so 0, 9, 24 or 45 `f_rest` properties for SH degree 0, 1, 2, 3;
//! - `opacity`: the opacity *logit*; `scale_i`: *log*-scales; `rot_0..3`: the quaternion
//!   (w, x, y, z) as stored (not renormalised);
//! - `motion_prob`: M in [0, 1], this project's addition (viewers ignore unknown properties).
//!   Always written: zeros when [`Gaussians::motion_prob`] is empty.
//!
//! Written binary little endian (what 3DGS writes) or, with [`write_gaussians_ply_as`], ascii
//! or binary big endian. Read from any of the three encodings with `float` or `double`
//! properties in any order; other properties and other elements are ignored, `nx ny nz` and
//! `motion_prob` are optional (M = 0 when absent). float32 values round-trip bit for bit in
//! every encoding. An empty map is written as SH degree 0.
//!
//! **Point clouds** ([`write_points_ply`], [`read_points_ply`]): a `vertex` element with
//! `float x y z` (`static_cloud.ply`); reading accepts `float` or `double` coordinates (kept
//! as float32) and skips every other property and element.
//!
//! Every failure is a [`CoreError`] naming the file: [`CoreError::Io`] when the file cannot be
//! opened, read or written; [`CoreError::FileFormat`] for malformed content (not a PLY file,
//! no `vertex` element, a missing or non-float property, an `f_rest` count that is no SH
//! degree, truncated data, a NaN or infinite value, M outside [0, 1]), naming the property and
//! vertex. The writers check their input first (lengths, finiteness, M in [0, 1]: what the
//! reader would refuse), so bad input starts no file.

use std::cell::Cell;
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, ErrorKind, Write};
use std::path::Path;

use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Header, PropertyAccess, PropertyAccessResult, PropertyDef,
    PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;

use crate::error::{CoreError, CoreResult};
use crate::raster::{sh_coeff_count, Gaussians};

/// Payload encoding of a PLY file that this module writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    /// Human-readable text, one vertex per line (shortest round-tripping decimal per value).
    Ascii,
    /// `binary_little_endian`: what INRIA 3DGS and most viewers write.
    #[default]
    BinaryLittleEndian,
    /// `binary_big_endian`.
    BinaryBigEndian,
}

impl From<PlyEncoding> for Encoding {
    fn from(e: PlyEncoding) -> Self {
        match e {
            PlyEncoding::Ascii => Encoding::Ascii,
            PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
            PlyEncoding::BinaryBigEndian => Encoding::BinaryBigEndian,
        }
    }
}

/// Properties of the Gaussian map in file order, for K SH coefficients per channel.
fn gaussian_property_names(k: usize) -> Vec<String> {
    let head = [
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ];
    let tail = [
        "opacity",
        "scale_0",
        "scale_1",
        "scale_2",
        "rot_0",
        "rot_1",
        "rot_2",
        "rot_3",
        "motion_prob",
    ];
    let rest = 3 * k.saturating_sub(1);
    let mut names: Vec<String> = head.iter().map(|s| s.to_string()).collect();
    names.extend((0..rest).map(|j| format!("f_rest_{j}")));
    names.extend(tail.iter().map(|s| s.to_string()));
    names
}

// ---------------------------------------------------------------------------------------------
// Errors

fn path_text(path: &Path) -> String {
    path.display().to_string()
}

fn format_error(path: &Path, reason: impl Into<String>) -> CoreError {
    CoreError::FileFormat {
        path: path_text(path),
        reason: reason.into(),
    }
}

fn io_error(path: &Path, action: &str, err: &std::io::Error) -> CoreError {
    let reason = if err.kind() == ErrorKind::NotFound {
        "file not found".to_string()
    } else {
        format!("cannot {action}: {err}")
    };
    CoreError::Io {
        path: path_text(path),
        kind: err.kind(),
        reason,
    }
}

/// The crate's multi-line messages ("...\n\tString: ...\n\tError: ...") on one line.
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Whether a parser error is about the content (as opposed to the operating system failing).
fn is_content_error(kind: ErrorKind) -> bool {
    matches!(
        kind,
        ErrorKind::InvalidInput | ErrorKind::InvalidData | ErrorKind::UnexpectedEof
    )
}

fn header_error(path: &Path, err: &ParseError) -> CoreError {
    let msg = one_line(&err.to_string());
    if !is_content_error(err.kind()) {
        return CoreError::Io {
            path: path_text(path),
            kind: err.kind(),
            reason: format!("cannot read: {msg}"),
        };
    }
    // A first line that is not "ply" (or not even text) is reported without a line number.
    if msg.contains("magic number") || err.line().is_none_or(|l| l <= 1) {
        format_error(path, format!("not a PLY file ({msg})"))
    } else {
        format_error(path, format!("malformed PLY header: {msg}"))
    }
}

fn payload_error(path: &Path, element: &str, err: &ParseError) -> CoreError {
    let msg = one_line(&err.to_string());
    match err.kind() {
        ErrorKind::UnexpectedEof => format_error(
            path,
            format!("truncated: the data ends before the header's '{element}' count ({msg})"),
        ),
        kind if is_content_error(kind) => {
            format_error(path, format!("malformed '{element}' data: {msg}"))
        }
        kind => CoreError::Io {
            path: path_text(path),
            kind,
            reason: format!("cannot read: {msg}"),
        },
    }
}

// ---------------------------------------------------------------------------------------------
// Writing

/// One vertex handed to the crate's writer: values in header order, found by name.
///
/// The writer asks for the properties in header order, so `cursor` (the slot after the last
/// one asked for) finds each name with one comparison; any other order falls back to `index`.
struct OutRow<'a> {
    values: Vec<f32>,
    names: &'a [String],
    index: Option<&'a HashMap<String, usize>>,
    cursor: Cell<usize>,
}

impl PropertyAccess for OutRow<'_> {
    fn new() -> Self {
        OutRow {
            values: Vec::new(),
            names: &[],
            index: None,
            cursor: Cell::new(0),
        }
    }

    fn get_float(&self, name: &str) -> Option<f32> {
        let next = self.cursor.get();
        let slot = if self.names.get(next).is_some_and(|n| n == name) {
            next
        } else {
            *self.index?.get(name)?
        };
        self.cursor.set(slot + 1);
        self.values.get(slot).copied()
    }
}

/// Writes `count` vertices of float properties `names`; `fill(i, row)` sets vertex `i`.
fn write_vertex_table(
    path: &Path,
    encoding: PlyEncoding,
    names: &[String],
    count: usize,
    mut fill: impl FnMut(usize, &mut [f32]),
) -> CoreResult<()> {
    let mut header = Header::new();
    header.encoding = encoding.into();
    let mut vertex = ElementDef::new("vertex".to_string());
    vertex.count = count;
    for name in names {
        vertex.properties.add(PropertyDef::new(
            name.clone(),
            PropertyType::Scalar(ScalarType::Float),
        ));
    }
    header.elements.add(vertex.clone());
    let index: HashMap<String, usize> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.clone(), i))
        .collect();

    let file = File::create(path).map_err(|e| io_error(path, "create the file", &e))?;
    let mut out = BufWriter::new(file);
    let write_err = |e: std::io::Error| io_error(path, "write", &e);
    let writer = Writer::<OutRow<'_>>::new();
    writer.write_header(&mut out, &header).map_err(write_err)?;
    let mut row = OutRow {
        values: vec![0.0; names.len()],
        names,
        index: Some(&index),
        cursor: Cell::new(0),
    };
    for i in 0..count {
        fill(i, &mut row.values);
        row.cursor.set(0);
        match encoding {
            PlyEncoding::Ascii => writer.write_ascii_element(&mut out, &row, &vertex),
            PlyEncoding::BinaryLittleEndian => {
                writer.write_little_endian_element(&mut out, &row, &vertex)
            }
            PlyEncoding::BinaryBigEndian => {
                writer.write_big_endian_element(&mut out, &row, &vertex)
            }
        }
        .map_err(write_err)?;
    }
    out.flush().map_err(write_err)?;
    Ok(())
}

fn length_error(path: &Path, field: &str, n: usize, got: usize, extra: &str) -> CoreError {
    CoreError::Shape {
        what: format!("{}: gaussians.{field}", path.display()),
        expected: format!("{n} entries (one per mean){extra}"),
        got: got.to_string(),
    }
}

/// First Gaussian (or point) `i` whose values are not all finite.
fn check_finite<'v, I>(path: &Path, what: &str, rows: I) -> CoreResult<()>
where
    I: IntoIterator<Item = &'v [f32]>,
{
    match rows
        .into_iter()
        .position(|r| !r.iter().all(|v| v.is_finite()))
    {
        None => Ok(()),
        Some(index) => Err(CoreError::NonFinite {
            what: format!("{}: {what}", path.display()),
            index,
        }),
    }
}

/// Checks what the reader would refuse; returns K (SH coefficients per channel).
fn check_gaussians(path: &Path, g: &Gaussians) -> CoreResult<usize> {
    let n = g.len();
    for (field, len) in [
        ("log_scales", g.log_scales.len()),
        ("quats", g.quats.len()),
        ("opacity_logits", g.opacity_logits.len()),
    ] {
        if len != n {
            return Err(length_error(path, field, n, len, ""));
        }
    }
    if !g.motion_prob.is_empty() && g.motion_prob.len() != n {
        return Err(length_error(
            path,
            "motion_prob",
            n,
            g.motion_prob.len(),
            " or none",
        ));
    }
    let degree = g.sh_degree().map_err(|e| match e {
        CoreError::Shape {
            what,
            expected,
            got,
        } => CoreError::Shape {
            what: format!("{}: {what}", path.display()),
            expected,
            got,
        },
        other => other,
    })?;
    check_finite(path, "gaussians.means", g.means.iter().map(|v| &v[..]))?;
    check_finite(
        path,
        "gaussians.log_scales",
        g.log_scales.iter().map(|v| &v[..]),
    )?;
    check_finite(path, "gaussians.quats", g.quats.iter().map(|v| &v[..]))?;
    check_finite(path, "gaussians.opacity_logits", g.opacity_logits.chunks(1))?;
    let k = sh_coeff_count(degree);
    check_finite(
        path,
        "gaussians.sh",
        g.sh.as_flattened().chunks(3 * k.max(1)),
    )?;
    check_finite(path, "gaussians.motion_prob", g.motion_prob.chunks(1))?;
    if let Some((index, &m)) = g
        .motion_prob
        .iter()
        .enumerate()
        .find(|(_, m)| !(0.0..=1.0).contains(*m))
    {
        return Err(CoreError::OutOfRange {
            what: format!("{}: gaussians.motion_prob", path.display()),
            index,
            value: f64::from(m),
            expected: "must lie in [0, 1]".into(),
        });
    }
    Ok(k)
}

/// Writes `g` as a binary little-endian INRIA 3DGS PLY with `motion_prob` (module docs).
pub fn write_gaussians_ply(path: &Path, g: &Gaussians) -> CoreResult<()> {
    write_gaussians_ply_as(path, g, PlyEncoding::BinaryLittleEndian)
}

/// [`write_gaussians_ply`] in the payload encoding `encoding`.
pub fn write_gaussians_ply_as(path: &Path, g: &Gaussians, encoding: PlyEncoding) -> CoreResult<()> {
    let k = check_gaussians(path, g)?;
    let names = gaussian_property_names(k);
    let rest = k - 1;
    write_vertex_table(path, encoding, &names, g.len(), |i, row| {
        let sh = &g.sh[i * k..(i + 1) * k];
        row[0..3].copy_from_slice(&g.means[i]);
        row[3..6].fill(0.0);
        row[6..9].copy_from_slice(&sh[0]);
        for c in 0..3 {
            for kk in 1..k {
                row[9 + c * rest + (kk - 1)] = sh[kk][c];
            }
        }
        let t = 9 + 3 * rest;
        row[t] = g.opacity_logits[i];
        row[t + 1..t + 4].copy_from_slice(&g.log_scales[i]);
        row[t + 4..t + 8].copy_from_slice(&g.quats[i]);
        row[t + 8] = g.motion_prob.get(i).copied().unwrap_or(0.0);
    })
}

/// Writes `points` as a binary little-endian PLY with `float x y z`.
pub fn write_points_ply(path: &Path, points: &[[f32; 3]]) -> CoreResult<()> {
    write_points_ply_as(path, points, PlyEncoding::BinaryLittleEndian)
}

/// [`write_points_ply`] in the payload encoding `encoding`.
pub fn write_points_ply_as(
    path: &Path,
    points: &[[f32; 3]],
    encoding: PlyEncoding,
) -> CoreResult<()> {
    check_finite(path, "points", points.iter().map(|p| &p[..]))?;
    let names = ["x", "y", "z"].map(String::from);
    write_vertex_table(path, encoding, &names, points.len(), |i, row| {
        row.copy_from_slice(&points[i]);
    })
}

// ---------------------------------------------------------------------------------------------
// Reading

thread_local! {
    /// Scalar properties per vertex of the table being read (a capacity hint for [`InRow`]).
    static ROW_WIDTH: Cell<usize> = const { Cell::new(0) };
}

/// One vertex as the parser hands it over: every scalar property in header order, as f32
/// (lists are skipped, so a property's slot is its position among the scalar ones).
struct InRow(Vec<f32>);

impl InRow {
    fn push(&mut self, v: f32) -> PropertyAccessResult {
        self.0.push(v);
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for InRow {
    fn new() -> Self {
        InRow(Vec::with_capacity(ROW_WIDTH.with(Cell::get)))
    }
    fn set_char(&mut self, _: &str, v: i8) -> PropertyAccessResult {
        self.push(f32::from(v))
    }
    fn set_uchar(&mut self, _: &str, v: u8) -> PropertyAccessResult {
        self.push(f32::from(v))
    }
    fn set_short(&mut self, _: &str, v: i16) -> PropertyAccessResult {
        self.push(f32::from(v))
    }
    fn set_ushort(&mut self, _: &str, v: u16) -> PropertyAccessResult {
        self.push(f32::from(v))
    }
    fn set_int(&mut self, _: &str, v: i32) -> PropertyAccessResult {
        self.push(v as f32)
    }
    fn set_uint(&mut self, _: &str, v: u32) -> PropertyAccessResult {
        self.push(v as f32)
    }
    fn set_float(&mut self, _: &str, v: f32) -> PropertyAccessResult {
        self.push(v)
    }
    fn set_double(&mut self, _: &str, v: f64) -> PropertyAccessResult {
        // Out of float32 range becomes ±inf, which the finiteness check then reports.
        self.push(v as f32)
    }
}

/// An element read only to get past it (elements declared before `vertex`).
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

fn type_name(t: &ScalarType) -> &'static str {
    match t {
        ScalarType::Char => "char",
        ScalarType::UChar => "uchar",
        ScalarType::Short => "short",
        ScalarType::UShort => "ushort",
        ScalarType::Int => "int",
        ScalarType::UInt => "uint",
        ScalarType::Float => "float",
        ScalarType::Double => "double",
    }
}

/// The `vertex` element of an opened file: its header and the slot of each scalar property.
struct VertexTable<'p> {
    path: &'p Path,
    reader: Reader<BufReader<File>>,
    header: Header,
    vertex: ElementDef,
    /// Scalar property names by slot.
    names: Vec<String>,
}

impl<'p> VertexTable<'p> {
    fn open(path: &'p Path) -> CoreResult<Self> {
        let file = File::open(path).map_err(|e| io_error(path, "open the file", &e))?;
        let mut reader = Reader::new(BufReader::new(file));
        let header = Parser::<Skip>::new()
            .read_header(&mut reader)
            .map_err(|e| header_error(path, &e))?;
        let Some(vertex) = header.elements.get("vertex").cloned() else {
            let found: Vec<&str> = header.elements.keys().map(String::as_str).collect();
            let found = if found.is_empty() {
                "none".to_string()
            } else {
                found.join(", ")
            };
            return Err(format_error(
                path,
                format!("no 'vertex' element (elements in the file: {found})"),
            ));
        };
        let names = vertex
            .properties
            .iter()
            .filter(|(_, p)| matches!(p.data_type, PropertyType::Scalar(_)))
            .map(|(name, _)| name.clone())
            .collect();
        Ok(VertexTable {
            path,
            reader,
            header,
            vertex,
            names,
        })
    }

    /// Slot of float or double property `name`; `None` when the file has no such property.
    fn optional(&self, name: &str) -> CoreResult<Option<usize>> {
        let Some(def) = self.vertex.properties.get(name) else {
            return Ok(None);
        };
        match &def.data_type {
            PropertyType::Scalar(ScalarType::Float | ScalarType::Double) => {
                Ok(self.names.iter().position(|n| n == name))
            }
            PropertyType::Scalar(t) => Err(format_error(
                self.path,
                format!(
                    "vertex property '{name}' is {}, expected float or double",
                    type_name(t)
                ),
            )),
            PropertyType::List(_, t) => Err(format_error(
                self.path,
                format!(
                    "vertex property '{name}' is a list of {}, expected a float or double scalar",
                    type_name(t)
                ),
            )),
        }
    }

    /// Slot of the float or double property `name`, which must exist.
    fn require(&self, name: &str) -> CoreResult<usize> {
        self.optional(name)?
            .ok_or_else(|| format_error(self.path, format!("missing vertex property '{name}'")))
    }

    /// Reads every vertex (after skipping the elements declared before it).
    fn rows(mut self) -> CoreResult<Vec<Vec<f32>>> {
        for (name, def) in &self.header.elements {
            if name == "vertex" {
                break;
            }
            Parser::<Skip>::new()
                .read_payload_for_element(&mut self.reader, def, &self.header)
                .map_err(|e| payload_error(self.path, name, &e))?;
        }
        let width = self.names.len();
        ROW_WIDTH.with(|w| w.set(width));
        let rows = Parser::<InRow>::new()
            .read_payload_for_element(&mut self.reader, &self.vertex, &self.header)
            .map_err(|e| payload_error(self.path, "vertex", &e))?;
        ROW_WIDTH.with(|w| w.set(0));
        let rows: Vec<Vec<f32>> = rows.into_iter().map(|r| r.0).collect();
        if let Some(i) = rows.iter().position(|r| r.len() != width) {
            return Err(format_error(
                self.path,
                format!(
                    "vertex {i} has {} scalar values, the header declares {width}",
                    rows[i].len()
                ),
            ));
        }
        Ok(rows)
    }
}

/// Value at `slot` of vertex `i`, which must be finite.
fn finite(path: &Path, names: &[String], row: &[f32], slot: usize, i: usize) -> CoreResult<f32> {
    let v = row[slot];
    if v.is_finite() {
        Ok(v)
    } else {
        let name = names.get(slot).map(String::as_str).unwrap_or("?");
        Err(format_error(
            path,
            format!("vertex {i}: property '{name}' is {v}, not a finite float32"),
        ))
    }
}

/// Slots of `f_rest_0 .. f_rest_{m-1}` in index order, m in {0, 9, 24, 45}.
fn f_rest_slots(table: &VertexTable<'_>) -> CoreResult<Vec<usize>> {
    let path = table.path;
    let mut found: Vec<&str> = table
        .vertex
        .properties
        .keys()
        .map(String::as_str)
        .filter(|n| n.starts_with("f_rest_"))
        .collect();
    found.sort_unstable();
    let m = found.len();
    if ![0, 9, 24, 45].contains(&m) {
        return Err(format_error(
            path,
            format!(
                "{m} f_rest_* vertex properties: expected 0, 9, 24 or 45 (SH degree 0, 1, 2 or 3)"
            ),
        ));
    }
    (0..m)
        .map(|j| {
            let name = format!("f_rest_{j}");
            match table.optional(&name)? {
                Some(slot) => Ok(slot),
                None => Err(format_error(
                    path,
                    format!(
                        "f_rest_* vertex properties are not numbered 0..{}: '{name}' is missing \
                         (found {})",
                        m - 1,
                        found.join(" ")
                    ),
                )),
            }
        })
        .collect()
}

/// Reads a Gaussian map PLY (INRIA 3DGS layout, `motion_prob` optional; module docs).
pub fn read_gaussians_ply(path: &Path) -> CoreResult<Gaussians> {
    let table = VertexTable::open(path)?;
    let req3 = |names: [&str; 3]| -> CoreResult<[usize; 3]> {
        Ok([
            table.require(names[0])?,
            table.require(names[1])?,
            table.require(names[2])?,
        ])
    };
    let mean = req3(["x", "y", "z"])?;
    let dc = req3(["f_dc_0", "f_dc_1", "f_dc_2"])?;
    let rest = f_rest_slots(&table)?;
    let opacity = table.require("opacity")?;
    let scale = req3(["scale_0", "scale_1", "scale_2"])?;
    let rot = [
        table.require("rot_0")?,
        table.require("rot_1")?,
        table.require("rot_2")?,
        table.require("rot_3")?,
    ];
    let motion = table.optional("motion_prob")?;
    let names = table.names.clone();
    let rows = table.rows()?;

    let n = rows.len();
    let k = rest.len() / 3 + 1;
    let mut g = Gaussians {
        means: Vec::with_capacity(n),
        log_scales: Vec::with_capacity(n),
        quats: Vec::with_capacity(n),
        opacity_logits: Vec::with_capacity(n),
        sh: Vec::with_capacity(n * k),
        motion_prob: Vec::with_capacity(n),
    };
    for (i, row) in rows.iter().enumerate() {
        let get = |slot: usize| finite(path, &names, row, slot, i);
        let get3 =
            |s: [usize; 3]| -> CoreResult<[f32; 3]> { Ok([get(s[0])?, get(s[1])?, get(s[2])?]) };
        g.means.push(get3(mean)?);
        g.sh.push(get3(dc)?);
        for kk in 1..k {
            let at = |c: usize| rest[c * (k - 1) + (kk - 1)];
            g.sh.push([get(at(0))?, get(at(1))?, get(at(2))?]);
        }
        g.opacity_logits.push(get(opacity)?);
        g.log_scales.push(get3(scale)?);
        g.quats
            .push([get(rot[0])?, get(rot[1])?, get(rot[2])?, get(rot[3])?]);
        let m = match motion {
            Some(slot) => get(slot)?,
            None => 0.0,
        };
        if !(0.0..=1.0).contains(&m) {
            return Err(format_error(
                path,
                format!("vertex {i}: property 'motion_prob' is {m}, must lie in [0, 1]"),
            ));
        }
        g.motion_prob.push(m);
    }
    Ok(g)
}

/// Reads the `x y z` of every vertex of a PLY file (float or double; other properties and
/// elements are skipped).
pub fn read_points_ply(path: &Path) -> CoreResult<Vec<[f32; 3]>> {
    let table = VertexTable::open(path)?;
    let xyz = [
        table.require("x")?,
        table.require("y")?,
        table.require("z")?,
    ];
    let names = table.names.clone();
    let rows = table.rows()?;
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            Ok([
                finite(path, &names, row, xyz[0], i)?,
                finite(path, &names, row, xyz[1], i)?,
                finite(path, &names, row, xyz[2], i)?,
            ])
        })
        .collect()
}

#[cfg(test)]
mod tests;
