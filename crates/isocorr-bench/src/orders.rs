//! `isocorr-bench orders`: one Dijkstra field's cost under different vertex
//! orders of the same graph (issue 12, Session 9: the graph out of cache on
//! raw-scan-sized meshes). Each order runs the field on the renumbered
//! graph and maps it back ([`DijkstraWorkspace::field_in`]); every field is
//! checked bit for bit against the graph's own order.

use isocorr::geodesic::dijkstra::{DijkstraWorkspace, Queue};
use isocorr::geometry::{bfs_order, rcm_order, Adjacency, CacheOrder};
use isocorr::mesh::TriMesh;
use std::time::Instant;

/// `m` with vertex `order[i]` renumbered `i`.
pub fn renumbered(m: &TriMesh, order: &[u32]) -> TriMesh {
    let mut rank = vec![0u32; order.len()];
    for (i, &v) in order.iter().enumerate() {
        rank[v as usize] = i as u32;
    }
    TriMesh {
        positions: order.iter().map(|&v| m.positions[v as usize]).collect(),
        faces: m
            .faces
            .iter()
            .map(|f| f.map(|v| rank[v as usize]))
            .collect(),
    }
}

/// A fixed pseudo-random permutation (xorshift Fisher–Yates): a raw file's
/// worst case.
pub fn random_order(n: usize, seed: u64) -> Vec<u32> {
    let mut s = seed | 1;
    let mut o: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        o.swap(i, (s % (i as u64 + 1)) as usize);
    }
    o
}

/// Z-order (Morton) of the positions quantised to 2²¹ cells per axis of
/// the bounding box.
fn morton_order(m: &TriMesh) -> Vec<u32> {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in &m.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let spread = |x: u64| {
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    let mut keys: Vec<(u64, u32)> = m
        .positions
        .iter()
        .enumerate()
        .map(|(v, p)| {
            let mut key = 0;
            for k in 0..3 {
                let t = if hi[k] > lo[k] {
                    (p[k] - lo[k]) / (hi[k] - lo[k])
                } else {
                    0.0
                };
                key |= spread((t * 2097151.0) as u64) << k;
            }
            (key, v as u32)
        })
        .collect();
    keys.sort_unstable();
    keys.into_iter().map(|k| k.1).collect()
}

/// Best of `reps` ms per field, one thread, and the fields.
fn time_fields(
    sources: &[u32],
    reps: usize,
    mut field: impl FnMut(u32) -> Vec<f64>,
) -> (f64, Vec<Vec<f64>>) {
    let out: Vec<Vec<f64>> = sources.iter().map(|&s| field(s)).collect();
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        for &s in sources {
            std::hint::black_box(field(s));
        }
        best = best.min(t.elapsed().as_secs_f64() * 1e3 / sources.len() as f64);
    }
    (best, out)
}

/// The orders' table over `meshes`: every order timed in turn, round
/// after round (the machine's load moves between rounds), best round kept.
pub fn run(meshes: Vec<(String, TriMesh)>) {
    println!("| mesh | V | order | mean edge gap | ms per field (1 thread, best of 5 interleaved rounds, incl. map back) | ns / (V log2 V) | order + renumbering ms |");
    println!("|---|---|---|---|---|---|---|");
    for (name, m) in meshes {
        let n = m.n_vertices();
        let adj = Adjacency::from_mesh(&m).in_own_order();
        let sources: Vec<u32> = (0..12).map(|k| ((k * n) / 12) as u32).collect();
        let queue = Queue::for_graph(&adj);
        let mut ws = DijkstraWorkspace::new(n);
        let want: Vec<Vec<f64>> = sources
            .iter()
            .map(|&s| ws.plain_field_with(&adj, s, queue).to_vec())
            .collect();
        type OrderFn = fn(&TriMesh, &Adjacency) -> Vec<u32>;
        let orders: [(&str, OrderFn); 3] = [
            ("BFS", |_, a| bfs_order(a)),
            ("RCM (used)", |_, a| rcm_order(a)),
            ("Morton", |m, _| morton_order(m)),
        ];
        let mut built: Vec<(&str, CacheOrder, f64)> = Vec::new();
        for (oname, of) in orders {
            let t = Instant::now();
            let c = adj.renumbered(of(&m, &adj));
            built.push((oname, c, t.elapsed().as_secs_f64() * 1e3));
        }
        for (oname, c, _) in &built {
            for (s, w) in sources.iter().zip(&want) {
                let got = ws.field_in(c, *s, queue);
                assert!(
                    got.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{name} {oname}: the fields differ"
                );
            }
        }
        let mut best = vec![f64::INFINITY; 1 + built.len()];
        for _ in 0..5 {
            best[0] = best[0].min(
                time_fields(&sources, 1, |s| {
                    std::hint::black_box(ws.plain_field_with(&adj, s, queue));
                    Vec::new()
                })
                .0,
            );
            for (k, (_, c, _)) in built.iter().enumerate() {
                best[k + 1] = best[k + 1].min(
                    time_fields(&sources, 1, |s| {
                        std::hint::black_box(ws.field_in(c, s, queue));
                        Vec::new()
                    })
                    .0,
                );
            }
        }
        let vlog = n as f64 * (n as f64).log2();
        println!(
            "| {name} | {n} | as is | {:.0} | {:.2} | {:.2} | |",
            adj.mean_edge_gap(),
            best[0],
            best[0] * 1e6 / vlog
        );
        for (k, (oname, c, t)) in built.iter().enumerate() {
            println!(
                "| {name} | {n} | {oname} | {:.0} | {:.2} | {:.2} | {t:.1} |",
                c.graph.mean_edge_gap(),
                best[k + 1],
                best[k + 1] * 1e6 / vlog
            );
        }
    }
}
