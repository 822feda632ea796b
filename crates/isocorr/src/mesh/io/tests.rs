//! Reader tests: round trips in every format, and one test per malformed case.

use super::*;
use crate::mesh::{validate, LoadOptions, MeshWarning};
use crate::synth;

fn tmp_file(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("isocorr-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Load through the file path, so the error must name the file.
fn load(name: &str, bytes: &[u8]) -> Result<LoadedMesh, MeshErrorKind> {
    let p = tmp_file(name, bytes);
    read_mesh(&p, &LoadOptions::default()).map_err(|e| {
        assert!(
            e.to_string().contains(name),
            "error does not name the file: {e}"
        );
        e.kind
    })
}

const TET: &str = "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

#[test]
fn round_trip_every_format_is_exact() {
    let m = synth::creature(&synth::Pose::numbered(2));
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("rt.off", to_off(&m)),
        ("rt.obj", to_obj(&m)),
        ("rt_ascii.ply", to_ply(&m, PlyEncoding::Ascii)),
        ("rt_le.ply", to_ply(&m, PlyEncoding::BinaryLittleEndian)),
        ("rt_be.ply", to_ply(&m, PlyEncoding::BinaryBigEndian)),
    ];
    for (name, bytes) in cases {
        let back = load(name, &bytes).unwrap().mesh;
        assert_eq!(back, m, "{name}");
    }
}

#[test]
fn polygons_are_fanned_and_order_is_kept() {
    // a quad and a pentagon; vertex 6 is unreferenced and keeps its index
    let off = "OFF\n7 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n2 1 0\n9 9 9\n4 0 1 2 3\n4 1 4 5 2\n";
    let l = load("poly.off", off.as_bytes()).unwrap();
    assert_eq!(
        l.mesh.faces,
        vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]
    );
    assert_eq!(l.mesh.positions[6], [9.0, 9.0, 9.0]);
    assert!(l
        .warnings
        .contains(&MeshWarning::UnreferencedVertices { count: 1 }));
}

#[test]
fn unusual_dress_loads_like_the_plain_twin() {
    let plain = load("plain.off", TET.as_bytes()).unwrap().mesh;
    let dressed = String::from(
        "\u{feff}# a comment\r\nOFF 4 4 0\r\n\r\n0 0 0 # origin\r\n1 0 0\n0 1 0 255 0 0\r\n0 0 1\n3 0 2 1 1 1 1\n3 0 1 3\n# faces\n3 0 3 2\n3 1 2 3\n"
    );
    assert_eq!(load("dressed.off", dressed.as_bytes()).unwrap().mesh, plain);
    let obj = "# obj\r\nv 0 0 0\nv 1 0 0\nvn 0 0 1\nv 0 1 0\nvt 0 0\nv 0 0 1\ng x\ns 1\nf 1/1/1 3//1 2\nf -4 -3 -1\nf 1/1 4 3\nf 2 3 4\n";
    assert_eq!(load("dressed.obj", obj.as_bytes()).unwrap().mesh, plain);
    let ply = "ply\nformat ascii 1.0\ncomment hi\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty uchar red\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n0 0 0 0 1\n1 0 0 0 1\n0 1 0 0 1\n0 0 1 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(load("dressed.ply", ply.as_bytes()).unwrap().mesh, plain);
}

#[test]
fn off_separators_are_every_whitespace_ascii_or_not() {
    // the ASCII tokenizer must split where `split_whitespace` does: the
    // vertical tab and form feed too, and non-ASCII lines still split on
    // Unicode spaces (no-break space, ideographic space)
    let plain = load("plain.off", TET.as_bytes()).unwrap().mesh;
    let spaced = "OFF\x0b4\x0c4\t0\n0\x0b0 0\n1\u{a0}0 0\n0\u{3000}1 0\n0 0\x0c1\n3 0 2 1\n3\x0b0 1 3\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(load("spaced.off", spaced.as_bytes()).unwrap().mesh, plain);
    // and a token glued by a non-space stays one (bad) token
    let glued = "OFF\n4 4 0\n0 0 0\n1_0 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    let e = load("glued.off", glued.as_bytes()).unwrap_err().to_string();
    assert!(e.contains("line 4") && e.contains("\"1_0\""), "{e}");
}

#[test]
fn missing_file_is_an_io_error() {
    let p = std::env::temp_dir().join("isocorr-does-not-exist.off");
    let e = read_mesh(&p, &LoadOptions::default()).unwrap_err();
    assert!(matches!(e.kind, MeshErrorKind::Io(_)));
    assert!(e.to_string().contains("isocorr-does-not-exist.off"));
}

#[test]
fn directory_is_an_io_error() {
    let e = read_mesh(&std::env::temp_dir(), &LoadOptions::default()).unwrap_err();
    assert!(matches!(e.kind, MeshErrorKind::Io(_)));
}

#[test]
fn empty_file() {
    assert!(matches!(load("empty.off", b""), Err(MeshErrorKind::Empty)));
    assert!(matches!(
        load("blank.ply", b"  \n\n"),
        Err(MeshErrorKind::Empty)
    ));
}

#[test]
fn wrong_magic() {
    assert!(matches!(
        load("magic.off", b"OFX\n3 1 0\n"),
        Err(MeshErrorKind::BadHeader { .. })
    ));
    assert!(matches!(
        load("magic.ply", b"plx\nformat ascii 1.0\n"),
        Err(MeshErrorKind::BadHeader { .. })
    ));
}

#[test]
fn unknown_format() {
    assert!(matches!(
        load("mesh.stl", b"solid x\n"),
        Err(MeshErrorKind::UnknownFormat)
    ));
}

#[test]
fn truncated_off() {
    let t = &TET[..TET.find("3 0 1 3").unwrap()];
    assert!(matches!(
        load("trunc.off", t.as_bytes()),
        Err(MeshErrorKind::Truncated { .. })
    ));
    // long enough to hold the announced counts, but the lines are missing
    let t = "OFF\n4 4 0\n0.00000000000 0.0000000000 0.00000000000\n1.0000000000 0.00000000000 0.0000000000\n";
    assert!(matches!(
        load("trunc2.off", t.as_bytes()),
        Err(MeshErrorKind::Truncated { .. })
    ));
}

#[test]
fn absurd_counts_are_refused_before_allocating() {
    let off = "OFF\n1000000000000 1 0\n0 0 0\n";
    match load("huge.off", off.as_bytes()) {
        Err(MeshErrorKind::CountTooLarge { announced, .. }) => {
            assert_eq!(announced, 1_000_000_000_000)
        }
        other => panic!("{other:?}"),
    }
    let ply = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    assert!(matches!(
        load("huge.ply", ply.as_bytes()),
        Err(MeshErrorKind::CountTooLarge { .. })
    ));
}

#[test]
fn nan_and_inf_coordinates() {
    let off = TET.replace("1 0 0\n", "1 nan 0\n");
    match load("nan.off", off.as_bytes()) {
        Err(MeshErrorKind::NonFinite { vertex, loc, .. }) => {
            assert_eq!((vertex, loc.line), (1, Some(4)))
        }
        other => panic!("{other:?}"),
    }
    let obj = "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n";
    assert!(matches!(
        load("inf.obj", obj.as_bytes()),
        Err(MeshErrorKind::NonFinite { vertex: 1, .. })
    ));
}

#[test]
fn non_numeric_token() {
    let off = TET.replace("0 1 0\n", "0 one 0\n");
    match load("word.off", off.as_bytes()) {
        Err(MeshErrorKind::Syntax { loc, .. }) => assert_eq!(loc.line, Some(5)),
        other => panic!("{other:?}"),
    }
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n";
    assert!(matches!(
        load("word.obj", obj.as_bytes()),
        Err(MeshErrorKind::Syntax { .. })
    ));
}

#[test]
fn out_of_range_index() {
    let off = TET.replace("3 1 2 3", "3 1 2 4");
    match load("range.off", off.as_bytes()) {
        Err(MeshErrorKind::IndexOutOfRange {
            face, index, loc, ..
        }) => assert_eq!((face, index, loc.line), (3, 4, Some(10))),
        other => panic!("{other:?}"),
    }
}

#[test]
fn negative_index_in_off_and_ply() {
    let off = TET.replace("3 1 2 3", "3 1 -2 3");
    assert!(matches!(
        load("neg.off", off.as_bytes()),
        Err(MeshErrorKind::IndexOutOfRange { index: -2, .. })
    ));
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n";
    assert!(matches!(
        load("neg.ply", ply.as_bytes()),
        Err(MeshErrorKind::IndexOutOfRange { index: -1, .. })
    ));
}

#[test]
fn obj_relative_index_out_of_range() {
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n";
    assert!(matches!(
        load("rel.obj", obj.as_bytes()),
        Err(MeshErrorKind::IndexOutOfRange { .. })
    ));
}

#[test]
fn repeated_index_in_a_face() {
    let off = TET.replace("3 1 2 3", "3 1 2 1");
    assert!(matches!(
        load("rep.off", off.as_bytes()),
        Err(MeshErrorKind::RepeatedIndex {
            face: 3,
            vertex: 1,
            ..
        })
    ));
}

#[test]
fn face_with_too_few_corners() {
    let off = TET.replace("3 1 2 3", "2 1 2");
    assert!(matches!(
        load("two.off", off.as_bytes()),
        Err(MeshErrorKind::TooFewCorners {
            face: 3,
            corners: 2,
            ..
        })
    ));
}

#[test]
fn corner_count_larger_than_the_line() {
    let off = TET.replace("3 1 2 3", "4 1 2 3");
    assert!(matches!(
        load("short.off", off.as_bytes()),
        Err(MeshErrorKind::Syntax { .. })
    ));
}

#[test]
fn no_faces() {
    assert!(matches!(
        load("nofaces.off", b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n"),
        Err(MeshErrorKind::NoTriangles { .. })
    ));
}

#[test]
fn non_manifold_edge() {
    // three triangles on edge (0, 1)
    let off = "OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n3 0 1 2\n3 1 0 3\n3 0 1 4\n";
    match load("nme.off", off.as_bytes()) {
        Err(MeshErrorKind::NonManifoldEdge { a, b, n_faces, .. }) => {
            assert_eq!((a, b, n_faces), (0, 1, 3))
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn several_components_refused_unless_asked() {
    let off = "OFF\n6 2 0\n0 0 0\n1 0 0\n0 1 0\n5 0 0\n6 0 0\n5 1 0\n3 0 1 2\n3 3 4 5\n";
    assert!(matches!(
        load("comp.off", off.as_bytes()),
        Err(MeshErrorKind::SeveralComponents { count: 2, .. })
    ));
    let p = tmp_file("comp2.off", off.as_bytes());
    let l = read_mesh(
        &p,
        &LoadOptions {
            largest_component: true,
        },
    )
    .unwrap();
    assert_eq!(l.mesh.faces, vec![[0, 1, 2]]);
    assert_eq!(l.mesh.n_vertices(), 6);
    assert!(l.warnings.iter().any(|w| matches!(
        w,
        MeshWarning::DroppedComponents {
            components: 1,
            vertices: 3
        }
    )));
    // the dropped component's vertices are not named a second time as
    // "used by no face": faces used them in the input
    assert!(
        !l.warnings
            .iter()
            .any(|w| matches!(w, MeshWarning::UnreferencedVertices { .. })),
        "{:?}",
        l.warnings
    );
}

#[test]
fn pinched_vertex_warns_and_loads() {
    // two tetrahedra sharing vertex 0 only
    let off = "OFF\n7 8 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n-1 0 0\n0 -1 0\n0 0 -1\n\
               3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n3 0 5 4\n3 0 4 6\n3 0 6 5\n3 4 5 6\n";
    let l = load("pinch.off", off.as_bytes()).unwrap();
    assert!(
        l.warnings
            .contains(&MeshWarning::PinchedVertices { vertices: vec![0] }),
        "{:?}",
        l.warnings
    );
    assert_eq!(l.topology.genus, None);
}

#[test]
fn zero_area_faces_warn_and_all_zero_is_refused() {
    let off = "OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n2 0 0\n3 0 0\n3 0 1 2\n3 1 3 4\n3 2 1 3\n";
    let l = load("zero.off", off.as_bytes()).unwrap();
    assert!(
        l.warnings.iter().any(
            |w| matches!(w, MeshWarning::ZeroAreaFaces { count: 1, first } if first == &vec![1])
        ),
        "{:?}",
        l.warnings
    );
    let off = "OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n";
    assert!(matches!(
        load("allzero.off", off.as_bytes()),
        Err(MeshErrorKind::NoPositiveArea)
    ));
}

#[test]
fn truncated_binary_ply() {
    let m = synth::uv_sphere(1.0, 6, 8);
    let bytes = to_ply(&m, PlyEncoding::BinaryLittleEndian);
    let cut = &bytes[..bytes.len() - 7];
    assert!(matches!(
        load("trunc.ply", cut),
        Err(MeshErrorKind::Truncated { .. }) | Err(MeshErrorKind::CountTooLarge { .. })
    ));
    let bytes = to_ply(&m, PlyEncoding::Ascii);
    let cut = &bytes[..bytes.len() / 2];
    assert!(load("trunc_ascii.ply", cut).is_err());
}

#[test]
fn ply_without_faces_or_coordinates() {
    let ply = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n";
    assert!(matches!(
        load("noz.ply", ply.as_bytes()),
        Err(MeshErrorKind::BadHeader { .. })
    ));
}

#[test]
fn garbage_after_a_valid_ply_header_is_an_error() {
    let head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let mut bytes = head.as_bytes().to_vec();
    // 36 bytes of vertices, then a face whose indices are garbage
    bytes.extend((0..36).map(|i| (i * 37 % 251) as u8));
    bytes.extend([3u8, 0xff, 0xff, 0xff, 0x7f, 1, 0, 0, 0, 2, 0, 0, 0]);
    assert!(load("garbage.ply", &bytes).is_err());
}

#[test]
fn coordinates_too_large_to_square_are_refused() {
    let off = TET.replace("0 0 1\n", "0 0 1e200\n");
    assert!(matches!(
        load("huge-coord.off", off.as_bytes()),
        Err(MeshErrorKind::CoordinateTooLarge { vertex: 3, .. })
    ));
}

#[test]
fn a_tiny_mesh_is_refused_or_loads_without_nan() {
    // scaled so far down that areas underflow: refused, not NaN later
    let m = crate::synth::uv_sphere(1e-170, 6, 8);
    match validate(m, &LoadOptions::default()) {
        Err(MeshErrorKind::NoPositiveArea) => {}
        Ok((m, _, _)) => {
            let curvature = crate::geometry::gaussian_curvature(&m);
            assert!(curvature.iter().all(|k| k.is_finite()));
        }
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn off_lines_after_the_last_face_warn() {
    let extra = format!("{TET}3 0 1 2\n# a comment\n\n0.5 0.5 0.5\n");
    let l = load("extra.off", extra.as_bytes()).unwrap();
    assert_eq!(l.mesh, load("plain.off", TET.as_bytes()).unwrap().mesh);
    // TET has 10 lines; the two leftover content lines start at line 11
    assert!(
        l.warnings.contains(&MeshWarning::TrailingData {
            amount: 2,
            unit: "line(s)",
            first_line: Some(11)
        }),
        "{:?}",
        l.warnings
    );
    // the exact file has no such warning
    assert!(!load("exact.off", TET.as_bytes())
        .unwrap()
        .warnings
        .iter()
        .any(|w| matches!(w, MeshWarning::TrailingData { .. })));
}

/// The message of a truncated file, or a panic saying what came instead.
fn truncated_message(name: &str, bytes: &[u8]) -> String {
    match load(name, bytes) {
        Err(MeshErrorKind::Truncated { message }) => message,
        other => panic!("{name}: expected a truncated-file error, got {other:?}"),
    }
}

#[test]
fn ply_truncation_is_found_by_counting_not_by_the_parsers_words() {
    let m = synth::uv_sphere(1.0, 6, 8);
    let nf = m.n_faces();
    for enc in [
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let bytes = to_ply(&m, enc);
        // inside the last face's indices, and inside the last face's count byte
        for cut in [7, 13] {
            let msg = truncated_message("cut.ply", &bytes[..bytes.len() - cut]);
            assert_eq!(
                msg,
                format!(
                    "the header announces {nf} faces but the file ends inside face {}",
                    nf - 1
                ),
                "{enc:?}, {cut} bytes cut"
            );
        }
    }
    let text = String::from_utf8(to_ply(&m, PlyEncoding::Ascii)).unwrap();
    let keep = text.lines().count() - 5;
    let cut: String = text.lines().take(keep).map(|l| format!("{l}\n")).collect();
    assert_eq!(
        truncated_message("cut_ascii.ply", cut.as_bytes()),
        format!(
            "the header announces {nf} faces but the file ends after {} of them",
            nf - 5
        )
    );
}

#[test]
fn ply_data_after_the_last_element_warns() {
    let m = synth::uv_sphere(1.0, 6, 8);
    let mut bin = to_ply(&m, PlyEncoding::BinaryLittleEndian);
    bin.extend([0u8; 9]);
    let l = load("extra.ply", &bin).unwrap();
    assert_eq!(l.mesh, m);
    assert!(l.warnings.contains(&MeshWarning::TrailingData {
        amount: 9,
        unit: "byte(s)",
        first_line: None
    }));
    let mut text = to_ply(&m, PlyEncoding::Ascii);
    let lines = String::from_utf8_lossy(&text).lines().count();
    text.extend(b"1 2 3\n\n4 5 6\n");
    let l = load("extra_ascii.ply", &text).unwrap();
    assert_eq!(l.mesh, m);
    assert!(
        l.warnings.contains(&MeshWarning::TrailingData {
            amount: 2,
            unit: "line(s)",
            first_line: Some(lines + 1)
        }),
        "{:?}",
        l.warnings
    );
    // an exact file has no such warning
    assert!(load("exact.ply", &to_ply(&m, PlyEncoding::BinaryBigEndian))
        .unwrap()
        .warnings
        .is_empty());
}

#[test]
fn ply_negative_list_length_is_a_syntax_error() {
    let head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list char int vertex_indices\nend_header\n";
    let mut bytes = head.as_bytes().to_vec();
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for c in v {
            bytes.extend(c.to_le_bytes());
        }
    }
    bytes.push(0xfd); // -3
    bytes.extend([0u8; 12]);
    match load("neglist.ply", &bytes) {
        Err(MeshErrorKind::Syntax { message, .. }) => {
            assert!(message.contains("negative length -3"), "{message}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn ply_cut_before_a_list_count_with_more_properties_after_it() {
    // the face's list count is cut off and a property follows it: the size
    // walk must stop there (it once overflowed adding the next size)
    let head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nproperty int flags\nend_header\n";
    let mut bytes = head.as_bytes().to_vec();
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for c in v {
            bytes.extend(c.to_le_bytes());
        }
    }
    bytes.push(3);
    for i in [0i32, 1, 2, 7] {
        bytes.extend(i.to_le_bytes()); // three indices, then the flags
    }
    // face 1 missing entirely: 53 bytes still pass the header's minimum
    // (36 for the vertices, 5 a face)
    let msg = truncated_message("cut_count.ply", &bytes);
    assert!(msg.contains("inside face 1"), "{msg}");
}

/// Arrays go through the file reader's checks: what a file gives, the
/// arrays give; what a file refuses, the arrays refuse with the same text.
#[test]
fn arrays_are_checked_like_files() {
    let m = synth::creature(&synth::Pose::numbered(2));
    let tri = |m: &TriMesh| -> Vec<[i64; 3]> {
        m.faces.iter().map(|f| f.map(i64::from)).collect::<Vec<_>>()
    };
    let from_file = load("c.off", &to_off(&m)).unwrap();
    let from_arrays =
        mesh_from_arrays(m.positions.clone(), &tri(&m), &LoadOptions::default()).unwrap();
    assert_eq!(from_arrays.mesh, from_file.mesh);
    assert_eq!(from_arrays.warnings, from_file.warnings);
    assert_eq!(from_arrays.topology, from_file.topology);

    let tet = parse_bytes(TET.as_bytes(), Format::Off).unwrap();
    let refuse = |pos: Vec<[f64; 3]>, faces: Vec<[i64; 3]>| {
        mesh_from_arrays(pos, &faces, &LoadOptions::default())
            .unwrap_err()
            .to_string()
    };
    let mut nan = tet.positions.clone();
    nan[2][1] = f64::NAN;
    assert_eq!(
        refuse(nan, tri(&tet)),
        "vertex 2 has a non-finite coordinate (NaN)"
    );
    let mut far = tri(&tet);
    far[3][2] = 4;
    assert!(refuse(tet.positions.clone(), far).starts_with("face 3 refers to vertex 4"));
    let mut neg = tri(&tet);
    neg[0][0] = -1;
    assert!(refuse(tet.positions.clone(), neg).starts_with("face 0 refers to vertex -1"));
    let mut rep = tri(&tet);
    rep[1][1] = rep[1][0];
    assert!(refuse(tet.positions.clone(), rep).contains("uses vertex 0 more than once"));
    assert!(refuse(Vec::new(), Vec::new()).contains("at least one triangle"));
    // two tetrahedra: two components, refused as from a file
    let mut two = tet.positions.clone();
    two.extend(tet.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    let mut f2 = tri(&tet);
    f2.extend(tri(&tet).iter().map(|f| f.map(|i| i + 4)));
    assert!(refuse(two, f2).contains("2 connected components"));
}

// ------------------------------------------------- fast paths = plain ones

/// The real meshes the fast paths are checked on (those present).
fn real_files() -> Vec<PathBuf> {
    let dir = std::env::var_os("ISOCORR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    let files: Vec<PathBuf> = [
        "tosca/dog0.off",
        "tosca/wolf0.off",
        "faust/tr_reg_000.off",
        "scape/mesh000.off",
        "horse_gallop/horse-gallop-0001.obj",
        "pdance/pdance-001.obj",
    ]
    .iter()
    .map(|r| dir.join(r))
    .filter(|p| p.is_file())
    .collect();
    if files.is_empty() {
        eprintln!(
            "SKIPPED: no real data in {} (set ISOCORR_DATA)",
            dir.display()
        );
    }
    files
}

/// Equal to the bit: positions compared as bit patterns (`==` on f64
/// would let -0.0 pass for 0.0), faces as they are.
fn assert_same_bits(fast: &TriMesh, plain: &TriMesh, what: &str) {
    let bits = |m: &TriMesh| -> Vec<[u64; 3]> {
        m.positions.iter().map(|p| p.map(f64::to_bits)).collect()
    };
    assert_eq!(
        fast.n_vertices(),
        plain.n_vertices(),
        "{what}: vertex count"
    );
    assert!(bits(fast) == bits(plain), "{what}: positions differ");
    assert!(fast.faces == plain.faces, "{what}: faces differ");
}

/// The fast path's mesh and warnings for `bytes`, which it must take, and
/// the plain reader's; they must agree to the bit.
fn fast_equals_plain(bytes: &[u8], format: Format, what: &str) {
    let fast = match format {
        Format::Off => fast::off(bytes).map(|m| (m, Vec::new())),
        Format::Obj => fast::obj(bytes).map(|m| (m, Vec::new())),
        Format::Ply => ply::parse_fast(bytes),
    };
    let (fast, fast_warnings) = fast.unwrap_or_else(|| panic!("{what}: the fast path refused it"));
    let (plain, plain_warnings) = parse_bytes_plain(bytes, format).unwrap();
    assert_same_bits(&fast, &plain, what);
    assert_eq!(fast_warnings, plain_warnings, "{what}: warnings");
}

#[test]
fn fast_readers_read_real_files_and_their_conversions_as_the_plain_ones() {
    for path in real_files() {
        let name = path.display().to_string();
        let bytes = std::fs::read(&path).unwrap();
        let format = Format::from_extension(&path).unwrap();
        fast_equals_plain(&bytes, format, &name);
        let m = parse_bytes_plain(&bytes, format).unwrap().0;
        fast_equals_plain(&to_off(&m), Format::Off, &format!("{name} as OFF"));
        fast_equals_plain(&to_obj(&m), Format::Obj, &format!("{name} as OBJ"));
        for enc in [
            PlyEncoding::BinaryLittleEndian,
            PlyEncoding::BinaryBigEndian,
        ] {
            fast_equals_plain(
                &to_ply(&m, enc),
                Format::Ply,
                &format!("{name} as {enc:?} PLY"),
            );
        }
    }
}

#[test]
fn fast_readers_read_every_dress_as_the_plain_ones() {
    let m = synth::creature(&synth::Pose::numbered(3));
    fast_equals_plain(&to_off(&m), Format::Off, "creature OFF");
    fast_equals_plain(&to_obj(&m), Format::Obj, "creature OBJ");
    // comments, blank lines, CRLF, a BOM, counts on the keyword line,
    // colours after coordinates, extra face numbers, polygons
    let off = "\u{feff}# c\r\nCOFF 7 2 0 # counts\r\n\r\n0 0 0 1 1 1 1\n1 0 0\n\t1 1 0\n0 1 0\x0b# x\n2 0 0\n2 1 0\n9 9 9\n4 0 1 2 3 7 7\n# q\n4 1 4 5 2\n";
    fast_equals_plain(off.as_bytes(), Format::Off, "dressed OFF");
    let forms = "OFF\n3 1\n1e-3 -2.5E+2 +.5\n1. -0 0\n0 1 0\n3 +0 1 002\n";
    fast_equals_plain(forms.as_bytes(), Format::Off, "number forms");
    // a/b/c corners, negative indices, a polygon, other statements,
    // a face before the last vertex it names
    let obj = "# obj\r\nmtllib a.mtl\nv 0 0 0\nv 1 0 0 1.0\nvn 0 0 1\nvt 0 0\nf 1/1/1 -1//1 3\nv 0 1 0\ng x\ns off\nf 2/1 -1 4 1\nv 0 0 1\nusemtl m\nf +2 3 4\n";
    fast_equals_plain(obj.as_bytes(), Format::Obj, "dressed OBJ");
    // PLY: float and double coordinates, u8/i32/u32 list counts, i32/u32
    // indices, extra properties and an extra element, both byte orders
    let s = synth::uv_sphere(1.0, 6, 8);
    for big in [false, true] {
        for (count, index) in [
            ("uchar", "int"),
            ("int", "uint"),
            ("uint", "int"),
            ("ushort", "uint"),
        ] {
            for extra in [false, true] {
                let bytes = custom_ply(&s, big, count, index, extra);
                fast_equals_plain(
                    &bytes,
                    Format::Ply,
                    &format!("PLY {big} {count} {index} {extra}"),
                );
            }
        }
    }
    // data after the last element: the same warning
    let mut bin = to_ply(&s, PlyEncoding::BinaryLittleEndian);
    bin.extend([0u8; 5]);
    fast_equals_plain(&bin, Format::Ply, "PLY with trailing bytes");
}

/// A binary PLY of `m` with float x, double y, float z, `vertex_indices`
/// as a `count`-counted list of `index` (PLY type names); with `extra`, a
/// colour and a normal on each vertex, a flag after each face's list and
/// an `edge` element before the faces.
fn custom_ply(m: &TriMesh, big: bool, count: &str, index: &str, extra: bool) -> Vec<u8> {
    let enc = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut head = format!(
        "ply\nformat {enc} 1.0\ncomment made by a test\nelement vertex {}\n",
        m.n_vertices()
    );
    head += "property float x\n";
    if extra {
        head += "property uchar red\n";
    }
    head += "property double y\nproperty float z\n";
    if extra {
        head += "property float nx\nelement edge 2\nproperty int vertex1\nproperty int vertex2\n";
    }
    head += &format!(
        "element face {}\nproperty list {count} {index} vertex_indices\n",
        m.n_faces()
    );
    if extra {
        head += "property short flags\n";
    }
    head += "end_header\n";
    let mut b = head.into_bytes();
    macro_rules! put {
        ($v:expr) => {
            if big {
                b.extend($v.to_be_bytes())
            } else {
                b.extend($v.to_le_bytes())
            }
        };
    }
    for p in &m.positions {
        put!(p[0] as f32);
        if extra {
            put!(200u8);
        }
        put!(p[1]);
        put!(p[2] as f32);
        if extra {
            put!(-1.5f32);
        }
    }
    if extra {
        for e in [[0i32, 1], [1, 2]] {
            put!(e[0]);
            put!(e[1]);
        }
    }
    for f in &m.faces {
        match count {
            "uchar" => put!(3u8),
            "ushort" => put!(3u16),
            "int" => put!(3i32),
            _ => put!(3u32),
        }
        for &v in f {
            if index == "int" {
                put!(v as i32)
            } else {
                put!(v)
            }
        }
        if extra {
            put!(-7i16);
        }
    }
    b
}

#[test]
fn fast_readers_leave_every_problem_to_the_plain_ones() {
    // each of these the plain reader refuses or warns about; the fast path
    // must not take it (so the error, and its line, are the plain one's)
    let off_cases = [
        TET.replace("3 1 2 3", "3 1 2 4"),     // index out of range
        TET.replace("3 1 2 3", "3 1 -2 3"),    // negative index
        TET.replace("3 1 2 3", "3 1 2 1"),     // repeated index
        TET.replace("3 1 2 3", "2 1 2"),       // too few corners
        TET.replace("3 1 2 3", "4 1 2 3"),     // count beyond the line
        TET.replace("0 1 0\n", "0 one 0\n"),   // not a number
        TET.replace("1 0 0\n", "1 nan 0\n"),   // not finite
        TET.replace("0 0 1\n", "0 0 1e200\n"), // too large
        TET.replace("0 0 1\n", "0 0\n"),       // two coordinates
        format!("{TET}3 0 1 2\n"),             // lines after the last face
        TET[..TET.find("3 0 1 3").unwrap()].to_string(), // truncated
        TET.replace("OFF\n", "OFX\n"),         // not OFF
        TET.replace("4 4 0", "4 0 0"),         // no faces
        TET.replace("1 0 0\n", "1\u{a0}0 0\n"), // non-ASCII (decoded by the plain reader)
    ];
    for (i, off) in off_cases.iter().enumerate() {
        assert!(fast::off(off.as_bytes()).is_none(), "OFF case {i}: {off:?}");
        assert!(
            parse_bytes_plain(off.as_bytes(), Format::Off).map_or(true, |r| !r.1.is_empty())
                || i == 13,
            "OFF case {i} is not a problem for the plain reader"
        );
    }
    let obj_cases = [
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", // past the last vertex
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n", // relative, before the first
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", // 0 is no OBJ index
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1\n", // repeated
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",   // too few
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n", // not a number
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf /1 2 3\n", // no vertex index
        "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n", // not finite
        "v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n",   // two coordinates
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n",          // no face
    ];
    for (i, obj) in obj_cases.iter().enumerate() {
        assert!(fast::obj(obj.as_bytes()).is_none(), "OBJ case {i}: {obj:?}");
        assert!(
            parse_bytes_plain(obj.as_bytes(), Format::Obj).is_err(),
            "OBJ case {i}"
        );
    }
    let s = synth::uv_sphere(1.0, 6, 8);
    let le = to_ply(&s, PlyEncoding::BinaryLittleEndian);
    let mut bad_index = custom_ply(&s, false, "uchar", "int", false);
    let n = bad_index.len();
    bad_index[n - 4..].copy_from_slice(&(s.n_vertices() as i32).to_le_bytes());
    let ply_cases: Vec<Vec<u8>> = vec![
        le[..le.len() - 7].to_vec(),    // truncated
        bad_index,                      // index out of range
        to_ply(&s, PlyEncoding::Ascii), // ASCII: the plain reader's
    ];
    for (i, ply) in ply_cases.iter().enumerate() {
        assert!(ply::parse_fast(ply).is_none(), "PLY case {i}");
    }
}

/// Every input of the fuzz corpus (3,300 files, most of them malformed)
/// read with the fast paths and without: the same mesh to the bit and the
/// same warnings, or the same error text; then validated both ways, with
/// the same outcome.
#[test]
fn fast_paths_agree_with_the_plain_ones_on_the_fuzz_corpus() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus");
    let (mut inputs, mut fast_read, mut fast_checked) = (0, 0, 0);
    for (dir, format) in [
        ("off", Some(Format::Off)),
        ("obj", Some(Format::Obj)),
        ("ply", Some(Format::Ply)),
        ("load_and_prepare", None),
    ] {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        for path in entries.flatten().map(|e| e.path()) {
            let data = std::fs::read(&path).unwrap();
            // as the fuzz targets read them: the first byte of a
            // load_and_prepare input picks the format
            let (format, bytes) = match (format, data.split_first()) {
                (Some(f), _) => (f, &data[..]),
                (None, Some((&pick, rest))) => (
                    [Format::Off, Format::Obj, Format::Ply][pick as usize % 3],
                    rest,
                ),
                (None, None) => continue,
            };
            inputs += 1;
            let what = path.display();
            let plain = parse_bytes_plain(bytes, format);
            let fast = parse_bytes_with_warnings(bytes, format);
            let mesh = match (fast, plain) {
                (Ok((f, fw)), Ok((p, pw))) => {
                    assert_same_bits(&f, &p, &what.to_string());
                    assert_eq!(fw, pw, "{what}");
                    p
                }
                (Err(f), Err(p)) => {
                    assert_eq!(f.to_string(), p.to_string(), "{what}");
                    continue;
                }
                (f, p) => panic!(
                    "{what}: fast {:?}, plain {:?}",
                    f.map(|_| ()),
                    p.map(|_| ())
                ),
            };
            let took = match format {
                Format::Off => fast::off(bytes).is_some(),
                Format::Obj => fast::obj(bytes).is_some(),
                Format::Ply => ply::parse_fast(bytes).is_some(),
            };
            fast_read += took as usize;
            fast_checked +=
                crate::mesh::validate_fast(&mesh, crate::Parallelism::Rayon).is_some() as usize;
            let opts = LoadOptions::default();
            match (
                validate(mesh.clone(), &opts),
                crate::mesh::validate_plain(mesh, &opts),
            ) {
                (Ok(f), Ok(p)) => assert!(f == p, "{what}: validation differs"),
                (Err(f), Err(p)) => assert_eq!(f.to_string(), p.to_string(), "{what}"),
                (f, p) => panic!(
                    "{what}: fast {:?}, plain {:?}",
                    f.map(|_| ()),
                    p.map(|_| ())
                ),
            }
        }
    }
    if inputs == 0 {
        eprintln!("SKIPPED: no fuzz corpus at {}", root.display());
        return;
    }
    // the fast paths were exercised, not only the plain ones
    assert!(
        fast_read > 20 && fast_checked > 20,
        "{inputs} inputs: {fast_read} read fast, {fast_checked} validated fast"
    );
    eprintln!("{inputs} inputs: {fast_read} read fast, {fast_checked} validated fast");
}

/// The OBJ fast path sizes its arrays from a count of `v ` / `f ` lines:
/// on files as writers produce them the count is exact, so the arrays are
/// never regrown (capacity = length), and the mesh is the one the same
/// mesh's OFF gives; a malformed line still names the file and the line.
#[test]
fn obj_is_sized_up_front_and_reads_as_its_off_twin() {
    let mut meshes = vec![(
        "creature".to_string(),
        synth::creature(&synth::Pose::numbered(3)),
    )];
    for path in real_files() {
        let bytes = std::fs::read(&path).unwrap();
        let format = Format::from_extension(&path).unwrap();
        meshes.push((
            path.display().to_string(),
            parse_bytes(&bytes, format).unwrap(),
        ));
    }
    for (name, m) in &meshes {
        let obj = to_obj(m);
        assert_eq!(
            fast::obj_statement_counts(&obj),
            (m.n_vertices(), m.n_faces()),
            "{name}"
        );
        let read = fast::obj(&obj).unwrap_or_else(|| panic!("{name}: fast path refused"));
        assert_eq!(read.positions.capacity(), read.positions.len(), "{name}");
        assert_eq!(read.faces.capacity(), read.faces.len(), "{name}");
        let stem = name.rsplit('/').next().unwrap();
        let as_obj = load(&format!("{stem}-twin.obj"), &obj).unwrap();
        let as_off = load(&format!("{stem}-twin.off"), &to_off(m)).unwrap();
        assert_same_bits(&as_obj.mesh, &as_off.mesh, name);
        assert_eq!(as_obj.topology, as_off.topology, "{name}");
    }
    // a statement the counts see but the reader refuses: the plain
    // reader's error, with the file and the line
    let bad = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 x\n";
    let p = tmp_file("bad-face.obj", bad.as_bytes());
    let e = read_mesh(&p, &LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("bad-face.obj"), "{e}");
    match e.kind {
        MeshErrorKind::Syntax { loc, .. } => assert_eq!(loc.line, Some(6)),
        other => panic!("{other:?}"),
    }
    // a leading line, vt/vn and tabs: counted as their statements
    let dressed = "v\t0 0 0\nvt 0 0\nvn 0 0 1\nv 1 0 0\n v 0 1 0\nf 1 2 3\nf\t1 3 2\n";
    assert_eq!(fast::obj_statement_counts(dressed.as_bytes()), (2, 2));
}

/// Writing to a device (`--out /dev/null`) writes through it and leaves
/// the device node in place: the temporary-file-then-rename path replaced
/// it with a regular file (as root, the machine's /dev/null).
#[cfg(unix)]
#[test]
fn writing_to_a_device_keeps_the_device() {
    use std::os::unix::fs::FileTypeExt;
    let null = std::path::Path::new("/dev/null");
    let is_device = |p: &std::path::Path| {
        std::fs::metadata(p)
            .map(|m| m.file_type().is_char_device())
            .unwrap_or(false)
    };
    if !is_device(null) {
        eprintln!("SKIPPED: /dev/null is not a character device on this machine");
        return;
    }
    super::write_atomic(null, b"a result nobody keeps\n").unwrap();
    assert!(
        is_device(null),
        "/dev/null is no longer a device after write_atomic"
    );
    assert_eq!(std::fs::read(null).unwrap(), b"");
}
