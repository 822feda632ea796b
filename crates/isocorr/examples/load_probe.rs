//! Measurement probe for loading and preparing a mesh (issue 12): the
//! median over repeats of reading the bytes, parsing them, validating the
//! parsed mesh, the whole `read_mesh`, and `PreparedMesh::new`.
//!
//! ```text
//! cargo run --release -p isocorr --example load_probe -- MESH [REPS]
//! cargo run --release -p isocorr --example load_probe -- --loop plain|fast|parse|prepare MESH N
//! cargo run --release -p isocorr --example load_probe -- --write MESH DIR
//! ```
//!
//! `--loop` reads, parses and validates MESH N times the plain way (the
//! readers and validation without their fast paths) or the usual way, or only parses it (`parse`: the fast paths, no validation; `prepare`: PreparedMesh::new N times), and
//! nothing else: for `perf stat -e task-clock`, which counts CPU time and
//! so is steadier than wall time on a busy machine. `--write` writes MESH
//! as DIR/mesh.obj, mesh-le.ply, mesh-be.ply and mesh-ascii.ply, for timing
//! the other formats on the same mesh.

use isocorr::mesh::io::{
    parse_bytes, parse_bytes_plain, read_mesh, to_obj, to_ply, write_atomic, Format, PlyEncoding,
};
use isocorr::mesh::{validate, validate_plain, LoadOptions};
use isocorr::pipeline::PreparedMesh;
use isocorr::Parallelism;
use std::path::Path;
use std::time::Instant;

/// Median wall milliseconds of `reps` calls of `f`.
fn median_ms<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(f());
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opts = LoadOptions::default();
    if args.first().map(String::as_str) == Some("--write") {
        let (mesh, dir) = (Path::new(&args[1]), Path::new(&args[2]));
        let m = read_mesh(mesh, &opts)
            .unwrap_or_else(|e| panic!("{e}"))
            .mesh;
        std::fs::create_dir_all(dir).expect("output directory");
        let files: [(&str, Vec<u8>); 4] = [
            ("mesh.obj", to_obj(&m)),
            ("mesh-le.ply", to_ply(&m, PlyEncoding::BinaryLittleEndian)),
            ("mesh-be.ply", to_ply(&m, PlyEncoding::BinaryBigEndian)),
            ("mesh-ascii.ply", to_ply(&m, PlyEncoding::Ascii)),
        ];
        for (name, bytes) in files {
            write_atomic(&dir.join(name), &bytes).expect("write");
        }
        return;
    }
    if args.first().map(String::as_str) == Some("--loop") {
        let path = Path::new(&args[2]);
        let format = Format::from_extension(path).expect("a .off, .obj or .ply file");
        let n: usize = args[3].parse().expect("N");
        if args[1] == "prepare" {
            let m = read_mesh(path, &opts).expect("load").mesh;
            for _ in 0..n {
                std::hint::black_box(PreparedMesh::new(m.clone(), Parallelism::Rayon));
            }
            return;
        }
        for _ in 0..n {
            let bytes = std::fs::read(path).expect("read");
            std::hint::black_box(if args[1] == "parse" {
                parse_bytes(&bytes, format).expect("parse")
            } else if args[1] == "plain" {
                let m = parse_bytes_plain(&bytes, format).expect("parse").0;
                validate_plain(m, &opts).expect("valid").0
            } else {
                read_mesh(path, &opts).expect("load").mesh
            });
        }
        return;
    }
    let path = Path::new(&args[0]);
    let reps: usize = args.get(1).map_or(9, |r| r.parse().expect("REPS"));
    let format = Format::from_extension(path).expect("a .off, .obj or .ply file");
    let bytes = std::fs::read(path).expect("read");
    let read = median_ms(reps, || std::fs::read(path).expect("read"));
    let plain = median_ms(reps, || parse_bytes_plain(&bytes, format).expect("parse"));
    let parse = median_ms(reps, || parse_bytes(&bytes, format).expect("parse"));
    let mesh = parse_bytes(&bytes, format).expect("parse");
    let check_plain = median_ms(reps, || validate_plain(mesh.clone(), &opts).expect("valid"));
    let check = median_ms(reps, || validate(mesh.clone(), &opts).expect("valid"));
    let load = median_ms(reps, || read_mesh(path, &opts).expect("load"));
    let prepare = median_ms(reps, || PreparedMesh::new(mesh.clone(), Parallelism::Rayon));
    println!(
        "{}: V {} F {}  read {read:.2} ms  plain parse {plain:.2}  parse {parse:.2}  plain validate {check_plain:.2}  validate {check:.2}  load {load:.2}  prepare {prepare:.2}",
        path.display(),
        mesh.n_vertices(),
        mesh.n_faces()
    );
}
