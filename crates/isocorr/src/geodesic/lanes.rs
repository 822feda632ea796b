//! Several edge-graph distance fields at once, one source per SIMD lane,
//! bit for bit equal to [`super::dijkstra`]'s.
//!
//! # Why the result is exact
//!
//! Write fl(a + w) for the rounded f64 sum. Dijkstra's field from `s` is
//! D(v) = the least, over edge paths s = p₀ … p_k = v, of the left-to-right
//! rounded sum fl(…fl(fl(0 + w₁) + w₂)… + w_k) (`INFINITY` when no path).
//! Any *label-correcting* process — start from d(s) = 0, d = ∞ elsewhere,
//! and repeatedly replace d(v) by min(d(v), fl(d(u) + w(u, v))) for edges
//! (u, v) in any order, until no replacement lowers anything — ends with
//! d = D exactly:
//! - every value it ever holds is such a rounded path sum, so d ≥ D;
//! - at the end d(v) ≤ fl(d(u) + w) for every edge, and rounding is
//!   monotone (a ≤ b ⇒ fl(a + w) ≤ fl(b + w)), so along the path that
//!   attains D(v), induction gives d(p_i) ≤ the rounded prefix sum, d ≤ D.
//!
//! The order of relaxations therefore does not matter, and neither does
//! which lane (source) is relaxed alongside which: a vector add and a
//! vector min are L independent IEEE adds and mins. (The bucket queue in
//! [`super::dijkstra`] rests on the same fact.)
//!
//! # The schedule
//!
//! A batch is one *head* source and up to `lanes` sources near it (found
//! by a breadth-first search from the head). The head's field is computed
//! by the scalar Dijkstra, and its distances give the sweep order:
//! vertices nearly sorted by distance from the head (counting sort on a
//! quantised key). Paths from sources near the head run mostly outward,
//! so a sweep in that order settles most lanes of most vertices at once.
//! The lanes are then relaxed by Gauss–Seidel sweeps over that order,
//! forward and backward in turn (graph and distances renumbered by rank
//! in that order, for locality), processing only the vertices whose
//! distances dropped since they were last processed (a bitset indexed by
//! rank in the order), until a sweep processes none. Processing a vertex
//! pushes all its lanes along each of its edges with one vector add and
//! one vector min per SIMD register.
//!
//! Measured (TOSCA, the sample's bases at the default radius, one thread,
//! a loaded 2-core machine, 8 lanes in two AVX2 registers; test `bench`):
//! per field 0.36 → 0.13 ms on wolf0, 2.5 → 1.3 ms on dog0, 5.7 → 3.7 ms
//! on michael0, 39 → 31 ms on michael0 subdivided (210K vertices), i.e.
//! 1.2–2.7×; with 4 lanes each vertex is processed 0.6–1.2 times per
//! field. The large mesh gains least: its 8-lane distances (13 MiB) are
//! out of cache and the sweeps are
//! memory-bound. (AVX-512 would give 8 lanes per register, but pulp
//! dispatches to it only with its `x86-v4` feature, which would also switch
//! faer's kernels and so the eigen-solve's rounding: not enabled.)

use super::dijkstra::{DijkstraWorkspace, Queue};
use crate::geometry::Adjacency;
use crate::Parallelism;
use pulp::{Arch, Simd, WithSimd};
use rayon::prelude::*;

/// The f64 lanes of the widest SIMD register pulp dispatches to here
/// (4 with AVX2, 1 without SIMD).
pub fn simd_lanes() -> usize {
    struct Lanes;
    impl WithSimd for Lanes {
        type Output = usize;
        #[inline(always)]
        fn with_simd<S: Simd>(self, _: S) -> usize {
            S::F64_LANES
        }
    }
    Arch::new().dispatch(Lanes)
}

/// Sources relaxed together beside the head: two SIMD registers' worth
/// (8 with AVX2). Measured per field on the sample's bases, one thread
/// (bench below): 4 lanes 1.2–2.3× faster than the scalar Dijkstra, 8
/// lanes 1.5–2.6×, 12 and 16 no better on dog0 and slower on michael0
/// (the sources of a batch are farther apart, each vertex is processed
/// more often, and the distances leave the L2 cache). Below 4 lanes the
/// scalar Dijkstra is used instead.
fn default_lanes() -> usize {
    2 * simd_lanes()
}

/// Above this many vertices fields run scalar: a batch's #V × lanes
/// distances (8 lanes: 64 B per vertex) no longer stay in a core's L2
/// cache (2 MiB here) and the sweeps become memory-bound. Measured on the
/// 210K-vertex subdivided michael pair (2 cores): geodesics 1.34 s scalar
/// against 1.83 s in lanes; on michael0 (52K) the lanes still win (1.6×
/// per field on one thread).
const MAX_LANE_VERTICES: usize = 100_000;

/// The fewest lanes worth a batch: a batch with fewer sources beside its
/// head runs them through the scalar Dijkstra.
const MIN_LANES: usize = 3;

/// Reusable buffers for one thread's batches.
#[derive(Debug, Clone)]
pub struct LaneWorkspace {
    /// For the head's field.
    dijkstra: DijkstraWorkspace,
    /// #V × lanes distances, vertex-major.
    dist: Vec<f64>,
    /// Vertices nearly in order of the head's distance.
    order: Vec<u32>,
    /// `rank[v]`: position of `v` in `order`.
    rank: Vec<u32>,
    /// The edge graph renumbered by rank (CSR).
    offsets: Vec<u32>,
    nbrs: Vec<u32>,
    lens: Vec<f64>,
    /// One bit per rank: the vertex's distances dropped since it was last
    /// processed.
    bits: Vec<u64>,
    /// Counting-sort buckets.
    count: Vec<u32>,
    /// One lane's field, copied out.
    field: Vec<f64>,
    /// Vertex processings of the last batch (all lanes at once).
    processed: usize,
}

impl LaneWorkspace {
    /// Buffers for a mesh of `n` vertices.
    pub fn new(n: usize) -> Self {
        LaneWorkspace {
            dijkstra: DijkstraWorkspace::new(n),
            dist: Vec::new(),
            order: Vec::new(),
            rank: Vec::new(),
            bits: Vec::new(),
            offsets: Vec::new(),
            nbrs: Vec::new(),
            lens: Vec::new(),
            count: Vec::new(),
            field: Vec::new(),
            processed: 0,
        }
    }

    /// How many times the last batch processed a vertex (all its lanes at
    /// once); a machine-independent measure of the sweeps' work.
    pub fn processed(&self) -> usize {
        self.processed
    }

    /// Relax `sources` (at most `lanes`, lane k for `sources[k]`; the other
    /// lanes stay infinite) in sweeps over `self.order` with `simd`. The
    /// graph and the distances are renumbered by rank first: a sweep then
    /// walks the distances in memory order and a vertex's neighbours (at
    /// nearly its distance from the head) lie within a few rings of ranks,
    /// in cache even on meshes whose distances are not (on michael0
    /// subdivided, 210K vertices, the sweeps were memory-bound without).
    fn sweep<S: Simd>(&mut self, simd: S, adj: &Adjacency, sources: &[u32], lanes: usize) {
        let n = adj.n_vertices();
        self.offsets.clear();
        self.nbrs.clear();
        self.lens.clear();
        self.offsets.push(0);
        for &v in &self.order {
            let (nb, len) = adj.row(v as usize);
            self.nbrs.extend(nb.iter().map(|&u| self.rank[u as usize]));
            self.lens.extend_from_slice(len);
            self.offsets.push(self.nbrs.len() as u32);
        }
        self.dist.clear();
        self.dist.resize(n * lanes, f64::INFINITY);
        self.bits.clear();
        self.bits.resize(n.div_ceil(64), 0);
        for (k, &s) in sources.iter().enumerate() {
            let r = self.rank[s as usize] as usize;
            self.dist[r * lanes + k] = 0.0;
            self.bits[r / 64] |= 1 << (r % 64);
        }
        self.processed = simd.vectorize(Sweeps {
            offsets: &self.offsets,
            nbrs: &self.nbrs,
            lens: &self.lens,
            dist: &mut self.dist,
            bits: &mut self.bits,
            regs: lanes / S::F64_LANES,
        });
    }
}

/// `order` and `rank` from the head's field `f`: vertices by
/// ⌊d · (#V − 1) / max d⌋ (a counting sort; unreachable ones last).
fn order_by(order: &mut Vec<u32>, rank: &mut Vec<u32>, count: &mut Vec<u32>, f: &[f64]) {
    let n = f.len();
    let max = f
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    let scale = if max > 0.0 {
        (n.saturating_sub(1)) as f64 / max
    } else {
        0.0
    };
    let key = |d: f64| {
        if d.is_finite() {
            ((d * scale) as usize).min(n)
        } else {
            n
        }
    };
    count.clear();
    count.resize(n + 2, 0);
    for &d in f {
        count[key(d) + 1] += 1;
    }
    for i in 1..count.len() {
        count[i] += count[i - 1];
    }
    order.clear();
    order.resize(n, 0);
    rank.clear();
    rank.resize(n, 0);
    for (v, &d) in f.iter().enumerate() {
        let k = key(d);
        let r = count[k];
        count[k] += 1;
        order[r as usize] = v as u32;
        rank[v] = r;
    }
}

/// The sweeps of [`LaneWorkspace::sweep`], as a pulp kernel.
struct Sweeps<'a> {
    /// The graph in ranks (CSR).
    offsets: &'a [u32],
    nbrs: &'a [u32],
    lens: &'a [f64],
    /// #V × (regs · F64_LANES), by rank.
    dist: &'a mut [f64],
    bits: &'a mut [u64],
    /// SIMD registers per vertex.
    regs: usize,
}

impl WithSimd for Sweeps<'_> {
    type Output = usize;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> usize {
        let Sweeps {
            offsets,
            nbrs,
            lens,
            dist,
            bits,
            regs,
        } = self;
        let (dist, rest) = S::as_mut_simd_f64s(dist);
        debug_assert!(rest.is_empty());
        let words = bits.len();
        let (one, zero) = (simd.splat_u64s(1), simd.splat_u64s(0));
        let mut processed = 0;
        // a macro, not a closure: closures do not inherit the target
        // features (see dense::zoomout's `Descend`)
        macro_rules! process {
            ($v:expr) => {{
                let v = $v as usize;
                processed += 1;
                let (a, b) = (offsets[v] as usize, offsets[v + 1] as usize);
                let (nb, len) = (&nbrs[a..b], &lens[a..b]);
                for (&u, &w) in nb.iter().zip(len) {
                    let u = u as usize;
                    let w = simd.splat_f64s(w);
                    let mut any = 0u64;
                    for c in 0..regs {
                        let cand = simd.add_f64s(dist[v * regs + c], w);
                        let du = dist[u * regs + c];
                        // written unconditionally: a branch on it is
                        // unpredictable and was measured slower
                        dist[u * regs + c] = simd.min_f64s(cand, du);
                        let m = simd.select_u64s(simd.less_than_f64s(cand, du), one, zero);
                        any |=
                            pulp::bytemuck::cast_slice::<S::u64s, u64>(core::slice::from_ref(&m))
                                .iter()
                                .fold(0, |a, &x| a | x);
                    }
                    bits[u / 64] |= any << (u % 64);
                }
            }};
        }
        let mut forward = true;
        loop {
            let before = processed;
            // a bit set during the sweep ahead of the current rank is
            // taken in this sweep, one behind it in the next
            if forward {
                let mut wi = 0;
                while wi < words {
                    let w = bits[wi];
                    if w == 0 {
                        wi += 1;
                        continue;
                    }
                    let b = w.trailing_zeros() as usize;
                    bits[wi] &= !(1u64 << b);
                    process!(wi * 64 + b);
                }
            } else {
                let mut wi = words;
                while wi > 0 {
                    let w = bits[wi - 1];
                    if w == 0 {
                        wi -= 1;
                        continue;
                    }
                    let b = 63 - w.leading_zeros() as usize;
                    bits[wi - 1] &= !(1u64 << b);
                    process!((wi - 1) * 64 + b);
                }
            }
            if processed == before {
                return processed;
            }
            forward = !forward;
        }
    }
}

/// A batch: the head source and the sources relaxed in lanes beside it
/// (indices into the sources).
#[derive(Debug, Clone, PartialEq)]
struct Batch {
    head: usize,
    lanes: Vec<usize>,
}

/// Group `sources` into batches of a head and up to `lanes` sources near
/// it: heads in source order (the first not yet grouped), each taking the
/// not-yet-grouped sources a breadth-first search from it meets first.
/// The search stops once it has found them, so grouping costs about a
/// ball per batch.
fn batches(adj: &Adjacency, sources: &[u32], lanes: usize) -> Vec<Batch> {
    let n = adj.n_vertices();
    // sources at each vertex (a vertex may be given more than once)
    let mut at: Vec<(u32, usize)> = sources.iter().copied().zip(0..).collect();
    at.sort_unstable();
    let first = |v: u32| at.partition_point(|&(x, _)| x < v);
    let mut grouped = vec![false; sources.len()];
    let mut seen = vec![u32::MAX; n];
    let mut queue: Vec<u32> = Vec::new();
    let mut out = Vec::new();
    let mut stamp = 0u32;
    for head in 0..sources.len() {
        if grouped[head] {
            continue;
        }
        grouped[head] = true;
        let mut batch = Batch {
            head,
            lanes: Vec::with_capacity(lanes),
        };
        stamp += 1;
        queue.clear();
        queue.push(sources[head]);
        seen[sources[head] as usize] = stamp;
        let mut qi = 0;
        'search: while qi < queue.len() {
            let u = queue[qi];
            qi += 1;
            let mut i = first(u);
            while i < at.len() && at[i].0 == u {
                let k = at[i].1;
                if !grouped[k] {
                    grouped[k] = true;
                    batch.lanes.push(k);
                    if batch.lanes.len() == lanes {
                        break 'search;
                    }
                }
                i += 1;
            }
            for &v in adj.row(u as usize).0 {
                if seen[v as usize] != stamp {
                    seen[v as usize] = stamp;
                    queue.push(v);
                }
            }
        }
        out.push(batch);
    }
    out
}

/// One batch: `f(k, field)` for the head and each lane, in the batch's
/// order (head first). `adj` may be a [`crate::geometry::CacheOrder`]'s graph, `back` then
/// its `rank`: each field is handed to `f` in the original numbering.
#[allow(clippy::too_many_arguments)]
fn run_batch<T>(
    adj: &Adjacency,
    back: Option<&[u32]>,
    ws: &mut LaneWorkspace,
    sources: &[u32],
    batch: &Batch,
    lanes: usize,
    simd_kind: SimdKind,
    f: &(impl Fn(usize, &[f64]) -> T + Sync),
) -> Vec<(usize, T)> {
    // `field` in the original numbering (`adj`'s own when `back` is None)
    fn mapped<'a>(field: &'a [f64], back: Option<&[u32]>, out: &'a mut Vec<f64>) -> &'a [f64] {
        match back {
            None => field,
            Some(rank) => {
                out.clear();
                out.extend(rank.iter().map(|&r| field[r as usize]));
                out
            }
        }
    }
    let mut out = Vec::with_capacity(1 + batch.lanes.len());
    let head = ws
        .dijkstra
        .plain_field_with(adj, sources[batch.head], Queue::for_graph(adj));
    out.push((batch.head, f(batch.head, mapped(head, back, &mut ws.field))));
    if batch.lanes.len() < MIN_LANES {
        for &k in &batch.lanes {
            let field = ws
                .dijkstra
                .plain_field_with(adj, sources[k], Queue::for_graph(adj));
            out.push((k, f(k, mapped(field, back, &mut ws.field))));
        }
        return out;
    }
    order_by(&mut ws.order, &mut ws.rank, &mut ws.count, head);
    let src: Vec<u32> = batch.lanes.iter().map(|&k| sources[k]).collect();
    match simd_kind {
        SimdKind::Dispatch => {
            struct Run<'a>(&'a mut LaneWorkspace, &'a Adjacency, &'a [u32], usize);
            impl WithSimd for Run<'_> {
                type Output = ();
                #[inline(always)]
                fn with_simd<S: Simd>(self, simd: S) {
                    self.0.sweep(simd, self.1, self.2, self.3)
                }
            }
            Arch::new().dispatch(Run(ws, adj, &src, lanes));
        }
        SimdKind::Scalar4 => ws.sweep(pulp::Scalar256b, adj, &src, lanes),
        SimdKind::Scalar1 => ws.sweep(pulp::Scalar, adj, &src, lanes),
    }
    // the sweep rank of each vertex in the original numbering
    if let Some(rank) = back {
        let swept = &ws.rank;
        ws.count.clear();
        ws.count.extend(rank.iter().map(|&r| swept[r as usize]));
        std::mem::swap(&mut ws.count, &mut ws.rank);
    }
    let mut field = std::mem::take(&mut ws.field);
    for (lane, &k) in batch.lanes.iter().enumerate() {
        field.clear();
        field.extend(ws.rank.iter().map(|&r| ws.dist[r as usize * lanes + lane]));
        out.push((k, f(k, &field)));
    }
    ws.field = field;
    out
}

/// Which SIMD the sweeps use: the machine's (runtime dispatch), or pulp's
/// scalar fallbacks (for tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum SimdKind {
    Dispatch,
    /// 4 lanes emulated in scalar code (the tests run pulp's fallbacks,
    /// which a machine with SIMD never dispatches to).
    #[cfg_attr(not(test), allow(dead_code))]
    Scalar4,
    /// 1 lane.
    #[cfg_attr(not(test), allow(dead_code))]
    Scalar1,
}

/// `f(k, field_k)` for every source k, where `field_k` is the edge-graph
/// Dijkstra field from `sources[k]` (#V distances, `INFINITY` when
/// unreachable), bit for bit [`super::dijkstra::single_source`]'s;
/// results in source order. Fields are computed in batches (module docs);
/// identical results for any thread count.
pub fn map_fields<T: Send>(
    adj: &Adjacency,
    sources: &[u32],
    par: Parallelism,
    f: impl Fn(usize, &[f64]) -> T + Sync,
) -> Vec<T> {
    fields_by(adj, sources, par, true, f)
}

/// [`map_fields`], each field handed to `f` in the numbering it was run
/// in: `adj`'s [`Adjacency::cache_order`] when it has one (the distance
/// to original vertex `v` is then `field[rank[v]]`), else `adj`'s own.
/// The same distances, without the map back (one gather of #V per field)
/// for callers that read a field at few vertices ([`crate::refine`]).
pub fn map_fields_in_cache_order<T: Send>(
    adj: &Adjacency,
    sources: &[u32],
    par: Parallelism,
    f: impl Fn(usize, &[f64]) -> T + Sync,
) -> Vec<T> {
    fields_by(adj, sources, par, false, f)
}

/// [`map_fields`] (`map_back`) or [`map_fields_in_cache_order`].
fn fields_by<T: Send>(
    adj: &Adjacency,
    sources: &[u32],
    par: Parallelism,
    map_back: bool,
    f: impl Fn(usize, &[f64]) -> T + Sync,
) -> Vec<T> {
    let lanes = default_lanes();
    // A batch is one thread's work: with fewer sources than a full batch
    // per thread, batches would leave a core idle (and run part-empty
    // lanes), so such calls — the first, small rounds of
    // `BaseGeodesics::compute_unless_beyond`, a refinement's few moved
    // points — run one scalar field per task instead (dog0→dog3's
    // geodesics stage: 190–290 ms with batches throughout against
    // 150–155 ms before the lanes, on 2 cores).
    let threads = match par {
        Parallelism::Sequential => 1,
        Parallelism::Rayon => rayon::current_num_threads().max(1),
    };
    let lanes = if lanes < 4
        || sources.len() < threads * (lanes + 1)
        || adj.n_vertices() > MAX_LANE_VERTICES
    {
        0
    } else {
        lanes
    };
    map_fields_numbered(adj, sources, par, lanes, SimdKind::Dispatch, map_back, f)
}

/// The sources one thread's call of [`map_fields`] needs to run them all
/// in one full batch of lanes (a head and `lanes` beside it) on a graph of
/// `n_vertices` vertices; 1 where fields run scalar anyway (no SIMD, or
/// too many vertices).
pub(crate) fn full_batch(n_vertices: usize) -> usize {
    batch_lanes(n_vertices) + 1
}

/// Sources a batch relaxes in lanes beside its head on a mesh of
/// `n_vertices` (8 with AVX2), or 0 where [`map_fields`] would run every
/// field by the scalar Dijkstra (no SIMD wide enough, or more than
/// `MAX_LANE_VERTICES` vertices).
pub fn batch_lanes(n_vertices: usize) -> usize {
    let lanes = default_lanes();
    if lanes < 4 || n_vertices > MAX_LANE_VERTICES {
        0
    } else {
        lanes
    }
}

/// Run `groups` (batches over `sources`) as tasks, each on one thread's
/// workspace; results in source order.
#[allow(clippy::too_many_arguments)]
fn run_batches<T: Send>(
    adj: &Adjacency,
    back: Option<&[u32]>,
    sources: &[u32],
    groups: &[Batch],
    par: Parallelism,
    lanes: usize,
    simd_kind: SimdKind,
    f: &(impl Fn(usize, &[f64]) -> T + Sync),
) -> Vec<T> {
    let n = adj.n_vertices();
    let run = |ws: &mut LaneWorkspace, b: &Batch| {
        run_batch(adj, back, ws, sources, b, lanes, simd_kind, f)
    };
    let done: Vec<Vec<(usize, T)>> = match par {
        Parallelism::Sequential => {
            let mut ws = LaneWorkspace::new(n);
            groups.iter().map(|b| run(&mut ws, b)).collect()
        }
        Parallelism::Rayon => groups
            .par_iter()
            .map_init(|| LaneWorkspace::new(n), run)
            .collect(),
    };
    let mut out: Vec<Option<T>> = (0..sources.len()).map(|_| None).collect();
    for (k, t) in done.into_iter().flatten() {
        out[k] = Some(t);
    }
    out.into_iter()
        .map(|t| t.expect("every source is in one batch"))
        .collect()
}

/// [`map_fields`] with `lanes` sources beside each head (a multiple of
/// the SIMD width; 0: every field by the scalar Dijkstra) and a given SIMD.
#[cfg(test)]
pub(crate) fn map_fields_with<T: Send>(
    adj: &Adjacency,
    sources: &[u32],
    par: Parallelism,
    lanes: usize,
    simd_kind: SimdKind,
    f: impl Fn(usize, &[f64]) -> T + Sync,
) -> Vec<T> {
    map_fields_numbered(adj, sources, par, lanes, simd_kind, true, f)
}

/// [`map_fields_with`], each field mapped back to `adj`'s own numbering
/// (`map_back`) or left in its cache order ([`map_fields_in_cache_order`]).
fn map_fields_numbered<T: Send>(
    adj: &Adjacency,
    sources: &[u32],
    par: Parallelism,
    lanes: usize,
    simd_kind: SimdKind,
    map_back: bool,
    f: impl Fn(usize, &[f64]) -> T + Sync,
) -> Vec<T> {
    // in the graph's cache order when it has one (module docs of
    // `super::dijkstra`, "Renumbering"), each field mapped back for `f`
    // unless the caller reads it in that order
    let renumbered: Vec<u32>;
    let (adj, back, sources) = match adj.cache_order() {
        Some(c) => {
            renumbered = sources.iter().map(|&s| c.rank[s as usize]).collect();
            (&c.graph, map_back.then_some(&c.rank[..]), &renumbered[..])
        }
        None => (adj, None, sources),
    };
    let groups = if lanes == 0 {
        (0..sources.len())
            .map(|head| Batch {
                head,
                lanes: Vec::new(),
            })
            .collect()
    } else {
        batches(adj, sources, lanes)
    };
    run_batches(adj, back, sources, &groups, par, lanes, simd_kind, &f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesic::dijkstra::single_source;
    use crate::mesh::TriMesh;
    use crate::synth;

    fn data(name: &str) -> Option<TriMesh> {
        let dir = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let path = dir.join(name);
        if !path.is_file() {
            eprintln!(
                "SKIPPED: real data {} not found (set ISOCORR_DATA)",
                path.display()
            );
            return None;
        }
        Some(
            crate::mesh::io::read_mesh(&path, &Default::default())
                .unwrap()
                .mesh,
        )
    }

    /// A grid whose columns are spaced geometrically (edge lengths from 1
    /// to 1e6 across it) and whose rows are jittered.
    fn wild() -> TriMesh {
        let mut m = synth::plane_grid(40, 25, 1.0, 1.0);
        for (i, p) in m.positions.iter_mut().enumerate() {
            p[0] = 1.4f64.powf(p[0] * 40.0);
            p[1] *= 1.0 + 0.3 * ((i * 7919 % 13) as f64 / 13.0);
        }
        m
    }

    /// Two creatures side by side with no edge between them, plus a
    /// vertex used by no face.
    fn disconnected() -> TriMesh {
        let a = synth::creature(&synth::Pose::numbered(1));
        let b = synth::plane_grid(20, 20, 1.0, 1.0);
        let mut m = a.clone();
        let off = m.positions.len() as u32;
        m.positions
            .extend(b.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
        m.faces.extend(b.faces.iter().map(|f| f.map(|v| v + off)));
        m.positions.push([9.0, 9.0, 9.0]);
        m
    }

    fn cases() -> Vec<(String, TriMesh)> {
        let mut v = vec![
            (
                "creature".to_string(),
                synth::creature(&synth::Pose::numbered(2)),
            ),
            ("wild".to_string(), wild()),
            ("disconnected".to_string(), disconnected()),
        ];
        for name in ["tosca/wolf0.off", "tosca/dog0.off"] {
            if let Some(m) = data(name) {
                v.push((name.to_string(), m));
            }
        }
        v
    }

    fn same(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn lane_fields_equal_single_source_bit_for_bit() {
        // each case as it is, and shuffled and run in a cache order (the
        // fields mapped back, compared with the shuffled graph's own)
        let mut graphs = Vec::new();
        for (name, m) in cases() {
            let shuffled = crate::geodesic::dijkstra::tests::shuffled(&m, 3);
            let own = Adjacency::from_mesh(&shuffled).in_own_order();
            let renumbered = own.with_cache_order(crate::geometry::rcm_order(&own));
            graphs.push((name.clone(), Adjacency::from_mesh(&m).in_own_order(), None));
            graphs.push((format!("{name} shuffled"), own, Some(renumbered)));
        }
        for (name, own, renumbered) in &graphs {
            let n = own.n_vertices() as u32;
            // spread sources, a repeated one, and the isolated vertex
            let mut sources: Vec<u32> = (0..37).map(|k| (k * 7919) % n).collect();
            sources.push(sources[3]);
            sources.push(n - 1);
            let want: Vec<Vec<f64>> = sources.iter().map(|&s| single_source(own, s)).collect();
            let adj = renumbered.as_ref().unwrap_or(own);
            for (lanes, kind) in [
                (simd_lanes().max(1) * 2, SimdKind::Dispatch),
                (simd_lanes().max(1), SimdKind::Dispatch),
                (4, SimdKind::Scalar4),
                (8, SimdKind::Scalar4),
                (5, SimdKind::Scalar1),
                (0, SimdKind::Dispatch),
            ] {
                for len in [1, 4, 9, sources.len()] {
                    let src = &sources[..len];
                    for threads in [1, 2, 3] {
                        let pool = rayon::ThreadPoolBuilder::new()
                            .num_threads(threads)
                            .build()
                            .unwrap();
                        for par in [Parallelism::Sequential, Parallelism::Rayon] {
                            let got = pool.install(|| {
                                map_fields_with(adj, src, par, lanes, kind, |k, f| (k, f.to_vec()))
                            });
                            for (k, (kk, f)) in got.iter().enumerate() {
                                assert_eq!(k, *kk);
                                assert!(
                                    same(f, &want[k]),
                                    "{name}: source {k} of {len}, {lanes} lanes {kind:?}, {threads} threads {par:?}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn batches_group_near_sources_and_each_once() {
        let m = synth::creature(&synth::Pose::numbered(2));
        let adj = Adjacency::from_mesh(&m);
        let sources: Vec<u32> = (0..40).map(|k| k * 97).chain([97, 97]).collect();
        let b = batches(&adj, &sources, 4);
        let mut all: Vec<usize> = b
            .iter()
            .flat_map(|b| std::iter::once(b.head).chain(b.lanes.iter().copied()))
            .collect();
        all.sort_unstable();
        assert_eq!(all, (0..sources.len()).collect::<Vec<_>>());
        assert!(b.iter().filter(|b| b.lanes.len() == 4).count() >= 7);
        // the lanes are the nearest ungrouped sources in hops: no ungrouped
        // source is nearer the head than the farthest lane taken
        let hops = |s: u32| {
            let mut d = vec![u32::MAX; adj.n_vertices()];
            let mut q = std::collections::VecDeque::from([s]);
            d[s as usize] = 0;
            while let Some(u) = q.pop_front() {
                for &v in adj.row(u as usize).0 {
                    if d[v as usize] == u32::MAX {
                        d[v as usize] = d[u as usize] + 1;
                        q.push_back(v);
                    }
                }
            }
            d
        };
        let mut grouped = vec![false; sources.len()];
        for bt in &b {
            grouped[bt.head] = true;
            let h = hops(sources[bt.head]);
            let far = bt.lanes.iter().map(|&k| h[sources[k] as usize]).max();
            for &k in &bt.lanes {
                grouped[k] = true;
            }
            if let (Some(far), true) = (far, bt.lanes.len() == 4) {
                for k in (0..sources.len()).filter(|&k| !grouped[k]) {
                    assert!(h[sources[k] as usize] >= far);
                }
            }
        }
    }

    #[test]
    fn sweeps_do_the_work_in_lanes() {
        // the lanes really run (not the scalar fallback), and process each
        // vertex about once per lane or less for sources near each other
        let m = synth::creature(&synth::Pose::numbered(2));
        let adj = Adjacency::from_mesh(&m);
        let n = adj.n_vertices();
        let sources: Vec<u32> = (0..5).map(|k| 1000 + 3 * k).collect();
        let b = batches(&adj, &sources, 4);
        assert_eq!(b.len(), 1);
        let mut ws = LaneWorkspace::new(n);
        let got = run_batch(
            &adj,
            None,
            &mut ws,
            &sources,
            &b[0],
            4,
            SimdKind::Scalar4,
            &|_, f| f.to_vec(),
        );
        assert_eq!(got.len(), 5);
        let p = ws.processed();
        assert!(p >= n && p <= 4 * n, "{p} processings for {n} vertices");
    }

    /// Per-field time, scalar Dijkstra against the batches, on the
    /// sample's bases of real meshes (and michael0 subdivided 1 → 4):
    /// `cargo test --release -p isocorr --lib lanes::tests::bench -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn bench() {
        use std::time::Instant;
        let time = |reps: usize, f: &mut dyn FnMut()| {
            (0..reps)
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64() * 1e3
                })
                .fold(f64::INFINITY, f64::min)
        };
        let pool1 = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        for name in [
            "tosca/wolf0.off",
            "tosca/dog0.off",
            "tosca/michael0.off",
            "sub",
            "sub, own order",
            "sub, shuffled",
        ] {
            let m = if name.starts_with("sub") {
                let Some(m) = data("tosca/michael0.off") else {
                    continue;
                };
                let m = subdivide(&m);
                if name == "sub, shuffled" {
                    crate::geodesic::dijkstra::tests::shuffled(&m, 7)
                } else {
                    m
                }
            } else {
                let Some(m) = data(name) else { continue };
                m
            };
            let p = crate::sampling::testing::Prepared::new(m);
            let s = p.sample(crate::sampling::Spacing::Radius(0.07));
            // "own order": the graph never renumbered (`cache_order` None)
            let own = p.adjacency.in_own_order();
            let adj = if name == "sub, own order" {
                &own
            } else {
                &p.adjacency
            };
            let src: Vec<u32> = s.bases.iter().map(|b| b.0).collect();
            let nf = src.len() as f64;
            let reps = if name.starts_with("sub") { 2 } else { 4 };
            for (label, par) in [("1 thread", None), ("all threads", Some(()))] {
                let mut row = format!(
                    "{name} V {} {} fields, {label}:",
                    adj.n_vertices(),
                    src.len()
                );
                for lanes in [0, 4, 8, 16] {
                    let mut run = || {
                        std::hint::black_box(map_fields_with(
                            adj,
                            &src,
                            Parallelism::Rayon,
                            lanes,
                            SimdKind::Dispatch,
                            |_, f| f[0],
                        ));
                    };
                    let ms = match par {
                        None => pool1.install(|| time(reps, &mut run)),
                        Some(()) => time(reps, &mut run),
                    };
                    row += &format!("  lanes {lanes}: {:.3} ms/field", ms / nf);
                }
                println!("{row}");
            }
            {
                use crate::geodesic::{BaseGeodesics, GeodesicSolver};
                let solver = GeodesicSolver::dijkstra(adj);
                let ids = &s.bases;
                let est = s.diameter;
                let full =
                    BaseGeodesics::compute_with(&solver, ids, est, false, Parallelism::Rayon);
                for d in [est, full.diameter] {
                    let t_all = time(reps, &mut || {
                        std::hint::black_box(BaseGeodesics::compute_with(
                            &solver,
                            ids,
                            d,
                            false,
                            Parallelism::Rayon,
                        ));
                    });
                    let t_unless = time(reps, &mut || {
                        std::hint::black_box(BaseGeodesics::compute_unless_beyond(
                            &solver,
                            ids,
                            d,
                            false,
                            Parallelism::Rayon,
                        ));
                    });
                    let t_scalar = time(reps, &mut || {
                        std::hint::black_box(map_fields_with(
                            adj,
                            &src,
                            Parallelism::Rayon,
                            0,
                            SimdKind::Dispatch,
                            |_, f| f[0],
                        ));
                    });
                    if let crate::geodesic::Measured::Beyond { fields_run, .. } =
                        BaseGeodesics::compute_unless_beyond(
                            &solver,
                            ids,
                            d,
                            false,
                            Parallelism::Rayon,
                        )
                    {
                        println!("  beyond: {fields_run} fields run");
                    }
                    println!("  diameter {d:.4}: compute_with {t_all:.1} ms, unless_beyond {t_unless:.1} ms, all scalar {t_scalar:.1} ms");
                }
            }
            let mut ws = LaneWorkspace::new(adj.n_vertices());
            let mut total = 0;
            for b in batches(adj, &src, 4) {
                run_batch(
                    adj,
                    None,
                    &mut ws,
                    &src,
                    &b,
                    4,
                    SimdKind::Dispatch,
                    &|_, _| (),
                );
                total += ws.processed();
            }
            println!(
                "  processings per vertex per lane field (4 lanes): {:.2}",
                total as f64 / adj.n_vertices() as f64 / (nf - (nf / 5.0).ceil())
            );
        }
    }

    /// Every triangle split 1 → 4 at its edge midpoints.
    fn subdivide(m: &TriMesh) -> TriMesh {
        let mut out = m.clone();
        let mut mid = std::collections::HashMap::new();
        let mut faces = Vec::with_capacity(4 * m.faces.len());
        let mut midpoint = |a: u32, b: u32, pos: &mut Vec<[f64; 3]>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (pos[a as usize], pos[b as usize]);
                pos.push([
                    (p[0] + q[0]) / 2.0,
                    (p[1] + q[1]) / 2.0,
                    (p[2] + q[2]) / 2.0,
                ]);
                pos.len() as u32 - 1
            })
        };
        for f in &m.faces {
            let [a, b, c] = *f;
            let ab = midpoint(a, b, &mut out.positions);
            let bc = midpoint(b, c, &mut out.positions);
            let ca = midpoint(c, a, &mut out.positions);
            faces.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        out.faces = faces;
        out
    }
}
