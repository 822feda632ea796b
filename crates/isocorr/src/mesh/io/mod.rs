//! Reading and writing meshes: OFF, OBJ and PLY (ASCII, binary little- and
//! big-endian).
//!
//! Every reader keeps the input vertex order exactly (ground truth depends
//! on it) and fans polygons with more than three corners into triangles
//! `(c0, c1, c2), (c0, c2, c3), …`. Readers check syntax, counts, finite
//! coordinates and face indices; topological checks (non-manifold edges,
//! components, pinched vertices) follow in [`crate::mesh::validate`].

mod fast;
mod obj;
mod off;
mod ply;

use super::{validate, LoadOptions, MeshWarning, Topology, TriMesh};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

pub use ply::PlyEncoding;

/// A mesh file could not be used; `path` names the file, `kind` what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct MeshError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong with it.
    pub kind: MeshErrorKind,
}

/// Where in a file a problem sits: a 1-based line (text formats) or only the
/// element's index (binary PLY).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// 1-based line number, when the format is line-based.
    pub line: Option<usize>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, " (line {l})"),
            None => Ok(()),
        }
    }
}

/// What is wrong with a mesh file. Each variant names the offending element.
#[derive(Debug, thiserror::Error)]
pub enum MeshErrorKind {
    /// The file could not be read (missing, a directory, no permission…).
    #[error("cannot read file: {0}")]
    Io(#[source] std::io::Error),
    /// Neither the extension nor the first bytes say OFF, OBJ or PLY.
    #[error("unknown mesh format: expected a .off, .obj or .ply file")]
    UnknownFormat,
    /// The file has no content.
    #[error("the file is empty")]
    Empty,
    /// The header is not what the format requires.
    #[error("bad header{loc}: {message}")]
    BadHeader {
        /// Where.
        loc: Location,
        /// What.
        message: String,
    },
    /// A token that should be a number is not one.
    #[error("syntax error{loc}: {message}")]
    Syntax {
        /// Where.
        loc: Location,
        /// What.
        message: String,
    },
    /// The file ends before everything its header announced was read.
    #[error("truncated file: {message}")]
    Truncated {
        /// What was expected.
        message: String,
    },
    /// The header announces more elements than the file could possibly hold.
    #[error("header announces {announced} {what} but the file is only {file_bytes} bytes long, so it cannot hold them")]
    CountTooLarge {
        /// "vertices" or "faces".
        what: &'static str,
        /// The count in the header.
        announced: u64,
        /// Size of the file.
        file_bytes: u64,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {vertex}{loc} has a non-finite coordinate ({value})")]
    NonFinite {
        /// 0-based vertex index.
        vertex: usize,
        /// Where.
        loc: Location,
        /// The value read.
        value: f64,
    },
    /// A coordinate so large that squared distances would overflow.
    #[error("vertex {vertex}{loc} has a coordinate of magnitude {value:e}; coordinates must stay within ±1e150 (rescale the mesh)")]
    CoordinateTooLarge {
        /// 0-based vertex index.
        vertex: usize,
        /// Where.
        loc: Location,
        /// The value read.
        value: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face}{loc} refers to vertex {index}, but the vertices are numbered 0..{n_vertices} (0-based, after resolving OBJ's 1-based/relative indices)")]
    IndexOutOfRange {
        /// 0-based face index, as in the file (before fanning).
        face: usize,
        /// Where.
        loc: Location,
        /// The index read (0-based).
        index: i64,
        /// Number of vertices.
        n_vertices: usize,
    },
    /// A face uses one vertex twice.
    #[error("face {face}{loc} uses vertex {vertex} more than once")]
    RepeatedIndex {
        /// 0-based face index, as in the file.
        face: usize,
        /// Where.
        loc: Location,
        /// The repeated vertex.
        vertex: usize,
    },
    /// A face with fewer than three corners.
    #[error("face {face}{loc} has {corners} corner(s); a face needs at least 3")]
    TooFewCorners {
        /// 0-based face index, as in the file.
        face: usize,
        /// Where.
        loc: Location,
        /// How many it has.
        corners: usize,
    },
    /// The file holds no vertex or no face.
    #[error("the mesh has {vertices} vertices and {faces} faces; at least one triangle is needed")]
    NoTriangles {
        /// Vertices read.
        vertices: usize,
        /// Triangles read.
        faces: usize,
    },
    /// Three or more faces share one edge.
    #[error("non-manifold edge ({a}, {b}): shared by {n_faces} faces (triangles {faces:?}); the method needs every edge on at most two faces — repair the mesh (e.g. MeshLab's 'repair non-manifold edges')")]
    NonManifoldEdge {
        /// Edge end.
        a: usize,
        /// Edge end.
        b: usize,
        /// How many faces share it.
        n_faces: usize,
        /// Up to a few of those triangles (0-based, after fanning).
        faces: Vec<usize>,
    },
    /// More than one connected component.
    #[error("the mesh has {count} connected components (vertex counts, largest first: {sizes:?}); the method needs one connected surface — pass --largest-component to keep the largest")]
    SeveralComponents {
        /// Number of components.
        count: usize,
        /// Their vertex counts, largest first (at most 10).
        sizes: Vec<usize>,
    },
    /// Every face has zero area.
    #[error("no face has positive area; the mesh is degenerate")]
    NoPositiveArea,
}

impl MeshError {
    pub(crate) fn new(path: &Path, kind: MeshErrorKind) -> Self {
        MeshError {
            path: path.to_path_buf(),
            kind,
        }
    }
}

/// Mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Object File Format.
    Off,
    /// Wavefront OBJ.
    Obj,
    /// Stanford PLY.
    Ply,
}

impl Format {
    /// Format from the file extension (case-insensitive).
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "off" => Some(Format::Off),
            "obj" => Some(Format::Obj),
            "ply" => Some(Format::Ply),
            _ => None,
        }
    }

    fn sniff(bytes: &[u8]) -> Option<Format> {
        let b = strip_bom(bytes);
        let start = b
            .iter()
            .position(|c| !c.is_ascii_whitespace())
            .unwrap_or(b.len());
        let b = &b[start..];
        if b.starts_with(b"ply") {
            Some(Format::Ply)
        } else if b.len() >= 3 && b.windows(3).take(8).any(|w| w == b"OFF") {
            Some(Format::Off)
        } else if b.starts_with(b"v ")
            || b.starts_with(b"#")
            || b.starts_with(b"o ")
            || b.starts_with(b"g ")
            || b.starts_with(b"mtllib")
        {
            Some(Format::Obj)
        } else {
            None
        }
    }
}

pub(crate) fn strip_bom(b: &[u8]) -> &[u8] {
    b.strip_prefix(&[0xEF, 0xBB, 0xBF]).unwrap_or(b)
}

/// Polygons as read from a file, before fanning and index checks.
pub(crate) struct RawMesh {
    pub positions: Vec<[f64; 3]>,
    /// Flattened corner indices (0-based, possibly out of range).
    pub corners: Vec<i64>,
    /// `corners[face_start[f]..face_start[f+1]]` are face f's corners.
    pub face_start: Vec<usize>,
    /// 1-based line of each face, for text formats.
    pub face_line: Option<Vec<usize>>,
    /// What the reader noticed but could go past (data after the last
    /// announced element).
    pub warnings: Vec<MeshWarning>,
}

impl RawMesh {
    pub fn new(text: bool) -> Self {
        RawMesh {
            positions: Vec::new(),
            corners: Vec::new(),
            face_start: vec![0],
            face_line: if text { Some(Vec::new()) } else { None },
            warnings: Vec::new(),
        }
    }

    pub fn push_face(&mut self, corners: impl IntoIterator<Item = i64>, line: usize) {
        self.corners.extend(corners);
        self.end_face(line);
    }

    /// End the face whose corners were pushed onto `corners` since the
    /// last face ended.
    pub fn end_face(&mut self, line: usize) {
        self.face_start.push(self.corners.len());
        if let Some(l) = &mut self.face_line {
            l.push(line);
        }
    }

    /// Check indices and fan polygons into triangles.
    fn into_trimesh(self) -> Result<TriMesh, MeshErrorKind> {
        let nv = self.positions.len();
        let n_faces = self.face_start.len() - 1;
        let mut faces = Vec::with_capacity(n_faces);
        for f in 0..n_faces {
            let loc = Location {
                line: self.face_line.as_ref().map(|l| l[f]),
            };
            let c = &self.corners[self.face_start[f]..self.face_start[f + 1]];
            if c.len() < 3 {
                return Err(MeshErrorKind::TooFewCorners {
                    face: f,
                    loc,
                    corners: c.len(),
                });
            }
            for &i in c {
                if i < 0 || i as u64 >= nv as u64 {
                    return Err(MeshErrorKind::IndexOutOfRange {
                        face: f,
                        loc,
                        index: i,
                        n_vertices: nv,
                    });
                }
            }
            for (k, &i) in c.iter().enumerate() {
                if c[..k].contains(&i) {
                    return Err(MeshErrorKind::RepeatedIndex {
                        face: f,
                        loc,
                        vertex: i as usize,
                    });
                }
            }
            for k in 1..c.len() - 1 {
                faces.push([c[0] as u32, c[k] as u32, c[k + 1] as u32]);
            }
        }
        if nv == 0 || faces.is_empty() {
            return Err(MeshErrorKind::NoTriangles {
                vertices: nv,
                faces: faces.len(),
            });
        }
        Ok(TriMesh {
            positions: self.positions,
            faces,
        })
    }
}

/// Parse a number token; `what` names it for the error message (built
/// only on error: formatting it for every token cost more than parsing).
pub(crate) fn parse_f64(
    tok: &str,
    line: usize,
    what: impl FnOnce() -> String,
) -> Result<f64, MeshErrorKind> {
    tok.parse::<f64>().map_err(|_| MeshErrorKind::Syntax {
        loc: Location { line: Some(line) },
        message: format!("expected a number for {}, found {tok:?}", what()),
    })
}

pub(crate) fn parse_i64(
    tok: &str,
    line: usize,
    what: impl FnOnce() -> String,
) -> Result<i64, MeshErrorKind> {
    tok.parse::<i64>().map_err(|_| MeshErrorKind::Syntax {
        loc: Location { line: Some(line) },
        message: format!("expected an integer for {}, found {tok:?}", what()),
    })
}

/// Largest coordinate magnitude accepted: squares and products of
/// coordinate differences must stay finite in f64 (max ≈ 1.8e308).
pub const MAX_COORDINATE: f64 = 1e150;

pub(crate) fn check_finite(p: [f64; 3], vertex: usize, loc: Location) -> Result<(), MeshErrorKind> {
    for v in p {
        if !v.is_finite() {
            return Err(MeshErrorKind::NonFinite {
                vertex,
                loc,
                value: v,
            });
        }
        if v.abs() > MAX_COORDINATE {
            return Err(MeshErrorKind::CoordinateTooLarge {
                vertex,
                loc,
                value: v,
            });
        }
    }
    Ok(())
}

/// Parse mesh bytes in a known format (no topology checks). The reader's
/// warnings are dropped; [`parse_bytes_with_warnings`] keeps them.
pub fn parse_bytes(bytes: &[u8], format: Format) -> Result<TriMesh, MeshErrorKind> {
    parse_bytes_with_warnings(bytes, format).map(|(mesh, _)| mesh)
}

/// Parse mesh bytes in a known format (no topology checks), with what the
/// reader noticed but went past ([`MeshWarning::TrailingData`]).
pub fn parse_bytes_with_warnings(
    bytes: &[u8],
    format: Format,
) -> Result<(TriMesh, Vec<MeshWarning>), MeshErrorKind> {
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(MeshErrorKind::Empty);
    }
    let fast = match format {
        Format::Off => fast::off(bytes).map(|m| (m, Vec::new())),
        Format::Obj => fast::obj(bytes).map(|m| (m, Vec::new())),
        Format::Ply => ply::parse_fast(bytes),
    };
    match fast {
        Some(read) => Ok(read),
        None => parse_bytes_plain(bytes, format),
    }
}

/// [`parse_bytes_with_warnings`] without the fast paths: the readers that
/// name every problem (the fast paths hand every file they do not take to
/// these, and must read the files they take as these do). The same result
/// as [`parse_bytes_with_warnings`], slower; for tests and measurements.
pub fn parse_bytes_plain(
    bytes: &[u8],
    format: Format,
) -> Result<(TriMesh, Vec<MeshWarning>), MeshErrorKind> {
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(MeshErrorKind::Empty);
    }
    let mut raw = match format {
        Format::Off => off::parse(bytes)?,
        Format::Obj => obj::parse(bytes)?,
        Format::Ply => ply::parse(bytes)?,
    };
    let warnings = std::mem::take(&mut raw.warnings);
    Ok((raw.into_trimesh()?, warnings))
}

/// A mesh read from a file and validated, with what the checks found.
#[derive(Debug, Clone)]
pub struct LoadedMesh {
    /// The mesh, in the file's vertex order.
    pub mesh: TriMesh,
    /// Non-fatal problems: the reader's (data after the announced
    /// elements), then validation's (pinched vertices, zero-area faces,
    /// dropped components…).
    pub warnings: Vec<MeshWarning>,
    /// Counts found by validation (components, boundary loops, genus…).
    pub topology: Topology,
}

/// Read, parse and validate a mesh file (format from the extension, else
/// from its first bytes).
pub fn read_mesh(path: &Path, opts: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let err = |kind| MeshError::new(path, kind);
    if path.is_dir() {
        return Err(err(MeshErrorKind::Io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "is a directory",
        ))));
    }
    let bytes = std::fs::read(path).map_err(|e| err(MeshErrorKind::Io(e)))?;
    let format = Format::from_extension(path)
        .or_else(|| Format::sniff(&bytes))
        .ok_or_else(|| err(MeshErrorKind::UnknownFormat))?;
    let (mesh, mut warnings) = parse_bytes_with_warnings(&bytes, format).map_err(err)?;
    let (mesh, checked, topology) = validate(mesh, opts).map_err(err)?;
    warnings.extend(checked);
    Ok(LoadedMesh {
        mesh,
        warnings,
        topology,
    })
}

/// Check and validate a mesh given as arrays (e.g. from Python): the same
/// checks and error texts as [`read_mesh`] after parsing (finite and not
/// too large coordinates, face indices in range and distinct, at least one
/// triangle, then [`validate`]), without a file. `positions` is #V × 3;
/// `triangles` is #F × 3 vertex indices, 0-based (signed, so that a
/// negative index is refused rather than wrapped).
pub fn mesh_from_arrays(
    positions: Vec<[f64; 3]>,
    triangles: &[[i64; 3]],
    opts: &LoadOptions,
) -> Result<LoadedMesh, MeshErrorKind> {
    for (v, &p) in positions.iter().enumerate() {
        check_finite(p, v, Location { line: None })?;
    }
    let raw = RawMesh {
        positions,
        corners: triangles.iter().flatten().copied().collect(),
        face_start: (0..=triangles.len()).map(|f| 3 * f).collect(),
        face_line: None,
        warnings: Vec::new(),
    };
    let (mesh, warnings, topology) = validate(raw.into_trimesh()?, opts)?;
    Ok(LoadedMesh {
        mesh,
        warnings,
        topology,
    })
}

/// Write bytes to `path` atomically: to a temporary file beside it, then
/// rename, so that a crash never leaves half a file under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    // A device or a pipe (`--out /dev/null`, `/dev/stdout`, a FIFO) is
    // written in place: renaming a temporary file onto it would replace the
    // device node with a regular file (run as root, `--out /dev/null` turned
    // the machine's /dev/null into a file that later readers of it got
    // other programs' output from). There is no half file to avoid there.
    if let Ok(meta) = std::fs::metadata(path) {
        if !meta.is_file() && !meta.is_dir() {
            return std::fs::OpenOptions::new()
                .write(true)
                .open(path)?
                .write_all(bytes);
        }
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "output path has no file name",
        )
    })?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// OFF text of a mesh (coordinates with 17 significant digits: exact).
pub fn to_off(mesh: &TriMesh) -> Vec<u8> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(40 * (mesh.n_vertices() + mesh.n_faces()));
    let _ = writeln!(s, "OFF\n{} {} 0", mesh.n_vertices(), mesh.n_faces());
    for p in &mesh.positions {
        let _ = writeln!(s, "{:e} {:e} {:e}", p[0], p[1], p[2]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "3 {} {} {}", f[0], f[1], f[2]);
    }
    s.into_bytes()
}

/// OBJ text of a mesh (1-based indices).
pub fn to_obj(mesh: &TriMesh) -> Vec<u8> {
    use std::fmt::Write as _;
    let mut s = String::new();
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:e} {:e} {:e}", p[0], p[1], p[2]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s.into_bytes()
}

pub use ply::to_ply;

/// Write a mesh in the format given by the extension of `path`
/// (PLY is written as binary little-endian), atomically.
pub fn write_mesh(path: &Path, mesh: &TriMesh) -> Result<(), MeshError> {
    let format = Format::from_extension(path)
        .ok_or_else(|| MeshError::new(path, MeshErrorKind::UnknownFormat))?;
    let bytes = match format {
        Format::Off => to_off(mesh),
        Format::Obj => to_obj(mesh),
        Format::Ply => to_ply(mesh, PlyEncoding::BinaryLittleEndian),
    };
    write_atomic(path, &bytes).map_err(|e| MeshError::new(path, MeshErrorKind::Io(e)))
}

#[cfg(test)]
mod tests;
