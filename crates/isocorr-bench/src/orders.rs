//! `isocorr-bench orders`: one Dijkstra field's cost under different vertex
//! orders of the same graph (issue 12, Session 9: the graph out of cache on
//! raw-scan-sized meshes). Each order runs the field on the renumbered
//! graph and maps it back ([`DijkstraWorkspace::field_in`]); every field is
//! checked bit for bit against the graph's own order.

use isocorr::geodesic::dijkstra::{DijkstraWorkspace, Queue};
use isocorr::geodesic::distance_fields;
use isocorr::geometry::{bfs_order, rcm_order, Adjacency, CacheOrder};
use isocorr::mesh::{TriMesh, VertexId};
use isocorr::Parallelism;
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

/// The orders' table over `meshes`.
pub fn run(meshes: Vec<(String, TriMesh)>) {
    println!("| mesh | V | order | mean edge gap | ms per field (1 thread, best of 5, incl. map back) | ns / (V log2 V) | all threads, `distance_fields`, ms per field | order build ms |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, m) in meshes {
        let n = m.n_vertices();
        let adj = Adjacency::from_mesh(&m).in_own_order();
        let sources: Vec<u32> = (0..12).map(|k| ((k * n) / 12) as u32).collect();
        let many: Vec<VertexId> = (0..48).map(|k| VertexId(((k * n) / 48) as u32)).collect();
        let queue = Queue::for_graph(&adj);
        let mut ws = DijkstraWorkspace::new(n);
        let (ms0, want) = time_fields(&sources, 5, |s| {
            ws.plain_field_with(&adj, s, queue).to_vec()
        });
        let vlog = n as f64 * (n as f64).log2();
        let all = |a: &Adjacency| {
            let t = Instant::now();
            std::hint::black_box(distance_fields(a, &many, Parallelism::Rayon));
            t.elapsed().as_secs_f64() * 1e3 / many.len() as f64
        };
        println!(
            "| {name} | {n} | as is | {:.0} | {ms0:.2} | {:.2} | {:.2} | |",
            adj.mean_edge_gap(),
            ms0 * 1e6 / vlog,
            all(&adj)
        );
        type OrderFn = fn(&TriMesh, &Adjacency) -> Vec<u32>;
        let orders: [(&str, OrderFn); 3] = [
            ("BFS", |_, a| bfs_order(a)),
            ("RCM", |_, a| rcm_order(a)),
            ("Morton", |m, _| morton_order(m)),
        ];
        for (oname, of) in orders {
            let t = Instant::now();
            let order = of(&m, &adj);
            let c: CacheOrder = adj.renumbered(order.clone());
            let t_order = t.elapsed().as_secs_f64() * 1e3;
            let (ms, got) = time_fields(&sources, 5, |s| ws.field_in(&c, s, queue).to_vec());
            assert!(
                want.iter()
                    .flatten()
                    .zip(got.iter().flatten())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{name} {oname}: the fields differ"
            );
            let cached = adj.with_cache_order(order);
            println!(
                "| {name} | {n} | {oname} | {:.0} | {ms:.2} | {:.2} | {:.2} | {t_order:.1} |",
                c.graph.mean_edge_gap(),
                ms * 1e6 / vlog,
                all(&cached),
            );
        }
    }
}
