//! Cost of `eval::dense_measures` on a real 25K-vertex pair (TOSCA cat0 →
//! cat2, identity truth, fast-marching truth): a good dense map (the truth
//! moved one or three edges), and a flipped one (each vertex sent to the
//! true target of its mirror image), with the default far-vertex sample and
//! exactly.

use isocorr::eval::{dense_measures, DenseMeasureOptions, DenseTruth, GroundTruth};
use isocorr::geodesic::{GeodesicSolver, Method};
use isocorr::geometry::{surface_area, Adjacency};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{TriMesh, VertexId};
use isocorr::Parallelism;
use std::time::Instant;

/// Each vertex moved `steps` edges along the mesh (a deterministic walk).
fn walked(adj: &Adjacency, steps: usize) -> Vec<VertexId> {
    (0..adj.n_vertices())
        .map(|v| {
            let mut u = v;
            for k in 0..steps {
                let (nb, _) = adj.row(u);
                if nb.is_empty() {
                    break;
                }
                u = nb[(v + k) % nb.len()] as usize;
            }
            VertexId(u as u32)
        })
        .collect()
}

/// The mirror image of each vertex of `m` (reflected through the plane
/// through the centroid, across the coordinate axis that makes the mesh most
/// symmetric), as its nearest vertex.
fn mirror(m: &TriMesh) -> Vec<VertexId> {
    let p = &m.positions;
    let n = p.len() as f64;
    let c: Vec<f64> = (0..3)
        .map(|k| p.iter().map(|q| q[k]).sum::<f64>() / n)
        .collect();
    let nearest = |q: [f64; 3]| {
        let d2 = |a: &[f64; 3]| (0..3).map(|k| (a[k] - q[k]).powi(2)).sum::<f64>();
        (0..p.len())
            .min_by(|&a, &b| d2(&p[a]).total_cmp(&d2(&p[b])))
            .unwrap()
    };
    let reflect = |q: [f64; 3], axis: usize| {
        let mut r = q;
        r[axis] = 2.0 * c[axis] - q[axis];
        r
    };
    let misfit = |axis: usize| {
        (0..p.len())
            .step_by(50)
            .map(|v| {
                let r = reflect(p[v], axis);
                let w = nearest(r);
                (0..3).map(|k| (p[w][k] - r[k]).powi(2)).sum::<f64>().sqrt()
            })
            .sum::<f64>()
    };
    let axis = (0..3)
        .min_by(|&a, &b| misfit(a).total_cmp(&misfit(b)))
        .unwrap();
    use rayon::prelude::*;
    (0..p.len())
        .into_par_iter()
        .map(|v| VertexId(nearest(reflect(p[v], axis)) as u32))
        .collect()
}

/// CPU seconds this process has used, all threads (Linux; NaN elsewhere):
/// on a shared machine a steadier measure of the work than wall time.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            // fields after the command's closing parenthesis; utime and
            // stime are the 14th and 15th fields, in clock ticks (100 Hz)
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            Some((f[11].parse::<f64>().ok()? + f[12].parse::<f64>().ok()?) / 100.0)
        })
        .unwrap_or(f64::NAN)
}

pub fn run() {
    let dir = crate::data_dir();
    let load = |f: &str| read_mesh(&dir.join(f), &Default::default()).unwrap().mesh;
    let (source, target) = (load("tosca/cat0.off"), load("tosca/cat2.off"));
    let adj = Adjacency::from_mesh(&target);
    let solver = GeodesicSolver::new(Method::FastMarching, &target, &adj);
    let truth = GroundTruth::Identity;
    let on = DenseTruth {
        target: &target,
        solver: &solver,
        truth: &truth,
        target_area: surface_area(&target),
        target_diameter: 1.0,
        radius: 1.0,
    };
    let maps = [
        ("truth moved 1 edge", walked(&adj, 1)),
        ("truth moved 3 edges", walked(&adj, 3)),
        ("flipped (mirror)", mirror(&source)),
    ];
    println!(
        "cat0 → cat2, {} vertices, fast marching, {} threads",
        source.n_vertices(),
        rayon::current_num_threads()
    );
    println!("| map | far-vertex fields | Princeton | ≤ 0.25 | far | measured | wall s | CPU s |");
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    for (name, map) in &maps {
        for (label, opts) in [
            ("default (≤ 2000)", DenseMeasureOptions::default()),
            (
                "all (exact)",
                DenseMeasureOptions {
                    max_far_fields: None,
                },
            ),
        ] {
            let (start, cpu) = (Instant::now(), cpu_seconds());
            let m = dense_measures(map, &source, &on, &opts, Parallelism::Rayon)
                .unwrap()
                .unwrap();
            let s = start.elapsed().as_secs_f64();
            let c = cpu_seconds() - cpu;
            println!(
                "| {name} | {label} | {:.4} | {:.1} % | {} | {} | {s:.2} | {c:.2} |",
                m.ground_truth.princeton_mean,
                100.0 * m.ground_truth.princeton_le_025,
                m.far_vertices,
                m.far_sampled
            );
            if m.far_vertices <= 2000 {
                break; // the two are the same run
            }
        }
    }
}
