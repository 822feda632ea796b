//! Geodesic distances on a mesh (SPEC §3, §5).
//!
//! Two solvers, chosen by [`Method`]: Dijkstra on the edge graph
//! ([`dijkstra`]), as in the paper, which over-estimates surface geodesics
//! (by up to √2 on a grid), and fast marching ([`fast_marching`]), which
//! follows the surface across triangles. Everything above this module asks
//! for distances through a [`GeodesicSolver`] (or the Dijkstra-only
//! [`distance_fields`] and [`BaseGeodesics::compute`]), never through a
//! solver's internals.
//!
//! Edge-graph fields from many sources ([`distance_fields_with`],
//! [`BaseGeodesics`]) are computed several at once in SIMD lanes
//! ([`lanes`]), bit for bit the single-source Dijkstra's: any
//! label-correcting process reaches the same rounded shortest-path sums.

pub mod dijkstra;
pub mod fast_marching;
pub mod lanes;

use crate::geometry::Adjacency;
use crate::mesh::{TriMesh, VertexId};
use crate::Parallelism;
use rayon::prelude::*;

pub use dijkstra::DijkstraWorkspace;
pub use fast_marching::{FastMarching, FmmBallWorkspace, FmmWorkspace};

/// Which geodesic solver to use. Names (CLI, JSON): `"dijkstra"`, `"fmm"`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum Method {
    /// Dijkstra on the edge graph, edge length = Euclidean length (the paper).
    #[default]
    #[serde(rename = "dijkstra")]
    EdgeDijkstra,
    /// Fast marching across the triangles (Kimmel & Sethian 1998), obtuse
    /// corners split by unfolding; never above `EdgeDijkstra`.
    #[serde(rename = "fmm")]
    FastMarching,
}

impl Method {
    /// Every method, the default first.
    pub const ALL: [Method; 2] = [Method::EdgeDijkstra, Method::FastMarching];

    /// The short name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::EdgeDijkstra => "dijkstra",
            Method::FastMarching => "fmm",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A geodesic method name that is not one of [`Method::ALL`]'s.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown geodesic method {0:?}; expected \"dijkstra\" or \"fmm\"")]
pub struct UnknownMethod(pub String);

impl std::str::FromStr for Method {
    type Err = UnknownMethod;
    /// Parse a [`Method::name`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

/// One mesh's geodesic solver, built once and used for any number of
/// sources (from any number of threads: it is read-only; each thread has
/// its own [`GeodesicWorkspace`]).
#[derive(Debug, Clone)]
pub struct GeodesicSolver<'a> {
    adj: &'a Adjacency,
    fmm: Option<FastMarching>,
}

/// Reusable buffers for one thread's runs of a [`GeodesicSolver`].
#[derive(Debug, Clone)]
pub enum GeodesicWorkspace {
    /// For [`Method::EdgeDijkstra`].
    Dijkstra(DijkstraWorkspace),
    /// For [`Method::FastMarching`].
    FastMarching(FmmWorkspace),
}

impl<'a> GeodesicSolver<'a> {
    /// The solver for `method` on `mesh`, whose edge graph is `adj`.
    /// Fast marching precomputes its triangle updates here (linear in the
    /// number of faces); Dijkstra needs only `adj`.
    pub fn new(method: Method, mesh: &TriMesh, adj: &'a Adjacency) -> Self {
        let fmm = match method {
            Method::EdgeDijkstra => None,
            Method::FastMarching => Some(FastMarching::new(mesh)),
        };
        GeodesicSolver { adj, fmm }
    }

    /// Edge-graph Dijkstra on `adj` (no mesh needed).
    pub fn dijkstra(adj: &'a Adjacency) -> Self {
        GeodesicSolver { adj, fmm: None }
    }

    /// Which method this solver runs.
    pub fn method(&self) -> Method {
        if self.fmm.is_some() {
            Method::FastMarching
        } else {
            Method::EdgeDijkstra
        }
    }

    /// The edge graph.
    pub fn adjacency(&self) -> &'a Adjacency {
        self.adj
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.adj.n_vertices()
    }

    /// Fresh buffers for this solver.
    pub fn workspace(&self) -> GeodesicWorkspace {
        match self.fmm {
            None => GeodesicWorkspace::Dijkstra(DijkstraWorkspace::new(self.adj.n_vertices())),
            Some(_) => GeodesicWorkspace::FastMarching(FmmWorkspace::new()),
        }
    }

    /// Distances from `source` to every vertex (#V values, in the mesh's
    /// length unit, `INFINITY` when unreachable); valid until the next call
    /// with `ws`. A workspace of the other method is replaced.
    pub fn field<'w>(&self, ws: &'w mut GeodesicWorkspace, source: VertexId) -> &'w [f64] {
        let matches = matches!(
            (&self.fmm, &*ws),
            (None, GeodesicWorkspace::Dijkstra(_)) | (Some(_), GeodesicWorkspace::FastMarching(_))
        );
        if !matches {
            *ws = self.workspace();
        }
        match (&self.fmm, ws) {
            (Some(f), GeodesicWorkspace::FastMarching(w)) => f.field(self.adj, w, source.0),
            (_, GeodesicWorkspace::Dijkstra(w)) => w.field(self.adj, source.0),
            (None, GeodesicWorkspace::FastMarching(_)) => unreachable!("workspace replaced above"),
        }
    }
}

/// Reusable buffers for one thread's truncated runs of a
/// [`GeodesicSolver`] ([`GeodesicSolver::distance_within`]): only what a
/// run touched is reset, so a small ball costs time in proportion to it.
#[derive(Debug, Clone)]
pub enum BallWorkspace {
    /// For [`Method::EdgeDijkstra`].
    Dijkstra(DijkstraWorkspace),
    /// For [`Method::FastMarching`].
    FastMarching(FmmBallWorkspace),
}

impl GeodesicSolver<'_> {
    /// Fresh buffers for [`distance_within`](Self::distance_within).
    pub fn ball_workspace(&self) -> BallWorkspace {
        match self.fmm {
            None => BallWorkspace::Dijkstra(DijkstraWorkspace::new(self.adj.n_vertices())),
            Some(_) => BallWorkspace::FastMarching(FmmBallWorkspace::new()),
        }
    }

    /// Distance from `source` to `target` when it is at most `limit`
    /// (`None` beyond it, or when unreachable), equal to
    /// `field(source)[target]` bit for bit, at the cost of a ball around
    /// `source` about as large as that distance: fast marching stops when
    /// `target` is accepted; Dijkstra (label-correcting, no such moment)
    /// searches balls of doubling radius. A workspace of the other method
    /// is replaced.
    pub fn distance_within(
        &self,
        ws: &mut BallWorkspace,
        source: VertexId,
        target: VertexId,
        limit: f64,
    ) -> Option<f64> {
        let matches = matches!(
            (&self.fmm, &*ws),
            (None, BallWorkspace::Dijkstra(_)) | (Some(_), BallWorkspace::FastMarching(_))
        );
        if !matches {
            *ws = self.ball_workspace();
        }
        match (&self.fmm, ws) {
            (Some(f), BallWorkspace::FastMarching(w)) => {
                f.distance_within(self.adj, w, source.0, target.0, limit)
            }
            (_, BallWorkspace::Dijkstra(w)) => {
                // no path is longer than #V longest edges: beyond that,
                // one search to `limit` settles it
                let longest = self.adj.max_edge_length();
                let reach = longest * self.adj.n_vertices() as f64;
                let mut r = (4.0 * self.adj.mean_edge_length()).min(limit);
                loop {
                    let mut found = None;
                    w.for_each_in_ball(self.adj, source.0, r, |v, d| {
                        if v == target.0 {
                            found = Some(d);
                        }
                    });
                    if found.is_some() || r >= limit {
                        return found;
                    }
                    r = if 2.0 * r >= reach || r <= 0.0 || r.is_nan() {
                        limit
                    } else {
                        (2.0 * r).min(limit)
                    };
                }
            }
            (None, BallWorkspace::FastMarching(_)) => unreachable!("workspace replaced above"),
        }
    }
}

/// Full distance field from each source, in order: `fields[k][v]` is the
/// distance from `sources[k]` to vertex `v` (`f64::INFINITY` when
/// unreachable). Identical results for any thread count.
pub fn distance_fields_with(
    solver: &GeodesicSolver,
    sources: &[VertexId],
    par: Parallelism,
) -> Vec<Vec<f64>> {
    if solver.method() == Method::EdgeDijkstra {
        return lanes::map_fields(solver.adj, &vertex_ids(sources), par, |_, f| f.to_vec());
    }
    match par {
        Parallelism::Sequential => {
            let mut ws = solver.workspace();
            sources
                .iter()
                .map(|&s| solver.field(&mut ws, s).to_vec())
                .collect()
        }
        Parallelism::Rayon => sources
            .par_iter()
            .map_init(|| solver.workspace(), |ws, &s| solver.field(ws, s).to_vec())
            .collect(),
    }
}

/// [`distance_fields_with`], each field in the numbering it was run in,
/// [`GeodesicSolver::field_rank`]: the distance from `sources[k]` to
/// vertex `v` is `fields[k][rank[v]]` (`fields[k][v]` when the rank is
/// `None`). The same distances, bit for bit, without mapping each field
/// back to the mesh's numbering; and a ball's vertices, near each other on
/// the surface, lie near each other in it.
pub fn distance_fields_in_cache_order(
    solver: &GeodesicSolver,
    sources: &[VertexId],
    par: Parallelism,
) -> Vec<Vec<f64>> {
    if solver.method() == Method::EdgeDijkstra {
        return lanes::map_fields_in_cache_order(solver.adj, &vertex_ids(sources), par, |_, f| {
            f.to_vec()
        });
    }
    distance_fields_with(solver, sources, par)
}

impl GeodesicSolver<'_> {
    /// The numbering of [`distance_fields_in_cache_order`]'s fields:
    /// `rank[v]` is mesh vertex `v`'s index in them (the edge graph's
    /// [`Adjacency::cache_order`]), `None` when they are in the mesh's own.
    pub fn field_rank(&self) -> Option<&[u32]> {
        match self.method() {
            Method::EdgeDijkstra => self.adj.cache_order().map(|c| &c.rank[..]),
            Method::FastMarching => None,
        }
    }
}

/// The raw vertex indices of `ids`.
fn vertex_ids(ids: &[VertexId]) -> Vec<u32> {
    ids.iter().map(|v| v.0).collect()
}

/// [`distance_fields_with`] edge-graph Dijkstra.
pub fn distance_fields(adj: &Adjacency, sources: &[VertexId], par: Parallelism) -> Vec<Vec<f64>> {
    distance_fields_with(&GeodesicSolver::dijkstra(adj), sources, par)
}

/// Estimate of the geodesic diameter by two sweeps (SPEC §3): the farthest
/// vertex `a` from `start`, then the farthest `b` from `a`; returns
/// `(a, b, d(a, b))`. A lower bound on the true diameter of the edge graph.
pub fn two_sweep_diameter(adj: &Adjacency, start: VertexId) -> (VertexId, VertexId, f64) {
    two_sweep_diameter_with(&GeodesicSolver::dijkstra(adj), start)
}

/// [`two_sweep_diameter`] under any solver: a lower bound on the largest
/// distance that solver gives.
pub fn two_sweep_diameter_with(
    solver: &GeodesicSolver,
    start: VertexId,
) -> (VertexId, VertexId, f64) {
    let mut ws = solver.workspace();
    let far = |field: &[f64]| {
        let mut best = (0u32, 0.0);
        for (v, &d) in field.iter().enumerate() {
            if d.is_finite() && d > best.1 {
                best = (v as u32, d);
            }
        }
        best
    };
    let (a, _) = far(solver.field(&mut ws, start));
    let (b, d) = far(solver.field(&mut ws, VertexId(a)));
    (VertexId(a), VertexId(b), d)
}

/// The first vertex that has an edge (a deterministic start for sweeps).
pub fn first_connected_vertex(adj: &Adjacency) -> Option<VertexId> {
    (0..adj.n_vertices())
        .find(|&v| adj.offsets[v + 1] > adj.offsets[v])
        .map(|v| VertexId(v as u32))
}

/// An upper bound on the eccentricity (longest finite distance in its
/// edge-graph Dijkstra field) of a vertex `d` away from a vertex of
/// eccentricity `ecc`, on a graph of `n_vertices` vertices.
///
/// Eccentricities bound each other: ecc(j) ≤ d(i, j) + ecc(i). In floating
/// point each distance is the rounded sum along a path of at most #V − 1
/// edges, within a factor 1 ± 2·#V·ε of the exact sum; the path from j
/// through i to the farthest vertex has at most 2·#V edges, and the bound
/// itself is rounded twice: so the bound is scaled up by 1 + 8·(#V + 1)·ε,
/// which covers all of it.
fn eccentricity_bound(d: f64, ecc: f64, n_vertices: usize) -> f64 {
    (d + ecc) * (1.0 + 8.0 * (n_vertices as f64 + 1.0) * f64::EPSILON)
}

/// What [`BaseGeodesics::compute_unless_beyond`] found.
#[derive(Debug, Clone)]
pub enum Measured {
    /// No field saw farther than the estimate: the geodesics, as
    /// [`BaseGeodesics::compute_with`] gives them.
    Within(BaseGeodesics),
    /// Some field saw farther: the largest distance any base's field sees
    /// (bit for bit [`BaseGeodesics::compute_with`]'s `diameter`).
    Beyond {
        /// That distance, in the mesh's length unit.
        diameter: f64,
        /// How many fields were run to find it (of one per base).
        fields_run: usize,
    },
}

/// Most bytes of f64 fields [`BaseGeodesics::compute_unless_beyond_reusing`]
/// holds from one sampling round for the next: a few per cent of a large
/// run's estimate (michael0 `--bases 1000`: ≈ 150 of the 207 fields a
/// Beyond round runs; every field of the default radius's rounds on TOSCA,
/// ≤ 36 fields, 15 MiB on michael).
pub const REUSE_BYTES: usize = 64 << 20;

/// Full edge-graph fields by source vertex, held from one sampling round
/// for the next ([`BaseGeodesics::compute_unless_beyond_reusing`]).
#[derive(Debug, Clone, Default)]
pub struct KnownFields {
    /// (source vertex, its #V distances), sorted by vertex.
    fields: Vec<(u32, Vec<f64>)>,
}

impl KnownFields {
    /// The field from vertex `v`, when held.
    fn get(&self, v: u32) -> Option<&[f64]> {
        self.fields
            .binary_search_by_key(&v, |f| f.0)
            .ok()
            .map(|k| self.fields[k].1.as_slice())
    }

    /// How many fields are held.
    pub fn len(&self) -> usize {
        self.fields.len()
    }

    /// No field is held.
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }
}

/// Groups of bases for [`BaseGeodesics::compute_unless_beyond`]'s rounds
/// in lanes: a head and the eligible bases a breadth-first search from it
/// meets first (as [`lanes`] groups a call's sources: sources near the
/// head share its sweep order best).
struct Nearest {
    /// (vertex, base index), sorted: the bases at each vertex.
    at: Vec<(u32, usize)>,
    /// BFS stamp per vertex.
    seen: Vec<u32>,
    stamp: u32,
    queue: Vec<u32>,
}

impl Nearest {
    fn new(n_vertices: usize, bases: &[VertexId]) -> Self {
        let mut at: Vec<(u32, usize)> = bases.iter().map(|b| b.0).zip(0..).collect();
        at.sort_unstable();
        Nearest {
            at,
            seen: vec![0; n_vertices],
            stamp: 0,
            queue: Vec::new(),
        }
    }

    /// Up to `count` groups of up to `size` bases, disjoint: each headed
    /// by the first base of `order` not yet grouped, followed by the
    /// `eligible` ungrouped bases nearest it (BFS hops from its vertex).
    fn groups(
        &mut self,
        adj: &Adjacency,
        bases: &[VertexId],
        order: &[usize],
        eligible: &[bool],
        size: usize,
        count: usize,
    ) -> Vec<Vec<usize>> {
        let mut taken = vec![false; eligible.len()];
        let mut out = Vec::new();
        for &head in order {
            if out.len() == count {
                break;
            }
            if taken[head] {
                continue;
            }
            taken[head] = true;
            let mut group = vec![head];
            let start = bases[head].0;
            self.stamp = self.stamp.wrapping_add(1);
            if self.stamp == 0 {
                self.seen.fill(0);
                self.stamp = 1;
            }
            self.queue.clear();
            self.queue.push(start);
            self.seen[start as usize] = self.stamp;
            let mut qi = 0;
            'search: while qi < self.queue.len() && group.len() < size {
                let u = self.queue[qi];
                qi += 1;
                let mut i = self.at.partition_point(|&(x, _)| x < u);
                while i < self.at.len() && self.at[i].0 == u {
                    let k = self.at[i].1;
                    if eligible[k] && !taken[k] {
                        taken[k] = true;
                        group.push(k);
                        if group.len() == size {
                            break 'search;
                        }
                    }
                    i += 1;
                }
                for &v in adj.row(u as usize).0 {
                    if self.seen[v as usize] != self.stamp {
                        self.seen[v as usize] = self.stamp;
                        self.queue.push(v);
                    }
                }
            }
            out.push(group);
        }
        out
    }
}

/// Geodesic distances between the base vertices of one mesh (SPEC §5) and,
/// optionally, the full field from each base.
#[derive(Debug, Clone)]
pub struct BaseGeodesics {
    /// Number of bases N.
    pub n: usize,
    /// N × N row-major distances between bases, **divided by `diameter`**
    /// (so in [0, 1]); exactly symmetric, zero diagonal.
    pub normalised: Vec<f64>,
    /// The geodesic diameter used to normalise: the larger of the two-sweep
    /// estimate given and the largest distance in any base's field.
    pub diameter: f64,
    /// Full field (raw distances, not normalised) from each base, as f32 to
    /// halve memory, when asked for: `fields[k][v]`.
    pub fields: Option<Vec<Vec<f32>>>,
}

/// One base's share of [`BaseGeodesics`]: its row of raw distances to the
/// bases, the longest finite distance of its field, and the field as f32
/// when kept.
type PerBase = (Vec<f64>, f64, Option<Vec<f32>>);

/// The field from base `s` read into its [`PerBase`].
fn measure_base(
    solver: &GeodesicSolver,
    ws: &mut GeodesicWorkspace,
    bases: &[VertexId],
    s: VertexId,
    keep_fields: bool,
) -> PerBase {
    measure_field(solver.field(ws, s), bases, keep_fields)
}

/// The [`PerBase`] of field `f` (#V distances from one base).
fn measure_field(f: &[f64], bases: &[VertexId], keep_fields: bool) -> PerBase {
    let row: Vec<f64> = bases.iter().map(|b| f[b.idx()]).collect();
    let max = f
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    let kept = keep_fields.then(|| f.iter().map(|&d| d as f32).collect::<Vec<f32>>());
    (row, max, kept)
}

impl BaseGeodesics {
    /// Compute from one Dijkstra per base. `diameter_estimate` is the
    /// two-sweep estimate (it is refined upward by every field's maximum).
    pub fn compute(
        adj: &Adjacency,
        bases: &[VertexId],
        diameter_estimate: f64,
        keep_fields: bool,
        par: Parallelism,
    ) -> Self {
        Self::compute_with(
            &GeodesicSolver::dijkstra(adj),
            bases,
            diameter_estimate,
            keep_fields,
            par,
        )
    }

    /// Compute from one run of `solver` per base. `diameter_estimate` is
    /// the two-sweep estimate (it is refined upward by every field's
    /// maximum). Identical results for any thread count.
    pub fn compute_with(
        solver: &GeodesicSolver,
        bases: &[VertexId],
        diameter_estimate: f64,
        keep_fields: bool,
        par: Parallelism,
    ) -> Self {
        let run = |ws: &mut GeodesicWorkspace, s: VertexId| {
            measure_base(solver, ws, bases, s, keep_fields)
        };
        let per_base: Vec<PerBase> = match par {
            _ if solver.method() == Method::EdgeDijkstra => {
                lanes::map_fields(solver.adj, &vertex_ids(bases), par, |_, f| {
                    measure_field(f, bases, keep_fields)
                })
            }
            Parallelism::Sequential => {
                let mut ws = solver.workspace();
                bases.iter().map(|&s| run(&mut ws, s)).collect()
            }
            Parallelism::Rayon => bases
                .par_iter()
                .map_init(|| solver.workspace(), |ws, &s| run(ws, s))
                .collect(),
        };
        Self::assemble(per_base, diameter_estimate, keep_fields)
    }

    /// The matrix, diameter and fields from each base's (row, longest
    /// distance, kept field), in base order.
    fn assemble(per_base: Vec<PerBase>, diameter_estimate: f64, keep_fields: bool) -> Self {
        let n = per_base.len();
        let diameter = per_base
            .iter()
            .map(|p| p.1)
            .fold(diameter_estimate, f64::max);
        let mut normalised = vec![0.0; n * n];
        for i in 0..n {
            for j in i + 1..n {
                // the runs from i and from j may differ in the last bits
                // (and fast marching is not symmetric): take the one from
                // the lower index so the matrix is symmetric
                let d = per_base[i].0[j] / diameter;
                normalised[i * n + j] = d;
                normalised[j * n + i] = d;
            }
        }
        let fields = keep_fields.then(|| {
            per_base
                .into_iter()
                .map(|p| p.2.unwrap_or_default())
                .collect()
        });
        BaseGeodesics {
            n,
            normalised,
            diameter,
            fields,
        }
    }

    /// [`compute_with`](Self::compute_with) when no base's field sees
    /// farther than `diameter_estimate`; otherwise only the diameter
    /// `compute_with` would have given (the largest distance any base's
    /// field sees), found without running every field.
    ///
    /// A round of [`crate::pipeline::PreparedMesh::sample_and_measure`]
    /// whose fields see farther than its diameter is discarded and the mesh
    /// sampled again; all it needs from that round is the new diameter
    /// (TOSCA dog0's source sample takes such a round at the default
    /// radius). Fields are run in batches, the bases that may be farthest
    /// out first (as in Takes & Kosters' bounding diameters): once one
    /// field has seen beyond the estimate, a base whose eccentricity is
    /// bounded by that of a base already run (triangle inequality, below)
    /// cannot raise the maximum and is not run. On dog0 (its source
    /// round at the two-sweep estimate) 34 fields of 96 are then run on one
    /// thread in 4 lanes batches, against 18 one at a time (about the same
    /// time: a batch of 9 costs about 5 scalar fields). Only edge-graph Dijkstra obeys the triangle inequality;
    /// other solvers run every field.
    pub fn compute_unless_beyond(
        solver: &GeodesicSolver,
        bases: &[VertexId],
        diameter_estimate: f64,
        keep_fields: bool,
        par: Parallelism,
    ) -> Measured {
        let mut known = KnownFields::default();
        Self::compute_unless_beyond_reusing(
            solver,
            bases,
            diameter_estimate,
            keep_fields,
            par,
            &mut known,
        )
    }

    /// [`compute_unless_beyond`](Self::compute_unless_beyond), bit for bit,
    /// taking the field of any base whose vertex has one in `known` instead
    /// of running it, and leaving in `known` the fields a Beyond round ran
    /// (emptied by a Within round): the next sampling round's bases are
    /// mostly the same vertices (TOSCA at the default radius: 64 of dog0's
    /// 87, 49 of michael2's 69, 95 of wolf1's 97, all 69 of remeshed hg's
    /// target), and a field is a function of its source vertex alone.
    /// `fields_run` counts only the fields run (whole or stopped early,
    /// below). At most [`REUSE_BYTES`] of fields are held.
    ///
    /// Where fields run scalar (graphs above the lanes' size limit) and are
    /// not kept, a base whose eccentricity is bounded by the estimate
    /// (the triangle bound from the fields already run) runs only until
    /// the bases after it are settled
    /// ([`DijkstraWorkspace::distances_to`]): its row supplies the matrix
    /// entries to those bases only (the lower index's run gives each
    /// entry, see `Self::assemble`), and its longest distance cannot
    /// raise the diameter, so the whole field is not needed (on the
    /// michael0 sample, ≈ 25 % of the vertex processings a round's fields
    /// make).
    pub fn compute_unless_beyond_reusing(
        solver: &GeodesicSolver,
        bases: &[VertexId],
        diameter_estimate: f64,
        keep_fields: bool,
        par: Parallelism,
        known: &mut KnownFields,
    ) -> Measured {
        let full = lanes::full_batch(solver.n_vertices());
        Self::unless_beyond(
            solver,
            bases,
            diameter_estimate,
            keep_fields,
            par,
            known,
            full,
            full == 1 && !keep_fields,
        )
        .0
    }

    /// [`compute_unless_beyond_reusing`](Self::compute_unless_beyond_reusing)
    /// with groups of `full` fields (1: scalar) and, when `rows_only`, the
    /// bases that need no whole field run only to the bases after them;
    /// also the number of those (tests force both on small graphs).
    #[allow(clippy::too_many_arguments)]
    fn unless_beyond(
        solver: &GeodesicSolver,
        bases: &[VertexId],
        diameter_estimate: f64,
        keep_fields: bool,
        par: Parallelism,
        known: &mut KnownFields,
        full: usize,
        rows_only: bool,
    ) -> (Measured, usize) {
        if solver.method() != Method::EdgeDijkstra {
            let g = Self::compute_with(solver, bases, diameter_estimate, keep_fields, par);
            return if g.diameter > diameter_estimate {
                (
                    Measured::Beyond {
                        diameter: g.diameter,
                        fields_run: bases.len(),
                    },
                    0,
                )
            } else {
                (Measured::Within(g), 0)
            };
        }
        let n = bases.len();
        let nv = solver.n_vertices();
        let threads = match par {
            Parallelism::Sequential => 1,
            Parallelism::Rayon => rayon::current_num_threads().max(1),
        };
        // Where fields run in SIMD lanes, a round runs groups of one full
        // lanes batch each: a head (the base of largest bound) and the
        // eligible bases nearest it, one group per thread, twice as many
        // groups each next round under rayon (see the scalar batches below
        // for why doubling). A group smaller than a full batch would run
        // scalar (`lanes::map_fields`), at about twice the cost per field:
        // with batches of 1, 2, 4 … fields, dog0→dog3's rounds ran mostly
        // scalar. On one thread a Beyond round's pruning still bites after
        // every group.
        let mut near = (full > 1).then(|| Nearest::new(nv, bases));
        // Scalar fields run in batches: the first one field per thread,
        // each next twice as large. Once a round is known to be beyond,
        // only the bases that can still raise the maximum run, so small
        // batches skip more fields; but every batch ends in a join, and a
        // round that is within runs every field, so batches of one field
        // per thread left one core idle for much of it (dog0→dog3's
        // geodesics 187 → 230 ms on 2 cores, barely faster than on 1).
        // Doubling keeps the first batches small and the join count
        // logarithmic.
        let mut batch = threads;
        // the fields a round may hold for the next one (see REUSE_BYTES)
        let room = (REUSE_BYTES / (nv.max(1) * 8)).saturating_sub(known.fields.len());
        let mut held: Vec<(u32, Vec<f64>)> = Vec::new();
        // sources `ids[k]`, k < `hold`, also hand their fields back
        let measure = |ids: &[u32], par: Parallelism, hold: usize| {
            // (this path is edge-graph Dijkstra's only: see above)
            lanes::map_fields(solver.adj, ids, par, |k, f| {
                (
                    measure_field(f, bases, keep_fields),
                    (k < hold).then(|| f.to_vec()),
                )
            })
        };
        // a row to the later bases only, its longest distance unknown (NaN)
        let measure_rows = |js: &[usize], par: Parallelism| {
            let run = |ws: &mut DijkstraWorkspace, j: usize| {
                let targets: Vec<u32> = bases[j + 1..].iter().map(|b| b.0).collect();
                let mut row = vec![f64::NAN; n];
                row[j + 1..].copy_from_slice(&ws.distances_to(solver.adj, bases[j].0, &targets));
                (row, f64::NAN, None)
            };
            match par {
                Parallelism::Sequential => {
                    let mut ws = DijkstraWorkspace::new(nv);
                    js.iter()
                        .map(|&j| run(&mut ws, j))
                        .collect::<Vec<PerBase>>()
                }
                Parallelism::Rayon => js
                    .par_iter()
                    .map_init(|| DijkstraWorkspace::new(nv), |ws, &j| run(ws, j))
                    .collect(),
            }
        };
        let mut rows_run = 0;
        let mut fields_run = 0;
        let mut per_base: Vec<Option<PerBase>> = vec![None; n];
        // upper bound on each base's eccentricity
        let mut bound = vec![f64::INFINITY; n];
        let mut longest = diameter_estimate;
        let mut beyond = false;
        let mut done: Vec<(usize, PerBase)> = bases
            .iter()
            .enumerate()
            .filter_map(|(i, b)| {
                known
                    .get(b.0)
                    .map(|f| (i, measure_field(f, bases, keep_fields)))
            })
            .collect();
        loop {
            for (i, r) in done.drain(..) {
                // (a row run only to the later bases bounds nothing)
                if !r.1.is_nan() {
                    longest = longest.max(r.1);
                    beyond |= r.1 > diameter_estimate;
                    for (b, &d) in bound.iter_mut().zip(&r.0) {
                        *b = b.min(eccentricity_bound(d, r.1, nv));
                    }
                }
                per_base[i] = Some(r);
            }
            if !beyond {
                // a round that stays within needs none of them
                held.clear();
            }
            // not run yet and, once the round is known to be beyond, able
            // to raise the maximum: the largest bounds first (ties by index)
            let eligible: Vec<bool> = (0..n)
                .map(|j| per_base[j].is_none() && !(beyond && bound[j] <= longest))
                .collect();
            let mut next: Vec<usize> = (0..n).filter(|&j| eligible[j]).collect();
            if next.is_empty() {
                break;
            }
            next.sort_by(|&a, &b| bound[b].total_cmp(&bound[a]).then(a.cmp(&b)));
            // the bases of this batch that need only their rows: not kept,
            // and their longest distance bounded by the estimate (so the
            // round cannot be beyond because of them)
            let mut rows: Vec<usize> = Vec::new();
            let groups: Vec<Vec<usize>> = match near.as_mut() {
                None => {
                    next.truncate(batch);
                    if rows_only && !beyond {
                        (rows, next) = next
                            .into_iter()
                            .partition(|&j| bound[j] <= diameter_estimate);
                    }
                    vec![next]
                }
                Some(near) => near.groups(solver.adj, bases, &next, &eligible, full, batch),
            };
            // how many of each group's fields are held, in group order
            let mut free = room.saturating_sub(held.len());
            let holds: Vec<usize> = groups
                .iter()
                .map(|g| {
                    let h = g.len().min(free);
                    free -= h;
                    h
                })
                .collect();
            let ids: Vec<Vec<u32>> = groups
                .iter()
                .map(|g| g.iter().map(|&i| bases[i].0).collect())
                .collect();
            let results: Vec<Vec<(PerBase, Option<Vec<f64>>)>> = match (near.is_some(), par) {
                // scalar: one call over all threads
                (false, _) => vec![measure(&ids[0], par, holds[0])],
                (true, Parallelism::Sequential) => ids
                    .iter()
                    .zip(&holds)
                    .map(|(g, &h)| measure(g, Parallelism::Sequential, h))
                    .collect(),
                (true, Parallelism::Rayon) => ids
                    .par_iter()
                    .zip(&holds)
                    .map(|(g, &h)| measure(g, Parallelism::Sequential, h))
                    .collect(),
            };
            for (&j, p) in rows.iter().zip(measure_rows(&rows, par)) {
                rows_run += 1;
                fields_run += 1;
                done.push((j, p));
            }
            if par == Parallelism::Rayon {
                batch = batch.saturating_mul(2);
            }
            for ((g, r), gid) in groups.iter().zip(results).zip(&ids) {
                for ((&i, (p, f)), &v) in g.iter().zip(r).zip(gid) {
                    fields_run += 1;
                    if let Some(f) = f {
                        held.push((v, f));
                    }
                    done.push((i, p));
                }
            }
        }
        if beyond {
            known.fields.append(&mut held);
            known.fields.sort_by_key(|f| f.0);
            return (
                Measured::Beyond {
                    diameter: longest,
                    fields_run,
                },
                rows_run,
            );
        }
        known.fields = Vec::new();
        let per_base: Vec<PerBase> = per_base
            .into_iter()
            .map(|p| p.expect("every base is run when none sees beyond"))
            .collect();
        (
            Measured::Within(Self::assemble(per_base, diameter_estimate, keep_fields)),
            rows_run,
        )
    }

    /// Normalised distance between bases `i` and `j`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.normalised[i * self.n + j]
    }

    /// Row `i` of the normalised matrix.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.normalised[i * self.n..(i + 1) * self.n]
    }
}

#[cfg(test)]
mod tests {
    use super::dijkstra::{multi_source, single_source};
    use super::*;
    use crate::mesh::TriMesh;
    use crate::synth;

    /// Edge-graph distance on a grid whose cells (cx × cy) are split along
    /// the (+1, +1) diagonal: diagonal steps only help when both offsets
    /// have the same sign.
    fn grid_graph_distance(di: i64, dj: i64, cx: f64, cy: f64) -> f64 {
        let (a, b) = (di.unsigned_abs() as f64, dj.unsigned_abs() as f64);
        if di.signum() * dj.signum() >= 0 {
            let m = a.min(b);
            m * (cx * cx + cy * cy).sqrt() + (a - m) * cx + (b - m) * cy
        } else {
            a * cx + b * cy
        }
    }

    #[test]
    fn plane_grid_matches_closed_form_and_bounds() {
        let (nx, ny, w, h) = (30usize, 20usize, 3.0, 1.6);
        let m = synth::plane_grid(nx, ny, w, h);
        let adj = Adjacency::from_mesh(&m);
        let (cx, cy) = (w / nx as f64, h / ny as f64);
        for &(i0, j0) in &[(0usize, 0usize), (7, 11), (30, 20), (15, 3)] {
            let d = single_source(&adj, (j0 * (nx + 1) + i0) as u32);
            for j in 0..=ny {
                for i in 0..=nx {
                    let v = j * (nx + 1) + i;
                    let (di, dj) = (i as i64 - i0 as i64, j as i64 - j0 as i64);
                    let exact = ((di as f64 * cx).powi(2) + (dj as f64 * cy).powi(2)).sqrt();
                    let expect = grid_graph_distance(di, dj, cx, cy);
                    assert!(
                        (d[v] - expect).abs() < 1e-9,
                        "({i},{j}): {} vs {expect}",
                        d[v]
                    );
                    assert!(d[v] >= exact - 1e-12, "below the exact distance");
                    assert!(
                        d[v] <= std::f64::consts::SQRT_2 * exact + 1e-12,
                        "above the √2 bound"
                    );
                }
            }
        }
    }

    #[test]
    fn cylinder_matches_unrolled_closed_form_and_bounds() {
        let (r, height, n, rings) = (1.0, 3.0, 40usize, 25usize);
        let m = synth::cylinder(r, height, n, rings);
        let adj = Adjacency::from_mesh(&m);
        // The prism of flat rectangles unrolls to a periodic flat strip:
        // circumferential step = chord c, vertical step = dz.
        let c = 2.0 * r * (std::f64::consts::PI / n as f64).sin();
        let dz = height / rings as f64;
        for &(i0, j0) in &[(0usize, 0usize), (13, 12), (39, 25)] {
            let d = single_source(&adj, (j0 * n + i0) as u32);
            for j in 0..=rings {
                for i in 0..n {
                    let v = j * n + i;
                    let k1 = ((i + n - i0) % n) as i64;
                    let k2 = n as i64 - k1;
                    let dj = j as i64 - j0 as i64;
                    let graph =
                        grid_graph_distance(k1, dj, c, dz).min(grid_graph_distance(-k2, dj, c, dz));
                    let k = k1.min(k2) as f64;
                    let exact = ((k * c).powi(2) + (dj as f64 * dz).powi(2)).sqrt();
                    assert!(
                        (d[v] - graph).abs() < 1e-9,
                        "({i},{j}): {} vs {graph}",
                        d[v]
                    );
                    assert!(d[v] >= exact - 1e-12);
                    assert!(d[v] <= std::f64::consts::SQRT_2 * exact + 1e-12);
                }
            }
        }
    }

    #[test]
    fn parallel_equals_sequential_bit_for_bit() {
        let m = synth::creature(&synth::Pose::numbered(1));
        let adj = Adjacency::from_mesh(&m);
        let sources: Vec<VertexId> = (0..40).map(|k| VertexId(k * 97)).collect();
        for method in Method::ALL {
            let solver = GeodesicSolver::new(method, &m, &adj);
            assert_eq!(solver.method(), method);
            let seq = distance_fields_with(&solver, &sources, Parallelism::Sequential);
            if method == Method::EdgeDijkstra {
                assert_eq!(
                    seq,
                    distance_fields(&adj, &sources, Parallelism::Sequential)
                );
            }
            let g1 =
                BaseGeodesics::compute_with(&solver, &sources, 1.0, true, Parallelism::Sequential);
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let par =
                    pool.install(|| distance_fields_with(&solver, &sources, Parallelism::Rayon));
                assert!(
                    seq.iter()
                        .flatten()
                        .zip(par.iter().flatten())
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{method}, {threads} threads"
                );
                let g2 = pool.install(|| {
                    BaseGeodesics::compute_with(&solver, &sources, 1.0, true, Parallelism::Rayon)
                });
                assert_eq!(g1.normalised, g2.normalised);
                assert_eq!(g1.fields, g2.fields);
                assert_eq!(g1.diameter.to_bits(), g2.diameter.to_bits());
            }
        }
    }

    /// Edge-graph solver cases for `compute_unless_beyond`: the creature
    /// (two-sweep estimate, half of it, and past the diameter), and TOSCA
    /// dog0 at its two-sweep estimate, whose fields see 5 % farther.
    fn unless_beyond_cases() -> Vec<(String, TriMesh, Vec<VertexId>, Vec<f64>)> {
        let m = synth::creature(&synth::Pose::numbered(2));
        let adj = Adjacency::from_mesh(&m);
        let bases: Vec<VertexId> = (0..60).map(|k| VertexId(k * 71)).collect();
        let (_, _, est) = two_sweep_diameter(&adj, VertexId(0));
        let full = BaseGeodesics::compute(&adj, &bases, 0.0, false, Parallelism::Rayon).diameter;
        let mut cases = vec![(
            "creature".to_string(),
            m,
            bases,
            vec![est, 0.5 * est, full, 2.0 * full],
        )];
        let dir = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let path = dir.join("tosca/dog0.off");
        if !path.is_file() {
            eprintln!(
                "SKIPPED: real data {} not found (set ISOCORR_DATA)",
                path.display()
            );
            return cases;
        }
        let p = crate::sampling::testing::Prepared::new(
            crate::mesh::io::read_mesh(&path, &Default::default())
                .unwrap()
                .mesh,
        );
        let s = p.sample(crate::sampling::Spacing::Radius(0.07));
        cases.push(("dog0".to_string(), p.mesh, s.bases, vec![s.diameter]));
        cases
    }

    #[test]
    fn eccentricity_bound_holds_for_every_pair_of_bases() {
        for (name, m, bases, _) in unless_beyond_cases() {
            let adj = Adjacency::from_mesh(&m);
            let fields = distance_fields(&adj, &bases, Parallelism::Rayon);
            let ecc: Vec<f64> = fields
                .iter()
                .map(|f| {
                    f.iter()
                        .copied()
                        .filter(|d| d.is_finite())
                        .fold(0.0, f64::max)
                })
                .collect();
            let mut slack = f64::INFINITY;
            for i in 0..bases.len() {
                for j in 0..bases.len() {
                    let b = eccentricity_bound(fields[i][bases[j].idx()], ecc[i], adj.n_vertices());
                    assert!(ecc[j] <= b, "{name}: bases {i}, {j}");
                    if i != j {
                        slack = slack.min(b - ecc[j]);
                    }
                }
            }
            // and it is of use: some pair of distinct bases nearly meets it
            assert!(slack < 0.05 * ecc[0], "{name}: slack {slack}");
        }
    }

    #[test]
    fn unless_beyond_equals_every_field_run_bit_for_bit() {
        let mut pruned = 0;
        for (name, m, bases, estimates) in unless_beyond_cases() {
            let adj = Adjacency::from_mesh(&m);
            for method in Method::ALL {
                let solver = GeodesicSolver::new(method, &m, &adj);
                for &est in &estimates {
                    let want = BaseGeodesics::compute_with(
                        &solver,
                        &bases,
                        est,
                        true,
                        Parallelism::Sequential,
                    );
                    for threads in [1, 2, 3] {
                        let pool = rayon::ThreadPoolBuilder::new()
                            .num_threads(threads)
                            .build()
                            .unwrap();
                        for par in [Parallelism::Sequential, Parallelism::Rayon] {
                            let got = pool.install(|| {
                                BaseGeodesics::compute_unless_beyond(
                                    &solver, &bases, est, true, par,
                                )
                            });
                            let case =
                                format!("{name} {method} estimate {est} {threads} threads {par:?}");
                            match got {
                                Measured::Within(g) => {
                                    assert!(want.diameter <= est, "{case}: sees beyond");
                                    assert_eq!(
                                        g.diameter.to_bits(),
                                        want.diameter.to_bits(),
                                        "{case}"
                                    );
                                    assert_eq!(g.normalised, want.normalised, "{case}");
                                    assert_eq!(g.fields, want.fields, "{case}");
                                }
                                Measured::Beyond {
                                    diameter,
                                    fields_run,
                                } => {
                                    assert!(want.diameter > est, "{case}: is within");
                                    assert_eq!(
                                        diameter.to_bits(),
                                        want.diameter.to_bits(),
                                        "{case}"
                                    );
                                    assert!(fields_run <= bases.len());
                                    if method == Method::EdgeDijkstra
                                        && par == Parallelism::Sequential
                                    {
                                        pruned += bases.len() - fields_run;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // the bound does leave fields out
        assert!(pruned > 0, "no field was left out");
    }

    /// Rows run only to the later bases (the scalar path's fields when not
    /// kept, forced here on small graphs by groups of one field) give
    /// the matrix and diameter every whole field gives, bit for bit, on
    /// 1–3 threads; and some rows are so run.
    #[test]
    fn rows_run_to_the_later_bases_equal_every_field_run_bit_for_bit() {
        let mut rows = 0;
        for (name, m, bases, estimates) in unless_beyond_cases() {
            let adj = Adjacency::from_mesh(&m);
            let solver = GeodesicSolver::dijkstra(&adj);
            for &est in &estimates {
                let want =
                    BaseGeodesics::compute_with(&solver, &bases, est, false, Parallelism::Rayon);
                for threads in [1, 2, 3] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    for par in [Parallelism::Sequential, Parallelism::Rayon] {
                        let (got, r) = pool.install(|| {
                            BaseGeodesics::unless_beyond(
                                &solver,
                                &bases,
                                est,
                                false,
                                par,
                                &mut KnownFields::default(),
                                1,
                                true,
                            )
                        });
                        rows += r;
                        let case = format!("{name} estimate {est} {threads} threads {par:?}");
                        match got {
                            Measured::Within(g) => {
                                assert!(want.diameter <= est, "{case}: sees beyond");
                                assert_eq!(g.diameter.to_bits(), want.diameter.to_bits(), "{case}");
                                assert!(
                                    g.normalised
                                        .iter()
                                        .zip(&want.normalised)
                                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                                    "{case}"
                                );
                                assert!(g.fields.is_none(), "{case}");
                            }
                            Measured::Beyond { diameter, .. } => {
                                assert!(want.diameter > est, "{case}: is within");
                                assert_eq!(diameter.to_bits(), want.diameter.to_bits(), "{case}");
                            }
                        }
                    }
                }
            }
        }
        assert!(rows > 0, "no row was run to the later bases only");
    }

    /// A discarded round's fields taken for the next round's bases at the
    /// same vertices give what running every field gives, bit for bit
    /// (Within: the geodesics; Beyond: the diameter), on 1 thread and all.
    #[test]
    fn reusing_a_discarded_rounds_fields_changes_nothing() {
        let mut reused = 0;
        for (name, m, bases, _) in unless_beyond_cases() {
            let adj = Adjacency::from_mesh(&m);
            let solver = GeodesicSolver::dijkstra(&adj);
            let nv = adj.n_vertices() as u32;
            let full =
                BaseGeodesics::compute(&adj, &bases, 0.0, false, Parallelism::Rayon).diameter;
            let mut known = KnownFields::default();
            let first = BaseGeodesics::compute_unless_beyond_reusing(
                &solver,
                &bases,
                0.5 * full,
                false,
                Parallelism::Sequential,
                &mut known,
            );
            assert!(
                matches!(first, Measured::Beyond { diameter, .. } if diameter.to_bits() == full.to_bits()),
                "{name}"
            );
            assert!(!known.is_empty(), "{name}: nothing held");
            // the next round: two thirds of the bases again, the rest moved
            let next: Vec<VertexId> = bases
                .iter()
                .enumerate()
                .map(|(k, b)| {
                    if k % 3 == 2 {
                        VertexId((b.0 + 7) % nv)
                    } else {
                        *b
                    }
                })
                .collect();
            reused += next.iter().filter(|b| known.get(b.0).is_some()).count();
            let d2 = BaseGeodesics::compute(&adj, &next, 0.0, false, Parallelism::Rayon).diameter;
            for par in [Parallelism::Sequential, Parallelism::Rayon] {
                let want =
                    BaseGeodesics::compute_with(&solver, &next, d2, true, Parallelism::Rayon);
                let mut k = known.clone();
                match BaseGeodesics::compute_unless_beyond_reusing(
                    &solver, &next, d2, true, par, &mut k,
                ) {
                    Measured::Within(g) => {
                        assert_eq!(g.diameter.to_bits(), want.diameter.to_bits(), "{name}");
                        assert_eq!(g.normalised, want.normalised, "{name}");
                        assert_eq!(g.fields, want.fields, "{name}");
                    }
                    Measured::Beyond { .. } => panic!("{name}: beyond its diameter"),
                }
                assert!(k.is_empty(), "{name}: a Within round keeps fields");
                let mut k = known.clone();
                match BaseGeodesics::compute_unless_beyond_reusing(
                    &solver,
                    &next,
                    0.5 * d2,
                    false,
                    par,
                    &mut k,
                ) {
                    Measured::Beyond { diameter, .. } => {
                        assert_eq!(diameter.to_bits(), d2.to_bits(), "{name}")
                    }
                    Measured::Within(_) => panic!("{name}: within half its diameter"),
                }
            }
        }
        assert!(reused > 0, "no field was reused");
    }

    #[test]
    fn fast_marching_base_geodesics_are_shorter_and_consistent() {
        let m = synth::creature(&synth::Pose::numbered(2));
        let adj = Adjacency::from_mesh(&m);
        let bases: Vec<VertexId> = (0..30).map(|k| VertexId(k * 131)).collect();
        let (_, _, est) = two_sweep_diameter(&adj, VertexId(0));
        let solver = GeodesicSolver::new(Method::FastMarching, &m, &adj);
        let g = BaseGeodesics::compute_with(&solver, &bases, est, true, Parallelism::Rayon);
        let d = BaseGeodesics::compute(&adj, &bases, est, false, Parallelism::Rayon);
        let fields = g.fields.as_ref().unwrap();
        let mut ws = solver.workspace();
        for i in 0..g.n {
            let f = solver.field(&mut ws, bases[i]);
            assert_eq!(fields[i], f.iter().map(|&x| x as f32).collect::<Vec<_>>());
            for j in 0..g.n {
                assert_eq!(g.get(i, j), g.get(j, i));
                assert!(g.get(i, j) * g.diameter <= d.get(i, j) * d.diameter);
                let lower = i.min(j);
                let from_lower = solver.field(&mut ws, bases[lower])[bases[i + j - lower].idx()];
                assert_eq!(g.get(i, j), from_lower / g.diameter);
            }
        }
        // a workspace of the other method is replaced, not misused
        let mut dws = GeodesicSolver::dijkstra(&adj).workspace();
        assert_eq!(
            solver.field(&mut dws, bases[3]).to_vec(),
            solver.field(&mut ws, bases[3]).to_vec()
        );
    }

    #[test]
    fn method_names_parse_and_serialise() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>(), Ok(m));
            assert_eq!(m.to_string(), m.name());
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
            assert_eq!(serde_json::from_str::<Method>(&json).unwrap(), m);
        }
        assert_eq!(Method::EdgeDijkstra.name(), "dijkstra");
        assert_eq!(Method::FastMarching.name(), "fmm");
        assert_eq!(Method::default(), Method::EdgeDijkstra);
        let err = "heat".parse::<Method>().unwrap_err();
        assert!(err.to_string().contains("\"heat\""), "{err}");
    }

    #[test]
    fn base_geodesics_are_symmetric_normalised_and_consistent() {
        let m = synth::creature(&synth::Pose::numbered(2));
        let adj = Adjacency::from_mesh(&m);
        let bases: Vec<VertexId> = (0..30).map(|k| VertexId(k * 131)).collect();
        let (_, _, est) = two_sweep_diameter(&adj, VertexId(0));
        let g = BaseGeodesics::compute(&adj, &bases, est, false, Parallelism::Rayon);
        assert!(g.diameter >= est);
        for i in 0..g.n {
            assert_eq!(g.get(i, i), 0.0);
            let f = single_source(&adj, bases[i].0);
            for j in 0..g.n {
                assert_eq!(g.get(i, j), g.get(j, i));
                assert!(g.get(i, j) <= 1.0);
                assert!((g.get(i, j) * g.diameter - f[bases[j].idx()]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn multi_source_labels_are_nearest_sources() {
        let m = synth::creature(&synth::Pose::rest());
        let adj = Adjacency::from_mesh(&m);
        let sources: Vec<u32> = vec![5, 900, 1800, 2700, 3600, 4500];
        let (dist, label) = multi_source(&adj, &sources);
        let fields: Vec<Vec<f64>> = sources.iter().map(|&s| single_source(&adj, s)).collect();
        for v in 0..adj.n_vertices() {
            let best = fields.iter().map(|f| f[v]).fold(f64::INFINITY, f64::min);
            assert_eq!(dist[v], best);
            assert_eq!(fields[label[v] as usize][v], best);
        }
    }

    #[test]
    fn two_sweep_is_a_lower_bound_on_the_diameter() {
        let m = synth::plane_grid(12, 9, 1.2, 0.9);
        let adj = Adjacency::from_mesh(&m);
        let (_, _, d) = two_sweep_diameter(&adj, VertexId(0));
        let all = distance_fields(
            &adj,
            &(0..adj.n_vertices() as u32)
                .map(VertexId)
                .collect::<Vec<_>>(),
            Parallelism::Rayon,
        );
        let true_max = all.iter().flatten().copied().fold(0.0, f64::max);
        assert!(
            d <= true_max + 1e-12 && d > 0.6 * true_max,
            "{d} vs {true_max}"
        );
    }
}
