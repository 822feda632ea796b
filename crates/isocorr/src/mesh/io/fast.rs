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

    /// The next token on the current line as a coordinate: `None` unless
    /// it is a number that `str::parse::<f64>` reads (fast-float2 reads
    /// the same grammar, correctly rounded, so the same bits) and is finite
    /// and within ±[`MAX_COORDINATE`]. The token ends at whitespace, `#`
    /// or the end of the buffer; anything else glued to the number makes
    /// it no number.
    #[inline]
    fn coordinate(&mut self) -> Option<f64> {
        self.skip_blanks();
        let (v, n): (f64, usize) = fast_float2::parse_partial(&self.b[self.pos..]).ok()?;
        self.pos += n;
        if !self.at_token_end() || !v.is_finite() || v.abs() > MAX_COORDINATE {
            return None;
        }
        Some(v)
    }

    /// The next token on the current line as [`index_below`] reads it,
    /// scanned and converted in one pass.
    #[inline]
    fn index(&mut self, limit: u64) -> Option<u32> {
        self.skip_blanks();
        if self.b.get(self.pos) == Some(&b'+') {
            self.pos += 1;
        }
        let (v, n) = self.digits()?;
        (n > 0 && v < limit && self.at_token_end()).then_some(v as u32)
    }

    /// The decimal digits from here on: their value and how many there
    /// were; `None` past 18 digits (the value could overflow, and no
    /// index or count that long is valid).
    #[inline]
    fn digits(&mut self) -> Option<(u64, usize)> {
        let start = self.pos;
        let mut v: u64 = 0;
        while let Some(&c) = self.b.get(self.pos) {
            let d = c.wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            v = v * 10 + d as u64;
            self.pos += 1;
            if self.pos - start > 18 {
                return None;
            }
        }
        Some((v, self.pos - start))
    }

    /// Past the whitespace before the next token on this line.
    #[inline]
    fn skip_blanks(&mut self) {
        while let Some(&c) = self.b.get(self.pos) {
            if c == b'\n' || !is_white(c) {
                return;
            }
            self.pos += 1;
        }
    }

    /// `true` where a token ends: whitespace, a comment, the end.
    #[inline]
    fn at_token_end(&self) -> bool {
        self.b
            .get(self.pos)
            .is_none_or(|&c| is_white(c) || c == b'#')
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
        let x = c.coordinate()?;
        let y = c.coordinate()?;
        let z = c.coordinate()?;
        positions.push([x, y, z]);
        c.skip_line();
    }
    let mut faces = Vec::with_capacity(nf);
    let mut corners = Vec::with_capacity(8);
    for _ in 0..nf {
        if !c.next_content_line() {
            return None;
        }
        let n = c.index(1 << 16)?;
        corners.clear();
        for _ in 0..n {
            corners.push(c.index(nv as u64)?);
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
    // sized up front: grown by doubling, the two arrays were copied and
    // their fresh pages faulted in again, ≈ a fifth of the parse on dog0
    let (nv, nf) = obj_statement_counts(bytes);
    let mut positions: Vec<[f64; 3]> = Vec::with_capacity(nv);
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(nf);
    let mut corners = Vec::with_capacity(8);
    while c.next_content_line() {
        match c.token()? {
            b"v" => {
                let x = c.coordinate()?;
                let y = c.coordinate()?;
                let z = c.coordinate()?;
                positions.push([x, y, z]);
            }
            b"f" => {
                corners.clear();
                loop {
                    c.skip_blanks();
                    if c.at_token_end() {
                        break;
                    }
                    corners.push(c.obj_corner(positions.len())?);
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

/// How many lines start with `v ` and with `f ` (no leading blanks, a
/// space or tab after the keyword): the vertex and face counts of the
/// files OBJ writers produce, used only as capacities. Line ends are
/// found with `position`, which the compiler turns into a fast byte
/// search; a byte-by-byte count of the two keywords cost more than the
/// regrowth it saves.
pub(super) fn obj_statement_counts(b: &[u8]) -> (usize, usize) {
    let (mut v, mut f) = (0usize, 0usize);
    let mut i = 0;
    while i + 1 < b.len() {
        if matches!(b[i + 1], b' ' | b'\t') {
            v += (b[i] == b'v') as usize;
            f += (b[i] == b'f') as usize;
        }
        match b[i..].iter().position(|&c| c == b'\n') {
            Some(k) => i += k + 1,
            None => break,
        }
    }
    (v, f)
}

impl Cursor<'_> {
    /// The next OBJ corner on this line (`a`, `a/t`, `a//n`, `a/t/n`) as a
    /// 0-based vertex index: `a` 1-based when positive, counting back from
    /// the `read` vertices read so far when negative. What follows the
    /// first `/` is not read (the plain reader ignores it too).
    #[inline]
    fn obj_corner(&mut self, read: usize) -> Option<u32> {
        let back = self.b.get(self.pos) == Some(&b'-');
        self.pos += back as usize;
        if !back && self.b.get(self.pos) == Some(&b'+') {
            self.pos += 1;
        }
        // (18 digits exceed u32: the checks below refuse them too)
        let (v, n) = self.digits()?;
        let digits = n > 0;
        if self.b.get(self.pos) == Some(&b'/') {
            while !self.at_token_end() {
                self.pos += 1;
            }
        }
        if !digits || !self.at_token_end() {
            return None;
        }
        if back {
            (v > 0 && v <= read as u64).then(|| (read as u64 - v) as u32)
        } else {
            (v > 0 && v < u32::MAX as u64).then(|| (v - 1) as u32)
        }
    }
}
