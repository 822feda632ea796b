//! OFF reader. Written by hand: the format is a header line and two blocks
//! of numbers, and a hand-written reader can name the offending line.
//!
//! Accepted: `OFF` (also `COFF`, `NOFF`, … — any keyword ending in `OFF`)
//! with the counts on the same or the next line, `#` comments, blank lines,
//! CRLF line endings, a UTF-8 byte-order mark, extra numbers after a
//! vertex's x y z or a face's indices (colours, normals; ignored). Lines
//! after the last announced face are ignored with a warning.

use super::{check_finite, parse_f64, parse_i64, strip_bom, Location, MeshErrorKind, RawMesh};
use crate::mesh::MeshWarning;

/// The lines with content, one at a time into a buffer the caller keeps
/// (a `Vec` per line was a third of the parse time on TOSCA dog0).
struct ContentLines<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
}

impl<'a> ContentLines<'a> {
    fn new(text: &'a str) -> Self {
        ContentLines {
            lines: text.lines().enumerate(),
        }
    }

    /// The next line with content: its 1-based number, and its tokens
    /// before any `#` in `toks`.
    fn next_into(&mut self, toks: &mut Vec<&'a str>) -> Option<usize> {
        for (i, l) in self.lines.by_ref() {
            let l = l.split('#').next().unwrap_or("");
            toks.clear();
            if l.is_ascii() {
                // the same tokens as `split_whitespace`, whose Unicode
                // tables cost more than all else in a line of numbers
                toks.extend(l.split(is_ascii_white).filter(|t| !t.is_empty()));
            } else {
                toks.extend(l.split_whitespace());
            }
            if !toks.is_empty() {
                return Some(i + 1);
            }
        }
        None
    }

    /// How many lines with content are left.
    fn count(self) -> usize {
        self.lines
            .filter(|(_, l)| {
                l.split('#')
                    .next()
                    .unwrap_or("")
                    .split_whitespace()
                    .next()
                    .is_some()
            })
            .count()
    }
}

/// `char::is_whitespace` on ASCII (which, unlike
/// `u8::is_ascii_whitespace`, counts the vertical tab).
fn is_ascii_white(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\n' | '\x0B' | '\x0C' | '\r')
}

fn parse_count(tok: &str, line: usize, what: &str) -> Result<u64, MeshErrorKind> {
    tok.parse::<u64>().map_err(|_| MeshErrorKind::BadHeader {
        loc: Location { line: Some(line) },
        message: format!("expected a non-negative integer {what} count, found {tok:?}"),
    })
}

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    let text = String::from_utf8_lossy(strip_bom(bytes));
    let mut lines = ContentLines::new(&text);
    let mut head = Vec::new();
    let hline = lines.next_into(&mut head).ok_or(MeshErrorKind::Empty)?;
    if !head[0].ends_with("OFF") {
        return Err(MeshErrorKind::BadHeader {
            loc: Location { line: Some(hline) },
            message: format!(
                "an OFF file starts with the keyword OFF, found {:?}",
                head[0]
            ),
        });
    }
    let mut counts = Vec::new();
    let cline = if head.len() > 1 {
        counts.extend_from_slice(&head[1..]);
        hline
    } else {
        lines
            .next_into(&mut counts)
            .ok_or_else(|| MeshErrorKind::Truncated {
                message: "the file ends after the OFF keyword, before the vertex and face counts"
                    .into(),
            })?
    };
    if counts.len() < 2 {
        return Err(MeshErrorKind::BadHeader {
            loc: Location { line: Some(cline) },
            message: "expected the vertex and face counts".into(),
        });
    }
    let nv = parse_count(counts[0], cline, "vertex")?;
    let nf = parse_count(counts[1], cline, "face")?;
    // A vertex line needs at least 6 bytes ("0 0 0\n"), a face line 8
    // ("3 0 1 2\n"): refuse impossible counts before allocating anything.
    let file_bytes = bytes.len() as u64;
    if nv > file_bytes / 6 {
        return Err(MeshErrorKind::CountTooLarge {
            what: "vertices",
            announced: nv,
            file_bytes,
        });
    }
    if nf > file_bytes / 8 {
        return Err(MeshErrorKind::CountTooLarge {
            what: "faces",
            announced: nf,
            file_bytes,
        });
    }
    let (nv, nf) = (nv as usize, nf as usize);
    let mut raw = RawMesh::new(true);
    raw.positions.reserve(nv);
    let mut toks = Vec::new();
    for v in 0..nv {
        let line = lines
            .next_into(&mut toks)
            .ok_or_else(|| MeshErrorKind::Truncated {
                message: format!("the header announces {nv} vertices but the file ends after {v}"),
            })?;
        if toks.len() < 3 {
            return Err(MeshErrorKind::Syntax {
                loc: Location { line: Some(line) },
                message: format!("vertex {v} needs three coordinates, found {}", toks.len()),
            });
        }
        let mut p = [0.0; 3];
        for k in 0..3 {
            p[k] = parse_f64(toks[k], line, || format!("coordinate {k} of vertex {v}"))?;
        }
        check_finite(p, v, Location { line: Some(line) })?;
        raw.positions.push(p);
    }
    for f in 0..nf {
        let line = lines
            .next_into(&mut toks)
            .ok_or_else(|| MeshErrorKind::Truncated {
                message: format!("the header announces {nf} faces but the file ends after {f}"),
            })?;
        let n = parse_i64(toks[0], line, || format!("the corner count of face {f}"))?;
        if n < 0 || toks.len() < 1 + n as usize {
            return Err(MeshErrorKind::Syntax {
                loc: Location { line: Some(line) },
                message: format!(
                    "face {f} announces {n} corners but the line holds {} indices",
                    toks.len() - 1
                ),
            });
        }
        for k in 0..n as usize {
            let c = parse_i64(toks[1 + k], line, || format!("corner {k} of face {f}"))?;
            raw.corners.push(c);
        }
        raw.end_face(line);
    }
    // Content after the last announced face is not ours to read, but it
    // usually means the header's counts are wrong: say so.
    if let Some(first) = lines.next_into(&mut toks) {
        raw.warnings.push(MeshWarning::TrailingData {
            amount: 1 + lines.count(),
            unit: "line(s)",
            first_line: Some(first),
        });
    }
    Ok(raw)
}
