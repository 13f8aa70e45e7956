//! VTK XML files for ParaView: balls and the flow grid as `.vtu`, intact bonds and
//! broken-bond points as `.vtp`, and one `.pvd` collection per kind so that ParaView plays a
//! run as an animation.
//!
//! A small writer of our own: the four file kinds need only a few `DataArray`s, and it keeps
//! the build free of a VTK crate.
//!
//! **Encoding.** [`Encoding::Binary`] (the default) writes inline base64 `format="binary"`
//! arrays with a `UInt64` byte-count header: f64 values round-trip bit for bit, files are
//! about a third of the ASCII size for coordinates, and ParaView parses them much faster.
//! [`Encoding::Ascii`] is kept for eyeballing a file and for debugging; it prints f64 with
//! Rust's shortest round-trip formatting, so it is lossless too.
//!
//! Bonds and breaks can also be written as `.vtu` ([`PolyFormat::Vtu`]) with the same arrays
//! (VTK_LINE / VTK_VERTEX cells): `meshio` reads only unstructured grids, so the tests check
//! the arrays through that variant and the `.vtp` envelope separately.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;

use super::{
    mode_code, write_file, BallsFrame, BondsFrame, BreakPoint, GridFrame, OutputError, CORNERS,
};

/// How `DataArray` values are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Encoding {
    /// Plain text.
    Ascii,
    /// Inline base64 with a UInt64 byte-count header (VTK's `format="binary"`).
    #[default]
    Binary,
}

/// Envelope for bonds and broken-bond points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PolyFormat {
    /// `.vtp` PolyData (Verts / Lines): ParaView's Tube and Glyph filters apply directly.
    #[default]
    Vtp,
    /// `.vtu` UnstructuredGrid with VTK_VERTEX / VTK_LINE cells (readable by meshio).
    Vtu,
}

const VTK_VERTEX: u8 = 1;
const VTK_LINE: u8 = 3;
const VTK_HEXAHEDRON: u8 = 12;

/// Values of one `DataArray`.
enum Values {
    F64(Vec<f64>),
    I64(Vec<i64>),
    I32(Vec<i32>),
    U8(Vec<u8>),
}

impl Values {
    fn type_name(&self) -> &'static str {
        match self {
            Values::F64(_) => "Float64",
            Values::I64(_) => "Int64",
            Values::I32(_) => "Int32",
            Values::U8(_) => "UInt8",
        }
    }
    fn bytes(&self) -> Vec<u8> {
        match self {
            Values::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::I64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::I32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::U8(v) => v.clone(),
        }
    }
    fn ascii(&self, out: &mut String) {
        // Line breaks every few values keep ASCII files viewable in an editor.
        fn put<T: std::fmt::Display>(out: &mut String, v: &[T]) {
            for (n, x) in v.iter().enumerate() {
                let sep = if n % 9 == 8 { '\n' } else { ' ' };
                let _ = write!(out, "{x}{sep}");
            }
        }
        match self {
            Values::F64(v) => {
                // Non-finite values are written as VTK's readers expect ("nan", "inf").
                for (n, x) in v.iter().enumerate() {
                    let sep = if n % 9 == 8 { '\n' } else { ' ' };
                    if x.is_nan() {
                        let _ = write!(out, "nan{sep}");
                    } else if x.is_infinite() {
                        let _ = write!(out, "{}inf{sep}", if *x < 0.0 { "-" } else { "" });
                    } else {
                        let _ = write!(out, "{x:?}{sep}");
                    }
                }
            }
            Values::I64(v) => put(out, v),
            Values::I32(v) => put(out, v),
            Values::U8(v) => put(out, v),
        }
    }
}

struct Array {
    name: &'static str,
    ncomp: usize,
    values: Values,
}

fn f64s(name: &'static str, ncomp: usize, v: Vec<f64>) -> Array {
    Array {
        name,
        ncomp,
        values: Values::F64(v),
    }
}

fn write_array(out: &mut String, a: &Array, enc: Encoding) {
    let _ = writeln!(
        out,
        "<DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"{}\">",
        a.values.type_name(),
        a.name,
        a.ncomp,
        match enc {
            Encoding::Ascii => "ascii",
            Encoding::Binary => "binary",
        }
    );
    match enc {
        Encoding::Ascii => a.values.ascii(out),
        Encoding::Binary => {
            let data = a.values.bytes();
            let mut block = (data.len() as u64).to_le_bytes().to_vec();
            block.extend_from_slice(&data);
            out.push_str(&base64::engine::general_purpose::STANDARD.encode(block));
        }
    }
    out.push_str("\n</DataArray>\n");
}

fn write_arrays(out: &mut String, tag: &str, arrays: &[Array], enc: Encoding) {
    if arrays.is_empty() {
        return;
    }
    let _ = writeln!(out, "<{tag}>");
    for a in arrays {
        write_array(out, a, enc);
    }
    let _ = writeln!(out, "</{tag}>");
}

/// One piece of points with cells (unstructured) or verts/lines (poly data).
struct Piece {
    points: Vec<[f64; 3]>,
    /// Cell connectivity, offsets (end of each cell) and VTK cell type.
    conn: Vec<i64>,
    offsets: Vec<i64>,
    types: Vec<u8>,
    point_data: Vec<Array>,
    cell_data: Vec<Array>,
}

impl Piece {
    fn new(points: Vec<[f64; 3]>) -> Self {
        Self {
            points,
            conn: Vec::new(),
            offsets: Vec::new(),
            types: Vec::new(),
            point_data: Vec::new(),
            cell_data: Vec::new(),
        }
    }
    fn cell(&mut self, ty: u8, nodes: &[i64]) {
        self.conn.extend_from_slice(nodes);
        self.offsets.push(self.conn.len() as i64);
        self.types.push(ty);
    }

    fn points_xml(&self, out: &mut String, enc: Encoding) {
        let flat = self.points.iter().flatten().copied().collect();
        write_arrays(out, "Points", &[f64s("Points", 3, flat)], enc);
    }

    fn cells_xml(&self, tag: &str, with_types: bool, enc: Encoding) -> String {
        let mut out = String::new();
        let mut arrays = vec![
            Array {
                name: "connectivity",
                ncomp: 1,
                values: Values::I64(self.conn.clone()),
            },
            Array {
                name: "offsets",
                ncomp: 1,
                values: Values::I64(self.offsets.clone()),
            },
        ];
        if with_types {
            arrays.push(Array {
                name: "types",
                ncomp: 1,
                values: Values::U8(self.types.clone()),
            });
        }
        // An empty piece still gets its (empty) arrays: readers expect the elements.
        let _ = writeln!(out, "<{tag}>");
        for a in &arrays {
            write_array(&mut out, a, enc);
        }
        let _ = writeln!(out, "</{tag}>");
        out
    }

    fn header(kind: &str) -> String {
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"{kind}\" version=\"1.0\" \
             byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<{kind}>\n"
        )
    }

    fn to_vtu(&self, enc: Encoding) -> String {
        let mut out = Self::header("UnstructuredGrid");
        let _ = writeln!(
            out,
            "<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
            self.points.len(),
            self.types.len()
        );
        write_arrays(&mut out, "PointData", &self.point_data, enc);
        write_arrays(&mut out, "CellData", &self.cell_data, enc);
        self.points_xml(&mut out, enc);
        out.push_str(&self.cells_xml("Cells", true, enc));
        out.push_str("</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
        out
    }

    /// PolyData with every cell either a vertex (`verts`) or a line.
    fn to_vtp(&self, verts: bool, enc: Encoding) -> String {
        let mut out = Self::header("PolyData");
        let n = self.types.len();
        let (nv, nl) = if verts { (n, 0) } else { (0, n) };
        let _ = writeln!(
            out,
            "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"{nv}\" NumberOfLines=\"{nl}\" \
             NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
            self.points.len()
        );
        write_arrays(&mut out, "PointData", &self.point_data, enc);
        write_arrays(&mut out, "CellData", &self.cell_data, enc);
        self.points_xml(&mut out, enc);
        out.push_str(&self.cells_xml(if verts { "Verts" } else { "Lines" }, false, enc));
        out.push_str("</Piece>\n</PolyData>\n</VTKFile>\n");
        out
    }
}

/// The balls as VTK_VERTEX cells with point data `radius` (m), `velocity` (m/s, 3
/// components), `intact_bonds`, `produced` (0/1) and `id`. Render with a Glyph filter
/// (sphere, scale by `radius`, factor 2).
pub fn balls_vtu(balls: &BallsFrame, enc: Encoding) -> Result<String, OutputError> {
    balls.validate()?;
    let mut p = Piece::new(balls.pos.iter().map(|v| v.to_array()).collect());
    for n in 0..balls.len() {
        p.cell(VTK_VERTEX, &[n as i64]);
    }
    p.point_data = vec![
        f64s("radius", 1, balls.radius.clone()),
        f64s(
            "velocity",
            3,
            balls.vel.iter().flat_map(|v| v.to_array()).collect(),
        ),
        Array {
            name: "intact_bonds",
            ncomp: 1,
            values: Values::I32(balls.bond_count.iter().map(|&c| c as i32).collect()),
        },
        Array {
            name: "produced",
            ncomp: 1,
            values: Values::U8(balls.produced.iter().map(|&b| b as u8).collect()),
        },
        Array {
            name: "id",
            ncomp: 1,
            values: Values::I64(balls.id.iter().map(|&i| i as i64).collect()),
        },
    ];
    Ok(p.to_vtu(enc))
}

/// Intact bonds as lines between ball centres; every ball is a point (with point data
/// `radius` and `id`) so that the file stands alone.
pub fn bonds_poly(
    balls: &BallsFrame,
    bonds: &BondsFrame,
    format: PolyFormat,
    enc: Encoding,
) -> Result<String, OutputError> {
    balls.validate()?;
    let n = balls.len();
    if let Some(bad) = bonds.pairs.iter().flatten().find(|&&i| i as usize >= n) {
        return Err(OutputError::Input(format!(
            "bond refers to ball index {bad}, but there are {n} balls"
        )));
    }
    let mut p = Piece::new(balls.pos.iter().map(|v| v.to_array()).collect());
    for [a, b] in &bonds.pairs {
        p.cell(VTK_LINE, &[*a as i64, *b as i64]);
    }
    p.point_data = vec![
        f64s("radius", 1, balls.radius.clone()),
        Array {
            name: "id",
            ncomp: 1,
            values: Values::I64(balls.id.iter().map(|&i| i as i64).collect()),
        },
    ];
    Ok(match format {
        PolyFormat::Vtp => p.to_vtp(false, enc),
        PolyFormat::Vtu => p.to_vtu(enc),
    })
}

/// Broken-bond points (one vertex each) with point data `mode` (0 tension, 1 shear,
/// 2 removal; paper Fig. 14 colours tension red, shear blue) and `time` (s).
pub fn breaks_poly(breaks: &[BreakPoint], format: PolyFormat, enc: Encoding) -> String {
    let mut p = Piece::new(breaks.iter().map(|b| b.pos.to_array()).collect());
    for n in 0..breaks.len() {
        p.cell(VTK_VERTEX, &[n as i64]);
    }
    p.point_data = vec![
        Array {
            name: "mode",
            ncomp: 1,
            values: Values::U8(breaks.iter().map(|b| mode_code(b.mode)).collect()),
        },
        f64s("time", 1, breaks.iter().map(|b| b.time).collect()),
    ];
    match format {
        PolyFormat::Vtp => p.to_vtp(true, enc),
        PolyFormat::Vtu => p.to_vtu(enc),
    }
}

/// The flow grid as hexahedra: nodes on the cylindrical grid converted to Cartesian (block
/// faces are flat, their arcs replaced by chords), cell data `pressure_mpa`,
/// `permeability_darcy`, `porosity`, `count` and the indices `i`, `j`, `k`; point data
/// `pressure_mpa` when the nodal pressures are known. Points follow [`crate::flow::Grid`]'s node
/// order, cells its block order.
pub fn grid_vtu(grid: &GridFrame, enc: Encoding) -> Result<String, OutputError> {
    grid.validate()?;
    let (nr, nt, nz) = (grid.nr(), grid.ntheta, grid.nz());
    let mut pts = Vec::with_capacity((nr + 1) * nt * (nz + 1));
    for k in 0..=nz {
        for j in 0..nt {
            for i in 0..=nr {
                pts.push(grid.node_position(i, j, k).to_array());
            }
        }
    }
    let mut p = Piece::new(pts);
    let mut ijk: [Vec<i32>; 3] = Default::default();
    for k in 0..nz {
        for j in 0..nt {
            for i in 0..nr {
                let nodes: Vec<i64> = CORNERS
                    .iter()
                    .map(|&(di, dj, dk)| grid.node_index(i + di, j + dj, k + dk) as i64)
                    .collect();
                p.cell(VTK_HEXAHEDRON, &nodes);
                ijk[0].push(i as i32);
                ijk[1].push(j as i32);
                ijk[2].push(k as i32);
            }
        }
    }
    let [ci, cj, ck] = ijk;
    p.cell_data = vec![
        f64s("pressure_mpa", 1, grid.pressure_mpa.clone()),
        f64s("permeability_darcy", 1, grid.permeability_darcy.clone()),
        f64s("porosity", 1, grid.porosity.clone()),
        Array {
            name: "count",
            ncomp: 1,
            values: Values::I32(grid.count.iter().map(|&c| c as i32).collect()),
        },
        Array {
            name: "i",
            ncomp: 1,
            values: Values::I32(ci),
        },
        Array {
            name: "j",
            ncomp: 1,
            values: Values::I32(cj),
        },
        Array {
            name: "k",
            ncomp: 1,
            values: Values::I32(ck),
        },
    ];
    if let Some(np) = &grid.node_pressure_mpa {
        p.point_data = vec![f64s("pressure_mpa", 1, np.clone())];
    }
    Ok(p.to_vtu(enc))
}

/// A `.pvd` collection: a list of (time, file) entries rewritten atomically on every
/// [`Pvd::add`], so ParaView can open it at any moment of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Pvd {
    path: PathBuf,
    entries: Vec<(f64, String)>,
}

impl Pvd {
    /// An empty collection at `path` (nothing is written until the first [`Pvd::add`]).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            entries: Vec::new(),
        }
    }

    /// Re-opens a collection written by [`Pvd`] (e.g. on resume); a missing file gives an
    /// empty collection.
    pub fn open(path: impl Into<PathBuf>) -> Result<Self, OutputError> {
        let path = path.into();
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::new(path)),
            Err(source) => {
                return Err(OutputError::Io {
                    path: path.display().to_string(),
                    source,
                })
            }
        };
        let attr = |line: &str, key: &str| -> Option<String> {
            let start = line.find(&format!("{key}=\""))? + key.len() + 2;
            let end = line[start..].find('"')? + start;
            Some(line[start..end].to_string())
        };
        let mut entries = Vec::new();
        for line in text.lines().filter(|l| l.contains("<DataSet")) {
            let t = attr(line, "timestep").and_then(|t| t.parse::<f64>().ok());
            match (t, attr(line, "file")) {
                (Some(t), Some(f)) => entries.push((t, f)),
                _ => {
                    return Err(OutputError::Input(format!(
                        "{}: unreadable DataSet line {line:?}",
                        path.display()
                    )))
                }
            }
        }
        Ok(Self { path, entries })
    }

    /// Path of the `.pvd` file.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The (time, file) entries, file names relative to the `.pvd`'s folder.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    /// Adds a frame and rewrites the collection. `file` is relative to the `.pvd`'s folder.
    /// A frame with the same file name replaces the old entry (a resumed run re-writing it);
    /// entries are kept in time order.
    pub fn add(&mut self, time: f64, file: &str) -> Result<(), OutputError> {
        self.entries.retain(|(_, f)| f != file);
        self.entries.push((time, file.to_string()));
        self.entries.sort_by(|a, b| a.0.total_cmp(&b.0));
        write_file(&self.path, self.to_xml().as_bytes())
    }

    fn to_xml(&self) -> String {
        let mut out = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" \
             byte_order=\"LittleEndian\">\n<Collection>\n",
        );
        for (t, f) in &self.entries {
            let _ = writeln!(
                out,
                "<DataSet timestep=\"{t:?}\" group=\"\" part=\"0\" file=\"{}\"/>",
                xml_escape(f)
            );
        }
        out.push_str("</Collection>\n</VTKFile>\n");
        out
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The VTK output of a run: a folder with `balls.pvd`, `bonds.pvd`, `breaks.pvd` and
/// `grid.pvd`, each frame a file `KIND_NNNNNN.EXT` beside them.
#[derive(Debug, Clone)]
pub struct VtkSeries {
    dir: PathBuf,
    /// Encoding of every file.
    pub encoding: Encoding,
    balls: Pvd,
    bonds: Pvd,
    breaks: Pvd,
    grid: Pvd,
}

impl VtkSeries {
    /// Opens (or re-opens, keeping existing frames) the series in `dir`.
    pub fn open(dir: impl Into<PathBuf>) -> Result<Self, OutputError> {
        let dir = dir.into();
        Ok(Self {
            balls: Pvd::open(dir.join("balls.pvd"))?,
            bonds: Pvd::open(dir.join("bonds.pvd"))?,
            breaks: Pvd::open(dir.join("breaks.pvd"))?,
            grid: Pvd::open(dir.join("grid.pvd"))?,
            encoding: Encoding::Binary,
            dir,
        })
    }

    fn put(
        dir: &Path,
        pvd: &mut Pvd,
        kind: &str,
        ext: &str,
        frame: u64,
        time: f64,
        text: &str,
    ) -> Result<PathBuf, OutputError> {
        let name = format!("{kind}_{frame:06}.{ext}");
        let path = dir.join(&name);
        write_file(&path, text.as_bytes())?;
        pvd.add(time, &name)?;
        Ok(path)
    }

    /// Writes frame `frame` of the balls and returns the file's path.
    pub fn write_balls(
        &mut self,
        frame: u64,
        time: f64,
        b: &BallsFrame,
    ) -> Result<PathBuf, OutputError> {
        let text = balls_vtu(b, self.encoding)?;
        Self::put(
            &self.dir,
            &mut self.balls,
            "balls",
            "vtu",
            frame,
            time,
            &text,
        )
    }
    /// Writes frame `frame` of the intact bonds.
    pub fn write_bonds(
        &mut self,
        frame: u64,
        time: f64,
        b: &BallsFrame,
        bonds: &BondsFrame,
    ) -> Result<PathBuf, OutputError> {
        let text = bonds_poly(b, bonds, PolyFormat::Vtp, self.encoding)?;
        Self::put(
            &self.dir,
            &mut self.bonds,
            "bonds",
            "vtp",
            frame,
            time,
            &text,
        )
    }
    /// Writes frame `frame` of the broken-bond points (all breaks up to `time`).
    pub fn write_breaks(
        &mut self,
        frame: u64,
        time: f64,
        breaks: &[BreakPoint],
    ) -> Result<PathBuf, OutputError> {
        let text = breaks_poly(breaks, PolyFormat::Vtp, self.encoding);
        Self::put(
            &self.dir,
            &mut self.breaks,
            "breaks",
            "vtp",
            frame,
            time,
            &text,
        )
    }
    /// Writes frame `frame` of the flow grid.
    pub fn write_grid(
        &mut self,
        frame: u64,
        time: f64,
        g: &GridFrame,
    ) -> Result<PathBuf, OutputError> {
        let text = grid_vtu(g, self.encoding)?;
        Self::put(&self.dir, &mut self.grid, "grid", "vtu", frame, time, &text)
    }
}
