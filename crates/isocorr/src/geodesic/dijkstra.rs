//! Dijkstra's algorithm on the edge graph: single source, truncated at a
//! radius, and multi-source with nearest-source labels (geodesic Voronoi
//! cells).
//!
//! Hand-written rather than taken from a graph crate: we need a reusable
//! workspace that resets only what a truncated search touched (COES runs
//! thousands of small searches), and deterministic tie-breaking of labels.
//!
//! # Renumbering
//!
//! Full fields ([`DijkstraWorkspace::field`], and the batches of
//! [`super::lanes`]) run on the graph's [`CacheOrder`] when it has one
//! (a graph of ≥ 16K vertices numbered far from locally, e.g. a
//! subdivided or shuffled file: [`Adjacency::cache_order`]), a reverse
//! Cuthill–McKee renumbering in which a vertex's neighbours lie close in
//! memory, and are mapped back to the mesh's numbering (one gather of #V
//! distances per field), unless the caller keeps them in that order
//! ([`super::distance_fields_in_cache_order`]: the refinement, which reads
//! each field at a few vertices). The distances are the same floats, bit
//! for bit:
//! D(v) is the least left-to-right rounded sum fl(…fl(0 + w₁)… + w_k)
//! over the edge paths to v, a property of the weighted graph alone,
//! which the renumbering keeps edge for edge (each row's lengths are
//! copied, the same f64s); and every queue here ends at exactly D,
//! whatever order it pops equal keys in (the heap breaks f32 key ties by
//! vertex number, the buckets pop in any order: both label-correcting,
//! see [`super::lanes`]' module docs for why any such order reaches D).
//!
//! Truncated searches ([`DijkstraWorkspace::ball`],
//! [`DijkstraWorkspace::for_each_in_ball`]) and the multi-source LABELS
//! run in the mesh's own numbering. A ball's *order* (the order the search
//! reached its vertices, which callers keep: the refinement's candidate
//! order, hence its ties) depends on the numbering; and a label is not a
//! property of the graph alone when sums round to a tie: a vertex takes
//! the lower label of two equal rounded distances only if both reach it,
//! and which do depends on the order the queue met the vertices before
//! it. Both are cheap next to the full fields (a ball is small; labels
//! run once per call).

use crate::geometry::{Adjacency, CacheOrder};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Which priority queue a Dijkstra run uses. Every choice gives the same
/// distances (and labels), bit for bit; they differ only in speed, which
/// depends on the spread of edge lengths ([`Queue::for_graph`] chooses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Queue {
    /// Binary heap of packed keys: `(d · scale)` rounded to f32 in the high
    /// half, the vertex in the low half. `scale` brings the distances into
    /// f32's range (keys beyond it would all round to infinity and tie, and
    /// the run would degrade to label-correcting in vertex order).
    Heap {
        /// Multiplier applied to distances before rounding them to f32.
        scale: f64,
    },
    /// Cyclic bucket queue with buckets `width` wide (Dial's algorithm,
    /// label-correcting within a bucket). A width that is not positive, or
    /// that would need more than 4096 buckets per longest edge, runs as
    /// [`Queue::heap`].
    Buckets {
        /// Bucket width, in the mesh's length unit (> 0).
        width: f64,
    },
}

/// A bucket queue whose buckets are at most this many times narrower than
/// the shortest edge re-processes few vertices; measured on the anisotropic
/// grid and real meshes (geodesics bench, `queues`), see [`Queue::for_graph`].
const MAX_BUCKETS_PER_LONGEST_EDGE: f64 = 4096.0;

impl Queue {
    /// The heap, scaled so that the longest edge has key length 1: any
    /// distance (at most #V longest edges) then has an f32 key far inside
    /// f32's range, whatever the mesh's unit.
    pub fn heap(adj: &Adjacency) -> Queue {
        let max = adj.max_edge_length();
        let scale = if max > 0.0 && (1.0 / max).is_finite() {
            1.0 / max
        } else {
            1.0
        };
        Queue::Heap { scale }
    }

    /// The queue to use on `adj`, chosen from its edge statistics.
    ///
    /// Within a bucket vertices are processed in any order, so a vertex
    /// can be processed before a neighbour in the same bucket lowers its
    /// distance, and is then processed again. That cannot happen when the
    /// width is at most the shortest edge (Dial's algorithm: every
    /// relaxation lands in a later bucket), and rarely when it is close to
    /// the shortest edges; a width of a fifth of the mean edge, used
    /// before, re-processed every vertex several times on an anisotropic
    /// grid (cells 100 : 1) and was 7× slower than the heap there. So the
    /// width is a fifth of the mean edge but no more than the 5th
    /// percentile of edge lengths (one edge in twenty may be shorter and
    /// cause a re-processing), and the heap is used when the longest edge
    /// would span more than 4096 buckets (too many empty buckets to scan).
    pub fn for_graph(adj: &Adjacency) -> Queue {
        let width = (0.2 * adj.mean_edge_length()).min(adj.short_edge_length());
        if width > 0.0 && adj.max_edge_length() / width <= MAX_BUCKETS_PER_LONGEST_EDGE {
            Queue::Buckets { width }
        } else {
            Queue::heap(adj)
        }
    }
}

impl Queue {
    /// `self`, or the heap when `self` is a bucket queue whose width is not
    /// positive or would need too many buckets on `adj`.
    fn usable(self, adj: &Adjacency) -> Queue {
        match self {
            Queue::Buckets { width }
                if width > 0.0 && adj.max_edge_length() / width <= MAX_BUCKETS_PER_LONGEST_EDGE =>
            {
                self
            }
            Queue::Buckets { .. } => Queue::heap(adj),
            Queue::Heap { scale } if !(scale > 0.0 && scale.is_finite()) => Queue::heap(adj),
            Queue::Heap { .. } => self,
        }
    }
}

/// The bucket queue's cyclic array of buckets `1 / inv` wide on `adj`:
/// its length less one, a power of two (so a slot is a mask, not a
/// division). An edge spans at most `max_edge · inv + 1` buckets, so an
/// array of at least `max_edge · inv + 2` never wraps onto a bucket still
/// in use, and each slot holds the vertices of one bucket only: a longer
/// array changes neither a bucket's contents nor their order.
fn bucket_mask(adj: &Adjacency, inv: f64) -> usize {
    ((adj.max_edge_length() * inv) as usize + 2).next_power_of_two() - 1
}

/// Heap key of vertex `v` at (scaled) distance `d` ≥ 0: f32 bits high,
/// vertex low.
#[inline]
fn pack(d: f64, v: u32) -> u64 {
    (((d as f32).to_bits() as u64) << 32) | v as u64
}

/// Reusable buffers for repeated Dijkstra runs on one mesh. Between runs
/// only the touched entries are reset, so a small truncated search costs
/// time proportional to what it reaches, not to the mesh size. Full
/// fields run in their own kernel on their own buffer (`state`); each
/// kernel's buffers are made on its first run, so a workspace that runs
/// only full fields (the lanes' heads, the base geodesics of a large mesh)
/// holds 16 B per vertex, one that runs both 32 B.
#[derive(Debug, Clone)]
pub struct DijkstraWorkspace {
    /// Vertices of the mesh the truncated kernel's buffers are for.
    n: usize,
    /// The truncated kernel's distances (empty before its first run).
    dist: Vec<f64>,
    /// Nearest-source label per vertex (multi-source runs only).
    label: Vec<u32>,
    touched: Vec<u32>,
    /// Entries packed in one u64 (see [`Queue::Heap`]): half the size of
    /// an (f64, u32) entry and one integer compare; measured faster than
    /// both that and a radix heap or an indexed 4-ary heap. See `run` for
    /// why the rounding keeps distances exact.
    heap: BinaryHeap<Reverse<u64>>,
    /// Cyclic bucket queue (see [`Queue::Buckets`]).
    buckets: Vec<Vec<u32>>,
    /// Distance at which each vertex was last processed (bucket queue);
    /// NaN when not processed since its last improvement (empty before the
    /// truncated kernel's first run).
    done: Vec<f64>,
    /// How many times the last run processed (relaxed the edges of) a
    /// vertex: #reached when no vertex was processed twice.
    processed: usize,
    /// A full field's buffers ([`Self::run_full`]): per vertex its
    /// distance and the distance it was last processed at (the bucket
    /// queue's `done`), side by side, so that popping a vertex reads one
    /// cache line instead of two.
    state: Vec<[f64; 2]>,
    /// A full field's distances handed out: copied from `state`, or
    /// mapped back from a [`CacheOrder`] to the graph's own numbering.
    out: Vec<f64>,
}

impl DijkstraWorkspace {
    /// Buffers for a mesh of `n` vertices (made on first use).
    pub fn new(n: usize) -> Self {
        DijkstraWorkspace {
            n,
            dist: Vec::new(),
            label: Vec::new(),
            touched: Vec::new(),
            heap: BinaryHeap::new(),
            buckets: Vec::new(),
            done: Vec::new(),
            processed: 0,
            state: Vec::new(),
            out: Vec::new(),
        }
    }

    fn reset(&mut self) {
        if self.dist.len() != self.n {
            // the truncated kernel's first run
            self.dist = vec![f64::INFINITY; self.n];
            self.done = vec![f64::NAN; self.n];
            self.touched.clear();
        } else if self.touched.len() * 4 > self.dist.len() {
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
        for b in &mut self.buckets {
            b.clear();
        }
        self.processed = 0;
    }

    /// How many times the last run processed a vertex (equal to the number
    /// of vertices reached when none was processed twice): a measure of the
    /// queue's overhead that does not depend on the machine.
    pub fn processed(&self) -> usize {
        self.processed
    }

    /// Core loop: settle vertices up to `radius` from the sources; their
    /// distances are in `dist`, the vertices reached in `touched`. With
    /// `LABELS`, `sources[k]` starts with label `k` and `label[v]` ends as
    /// the lowest label among the sources nearest to `v`.
    fn run<const LABELS: bool>(
        &mut self,
        adj: &Adjacency,
        sources: &[u32],
        radius: f64,
        queue: Queue,
    ) {
        self.reset();
        if LABELS {
            self.label.clear();
            self.label.resize(adj.n_vertices(), u32::MAX);
        }
        for (k, &s) in sources.iter().enumerate() {
            if self.dist[s as usize] == f64::INFINITY {
                self.touched.push(s);
            }
            self.dist[s as usize] = 0.0;
            if LABELS {
                let l = &mut self.label[s as usize];
                *l = (*l).min(k as u32);
            }
        }
        match queue.usable(adj) {
            Queue::Heap { scale } => self.run_heap::<LABELS>(adj, radius, scale),
            Queue::Buckets { width } => self.run_buckets::<LABELS>(adj, radius, width),
        }
    }

    /// Relax the edges of `u` (at distance `d`), calling `push` for every
    /// neighbour whose distance (or, with `LABELS`, label) improved.
    #[inline(always)]
    fn relax<const LABELS: bool>(
        &mut self,
        adj: &Adjacency,
        u: u32,
        d: f64,
        radius: f64,
        mut push: impl FnMut(&mut Self, u32, f64),
    ) {
        self.processed += 1;
        let (nb, len) = adj.row(u as usize);
        let l = if LABELS { self.label[u as usize] } else { 0 };
        for (&v, &w) in nb.iter().zip(len) {
            let nd = d + w;
            let vi = v as usize;
            if nd > radius {
                continue;
            }
            let better = nd < self.dist[vi];
            if better || (LABELS && nd == self.dist[vi] && l < self.label[vi]) {
                if self.dist[vi] == f64::INFINITY {
                    self.touched.push(v);
                }
                self.dist[vi] = nd;
                if LABELS {
                    self.label[vi] = l;
                    // processed before at this distance, but with a worse
                    // label: process again
                    self.done[vi] = f64::NAN;
                }
                push(self, v, nd);
            }
        }
    }

    /// Entries with equal f32 keys may pop out of exact order; a vertex
    /// whose f64 distance later drops is pushed and processed again
    /// (label-correcting), so the final distances are the exact
    /// shortest-path fixpoint, as with a plain f64 heap.
    fn run_heap<const LABELS: bool>(&mut self, adj: &Adjacency, radius: f64, scale: f64) {
        for &s in &self.touched {
            self.heap.push(Reverse(pack(0.0, s)));
        }
        while let Some(Reverse(entry)) = self.heap.pop() {
            let u = entry as u32;
            let d = self.dist[u as usize];
            if pack(d * scale, u) < entry {
                continue; // stale: u was reached more cheaply since
            }
            self.relax::<LABELS>(adj, u, d, radius, |ws, v, nd| {
                ws.heap.push(Reverse(pack(nd * scale, v)))
            });
        }
    }

    /// Bucket queue (Dial / Δ-stepping with one thread): vertices are kept
    /// in buckets of distance width `width`, processed bucket by bucket in
    /// any order within a bucket, and re-processed when their distance
    /// drops (label-correcting). The fixpoint reached is the same as
    /// Dijkstra's, bit for bit: each final distance is the minimum over
    /// paths of the same floating-point path sums.
    fn run_buckets<const LABELS: bool>(&mut self, adj: &Adjacency, radius: f64, width: f64) {
        let inv = 1.0 / width;
        let mask = bucket_mask(adj, inv);
        if self.buckets.len() <= mask {
            self.buckets.resize_with(mask + 1, Vec::new);
        }
        let mut queued = self.touched.len();
        self.buckets[0].extend_from_slice(&self.touched);
        let mut k = 0usize;
        while queued > 0 {
            let slot = k & mask;
            while let Some(u) = self.buckets[slot].pop() {
                queued -= 1;
                let d = self.dist[u as usize];
                if self.done[u as usize] == d {
                    continue; // already processed at this distance
                }
                self.done[u as usize] = d;
                self.relax::<LABELS>(adj, u, d, radius, |ws, v, nd| {
                    ws.buckets[(nd * inv) as usize & mask].push(v);
                    queued += 1;
                });
            }
            k += 1;
        }
    }

    /// Full field from `source` (no radius, no labels) into `state`:
    /// `state[v][0]` is the distance. The same relaxations as
    /// [`Self::run`]'s (so the same distances, bit for bit: module docs),
    /// without what only truncated runs need (the `touched` list, the
    /// radius test): each vertex's distance and `done` side by side, and
    /// every vertex reset at the start.
    fn run_full(&mut self, adj: &Adjacency, source: u32, queue: Queue) {
        self.processed = 0;
        self.state.clear();
        self.state
            .resize(adj.n_vertices(), [f64::INFINITY, f64::NAN]);
        self.state[source as usize][0] = 0.0;
        match queue.usable(adj) {
            Queue::Heap { scale } => self.full_heap(adj, source, scale),
            Queue::Buckets { width } => self.full_buckets(adj, source, width),
        }
    }

    /// [`Self::run_heap`] on `state`.
    fn full_heap(&mut self, adj: &Adjacency, source: u32, scale: f64) {
        let Self {
            state,
            heap,
            processed,
            ..
        } = self;
        heap.clear();
        heap.push(Reverse(pack(0.0, source)));
        while let Some(Reverse(entry)) = heap.pop() {
            let u = entry as u32;
            let d = state[u as usize][0];
            if pack(d * scale, u) < entry {
                continue; // stale: u was reached more cheaply since
            }
            *processed += 1;
            let (nb, len) = adj.row(u as usize);
            for (&v, &w) in nb.iter().zip(len) {
                let nd = d + w;
                let dv = &mut state[v as usize][0];
                if nd < *dv {
                    *dv = nd;
                    heap.push(Reverse(pack(nd * scale, v)));
                }
            }
        }
    }

    /// [`Self::run_buckets`] on `state`.
    fn full_buckets(&mut self, adj: &Adjacency, source: u32, width: f64) {
        let inv = 1.0 / width;
        let mask = bucket_mask(adj, inv);
        let Self {
            state,
            buckets,
            processed,
            ..
        } = self;
        if buckets.len() <= mask {
            buckets.resize_with(mask + 1, Vec::new);
        }
        for b in buckets.iter_mut() {
            b.clear();
        }
        buckets[0].push(source);
        let mut queued = 1usize;
        let mut k = 0usize;
        while queued > 0 {
            let slot = k & mask;
            while let Some(u) = buckets[slot].pop() {
                queued -= 1;
                let su = &mut state[u as usize];
                let d = su[0];
                if su[1] == d {
                    continue; // already processed at this distance
                }
                su[1] = d;
                *processed += 1;
                let (nb, len) = adj.row(u as usize);
                for (&v, &w) in nb.iter().zip(len) {
                    let nd = d + w;
                    let dv = &mut state[v as usize][0];
                    if nd < *dv {
                        *dv = nd;
                        buckets[(nd * inv) as usize & mask].push(v);
                        queued += 1;
                    }
                }
            }
            k += 1;
        }
    }

    /// Distances from `source` to every vertex (`INFINITY` if unreachable).
    /// The slice is valid until the next call. Run in `adj`'s
    /// [`Adjacency::cache_order`] when it has one (module docs).
    pub fn field(&mut self, adj: &Adjacency, source: u32) -> &[f64] {
        self.field_with(adj, source, Queue::for_graph(adj))
    }

    /// [`field`](Self::field) with a given queue (the result is the same
    /// for every queue; this is for tests and benchmarks). Run in `adj`'s
    /// [`Adjacency::cache_order`] when it has one, and mapped back.
    pub fn field_with(&mut self, adj: &Adjacency, source: u32, queue: Queue) -> &[f64] {
        match adj.cache_order() {
            Some(c) => self.field_in(c, source, queue),
            None => self.plain_field_with(adj, source, queue),
        }
    }

    /// [`field_with`](Self::field_with) in `adj`'s own numbering, never
    /// renumbered (for tests and benchmarks: the same distances).
    pub fn plain_field_with(&mut self, adj: &Adjacency, source: u32, queue: Queue) -> &[f64] {
        self.run_full(adj, source, queue);
        self.out.clear();
        self.out.extend(self.state.iter().map(|s| s[0]));
        &self.out
    }

    /// The field from `source` (a vertex of the original graph) run on
    /// `c.graph` and returned in the original numbering: #V distances,
    /// bit for bit [`plain_field_with`](Self::plain_field_with)'s on the
    /// original graph (module docs, "Renumbering").
    pub fn field_in(&mut self, c: &CacheOrder, source: u32, queue: Queue) -> &[f64] {
        self.run_full(&c.graph, c.rank[source as usize], queue);
        let state = &self.state;
        self.out.clear();
        self.out
            .extend(c.rank.iter().map(|&r| state[r as usize][0]));
        &self.out
    }

    /// Every vertex within `radius` of `source` (inclusive), with its
    /// distance, in the order the search reached them.
    pub fn ball(&mut self, adj: &Adjacency, source: u32, radius: f64) -> Vec<(u32, f64)> {
        self.run::<false>(adj, &[source], radius, Queue::for_graph(adj));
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
        self.run::<false>(adj, &[source], radius, Queue::for_graph(adj));
        for &v in &self.touched {
            f(v, self.dist[v as usize]);
        }
    }

    /// [`multi_source`] with a given queue, into this workspace's buffers:
    /// `(dist, label)`, valid until the next call.
    pub fn multi_source_with(
        &mut self,
        adj: &Adjacency,
        sources: &[u32],
        queue: Queue,
    ) -> (&[f64], &[u32]) {
        self.run::<true>(adj, sources, f64::INFINITY, queue);
        (&self.dist, &self.label)
    }
}

impl DijkstraWorkspace {
    /// The distances from `source` to `targets`, in their order: bit for
    /// bit [`field`](Self::field)`(adj, source)` at them, from a search
    /// that stops once every target is settled (the base-to-base rows of
    /// a mesh whose fields are not kept: `BaseGeodesics`). Run in `adj`'s
    /// [`Adjacency::cache_order`] when it has one, as `field` is.
    ///
    /// With the bucket queue, once bucket k is drained every vertex whose
    /// shortest rounded distance D lies in a bucket ≤ k holds D (the queue
    /// is label-correcting: a vertex in bucket k can only be lowered from
    /// buckets ≤ k, all of them done); a target whose current distance is
    /// in a bucket ≤ k has D at most that, so it holds D. The heap (f32
    /// keys popped out of exact order) has no such moment here: it runs
    /// the whole field.
    pub fn distances_to(&mut self, adj: &Adjacency, source: u32, targets: &[u32]) -> Vec<f64> {
        self.distances_to_with(adj, source, targets, Queue::for_graph(adj))
    }

    /// [`distances_to`](Self::distances_to) with a given queue (for tests).
    pub fn distances_to_with(
        &mut self,
        adj: &Adjacency,
        source: u32,
        targets: &[u32],
        queue: Queue,
    ) -> Vec<f64> {
        let renumbered: Vec<u32>;
        let (adj, source, targets) = match adj.cache_order() {
            Some(c) => {
                renumbered = targets.iter().map(|&t| c.rank[t as usize]).collect();
                (&c.graph, c.rank[source as usize], &renumbered[..])
            }
            None => (adj, source, targets),
        };
        match queue.usable(adj) {
            Queue::Buckets { width } => {
                self.processed = 0;
                self.state.clear();
                self.state
                    .resize(adj.n_vertices(), [f64::INFINITY, f64::NAN]);
                self.state[source as usize][0] = 0.0;
                self.buckets_until_settled(adj, source, width, targets);
            }
            heap => self.run_full(adj, source, heap),
        }
        targets.iter().map(|&t| self.state[t as usize][0]).collect()
    }

    /// [`Self::full_buckets`], stopped after the first bucket at whose end
    /// every target is settled (see [`Self::distances_to`]).
    fn buckets_until_settled(&mut self, adj: &Adjacency, source: u32, width: f64, targets: &[u32]) {
        let inv = 1.0 / width;
        let mask = bucket_mask(adj, inv);
        let Self {
            state,
            buckets,
            processed,
            ..
        } = self;
        if buckets.len() <= mask {
            buckets.resize_with(mask + 1, Vec::new);
        }
        for b in buckets.iter_mut() {
            b.clear();
        }
        buckets[0].push(source);
        let mut pending: Vec<u32> = targets.to_vec();
        // the bucket at whose end `pending` is next looked at: a lower
        // bound on the buckets of the reached targets' distances, which
        // only fall, so a check is at worst late (more work, same result);
        // while some target is unreached, every few buckets
        let mut next_check = 0usize;
        let mut queued = 1usize;
        let mut k = 0usize;
        while queued > 0 {
            let slot = k & mask;
            while let Some(u) = buckets[slot].pop() {
                queued -= 1;
                let su = &mut state[u as usize];
                let d = su[0];
                if su[1] == d {
                    continue; // already processed at this distance
                }
                su[1] = d;
                *processed += 1;
                let (nb, len) = adj.row(u as usize);
                for (&v, &w) in nb.iter().zip(len) {
                    let nd = d + w;
                    let dv = &mut state[v as usize][0];
                    if nd < *dv {
                        *dv = nd;
                        buckets[(nd * inv) as usize & mask].push(v);
                        queued += 1;
                    }
                }
            }
            if k >= next_check {
                // bucket k is drained: a target in a bucket ≤ k is settled
                pending.retain(|&t| {
                    let d = state[t as usize][0];
                    !(d.is_finite() && (d * inv) as usize <= k)
                });
                if pending.is_empty() {
                    return;
                }
                next_check = pending
                    .iter()
                    .map(|&t| {
                        let d = state[t as usize][0];
                        if d.is_finite() {
                            (d * inv) as usize
                        } else {
                            k + 8
                        }
                    })
                    .min()
                    .unwrap_or(k + 1)
                    .max(k + 1);
            }
            k += 1;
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
    let mut ws = DijkstraWorkspace::new(adj.n_vertices());
    let (d, l) = ws.multi_source_with(adj, sources, Queue::for_graph(adj));
    (d.to_vec(), l.to_vec())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::mesh::TriMesh;
    use crate::synth;
    use std::cmp::Ordering;

    /// Textbook Dijkstra with exact f64 keys (ties by vertex), to check the
    /// packed-key heap and the bucket queue.
    fn reference(adj: &Adjacency, source: u32) -> Vec<f64> {
        #[derive(PartialEq)]
        struct Key(f64, u32);
        impl Eq for Key {}
        impl PartialOrd for Key {
            fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
                Some(self.cmp(o))
            }
        }
        impl Ord for Key {
            fn cmp(&self, o: &Self) -> Ordering {
                self.0.total_cmp(&o.0).then(self.1.cmp(&o.1))
            }
        }
        let mut dist = vec![f64::INFINITY; adj.n_vertices()];
        let mut heap = BinaryHeap::new();
        dist[source as usize] = 0.0;
        heap.push(Reverse(Key(0.0, source)));
        while let Some(Reverse(Key(d, u))) = heap.pop() {
            if d > dist[u as usize] {
                continue;
            }
            let (nb, len) = adj.row(u as usize);
            for (&v, &w) in nb.iter().zip(len) {
                if d + w < dist[v as usize] {
                    dist[v as usize] = d + w;
                    heap.push(Reverse(Key(d + w, v)));
                }
            }
        }
        dist
    }

    fn scaled(mut m: TriMesh, s: f64) -> TriMesh {
        for p in m.positions.iter_mut() {
            *p = p.map(|x| x * s);
        }
        m
    }

    /// An anisotropic mesh: a thin torus whose edges around the tube are
    /// 1000 times shorter than those along it.
    fn anisotropic() -> TriMesh {
        synth::torus(1.0, 0.001, 100, 100)
    }

    /// Meshes that stress the queues: the creature; a grid with zero-length
    /// edges (duplicate vertex positions), where f32 keys tie and vertices
    /// get re-processed; the anisotropic grid; a grid so large that its
    /// distances are beyond f32's range; one so small they underflow it.
    fn queue_meshes() -> Vec<(&'static str, TriMesh)> {
        let mut dup = synth::plane_grid(30, 30, 1.0, 1.0);
        for p in dup.positions.iter_mut() {
            p[0] = (p[0] * 10.0).round() / 10.0;
        }
        vec![
            ("creature", synth::creature(&synth::Pose::numbered(2))),
            ("duplicates", dup),
            ("anisotropic", anisotropic()),
            ("huge", scaled(synth::plane_grid(40, 30, 1.0, 0.7), 1e40)),
            ("tiny", scaled(synth::plane_grid(40, 30, 1.0, 0.7), 1e-50)),
        ]
    }

    #[test]
    fn packed_heap_and_buckets_equal_textbook_dijkstra_bit_for_bit() {
        for (name, m) in queue_meshes() {
            let adj = Adjacency::from_mesh(&m);
            let mean = adj.mean_edge_length();
            let queues = [
                Queue::heap(&adj),
                Queue::Heap { scale: 1.0 },
                Queue::Buckets { width: 0.2 * mean },
                Queue::Buckets {
                    width: adj.short_edge_length(),
                },
                Queue::for_graph(&adj),
            ];
            let mut ws = DijkstraWorkspace::new(adj.n_vertices());
            for s in (0..adj.n_vertices() as u32).step_by(97) {
                let want = reference(&adj, s);
                for q in queues {
                    let got = ws.field_with(&adj, s, q);
                    assert!(
                        got.iter()
                            .zip(&want)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{name}, source {s}, {q:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn heap_key_scale_keeps_huge_and_tiny_meshes_from_reprocessing() {
        // Unscaled f32 keys saturate to infinity (huge) or flush to zero
        // (tiny): every key ties and vertices are processed many times over.
        // (Zero-length edges tie whatever the scale, and f32 rounding makes
        // near-equal distances tie on grids: a few re-processings remain.)
        for (name, m) in queue_meshes().into_iter().filter(|c| c.0 != "duplicates") {
            let adj = Adjacency::from_mesh(&m);
            let n = adj.n_vertices();
            let mut ws = DijkstraWorkspace::new(n);
            let mid = n as u32 / 2 + 7;
            ws.field_with(&adj, mid, Queue::heap(&adj));
            let scaled = ws.processed();
            assert!(
                scaled <= n + n / 2,
                "{name}: scaled heap processed {scaled} times for {n} vertices"
            );
            if name == "huge" || name == "tiny" {
                ws.field_with(&adj, mid, Queue::Heap { scale: 1.0 });
                assert!(ws.processed() > 4 * n, "{name}: unscaled keys do tie");
            }
        }
    }

    #[test]
    fn chosen_queue_rarely_reprocesses() {
        // (zero-length edges tie whatever the queue)
        for (name, m) in queue_meshes().into_iter().filter(|c| c.0 != "duplicates") {
            let adj = Adjacency::from_mesh(&m);
            let n = adj.n_vertices();
            let mut ws = DijkstraWorkspace::new(n);
            for s in [0, n as u32 / 2 + 7, n as u32 - 1] {
                ws.field(&adj, s);
                let p = ws.processed();
                assert!(p <= n + n / 10, "{name}: {p} for {n} vertices");
            }
        }
        // the width used before (a fifth of the mean edge) does reprocess
        // the anisotropic mesh, several times per vertex
        let adj = Adjacency::from_mesh(&anisotropic());
        let n = adj.n_vertices();
        let mut ws = DijkstraWorkspace::new(n);
        let old = Queue::Buckets {
            width: 0.2 * adj.mean_edge_length(),
        };
        ws.field_with(&adj, n as u32 / 2 + 7, old);
        assert!(ws.processed() > 2 * n, "{} for {n}", ws.processed());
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

    #[test]
    fn multi_source_labels_are_the_lowest_nearest_source_with_every_queue() {
        // sources on a regular grid, so that many vertices are equally far
        // from two of them and the tie rule matters; one source repeated
        let m = synth::plane_grid(24, 24, 1.0, 1.0);
        let adj = Adjacency::from_mesh(&m);
        let sources: Vec<u32> = vec![0, 12, 24, 300, 312, 324, 600, 612, 624, 312];
        let fields: Vec<Vec<f64>> = sources.iter().map(|&s| reference(&adj, s)).collect();
        let mut ties = 0;
        let mut ws = DijkstraWorkspace::new(adj.n_vertices());
        for q in [
            Queue::heap(&adj),
            Queue::Buckets {
                width: 0.2 * adj.mean_edge_length(),
            },
            Queue::for_graph(&adj),
        ] {
            let (dist, label) = ws.multi_source_with(&adj, &sources, q);
            for v in 0..adj.n_vertices() {
                let best = fields.iter().map(|f| f[v]).fold(f64::INFINITY, f64::min);
                let first = fields.iter().position(|f| f[v] == best).unwrap();
                ties += fields.iter().filter(|f| f[v] == best).count() - 1;
                assert_eq!(dist[v].to_bits(), best.to_bits(), "{q:?} vertex {v}");
                assert_eq!(label[v] as usize, first, "{q:?} vertex {v}");
            }
        }
        assert!(ties > 100, "the case has ties ({ties})");
    }

    /// `m` with its vertices shuffled (a fixed xorshift Fisher–Yates): a
    /// raw file's worst order.
    pub(crate) fn shuffled(m: &TriMesh, seed: u64) -> TriMesh {
        let n = m.n_vertices();
        let mut x = seed | 1;
        let mut order: Vec<u32> = (0..n as u32).collect();
        for i in (1..n).rev() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            order.swap(i, (x % (i as u64 + 1)) as usize);
        }
        let mut rank = vec![0u32; n];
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

    #[test]
    fn renumbered_fields_balls_and_labels_equal_the_own_order_bit_for_bit() {
        for (name, m) in queue_meshes() {
            let m = shuffled(&m, 99);
            let own = Adjacency::from_mesh(&m).in_own_order();
            assert!(own.cache_order().is_none());
            let adj = own.with_cache_order(crate::geometry::rcm_order(&own));
            let c = adj.cache_order().expect("given one");
            assert!(
                c.graph.mean_edge_gap() < 0.2 * own.mean_edge_gap(),
                "{name}: the order is local"
            );
            let n = own.n_vertices();
            let mut ws = DijkstraWorkspace::new(n);
            let mut plain = DijkstraWorkspace::new(n);
            for s in (0..n as u32).step_by(89) {
                for q in [Queue::heap(&own), Queue::for_graph(&own)] {
                    let want = plain.plain_field_with(&own, s, q).to_vec();
                    let got = ws.field_with(&adj, s, q);
                    assert!(
                        got.iter()
                            .zip(&want)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{name}, source {s}, {q:?}"
                    );
                }
                let want = reference(&own, s);
                assert!(ws
                    .field(&adj, s)
                    .iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits()));
                let r = 3.0 * own.mean_edge_length();
                assert_eq!(
                    ws.ball(&adj, s, r),
                    plain.ball(&own, s, r),
                    "{name}, source {s}"
                );
            }
            let sources: Vec<u32> = (0..n as u32).step_by(n / 7).collect();
            assert_eq!(
                multi_source(&adj, &sources),
                multi_source(&own, &sources),
                "{name}"
            );
        }
    }

    /// The truncated kernel's ball (vertices in the order reached, with
    /// distances), with the bucket ring as it was before it became a
    /// power of two long: `max_edge / width + 2` slots, a slot by `%`.
    fn ball_with_plain_ring(adj: &Adjacency, s: u32, radius: f64, width: f64) -> Vec<(u32, f64)> {
        let inv = 1.0 / width;
        let n_buckets = (adj.max_edge_length() * inv) as usize + 2;
        let mut buckets = vec![Vec::new(); n_buckets];
        let mut dist = vec![f64::INFINITY; adj.n_vertices()];
        let mut done = vec![f64::NAN; adj.n_vertices()];
        let mut touched = vec![s];
        dist[s as usize] = 0.0;
        buckets[0].push(s);
        let (mut queued, mut k) = (1usize, 0usize);
        while queued > 0 {
            while let Some(u) = buckets[k % n_buckets].pop() {
                queued -= 1;
                let d = dist[u as usize];
                if done[u as usize] == d {
                    continue;
                }
                done[u as usize] = d;
                let (nb, len) = adj.row(u as usize);
                for (&v, &w) in nb.iter().zip(len) {
                    let nd = d + w;
                    if nd <= radius && nd < dist[v as usize] {
                        if dist[v as usize] == f64::INFINITY {
                            touched.push(v);
                        }
                        dist[v as usize] = nd;
                        buckets[(nd * inv) as usize % n_buckets].push(v);
                        queued += 1;
                    }
                }
            }
            k += 1;
        }
        touched.iter().map(|&v| (v, dist[v as usize])).collect()
    }

    #[test]
    fn full_fields_equal_the_truncated_kernel_bit_for_bit() {
        // the full-field kernel (distance and `done` side by side, no
        // touched list) against the truncated one at an infinite radius:
        // the same distances, and the same pops (so the same count of
        // processings), on one workspace used in turn for both, balls and
        // several sources (so a reset that leaves anything behind shows)
        for (name, m) in queue_meshes() {
            let adj = Adjacency::from_mesh(&m);
            let n = adj.n_vertices();
            let mean = adj.mean_edge_length();
            let queues = [
                Queue::heap(&adj),
                Queue::Buckets { width: 0.2 * mean },
                Queue::for_graph(&adj),
            ];
            let mut ws = DijkstraWorkspace::new(n);
            for s in (0..n as u32).step_by(131) {
                for q in queues {
                    let want: Vec<f64> = {
                        ws.run::<false>(&adj, &[s], f64::INFINITY, q);
                        ws.dist.clone()
                    };
                    let processed = ws.processed();
                    let got = ws.field_with(&adj, s, q);
                    assert!(
                        got.iter()
                            .zip(&want)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{name}, source {s}, {q:?}"
                    );
                    assert_eq!(ws.processed(), processed, "{name}, source {s}, {q:?}");
                    // a small ball between fields, on the same buffers
                    ws.ball(&adj, (s + 1) % n as u32, 2.0 * mean);
                }
            }
        }
    }

    #[test]
    fn a_power_of_two_bucket_ring_keeps_each_balls_order() {
        // balls keep their order (the refinement's candidate order): the
        // ring's length changes no bucket's contents nor their order
        for (name, m) in queue_meshes() {
            let adj = Adjacency::from_mesh(&m);
            let n = adj.n_vertices();
            let Queue::Buckets { width } = Queue::for_graph(&adj).usable(&adj) else {
                continue; // the heap: no ring
            };
            let mut ws = DijkstraWorkspace::new(n);
            for s in (0..n as u32).step_by(173) {
                for r in [1.5, 4.0, 10.0].map(|k| k * adj.mean_edge_length()) {
                    assert_eq!(
                        ws.ball(&adj, s, r),
                        ball_with_plain_ring(&adj, s, r, width),
                        "{name}, source {s}, radius {r}"
                    );
                }
            }
        }
    }

    #[test]
    fn only_large_graphs_numbered_far_from_locally_are_renumbered() {
        let grid = synth::plane_grid(130, 130, 1.0, 1.0);
        assert!(grid.n_vertices() >= crate::geometry::MIN_CACHE_ORDER_VERTICES);
        assert!(
            Adjacency::from_mesh(&grid).cache_order().is_none(),
            "a grid is local"
        );
        let adj = Adjacency::from_mesh(&shuffled(&grid, 5));
        assert!(adj.mean_edge_gap() > crate::geometry::MAX_LOCAL_EDGE_GAP);
        assert!(adj.cache_order().is_some(), "a shuffled grid is renumbered");
        let small = synth::creature(&synth::Pose::rest());
        assert!(Adjacency::from_mesh(&shuffled(&small, 5))
            .cache_order()
            .is_none());
    }

    /// `distances_to` (a search stopped once its targets are settled)
    /// gives the full field's distances at the targets bit for bit, with
    /// every queue (buckets narrow and wide enough to re-process vertices,
    /// and the heap), in the own order and in a cache order, on targets
    /// near and far; and it does stop early.
    #[test]
    fn distances_to_targets_equal_the_full_field_bit_for_bit() {
        let (mut stopped, mut runs) = (0, 0);
        for (name, m) in queue_meshes() {
            let own = Adjacency::from_mesh(&m).in_own_order();
            let sh = Adjacency::from_mesh(&shuffled(&m, 7)).in_own_order();
            let renumbered = sh.with_cache_order(crate::geometry::rcm_order(&sh));
            for (order, adj) in [("own", &own), ("cache order", &renumbered)] {
                let n = adj.n_vertices();
                let mean = adj.mean_edge_length();
                let queues = [
                    Queue::for_graph(adj),
                    Queue::Buckets {
                        width: adj.short_edge_length(),
                    },
                    Queue::Buckets { width: 3.0 * mean },
                    Queue::heap(adj),
                ];
                let mut ws = DijkstraWorkspace::new(n);
                for s in (0..n as u32).step_by(131) {
                    let want = reference(adj, s);
                    // far targets, near ones (the source's first rows), and
                    // the source itself
                    let far: Vec<u32> = (0..n as u32).step_by(n / 5 + 1).collect();
                    let near: Vec<u32> = (0..n as u32)
                        .filter(|&v| want[v as usize] <= 4.0 * mean)
                        .take(12)
                        .collect();
                    for targets in [far, near, vec![s]] {
                        for q in queues {
                            let got = ws.distances_to_with(adj, s, &targets, q);
                            let case = format!("{name} {order}, source {s}, {q:?}");
                            assert_eq!(got.len(), targets.len(), "{case}");
                            for (&t, d) in targets.iter().zip(&got) {
                                assert_eq!(d.to_bits(), want[t as usize].to_bits(), "{case}: {t}");
                            }
                            runs += 1;
                            stopped += usize::from(ws.processed() < n / 2);
                        }
                    }
                }
            }
        }
        assert!(
            stopped * 4 > runs,
            "stopped early in {stopped} of {runs} runs"
        );
    }
}
