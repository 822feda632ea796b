//! Measurement probe for the base frames' normals (issue 12): the median
//! wall time of `geometry::oriented_vertex_normals` on a mesh — orienting a
//! copy's faces consistently, then area-weighted vertex normals — which
//! `match` runs for both meshes inside its EM stage.
//!
//! ```text
//! cargo run --release -p isocorr --example orient_probe -- MESH [REPS]
//! ```
//!
//! Prints the median milliseconds and a checksum of the normals and the
//! report (so two builds can be compared for identical output).

use isocorr::geometry::oriented_vertex_normals;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!("usage: orient_probe MESH [REPS]");
        std::process::exit(2);
    };
    let reps: usize = args.get(1).and_then(|r| r.parse().ok()).unwrap_or(21);
    let mesh = match read_mesh(path.as_ref(), &LoadOptions::default()) {
        Ok(loaded) => loaded.mesh,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(3);
        }
    };
    let mut times: Vec<f64> = Vec::with_capacity(reps);
    let mut last = None;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let out = oriented_vertex_normals(&mesh);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        last = Some(out);
    }
    times.sort_by(f64::total_cmp);
    let (normals, report) = last.expect("at least one repeat");
    // a checksum of every bit of the output
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut mix = |x: u64| h = (h ^ x).wrapping_mul(0x100_0000_01b3);
    for n in &normals {
        n.iter().for_each(|c| mix(c.to_bits()));
    }
    report.flipped.iter().for_each(|&f| mix(u64::from(f)));
    mix(report.components as u64);
    mix(report.turned_outward as u64);
    mix(report.non_orientable as u64);
    println!(
        "{path}: {} vertices, {} faces; median {:.2} ms over {reps} (min {:.2}); flipped {}, components {}; checksum {h:016x}",
        mesh.n_vertices(),
        mesh.faces.len(),
        times[times.len() / 2],
        times[0],
        report.flipped.len(),
        report.components,
    );
}
