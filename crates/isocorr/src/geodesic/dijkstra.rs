//! Dijkstra's algorithm on the edge graph: single source, truncated at a
//! radius, and multi-source with nearest-source labels (geodesic Voronoi
//! cells).
//!
//! Hand-written rather than taken from a graph crate: we need a reusable
//! workspace that resets only what a truncated search touched (COES runs
//! thousands of small searches), and deterministic tie-breaking of labels.

use crate::geometry::Adjacency;
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// Heap entry ordered so that `BinaryHeap` pops the smallest distance
/// first; ties by label, then by vertex, so the order is deterministic.
#[derive(Debug, Clone, Copy)]
struct Entry {
    dist: f64,
    label: u32,
    vertex: u32,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.dist
            .total_cmp(&self.dist)
            .then(o.label.cmp(&self.label))
            .then(o.vertex.cmp(&self.vertex))
    }
}

/// Heap key of vertex `v` at distance `d` ≥ 0: f32 bits high, vertex low.
#[inline]
fn pack(d: f64, v: u32) -> u64 {
    (((d as f32).to_bits() as u64) << 32) | v as u64
}

/// Reusable buffers for repeated Dijkstra runs on one mesh. Between runs
/// only the touched entries are reset, so a small truncated search costs
/// time proportional to what it reaches, not to the mesh size.
#[derive(Debug, Clone)]
pub struct DijkstraWorkspace {
    dist: Vec<f64>,
    touched: Vec<u32>,
    /// Entries packed in one u64: the distance rounded to f32 (whose bit
    /// pattern orders like the value for non-negative numbers) in the high
    /// half, the vertex in the low half. Half the size of an (f64, u32)
    /// entry and one integer compare; measured faster than both that and
    /// a radix heap or an indexed 4-ary heap. See `run` for why the
    /// rounding keeps distances exact.
    heap: BinaryHeap<Reverse<u64>>,
    /// Cyclic bucket queue (see `run_buckets`).
    buckets: Vec<Vec<u32>>,
    /// Distance at which each vertex was last processed (bucket queue).
    done: Vec<f64>,
}

impl DijkstraWorkspace {
    /// Buffers for a mesh of `n` vertices.
    pub fn new(n: usize) -> Self {
        DijkstraWorkspace {
            dist: vec![f64::INFINITY; n],
            touched: Vec::new(),
            heap: BinaryHeap::new(),
            buckets: Vec::new(),
            done: vec![f64::NAN; n],
        }
    }

    fn reset(&mut self) {
        if self.touched.len() * 4 > self.dist.len() {
            self.dist.fill(f64::INFINITY);
            self.done.fill(f64::NAN);
        } else {
            for &v in &self.touched {
                self.dist[v as usize] = f64::INFINITY;
                self.done[v as usize] = f64::NAN;
            }
        }
        self.touched.clear();
        self.heap.clear();
    }

    /// Core loop: settle vertices up to `radius` from `source`; their
    /// distances are in `dist`, the vertices reached in `touched`.
    fn run(&mut self, adj: &Adjacency, source: u32, radius: f64) {
        self.reset();
        self.dist[source as usize] = 0.0;
        self.touched.push(source);
        let width = adj.bucket_width();
        if width > 0.0 {
            self.run_buckets(adj, source, radius, width);
            return;
        }
        // Entries with equal f32 keys may pop out of exact order; a vertex
        // whose f64 distance later drops is pushed and processed again
        // (label-correcting), so the final distances are the exact
        // shortest-path fixpoint, as with a plain f64 heap.
        self.heap.push(Reverse(pack(0.0, source)));
        while let Some(Reverse(entry)) = self.heap.pop() {
            let u = entry as u32;
            let d = self.dist[u as usize];
            if pack(d, u) < entry {
                continue; // stale: u was reached more cheaply since
            }
            let (nb, len) = adj.row(u as usize);
            for (&v, &w) in nb.iter().zip(len) {
                let nd = d + w;
                if nd <= radius && nd < self.dist[v as usize] {
                    if self.dist[v as usize] == f64::INFINITY {
                        self.touched.push(v);
                    }
                    self.dist[v as usize] = nd;
                    self.heap.push(Reverse(pack(nd, v)));
                }
            }
        }
    }

    /// Bucket queue (Dial / Δ-stepping with one thread): vertices are kept
    /// in buckets of distance width `width`, processed bucket by bucket in
    /// any order within a bucket, and re-processed when their distance
    /// drops (label-correcting). The fixpoint reached is the same as
    /// Dijkstra's, bit for bit: each final distance is the minimum over
    /// paths of the same floating-point path sums.
    fn run_buckets(&mut self, adj: &Adjacency, source: u32, radius: f64, width: f64) {
        let inv = 1.0 / width;
        // an edge spans at most this many buckets, so a cyclic array of
        // them never wraps onto a bucket still in use
        let n_buckets = (adj.max_edge_length() * inv) as usize + 2;
        if self.buckets.len() < n_buckets {
            self.buckets.resize_with(n_buckets, Vec::new);
        }
        self.buckets[0].push(source);
        let mut queued = 1usize;
        let mut k = 0usize;
        while queued > 0 {
            let slot = k % n_buckets;
            while let Some(u) = self.buckets[slot].pop() {
                queued -= 1;
                let d = self.dist[u as usize];
                if self.done[u as usize] == d {
                    continue; // already processed at this distance
                }
                self.done[u as usize] = d;
                let (nb, len) = adj.row(u as usize);
                for (&v, &w) in nb.iter().zip(len) {
                    let nd = d + w;
                    if nd <= radius && nd < self.dist[v as usize] {
                        if self.dist[v as usize] == f64::INFINITY {
                            self.touched.push(v);
                        }
                        self.dist[v as usize] = nd;
                        self.buckets[(nd * inv) as usize % n_buckets].push(v);
                        queued += 1;
                    }
                }
            }
            k += 1;
        }
    }

    /// Distances from `source` to every vertex (`INFINITY` if unreachable).
    /// The slice is valid until the next call.
    pub fn field(&mut self, adj: &Adjacency, source: u32) -> &[f64] {
        self.run(adj, source, f64::INFINITY);
        &self.dist
    }

    /// Every vertex within `radius` of `source` (inclusive), with its
    /// distance, in the order the search reached them.
    pub fn ball(&mut self, adj: &Adjacency, source: u32, radius: f64) -> Vec<(u32, f64)> {
        self.run(adj, source, radius);
        self.touched
            .iter()
            .map(|&v| (v, self.dist[v as usize]))
            .collect()
    }

    /// Call `f` for every vertex within `radius` of `source` (inclusive).
    pub fn for_each_in_ball(
        &mut self,
        adj: &Adjacency,
        source: u32,
        radius: f64,
        mut f: impl FnMut(u32, f64),
    ) {
        self.run(adj, source, radius);
        for &v in &self.touched {
            f(v, self.dist[v as usize]);
        }
    }
}

/// Single-source distances from `source` to every vertex.
pub fn single_source(adj: &Adjacency, source: u32) -> Vec<f64> {
    DijkstraWorkspace::new(adj.n_vertices())
        .field(adj, source)
        .to_vec()
}

/// Distances from the nearest of several sources, and which one it is:
/// `(dist[v], label[v])` with `label[v]` the index into `sources` of the
/// nearest source (ties go to the lower index), `u32::MAX` if unreachable.
/// The labels are the sources' geodesic Voronoi cells.
pub fn multi_source(adj: &Adjacency, sources: &[u32]) -> (Vec<f64>, Vec<u32>) {
    let n = adj.n_vertices();
    let mut dist = vec![f64::INFINITY; n];
    let mut label = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    for (k, &s) in sources.iter().enumerate() {
        if dist[s as usize] > 0.0 || label[s as usize] > k as u32 {
            dist[s as usize] = 0.0;
            label[s as usize] = label[s as usize].min(k as u32);
        }
    }
    for (k, &s) in sources.iter().enumerate() {
        if label[s as usize] == k as u32 {
            heap.push(Entry {
                dist: 0.0,
                label: k as u32,
                vertex: s,
            });
        }
    }
    while let Some(Entry {
        dist: d,
        label: l,
        vertex: u,
    }) = heap.pop()
    {
        if d > dist[u as usize] || l != label[u as usize] {
            continue;
        }
        let (nb, len) = adj.row(u as usize);
        for (&v, &w) in nb.iter().zip(len) {
            let nd = d + w;
            let vi = v as usize;
            if nd < dist[vi] || (nd == dist[vi] && l < label[vi]) {
                dist[vi] = nd;
                label[vi] = l;
                heap.push(Entry {
                    dist: nd,
                    label: l,
                    vertex: v,
                });
            }
        }
    }
    (dist, label)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth;

    /// Textbook Dijkstra with exact f64 keys, to check the packed-key heap.
    fn reference(adj: &Adjacency, source: u32) -> Vec<f64> {
        let mut dist = vec![f64::INFINITY; adj.n_vertices()];
        let mut heap = BinaryHeap::new();
        dist[source as usize] = 0.0;
        heap.push(Entry {
            dist: 0.0,
            label: 0,
            vertex: source,
        });
        while let Some(Entry {
            dist: d, vertex: u, ..
        }) = heap.pop()
        {
            if d > dist[u as usize] {
                continue;
            }
            let (nb, len) = adj.row(u as usize);
            for (&v, &w) in nb.iter().zip(len) {
                if d + w < dist[v as usize] {
                    dist[v as usize] = d + w;
                    heap.push(Entry {
                        dist: d + w,
                        label: 0,
                        vertex: v,
                    });
                }
            }
        }
        dist
    }

    #[test]
    fn packed_heap_equals_textbook_dijkstra_bit_for_bit() {
        // the creature, plus a mesh with zero-length edges (duplicate vertex
        // positions), where f32 keys tie and vertices get re-processed
        let mut dup = synth::plane_grid(30, 30, 1.0, 1.0);
        for p in dup.positions.iter_mut() {
            p[0] = (p[0] * 10.0).round() / 10.0;
        }
        for m in [synth::creature(&synth::Pose::numbered(2)), dup] {
            let adj = Adjacency::from_mesh(&m);
            let mut ws = DijkstraWorkspace::new(adj.n_vertices());
            for s in (0..adj.n_vertices() as u32).step_by(97) {
                let got = ws.field(&adj, s).to_vec();
                let want = reference(&adj, s);
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "source {s}"
                );
            }
        }
    }

    #[test]
    fn ball_is_the_truncated_field() {
        let m = synth::creature(&synth::Pose::rest());
        let adj = Adjacency::from_mesh(&m);
        let full = reference(&adj, 123);
        let mut ws = DijkstraWorkspace::new(adj.n_vertices());
        let ball = ws.ball(&adj, 123, 0.3);
        let inside = full.iter().filter(|&&d| d <= 0.3).count();
        assert_eq!(ball.len(), inside);
        assert!(ball.iter().all(|&(v, d)| d == full[v as usize]));
    }
}
