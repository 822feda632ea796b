//! The fast paths of the text readers: OFF and OBJ files that are plain
//! ASCII and correct, read straight from the bytes into a [`TriMesh`].
//!
//! Why a second reader: the plain readers decode the file into a `String`,
//! split it into `&str` lines and tokens, collect each face's corners as
//! `i64` with its line number and check them afterwards; on TOSCA dog0 that
//! was most of the load. Here one cursor walks the bytes, indices are read
//! digit by digit and checked as they come, and faces go straight into the
//! mesh. Coordinates still go through `str::parse::<f64>`, so they are the
//! same bits as the plain reader's.
//!
//! What the fast path does not handle it refuses (`None`) and the plain
//! reader reads the file again from the start: a non-ASCII byte, anything
//! the plain reader would refuse or warn about (a bad token, an index out
//! of range or repeated, too few corners, content after the last announced
//! face, no triangle…). So every error and warning, with its line, comes
//! from the one plain reader, and the fast path only has to agree with it
//! on correct files (tests check that it does).

use super::MAX_COORDINATE;
use crate::mesh::TriMesh;

/// Whitespace as the plain readers split on it: `char::is_whitespace` on
/// ASCII (which, unlike `u8::is_ascii_whitespace`, counts the vertical tab).
#[inline]
fn is_white(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\x0B' | b'\x0C' | b'\r')
}

/// A position in an ASCII buffer, read line by line and token by token;
/// `#` starts a comment that runs to the end of the line.
struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    /// Move to the first token of the next line with content; `false` when
    /// no content is left.
    fn next_content_line(&mut self) -> bool {
        while self.pos < self.b.len() {
            match self.b[self.pos] {
                b'#' => self.skip_line(),
                c if is_white(c) => self.pos += 1,
                _ => return true,
            }
        }
        false
    }

    /// The next token on the current line, or `None` at its end (a
    /// newline, a comment or the end of the buffer; not consumed).
    #[inline]
    fn token(&mut self) -> Option<&'a [u8]> {
        while self.pos < self.b.len() {
            let c = self.b[self.pos];
            if c == b'\n' || c == b'#' {
                return None;
            }
            if !is_white(c) {
                let start = self.pos;
                while self.pos < self.b.len()
                    && !is_white(self.b[self.pos])
                    && self.b[self.pos] != b'#'
                {
                    self.pos += 1;
                }
                return Some(&self.b[start..self.pos]);
            }
            self.pos += 1;
        }
        None
    }

    /// Past the end of the current line (its newline included).
    #[inline]
    fn skip_line(&mut self) {
        match self.b[self.pos..].iter().position(|&c| c == b'\n') {
            Some(k) => self.pos += k + 1,
            None => self.pos = self.b.len(),
        }
    }
}

/// A coordinate as `str::parse::<f64>` reads it, if it is finite and
/// within ±[`MAX_COORDINATE`].
#[inline]
fn coordinate(tok: &[u8]) -> Option<f64> {
    let v: f64 = std::str::from_utf8(tok).ok()?.parse().ok()?;
    (v.is_finite() && v.abs() <= MAX_COORDINATE).then_some(v)
}

/// A non-negative decimal integer below `limit`, digits only (an optional
/// `+` aside), as `str::parse::<i64>` would read it; `None` for anything
/// else (a sign, a non-digit, a value at or above `limit`).
#[inline]
fn index_below(tok: &[u8], limit: u64) -> Option<u32> {
    let digits = tok.strip_prefix(b"+").unwrap_or(tok);
    if digits.is_empty() || digits.len() > 18 {
        return None;
    }
    let mut v: u64 = 0;
    for &c in digits {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + d as u64;
    }
    (v < limit).then_some(v as u32)
}

/// Fan the polygon `corners` into `faces`, if it has at least three
/// corners and no vertex twice.
#[inline]
pub(super) fn push_polygon(corners: &[u32], faces: &mut Vec<[u32; 3]>) -> Option<()> {
    if corners.len() < 3 {
        return None;
    }
    for (k, c) in corners.iter().enumerate() {
        if corners[..k].contains(c) {
            return None;
        }
    }
    for k in 1..corners.len() - 1 {
        faces.push([corners[0], corners[k], corners[k + 1]]);
    }
    Some(())
}

/// An OFF file read on the fast path, or `None` for the plain reader.
pub(super) fn off(bytes: &[u8]) -> Option<TriMesh> {
    let bytes = super::strip_bom(bytes);
    if !bytes.is_ascii() {
        return None;
    }
    let mut c = Cursor { b: bytes, pos: 0 };
    c.next_content_line();
    if !c.token()?.ends_with(b"OFF") {
        return None;
    }
    let count_tok = match c.token() {
        Some(t) => t,
        None => {
            c.next_content_line();
            c.token()?
        }
    };
    let nv = index_below(count_tok, u32::MAX as u64)? as usize;
    let nf = index_below(c.token()?, u32::MAX as u64)? as usize;
    // the plain reader's bound on the counts, before allocating
    if nv as u64 > bytes.len() as u64 / 6 || nf as u64 > bytes.len() as u64 / 8 || nf == 0 {
        return None;
    }
    c.skip_line();
    let mut positions = Vec::with_capacity(nv);
    for _ in 0..nv {
        if !c.next_content_line() {
            return None;
        }
        let x = coordinate(c.token()?)?;
        let y = coordinate(c.token()?)?;
        let z = coordinate(c.token()?)?;
        positions.push([x, y, z]);
        c.skip_line();
    }
    let mut faces = Vec::with_capacity(nf);
    let mut corners = Vec::with_capacity(8);
    for _ in 0..nf {
        if !c.next_content_line() {
            return None;
        }
        let n = index_below(c.token()?, 1 << 16)?;
        corners.clear();
        for _ in 0..n {
            corners.push(index_below(c.token()?, nv as u64)?);
        }
        push_polygon(&corners, &mut faces)?;
        c.skip_line();
    }
    // content after the last face: the plain reader warns about it
    if c.next_content_line() {
        return None;
    }
    Some(TriMesh { positions, faces })
}

/// An OBJ file read on the fast path, or `None` for the plain reader.
pub(super) fn obj(bytes: &[u8]) -> Option<TriMesh> {
    let bytes = super::strip_bom(bytes);
    if !bytes.is_ascii() {
        return None;
    }
    let mut c = Cursor { b: bytes, pos: 0 };
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut corners = Vec::with_capacity(8);
    while c.next_content_line() {
        match c.token()? {
            b"v" => {
                let x = coordinate(c.token()?)?;
                let y = coordinate(c.token()?)?;
                let z = coordinate(c.token()?)?;
                positions.push([x, y, z]);
            }
            b"f" => {
                corners.clear();
                while let Some(t) = c.token() {
                    let idx = t.split(|&b| b == b'/').next()?;
                    corners.push(obj_index(idx, positions.len())?);
                }
                push_polygon(&corners, &mut faces)?;
            }
            _ => {}
        }
        c.skip_line();
    }
    // an index may point past the vertices read so far, but not past the
    // last one (the plain reader checks against all of them)
    let nv = positions.len() as u32;
    if faces.is_empty() || faces.iter().flatten().any(|&i| i >= nv) {
        return None;
    }
    Some(TriMesh { positions, faces })
}

/// An OBJ corner index, 0-based: positive ones are 1-based, negative ones
/// count back from the `read` vertices read so far.
#[inline]
fn obj_index(tok: &[u8], read: usize) -> Option<u32> {
    match tok.strip_prefix(b"-") {
        Some(back) => {
            let k = index_below(back, read as u64 + 1)? as usize;
            (k > 0).then(|| (read - k) as u32)
        }
        None => index_below(tok, u32::MAX as u64)?.checked_sub(1),
    }
}
