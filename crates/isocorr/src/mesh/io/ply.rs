//! PLY reader and writer, on top of `ply-rs-bw` (ASCII, binary
//! little-endian and big-endian). We add what it leaves to the caller:
//! header counts checked against the file size before any allocation,
//! coordinates of any scalar type, face lists named `vertex_indices` or
//! `vertex_index`, and errors in our own terms. Extra properties (normals,
//! colours) and extra elements are read and ignored.

use super::{check_finite, strip_bom, Location, MeshErrorKind, RawMesh};
use crate::mesh::MeshWarning;
use crate::mesh::TriMesh;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType,
    ScalarType,
};
use std::io::Cursor;

/// Encoding of a PLY file we write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Text.
    Ascii,
    /// Binary, little-endian.
    BinaryLittleEndian,
    /// Binary, big-endian.
    BinaryBigEndian,
}

fn scalar_size(t: &ScalarType) -> u64 {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// The fewest bytes one element can take in the payload.
fn min_element_bytes(e: &ElementDef, encoding: &Encoding) -> u64 {
    e.properties
        .values()
        .map(|p| match (encoding, &p.data_type) {
            (Encoding::Ascii, _) => 2,
            (_, PropertyType::Scalar(t)) => scalar_size(t),
            (_, PropertyType::List(count, _)) => scalar_size(count),
        })
        .sum()
}

fn as_f64(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

fn as_indices(p: &Property) -> Option<Vec<i64>> {
    Some(match p {
        Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => return None,
    })
}

/// The header read, its length in bytes, its line count, and the face
/// list's name; with the checks both readers make before the payload
/// (counts against the file size, x/y/z, the face list).
struct Head<'a> {
    parser: Parser<DefaultElement>,
    reader: Reader<Cursor<&'a [u8]>>,
    header: ply_rs_bw::ply::Header,
    header_len: u64,
    face_prop: &'static str,
}

fn read_head(bytes: &[u8]) -> Result<Head<'_>, MeshErrorKind> {
    if !bytes.starts_with(b"ply") {
        return Err(MeshErrorKind::BadHeader {
            loc: Location { line: Some(1) },
            message: "a PLY file starts with the line 'ply'".into(),
        });
    }
    let parser = Parser::<DefaultElement>::new();
    let mut reader = Reader::new(Cursor::new(bytes));
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| MeshErrorKind::BadHeader {
            loc: Location {
                line: Some(reader.line().max(1)),
            },
            message: e.to_string(),
        })?;
    let header_len = reader.get_ref().position();
    let payload_bytes = bytes.len() as u64 - header_len;
    let mut need: u64 = 0;
    for (name, e) in &header.elements {
        let per = min_element_bytes(e, &header.encoding).max(1);
        let count = e.count as u64;
        if count > payload_bytes / per || need.saturating_add(count * per) > payload_bytes {
            let what = match name.as_str() {
                "vertex" => "vertices",
                "face" => "faces",
                _ => "elements",
            };
            return Err(MeshErrorKind::CountTooLarge {
                what,
                announced: count,
                file_bytes: bytes.len() as u64,
            });
        }
        need += count * per;
    }
    let vdef = header
        .elements
        .get("vertex")
        .ok_or_else(|| MeshErrorKind::BadHeader {
            loc: Location { line: None },
            message: "no 'vertex' element".into(),
        })?;
    for c in ["x", "y", "z"] {
        if !vdef.properties.contains_key(c) {
            return Err(MeshErrorKind::BadHeader {
                loc: Location { line: None },
                message: format!("the vertex element has no '{c}' property"),
            });
        }
    }
    let face_prop = header
        .elements
        .get("face")
        .and_then(|f| {
            ["vertex_indices", "vertex_index"]
                .into_iter()
                .find(|n| f.properties.contains_key(*n))
        })
        .ok_or_else(|| MeshErrorKind::BadHeader {
            loc: Location { line: None },
            message: "no 'face' element with a 'vertex_indices' list".into(),
        })?;
    Ok(Head {
        parser,
        reader,
        header,
        header_len,
        face_prop,
    })
}

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshErrorKind> {
    let bytes = strip_bom(bytes);
    let Head {
        parser,
        mut reader,
        header,
        header_len,
        face_prop,
    } = read_head(bytes)?;
    // Sizes are checked here, before the parser runs, so that a short file
    // is told apart from a malformed one by what we count, not by the
    // parser's wording; what the parser then reports is a syntax error.
    let payload_start = header_len as usize;
    let trailing = match header.encoding {
        Encoding::Ascii => check_ascii_size(&bytes[payload_start..], &header, reader.line())?,
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
            check_binary_size(&bytes[payload_start..], &header)?
        }
    };
    let payload = parser
        .read_payload(&mut reader, &header)
        .map_err(|e| MeshErrorKind::Syntax {
            loc: Location {
                line: (header.encoding == Encoding::Ascii).then(|| reader.line()),
            },
            message: e.to_string(),
        })?;

    let mut raw = RawMesh::new(false);
    let empty = Vec::new();
    let verts = payload.get("vertex").unwrap_or(&empty);
    raw.positions.reserve(verts.len());
    for (v, el) in verts.iter().enumerate() {
        let mut p = [0.0; 3];
        for (k, c) in ["x", "y", "z"].into_iter().enumerate() {
            p[k] = el
                .get(c)
                .and_then(as_f64)
                .ok_or_else(|| MeshErrorKind::Syntax {
                    loc: Location { line: None },
                    message: format!("vertex {v}: property '{c}' is not a number"),
                })?;
        }
        check_finite(p, v, Location { line: None })?;
        raw.positions.push(p);
    }
    for (f, el) in payload.get("face").unwrap_or(&empty).iter().enumerate() {
        let idx = el
            .get(face_prop)
            .and_then(as_indices)
            .ok_or_else(|| MeshErrorKind::Syntax {
                loc: Location { line: None },
                message: format!("face {f}: '{face_prop}' is not a list of integers"),
            })?;
        raw.push_face(idx, 0);
    }
    raw.warnings.extend(trailing);
    Ok(raw)
}

/// A binary PLY read straight from its bytes, or `None` for the plain
/// reader (an ASCII file, or anything the plain reader would refuse).
///
/// Why by hand: `ply-rs-bw`'s payload reader builds a map from property
/// name to value for every element (on TOSCA dog0, 29 ms and 39 MiB where
/// the OFF of the same mesh took 15 ms and 10 MiB). The header still comes
/// from `ply-rs-bw` and the same checks as the plain reader's; the payload
/// is walked as [`check_binary_size`] walks it, decoding only x, y, z and
/// the face list. Like the text fast paths it takes only what the plain
/// reader reads without complaint (its one warning, data after the last
/// element, it gives the same), so every error still comes from there.
pub(super) fn parse_fast(bytes: &[u8]) -> Option<(TriMesh, Vec<MeshWarning>)> {
    let bytes = strip_bom(bytes);
    let head = read_head(bytes).ok()?;
    let big = match head.header.encoding {
        Encoding::Ascii => return None,
        Encoding::BinaryBigEndian => true,
        Encoding::BinaryLittleEndian => false,
    };
    let payload = &bytes[head.header_len as usize..];
    let nv = head.header.elements.get("vertex")?.count;
    let nf = head.header.elements.get("face")?.count;
    let mut positions = Vec::with_capacity(nv);
    let mut faces = Vec::with_capacity(nf);
    let mut corners = Vec::with_capacity(8);
    let mut pos = 0usize;
    for (name, e) in &head.header.elements {
        // what each property is to us: a coordinate, the corners, or
        // bytes to step over
        let role: Vec<(Option<usize>, bool, &PropertyType)> = e
            .properties
            .iter()
            .map(|(prop, p)| {
                let coord = (name == "vertex")
                    .then(|| ["x", "y", "z"].iter().position(|c| c == prop))
                    .flatten();
                let corners = name == "face" && prop == head.face_prop;
                (coord, corners, &p.data_type)
            })
            .collect();
        for _ in 0..e.count {
            let mut p = [0.0; 3];
            for &(coord, is_corners, t) in &role {
                match t {
                    PropertyType::Scalar(st) => {
                        let size = scalar_size(st) as usize;
                        let b = payload.get(pos..pos + size)?;
                        if let Some(k) = coord {
                            p[k] = scalar_f64(b, st, big)?;
                        }
                        if is_corners {
                            return None; // not a list
                        }
                        pos += size;
                    }
                    PropertyType::List(count_type, item) => {
                        let size = scalar_size(count_type) as usize;
                        let n =
                            list_length(payload.get(pos..pos + size)?, count_type, big)?.ok()?;
                        pos += size;
                        let item_size = scalar_size(item) as usize;
                        let len = usize::try_from(n).ok()?.checked_mul(item_size)?;
                        let b = payload.get(pos..pos.checked_add(len)?)?;
                        if coord.is_some() {
                            return None; // a coordinate must be a number
                        }
                        if is_corners {
                            corners.clear();
                            for c in b.chunks_exact(item_size) {
                                let i = scalar_index(c, item, big)?;
                                corners.push(u32::try_from(i).ok().filter(|&i| (i as usize) < nv)?);
                            }
                            super::fast::push_polygon(&corners, &mut faces)?;
                        }
                        pos += len;
                    }
                }
            }
            if name == "vertex" {
                check_finite(p, positions.len(), Location { line: None }).ok()?;
                positions.push(p);
            }
        }
    }
    if faces.is_empty() {
        return None;
    }
    let trailing = (pos < payload.len()).then(|| MeshWarning::TrailingData {
        amount: payload.len() - pos,
        unit: "byte(s)",
        first_line: None,
    });
    Some((TriMesh { positions, faces }, trailing.into_iter().collect()))
}

/// A binary scalar of type `t` as f64 (exact for every PLY type).
fn scalar_f64(b: &[u8], t: &ScalarType, big: bool) -> Option<f64> {
    Some(match t {
        ScalarType::Float => f32::from_bits(word(b, big)? as u32) as f64,
        ScalarType::Double => f64::from_bits(word(b, big)?),
        _ => scalar_index(b, t, big)? as f64,
    })
}

/// A binary integer scalar of type `t`; `None` for a float type.
fn scalar_index(b: &[u8], t: &ScalarType, big: bool) -> Option<i64> {
    let w = word(b, big)?;
    Some(match t {
        ScalarType::Char => w as u8 as i8 as i64,
        ScalarType::UChar => w as u8 as i64,
        ScalarType::Short => w as u16 as i16 as i64,
        ScalarType::UShort => w as u16 as i64,
        ScalarType::Int => w as u32 as i32 as i64,
        ScalarType::UInt => w as u32 as i64,
        ScalarType::Float | ScalarType::Double => return None,
    })
}

/// The 1, 2, 4 or 8 bytes `b` as an unsigned number in the file's byte
/// order.
#[inline]
fn word(b: &[u8], big: bool) -> Option<u64> {
    Some(match (b.len(), big) {
        (1, _) => b[0] as u64,
        (2, false) => u16::from_le_bytes(b.try_into().ok()?) as u64,
        (2, true) => u16::from_be_bytes(b.try_into().ok()?) as u64,
        (4, false) => u32::from_le_bytes(b.try_into().ok()?) as u64,
        (4, true) => u32::from_be_bytes(b.try_into().ok()?) as u64,
        (8, false) => u64::from_le_bytes(b.try_into().ok()?),
        (8, true) => u64::from_be_bytes(b.try_into().ok()?),
        _ => return None,
    })
}

/// The name of `count` elements called `name`, for messages.
fn plural(name: &str) -> &str {
    match name {
        "vertex" => "vertices",
        "face" => "faces",
        other => other,
    }
}

/// ASCII payload: one line per element. Fewer lines than the header
/// announces is a truncated file; more is a warning. `header_lines` is the
/// number of lines the header took (for the line of the leftover data).
fn check_ascii_size(
    payload: &[u8],
    header: &ply_rs_bw::ply::Header,
    header_lines: usize,
) -> Result<Option<MeshWarning>, MeshErrorKind> {
    // (1-based line, is it content): blank lines do not hold elements
    let content: Vec<usize> = payload
        .split(|&b| b == b'\n')
        .enumerate()
        .filter(|(_, l)| !l.iter().all(|b| b.is_ascii_whitespace()))
        .map(|(i, _)| header_lines + i)
        .collect();
    let mut have = content.len() as u64;
    for (name, e) in &header.elements {
        let count = e.count as u64;
        if have < count {
            return Err(MeshErrorKind::Truncated {
                message: format!(
                    "the header announces {count} {} but the file ends after {have} of them",
                    plural(name)
                ),
            });
        }
        have -= count;
    }
    Ok((have > 0).then(|| MeshWarning::TrailingData {
        amount: have as usize,
        unit: "line(s)",
        first_line: Some(content[content.len() - have as usize]),
    }))
}

/// Binary payload: walk the elements' sizes (scalars have a fixed size, a
/// list's length is read from its count) without decoding the values. A
/// file shorter than the walk is truncated; a longer one gets a warning.
fn check_binary_size(
    payload: &[u8],
    header: &ply_rs_bw::ply::Header,
) -> Result<Option<MeshWarning>, MeshErrorKind> {
    let big = header.encoding == Encoding::BinaryBigEndian;
    let len = payload.len() as u64;
    let mut pos: u64 = 0;
    for (name, e) in &header.elements {
        for i in 0..e.count as u64 {
            for (prop, p) in &e.properties {
                let step = match &p.data_type {
                    PropertyType::Scalar(t) => scalar_size(t),
                    PropertyType::List(count_type, item) => {
                        let size = scalar_size(count_type);
                        // pos + size <= len here: checked after every step
                        let n = (pos + size <= len)
                            .then(|| {
                                list_length(
                                    &payload[pos as usize..][..size as usize],
                                    count_type,
                                    big,
                                )
                            })
                            .flatten();
                        let n = match n {
                            Some(Ok(n)) => n,
                            Some(Err(message)) => {
                                return Err(MeshErrorKind::Syntax {
                                    loc: Location { line: None },
                                    message: format!("{name} {i}: list '{prop}': {message}"),
                                })
                            }
                            None => u64::MAX, // the count itself is cut off
                        };
                        size.saturating_add(n.saturating_mul(scalar_size(item)))
                    }
                };
                pos = pos.saturating_add(step);
                if pos > len {
                    return Err(MeshErrorKind::Truncated {
                        message: format!(
                            "the header announces {} {} but the file ends inside {name} {i}",
                            e.count,
                            plural(name)
                        ),
                    });
                }
            }
        }
    }
    Ok((pos < len).then(|| MeshWarning::TrailingData {
        amount: (len - pos) as usize,
        unit: "byte(s)",
        first_line: None,
    }))
}

/// The length a binary list announces, from its count's bytes.
fn list_length(b: &[u8], t: &ScalarType, big: bool) -> Option<Result<u64, String>> {
    let int = |v: i64| u64::try_from(v).map_err(|_| format!("negative length {v}"));
    macro_rules! read {
        ($ty:ty) => {{
            let a = b.try_into().ok()?;
            if big {
                <$ty>::from_be_bytes(a)
            } else {
                <$ty>::from_le_bytes(a)
            }
        }};
    }
    Some(match t {
        ScalarType::UChar => Ok(b[0] as u64),
        ScalarType::Char => int(b[0] as i8 as i64),
        ScalarType::UShort => Ok(read!(u16) as u64),
        ScalarType::Short => int(read!(i16) as i64),
        ScalarType::UInt => Ok(read!(u32) as u64),
        ScalarType::Int => int(read!(i32) as i64),
        ScalarType::Float | ScalarType::Double => {
            Err("a list length must be an integer type".to_string())
        }
    })
}

/// PLY bytes of a mesh: double-precision x y z, `vertex_indices` as a
/// uchar-counted list of int.
pub fn to_ply(mesh: &TriMesh, encoding: PlyEncoding) -> Vec<u8> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => Encoding::BinaryBigEndian,
    };
    let mut vdef = ElementDef::new("vertex".to_string());
    for c in ["x", "y", "z"] {
        vdef.properties.add(PropertyDef::new(
            c.to_string(),
            PropertyType::Scalar(ScalarType::Double),
        ));
    }
    ply.header.elements.add(vdef);
    let mut fdef = ElementDef::new("face".to_string());
    fdef.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::Int),
    ));
    ply.header.elements.add(fdef);
    let verts = mesh
        .positions
        .iter()
        .map(|p| {
            let mut e = DefaultElement::new();
            for (k, c) in ["x", "y", "z"].into_iter().enumerate() {
                e.insert(c.to_string(), Property::Double(p[k]));
            }
            e
        })
        .collect();
    ply.payload.insert("vertex".to_string(), verts);
    let faces = mesh
        .faces
        .iter()
        .map(|f| {
            let mut e = DefaultElement::new();
            e.insert(
                "vertex_indices".to_string(),
                Property::ListInt(f.iter().map(|&v| v as i32).collect()),
            );
            e
        })
        .collect();
    ply.payload.insert("face".to_string(), faces);
    let mut buf = Vec::new();
    // Writing into a Vec cannot fail for a header we built ourselves.
    ply_rs_bw::writer::Writer::new()
        .write_ply(&mut buf, &mut ply)
        .expect("writing PLY into memory");
    buf
}
