//! OBJ reader. Written by hand rather than with `tobj`: `tobj` renumbers
//! vertices in order of first use by a face (and drops unreferenced ones),
//! which would break vertex-index ground truth, and it does not report the
//! offending line.
//!
//! Reads `v x y z [w]` and `f a b c …` with `a`, `a/t`, `a//n` or `a/t/n`
//! corners; positive indices are 1-based, negative ones relative to the
//! vertices read so far. Every other statement (vt, vn, g, o, s, usemtl,
//! mtllib, l, p, …) is ignored.

use super::{check_finite, parse_f64, parse_i64, strip_bom, Location, MeshErrorKind, RawMesh};

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    let text = String::from_utf8_lossy(strip_bom(bytes));
    let mut raw = RawMesh::new(true);
    for (i, l) in text.lines().enumerate() {
        let line = i + 1;
        let l = l.split('#').next().unwrap_or("");
        let mut toks = l.split_whitespace();
        match toks.next() {
            Some("v") => {
                let v = raw.positions.len();
                let mut p = [0.0; 3];
                for (k, c) in p.iter_mut().enumerate() {
                    let t = toks.next().ok_or_else(|| MeshErrorKind::Syntax {
                        loc: Location { line: Some(line) },
                        message: format!("vertex {v} needs three coordinates"),
                    })?;
                    *c = parse_f64(t, line, || format!("coordinate {k} of vertex {v}"))?;
                }
                check_finite(p, v, Location { line: Some(line) })?;
                raw.positions.push(p);
            }
            Some("f") => {
                let f = raw.face_start.len() - 1;
                let nv = raw.positions.len() as i64;
                for t in toks {
                    let idx = t.split('/').next().unwrap_or("");
                    let k = parse_i64(idx, line, || format!("a vertex index of face {f}"))?;
                    let resolved = match k {
                        0 => {
                            return Err(MeshErrorKind::IndexOutOfRange {
                                face: f,
                                loc: Location { line: Some(line) },
                                index: -1,
                                n_vertices: raw.positions.len(),
                            })
                        }
                        k if k > 0 => k - 1,
                        k => nv + k,
                    };
                    raw.corners.push(resolved);
                }
                raw.end_face(line);
            }
            _ => {}
        }
    }
    if raw.positions.is_empty() && raw.face_start.len() == 1 {
        return Err(MeshErrorKind::Syntax {
            loc: Location { line: None },
            message: "no 'v' or 'f' statement found: not an OBJ mesh".into(),
        });
    }
    Ok(raw)
}
