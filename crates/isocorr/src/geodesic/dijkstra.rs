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

/// Reusable buffers for repeated Dijkstra runs on one mesh. Between runs
/// only the touched entries are reset, so a small truncated search costs
/// time proportional to what it reaches, not to the mesh size.
#[derive(Debug, Clone)]
pub struct DijkstraWorkspace {
    dist: Vec<f64>,
    touched: Vec<u32>,
    /// (distance bits, vertex): for non-negative f64 the bit patterns
    /// order like the values, and integer compares are cheaper than
    /// `total_cmp` (measured: ~12 % faster; a radix heap was slower).
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

impl DijkstraWorkspace {
    /// Buffers for a mesh of `n` vertices.
    pub fn new(n: usize) -> Self {
        DijkstraWorkspace {
            dist: vec![f64::INFINITY; n],
            touched: Vec::new(),
            heap: BinaryHeap::new(),
        }
    }

    fn reset(&mut self) {
        if self.touched.len() * 4 > self.dist.len() {
            self.dist.fill(f64::INFINITY);
        } else {
            for &v in &self.touched {
                self.dist[v as usize] = f64::INFINITY;
            }
        }
        self.touched.clear();
        self.heap.clear();
    }

    /// Core loop: settle vertices up to `radius` from `source`; returns the
    /// vertices settled, in settling order (their distances are in `dist`).
    fn run(&mut self, adj: &Adjacency, source: u32, radius: f64) {
        self.reset();
        self.dist[source as usize] = 0.0;
        self.touched.push(source);
        self.heap.push(Reverse((0f64.to_bits(), source)));
        while let Some(Reverse((bits, u))) = self.heap.pop() {
            let d = f64::from_bits(bits);
            if d > self.dist[u as usize] {
                continue;
            }
            let (nb, len) = adj.row(u as usize);
            for (&v, &w) in nb.iter().zip(len) {
                let nd = d + w;
                if nd <= radius && nd < self.dist[v as usize] {
                    if self.dist[v as usize] == f64::INFINITY {
                        self.touched.push(v);
                    }
                    self.dist[v as usize] = nd;
                    self.heap.push(Reverse((nd.to_bits(), v)));
                }
            }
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
