//! Vertex-level refinement of a sparse map (issue 11, map `refined`).
//!
//! EM pairs source bases with *target bases*, so its error cannot fall
//! below the spacing of two independent samplings. Here each source base's
//! matched point moves off the target's base set to the mesh vertex that
//! minimises its isometric distortion against the other matched points:
//!
//! ```text
//! c_i(v) = 1/(N−1) · Σ_{j≠i} |g_S(s_i, s_j) − g_T(v, t_j)|
//! ```
//!
//! (normalised geodesics, SPEC §5 and §7; the d_iso of
//! [`crate::distortion`] with the target distances read from distance
//! fields). A field from every current target point t_j gives g_T(v, t_j)
//! for every vertex v, so scoring a candidate costs O(N). The candidates of
//! base i are the vertices within a ball around t_i (a multiple of the
//! sampling spacing r·diam); after a round, fields are recomputed only for
//! the points that moved. A round is kept only when the objective (D_iso
//! itself under uniform weights; by default a distortion weighted towards
//! near matches, see [`Weighting`]) falls and D_iso of the whole map does
//! not rise, so refinement never raises D_iso; the best map is returned.
//!
//! Target distances between the matched points follow one convention,
//! [`map_distances`], shared with the measures of a vertex map
//! ([`crate::eval::vertex_map_measures`]) so that a map nobody moved has
//! exactly the base map's D_iso.

use crate::distortion::pair_distortions;
use crate::geodesic::{
    distance_fields_in_cache_order, distance_fields_with, BaseGeodesics, DijkstraWorkspace,
    GeodesicSolver, Method,
};
use crate::mesh::VertexId;
use crate::Parallelism;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// How the points move within a round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Schedule {
    /// Every base picks its best vertex against the others' positions at
    /// the start of the round; the moved points' fields are then computed
    /// together (in parallel).
    #[default]
    #[serde(rename = "jacobi")]
    Jacobi,
    /// Bases move one after the other, in source-base order, each seeing
    /// the moves before it (its new field is computed before the next base
    /// is scored: one field at a time).
    #[serde(rename = "gauss_seidel")]
    GaussSeidel,
    /// One point moves per round: the base whose best vertex lowers its
    /// own distortion the most (the smallest change that helps; used to
    /// bring a placement just under a D_iso bound, [`adopt`]).
    #[serde(rename = "greedy")]
    Greedy,
}

/// How the other matches weigh in a point's distortion.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub enum Weighting {
    /// Every other match counts the same: the objective is D_iso itself.
    #[default]
    #[serde(rename = "uniform")]
    Uniform,
    /// w_ij = 1 / max(g_S(i, j), r): relative distortion.
    #[serde(rename = "relative")]
    Relative,
    /// w_ij = exp(−g_S(i, j)² / (2 (width · r)²)): near matches only.
    #[serde(rename = "local")]
    Local {
        /// Width in multiples of r.
        width: f64,
    },
}

/// Options of [`refine`]; `Default` is what `match` uses.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RefineOptions {
    /// Radius of the ball of candidate vertices around each current point,
    /// in multiples of the sampling spacing r·diam (edge-graph distance).
    /// Default 1.0.
    pub search_radius: f64,
    /// Most rounds (each: score, move, recompute the moved fields).
    /// Default 6.
    pub max_rounds: usize,
    /// Stop when a round lowers the objective by less than this fraction
    /// of it.
    /// Default 0.005.
    pub min_relative_gain: f64,
    /// How the points move within a round. Default Jacobi.
    pub schedule: Schedule,
    /// How the other matches weigh in (the objective). Default Gaussian
    /// weights of width 1.5 r: distances to far bases carry the stretch of
    /// every joint between, so near matches place a point better.
    pub weighting: Weighting,
    /// When the match also makes a dense map, the refined map becomes the
    /// dense map read at the source bases, polished by as few greedy moves
    /// as bring its D_iso to at most the start's ([`adopt`]); the
    /// distortion search runs only when that fails. Default true:
    /// measured (docs/refine.md), the spectral placement is nearer the
    /// truth than any distortion minimum (D_grd median 0.153 r against
    /// 0.334 r on 14 pairs), and a full distortion polish of it moves it
    /// away again.
    pub adopt_dense: bool,
    /// How far [`adopt`]'s polish may move a point, in multiples of r
    /// (edge-graph distance). Default 0.25.
    pub polish_radius: f64,
    /// Up to this many source bases a refused Jacobi round is redone
    /// Gauss–Seidel; above it the refusal ends the refinement. Default
    /// `usize::MAX`: always redo. A lower value saves about a third of
    /// the refinement at 500–3000 bases where the redo is refused (every
    /// TOSCA match measured there, docs/scale.md) but is not exact: on
    /// wolf0→wolf2 at 450 bases the redo is accepted and two more rounds
    /// follow (refined D_grd 0.503 r against 0.544 r without the redo).
    pub redo_up_to: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            search_radius: 1.0,
            max_rounds: 6,
            min_relative_gain: 0.005,
            schedule: Schedule::Jacobi,
            // measured on the 48 pairs of manifests/paper.csv with ground
            // truth (docs/refine.md): median D_grd 0.483 r (EM) → 0.322 r,
            // against 0.398 r with uniform weights (D_iso itself)
            weighting: Weighting::Local { width: 1.5 },
            adopt_dense: true,
            polish_radius: 0.25,
            redo_up_to: usize::MAX,
        }
    }
}

/// What [`refine`] needs from a match.
#[derive(Debug, Clone, Copy)]
pub struct RefineInput<'a> {
    /// The method's geodesic solver on the target (its edge graph gives the
    /// candidate balls).
    pub solver: &'a GeodesicSolver<'a>,
    /// Mesh vertex of each target base (the target sample's `bases`).
    pub target_bases: &'a [VertexId],
    /// The method's target base geodesics: `normalised` (N_T × N_T) and
    /// `diameter` (D, which normalises every target distance here). When
    /// `fields` holds the raw field from every target base (f32, N_T × #V,
    /// `sample_and_measure(.., keep_fields = true, ..)`), the start points'
    /// fields are taken from it instead of being computed.
    pub target_geodesics: &'a BaseGeodesics,
    /// The source base geodesics (N_S × N_S, normalised by the source's
    /// diameter).
    pub source_geodesics: &'a BaseGeodesics,
    /// Start: the target vertex of each source base, in source-base order
    /// (the chosen many-to-one map's target bases; may repeat).
    pub start: &'a [VertexId],
    /// The sampling radius r, a fraction of the diameter.
    pub radius: f64,
}

/// The refined map and how it was reached.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedMap {
    /// Target vertex of each source base, in source-base order (length N_S).
    pub target_vertices: Vec<VertexId>,
    /// Rounds whose result was kept.
    pub rounds: usize,
    /// Rounds run (the last may have been rejected or changed nothing).
    pub rounds_run: usize,
    /// D_iso of the start, then after each kept round (normalised units;
    /// never increasing).
    pub d_iso_history: Vec<f64>,
    /// The objective (see [`Weighting`]) of the start, then after each kept
    /// round (strictly decreasing; equal to `d_iso_history` under uniform
    /// weights). When `adopted`: the start's and the adopted map's (which
    /// may be higher: only D_iso is guarded then).
    pub objective_history: Vec<f64>,
    /// N_S × N_S row-major normalised target distances between the refined
    /// points (row = source base), by the convention of [`map_distances`].
    pub target_distances: Vec<f64>,
    /// Source bases whose point differs from the start.
    pub moved: usize,
    /// Distance fields computed (start fields not kept, then moved points;
    /// a field computed ahead on a wrong guess is not counted, so the count
    /// does not depend on the threads).
    pub fields_computed: usize,
    /// Wall time of the refinement, ms (with [`adopt`]'s when it ran).
    pub time_ms: f64,
    /// The points came from elsewhere (the dense map at the source bases,
    /// [`adopt`]); the histories are then the start's values and the
    /// adopted map's.
    pub adopted: bool,
}

impl RefinedMap {
    /// D_iso of the returned map (the last entry of the history).
    pub fn d_iso(&self) -> f64 {
        *self.d_iso_history.last().unwrap_or(&0.0)
    }
}

/// The base index of every vertex that is a target base (`None` elsewhere).
fn base_index_of(target_bases: &[VertexId], n_vertices: usize) -> Vec<Option<u32>> {
    let mut of = vec![None; n_vertices];
    for (b, v) in target_bases.iter().enumerate() {
        // a vertex listed twice keeps its first index (a sample never does)
        of[v.idx()].get_or_insert(b as u32);
    }
    of
}

/// Normalised target distance between the points `a` and `b` (mesh
/// vertices): 0 when they coincide; the method's base matrix when both are
/// target bases; else the field from the point that is not a base (the one
/// with the lower vertex id when neither is), read at the other. The
/// fields are numbered by `rank` (vertex `v` at `rank[v]`; `None`: the
/// mesh's own numbering).
fn pair_distance<'f>(
    a: VertexId,
    b: VertexId,
    base_of: &[Option<u32>],
    gt: &BaseGeodesics,
    field: &dyn Fn(VertexId) -> &'f [f64],
    rank: Option<&[u32]>,
) -> f64 {
    if a == b {
        return 0.0;
    }
    let at = |f: &[f64], v: VertexId| f[rank.map_or(v.idx(), |r| r[v.idx()] as usize)];
    match (base_of[a.idx()], base_of[b.idx()]) {
        (Some(i), Some(j)) => gt.get(i as usize, j as usize),
        (None, Some(_)) => at(field(a), b) / gt.diameter,
        (Some(_), None) => at(field(b), a) / gt.diameter,
        (None, None) => {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            at(field(lo), hi) / gt.diameter
        }
    }
}

/// The N × N row-major matrix of normalised target distances between
/// `points` (row/column = position in `points`) under one convention: 0
/// between equal points; `target_geodesics` between two target bases (so
/// a map on the bases has exactly the base map's distances); otherwise the
/// raw field, divided by `target_geodesics.diameter`, from the point that
/// is not a base (the lower vertex id when neither is), read at the other.
/// `field(v)` is the method's raw field from vertex `v` (#V values,
/// numbered by `rank` as in [`pair_distance`]); it is asked only for
/// points that are not bases.
fn distances_with<'f>(
    points: &[VertexId],
    base_of: &[Option<u32>],
    gt: &BaseGeodesics,
    field: &dyn Fn(VertexId) -> &'f [f64],
    rank: Option<&[u32]>,
) -> Vec<f64> {
    let n = points.len();
    let mut d = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let x = pair_distance(points[i], points[j], base_of, gt, field, rank);
            d[i * n + j] = x;
            d[j * n + i] = x;
        }
    }
    d
}

/// The target distances between `points` (one target vertex per source
/// base) from scratch, by the convention of [`RefinedMap::target_distances`]:
/// one field of `solver` per distinct point that is not a target base.
/// N × N row-major, normalised by `target_geodesics.diameter`.
pub fn map_distances(
    solver: &GeodesicSolver,
    target_bases: &[VertexId],
    target_geodesics: &BaseGeodesics,
    points: &[VertexId],
    par: Parallelism,
) -> Vec<f64> {
    let base_of = base_index_of(target_bases, solver.n_vertices());
    let mut off: Vec<VertexId> = points
        .iter()
        .copied()
        .filter(|v| base_of[v.idx()].is_none())
        .collect();
    off.sort_unstable();
    off.dedup();
    let fields: BTreeMap<VertexId, Vec<f64>> = off
        .iter()
        .copied()
        .zip(distance_fields_with(solver, &off, par))
        .collect();
    distances_with(points, &base_of, target_geodesics, &|v| &fields[&v], None)
}

/// D_iso of a map given its target distance matrix (N × N, source-base
/// indexed): the same sums, in the same order, as
/// [`crate::distortion::total_distortion`] on the base map.
pub fn map_d_iso(source_geodesics: &BaseGeodesics, target_distances: &[f64]) -> f64 {
    let d = map_pair_distortions(source_geodesics, target_distances);
    d.iter().sum::<f64>() / d.len().max(1) as f64
}

/// d_iso of each source base of a map given its target distance matrix
/// (N × N, source-base indexed), in source-base order.
pub fn map_pair_distortions(
    source_geodesics: &BaseGeodesics,
    target_distances: &[f64],
) -> Vec<f64> {
    let n = source_geodesics.n;
    assert_eq!(
        target_distances.len(),
        n * n,
        "target distances must be N × N"
    );
    let gt = BaseGeodesics {
        n,
        normalised: target_distances.to_vec(),
        diameter: 1.0,
        fields: None,
    };
    let pairs: Vec<(usize, usize)> = (0..n).map(|i| (i, i)).collect();
    pair_distortions(source_geodesics, &gt, &pairs)
}

/// A raw distance as the scoring reads it: rounded to f32 (as kept base
/// fields are), divided by the diameter (`inv` = 1 / D) and rounded to f32
/// again, so that a kept field and a freshly computed one score alike.
#[inline(always)]
fn scored(d: f32, inv: f64) -> f64 {
    (d as f64 * inv) as f32 as f64
}

/// The objective's N × N weights (`None` for uniform).
fn weights(gs: &BaseGeodesics, radius: f64, w: Weighting) -> Option<Vec<f64>> {
    let f: Box<dyn Fn(f64) -> f64> = match w {
        Weighting::Uniform => return None,
        Weighting::Relative => Box::new(move |g: f64| 1.0 / g.max(radius)),
        Weighting::Local { width } => {
            let s = width * radius;
            Box::new(move |g: f64| (-(g * g) / (2.0 * s * s)).exp())
        }
    };
    Some(gs.normalised.iter().map(|&g| f(g)).collect())
}

/// The objective under `w` ([`weights`]): D_iso itself when uniform
/// (`None`), else the weighted mean distortion.
fn objective_of(gs: &BaseGeodesics, w: Option<&[f64]>, d: &[f64]) -> f64 {
    match w {
        None => map_d_iso(gs, d),
        Some(w) => weighted_distortion(gs, w, d),
    }
}

/// Source bases whose point in `points` differs from `start`.
fn moved_from(points: &[VertexId], start: &[VertexId]) -> usize {
    points.iter().zip(start).filter(|(a, b)| a != b).count()
}

/// The weighted mean distortion: mean over i of
/// Σ_{j≠i} w_ij |g_S(i,j) − d_ij| / Σ_{j≠i} w_ij.
fn weighted_distortion(gs: &BaseGeodesics, w: &[f64], d: &[f64]) -> f64 {
    let n = gs.n;
    let mut total = 0.0;
    for i in 0..n {
        let (mut s, mut ws) = (0.0, 0.0);
        for j in 0..n {
            if j != i {
                s += w[i * n + j] * (gs.get(i, j) - d[i * n + j]).abs();
                ws += w[i * n + j];
            }
        }
        if ws > 0.0 {
            total += s / ws;
        }
    }
    total / n.max(1) as f64
}

/// A current point's raw field as the scoring reads it.
#[derive(Clone, Copy)]
enum FieldRef<'f> {
    /// A target base's field, rounded to f32 (kept, or computed here).
    Rounded(&'f [f32]),
    /// The exact field of a point off the bases.
    Exact(&'f [f64]),
}

/// Add point j's term to the scores of the candidates `cands` of base i:
/// `scores[k] += w · |g − scored(field(cands[k]))|`, where g = g_S(i, j)
/// and w = w_ij (`None`: uniform, no product, as D_iso sums it). An exact
/// field is read at `at[k]`, the candidate's index in its numbering
/// ([`Cands`]).
#[inline(always)]
fn accumulate(scores: &mut [f64], cands: Cands, field: FieldRef, g: f64, w: Option<f64>, inv: f64) {
    match (field, w) {
        (FieldRef::Rounded(f), None) => {
            for (s, &v) in scores.iter_mut().zip(cands.ids) {
                *s += (g - scored(f[v as usize], inv)).abs();
            }
        }
        (FieldRef::Rounded(f), Some(w)) => {
            for (s, &v) in scores.iter_mut().zip(cands.ids) {
                *s += w * (g - scored(f[v as usize], inv)).abs();
            }
        }
        (FieldRef::Exact(f), None) => {
            for (s, &v) in scores.iter_mut().zip(cands.at) {
                *s += (g - scored(f[v as usize] as f32, inv)).abs();
            }
        }
        (FieldRef::Exact(f), Some(w)) => {
            for (s, &v) in scores.iter_mut().zip(cands.at) {
                *s += w * (g - scored(f[v as usize] as f32, inv)).abs();
            }
        }
    }
}

/// A slice of a base's candidates: their mesh vertices (`ids`, where kept
/// base fields are read) and their indices in the exact fields' numbering
/// (`at`, [`GeodesicSolver::field_rank`]; equal to `ids` without one).
/// Exact fields stay in the order they were run in: the cache order of a
/// large mesh numbered far from locally, where a ball's vertices, scattered
/// over the mesh's numbering, lie close together, so the N reads of a
/// candidate's score land in few cache lines; and no field is mapped back.
#[derive(Clone, Copy)]
struct Cands<'c> {
    ids: &'c [u32],
    at: &'c [u32],
}

impl<'c> Cands<'c> {
    fn len(&self) -> usize {
        self.ids.len()
    }

    /// The candidates `range`.
    fn slice(self, range: std::ops::Range<usize>) -> Cands<'c> {
        Cands {
            ids: &self.ids[range.clone()],
            at: &self.at[range],
        }
    }
}

/// Base i's candidates: its current point first, then its ball (in any
/// order: [`pick`]'s choice does not depend on it).
fn candidates(cur: VertexId, ball: &[u32]) -> Vec<u32> {
    std::iter::once(cur.0).chain(ball.iter().copied()).collect()
}

/// The best candidate (strictly better than the current point, `cands[0]`,
/// else the current point; among equal better ones the lowest vertex id)
/// and how much lower its score is than the current point's (0 when it
/// stays). The choice does not depend on the order of `cands[1..]`: the
/// current point stays whenever it ties the least score (nothing strictly
/// below it can have been taken), else the lowest id among the least wins.
fn pick(cands: &[u32], scores: &[f64]) -> (VertexId, f64) {
    let cur = cands[0];
    let mut best = (scores[0], cur);
    for (&v, &c) in cands.iter().zip(scores).skip(1) {
        if c < best.0 || (c == best.0 && best.1 != cur && v < best.1) {
            best = (c, v);
        }
    }
    (VertexId(best.1), scores[0] - best.0)
}

/// A ball is read from its point's field ([`ball_in_field`]) when the mesh
/// has at most this many times the vertices of a ball: the pass costs well
/// under a nanosecond per vertex of the mesh, the search a queue push and
/// pop and a row of edges per vertex of the ball (≈ 0.1–0.2 µs). At the
/// default radius a ball holds ≈ 3 #V / N vertices, so the fields are
/// read up to N ≈ 200 (TOSCA pairs at the default N: 20–30× the ball);
/// at `--bases 1000` (≈ 150-vertex balls on 52K vertices) the search is
/// kept.
const BALL_SCAN_RATIO: usize = 64;

/// The vertices within `rho` (inclusive) of a point, read from its
/// edge-graph Dijkstra field: the ball [`DijkstraWorkspace::ball`] finds,
/// as a set. The search relaxes only paths whose every prefix is within
/// `rho`, and a path's rounded prefix sums never decrease, so it reaches
/// exactly the vertices whose field value is at most `rho`, at that value.
/// An exact field (in the numbering `order` maps back: `order[k]` is the
/// vertex at index k; `None`: the mesh's own) gives the set directly. A
/// rounded one (f32, mesh order) decides every vertex whose value is not
/// equal to `rho` rounded to f32 (rounding is monotone: a value below it
/// was at most `rho`, one above it was more); `None` when some value is
/// equal, which only the exact field can tell.
fn ball_in_field(field: FieldRef, order: Option<&[u32]>, rho: f64) -> Option<Vec<u32>> {
    match field {
        FieldRef::Exact(f) => Some(
            f.iter()
                .enumerate()
                .filter(|&(_, &d)| d <= rho)
                .map(|(k, _)| order.map_or(k as u32, |o| o[k]))
                .collect(),
        ),
        FieldRef::Rounded(f) => {
            let r = rho as f32;
            let mut ball = Vec::new();
            for (v, &d) in f.iter().enumerate() {
                if d == r {
                    return None;
                }
                if d < r {
                    ball.push(v as u32);
                }
            }
            Some(ball)
        }
    }
}

/// Test only: the switch and the counter of balls read from fields.
#[cfg(test)]
mod balls {
    use std::cell::Cell;
    use std::sync::atomic::AtomicUsize;

    thread_local! {
        /// Refinements started on this thread search every ball.
        pub static SEARCH_ONLY: Cell<bool> = const { Cell::new(false) };
    }

    /// Balls a refinement read from a field, over all threads and tests
    /// (only `balls_read_from_fields_refine_as_the_searched_ones` turns
    /// reading on and off, so only it can be the one that never read).
    pub static SCANNED: AtomicUsize = AtomicUsize::new(0);
}

/// Whether refinements started on this thread may read balls from fields
/// (always, except in tests that set [`balls::SEARCH_ONLY`]).
fn scan_balls() -> bool {
    #[cfg(test)]
    if balls::SEARCH_ONLY.get() {
        return false;
    }
    true
}

/// Bytes of candidate scores one pass of [`State::best_moves`] keeps
/// together: with the field being read, they stay in a core's L2 cache
/// (2 MiB here), so each field is streamed once per pass, not once per base.
const SCORE_BLOCK_BYTES: usize = 1 << 20;

/// Candidate-field reads (candidates × N) from which one base's scores are
/// shared out over the threads ([`State::best_move_in`]): below it the
/// work (a few microseconds) does not pay for a fork.
const PARALLEL_SCORE_READS: usize = 1 << 15;

/// Bases a Gauss–Seidel pass scores ahead for a guess
/// ([`State::field_with_guess`]). Measured (a trace of the redo passes of
/// `match` on dog0→dog3, michael0→michael2, cat0→cat2): the next base
/// whose move needs a field is mostly 1–4 bases on (about half the moves
/// of a redo are the refused Jacobi round's, whose fields are known), and
/// the guesses were right for 12 of 13 fields on dog0→dog3, 187 of 192 at
/// `--bases 1000` on michael, 27 of 29 on the 210K-vertex pair. Each base
/// scored costs the second thread a fraction of a field. Guessing further
/// (the fields of the next 2–3 guesses, or 8 companions in SIMD lanes,
/// beside the true one) was measured worse: on dog0→dog3 3 guesses were
/// right for 15 of 34 fields, 17 of 102 for two lanes batches of 9, and
/// lanes batches of far-apart sources need 1.5× the sweeps of near ones
/// (Session 8's `geodesic::lanes` test `bench_chosen`, removed with the
/// caller-chosen batches it measured in Session 9, docs/refine.md).
const GUESS_LOOK_AHEAD: usize = 4;

/// How a Gauss–Seidel pass computes the fields of its moves
/// ([`State::gauss_seidel`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Speculation {
    /// One field at a time, when its move is known (the plain pass; kept
    /// for the tests, which check the other against it).
    #[cfg_attr(not(test), allow(dead_code))]
    Off,
    /// With threads, the field of a guessed next move beside each needed
    /// one.
    Ahead,
}

/// The speculation of a refinement started on this thread: `Ahead`, or in
/// tests `Off` when [`spec::PLAIN`] is set.
fn speculation() -> Speculation {
    #[cfg(test)]
    if spec::PLAIN.get() {
        return Speculation::Off;
    }
    Speculation::Ahead
}

/// Test only: switch and counters of the speculative Gauss–Seidel pass.
#[cfg(test)]
mod spec {
    use std::cell::Cell;

    thread_local! {
        /// Refinements started on this thread run the plain pass.
        pub static PLAIN: Cell<bool> = const { Cell::new(false) };
        /// Fields computed on a guess: (taken by the move they were
        /// guessed for, dropped).
        pub static GUESSES: Cell<(usize, usize)> = const { Cell::new((0, 0)) };
    }

    pub fn count(taken: usize, dropped: usize) {
        let (t, d) = GUESSES.get();
        GUESSES.set((t + taken, d + dropped));
    }
}

/// The working state: current points and their fields.
///
/// Scoring reads the fields directly at the candidates: the earlier
/// vertex-major #V × N f32 table of all fields (one contiguous row per
/// candidate) cost #V × N writes, strided, per refill and as much memory
/// again for the snapshot a rejected round restored, while only the balls'
/// vertices are ever read. The values read are the table's (see
/// [`scored`]) and each score sums them in the same order, so the moves are
/// the same (test `scoring_from_the_fields_moves_as_the_table_did`).
struct State<'a> {
    input: RefineInput<'a>,
    base_of: Vec<Option<u32>>,
    n: usize,
    /// Raw f64 fields of the points that are not target bases, by vertex
    /// (exact distances for [`pair_distance`]).
    exact: BTreeMap<VertexId, Vec<f64>>,
    /// Raw fields (rounded to f32) of current points that are target bases
    /// when `input.target_geodesics.fields` does not keep them.
    base_fields: BTreeMap<VertexId, Vec<f32>>,
    points: Vec<VertexId>,
    fields_computed: usize,
    /// N × N weights of the objective (`None`: uniform).
    weights: Option<Vec<f64>>,
    /// How a Gauss–Seidel pass computes its fields.
    speculation: Speculation,
    /// Balls may be read from the points' fields ([`ball_in_field`]).
    scan_balls: bool,
    /// Numbering of the exact fields (`None`: the mesh's own):
    /// [`GeodesicSolver::field_rank`].
    rank: Option<&'a [u32]>,
    /// Test only: every move is checked against the earlier vertex-major
    /// table's scoring.
    #[cfg(test)]
    reference: Option<reference::Table>,
}

impl<'a> State<'a> {
    fn field_of(&self, v: VertexId) -> &[f64] {
        &self.exact[&v]
    }

    fn distances(&self) -> Vec<f64> {
        distances_with(
            &self.points,
            &self.base_of,
            self.input.target_geodesics,
            &|v| self.field_of(v),
            self.rank,
        )
    }

    /// `v`'s index in the exact fields.
    fn at(&self, v: usize) -> usize {
        self.rank.map_or(v, |r| r[v] as usize)
    }

    /// Candidate vertices `ids` with their indices in the exact fields.
    fn cands_at(&self, ids: &[u32]) -> Vec<u32> {
        match self.rank {
            Some(r) => ids.iter().map(|&v| r[v as usize]).collect(),
            None => ids.to_vec(),
        }
    }

    /// The field of point `v` (one of the current points; its field is
    /// known, [`Self::ensure_fields`]).
    fn field_ref(&self, v: VertexId) -> FieldRef<'_> {
        match (self.base_of[v.idx()], &self.input.target_geodesics.fields) {
            (Some(b), Some(kept)) => FieldRef::Rounded(&kept[b as usize]),
            (Some(_), None) => FieldRef::Rounded(&self.base_fields[&v]),
            (None, _) => FieldRef::Exact(&self.exact[&v]),
        }
    }

    /// Compute the fields of the given vertices that are not yet known
    /// (together, in parallel): exact ones off the bases, rounded ones of
    /// bases when the base fields are not kept.
    fn ensure_fields(&mut self, vertices: &[VertexId], par: Parallelism) {
        self.ensure_fields_with(vertices, par, &mut BTreeMap::new());
    }

    /// Whether [`Self::ensure_fields`] would compute `v`'s field.
    fn needs_field(&self, v: VertexId) -> bool {
        match self.base_of[v.idx()] {
            None => !self.exact.contains_key(&v),
            Some(_) => {
                self.input.target_geodesics.fields.is_none() && !self.base_fields.contains_key(&v)
            }
        }
    }

    /// [`Self::ensure_fields`], taking the raw fields found in `ready`
    /// (computed ahead, [`Self::gauss_seidel`]) instead of computing them;
    /// they count as computed here, when they are needed.
    fn ensure_fields_with(
        &mut self,
        vertices: &[VertexId],
        par: Parallelism,
        ready: &mut BTreeMap<VertexId, Vec<f64>>,
    ) {
        let mut need: Vec<VertexId> = vertices
            .iter()
            .copied()
            .filter(|&v| self.needs_field(v))
            .collect();
        need.sort_unstable();
        need.dedup();
        self.fields_computed += need.len();
        let compute: Vec<VertexId> = need
            .iter()
            .copied()
            .filter(|v| !ready.contains_key(v))
            .collect();
        let mut computed = compute
            .iter()
            .copied()
            .zip(distance_fields_in_cache_order(
                self.input.solver,
                &compute,
                par,
            ))
            .collect::<BTreeMap<_, _>>();
        for v in need {
            let f = ready
                .remove(&v)
                .or_else(|| computed.remove(&v))
                .expect("computed or ready");
            if self.base_of[v.idx()].is_some() {
                // in the mesh's numbering, as kept base fields are
                let rounded: Vec<f32> = (0..f.len()).map(|u| f[self.at(u)] as f32).collect();
                self.base_fields.insert(v, rounded);
            } else {
                self.exact.insert(v, f);
            }
        }
        self.sync_reference();
    }

    /// One Gauss–Seidel pass (`balls[i]` is base i's ball): bases move one
    /// after the other, each seeing the moves before it, so the field of
    /// each new point is needed before the next base is scored. The plain
    /// pass ([`Speculation::Off`]) computes them one at a time. With
    /// threads ([`Speculation::Ahead`]), whenever a move needs a field not
    /// yet computed, a second thread meanwhile guesses the next moves (the
    /// points as they are, this base still at its old point) and computes
    /// the field of the first guess that needs one
    /// ([`Self::field_with_guess`]). The walk goes on in order: a base
    /// whose true move (scored with every earlier move applied, as in the
    /// plain pass) was guessed takes the field computed ahead; the first
    /// that was not starts the next pair. So the moves are the plain
    /// pass's; the guesses only decide which fields are computed early,
    /// and a field computed on a wrong guess is dropped, not counted in
    /// `fields_computed`.
    fn gauss_seidel(&mut self, balls: &[Vec<u32>], par: Parallelism) {
        let n = self.n;
        let ahead = self.speculation == Speculation::Ahead
            && par == Parallelism::Rayon
            && rayon::current_num_threads() > 1;
        let mut ready: BTreeMap<VertexId, Vec<f64>> = BTreeMap::new();
        for i in 0..n {
            self.sync_reference();
            let v = self.best_move_in(i, &balls[i], par).0;
            if v == self.points[i] {
                continue;
            }
            #[cfg(test)]
            if self.needs_field(v) && ready.contains_key(&v) {
                spec::count(1, 0);
            }
            if ahead && self.needs_field(v) && !ready.contains_key(&v) {
                // a guess not taken by now was wrong
                #[cfg(test)]
                spec::count(0, ready.len());
                ready = self.field_with_guess(i, v, balls);
            }
            self.ensure_fields_with(&[v], Parallelism::Sequential, &mut ready);
            self.points[i] = v;
        }
        #[cfg(test)]
        spec::count(0, ready.len());
    }

    /// The field of base i's move `v`, and beside it (`rayon::join`) the
    /// field of a guessed move: the bases after i are scored in order with
    /// the current points (base i still at its old point), at most
    /// [`GUESS_LOOK_AHEAD`] of them, and the first whose best move is a
    /// vertex other than `v` whose field is not known is the guess (a base
    /// that stays, or moves to a known field, needs no field: looking past
    /// it keeps the second thread busy). Fields by vertex.
    fn field_with_guess(
        &self,
        i: usize,
        v: VertexId,
        balls: &[Vec<u32>],
    ) -> BTreeMap<VertexId, Vec<f64>> {
        let solver = self.input.solver;
        let field = move |v: VertexId| {
            distance_fields_in_cache_order(solver, &[v], Parallelism::Sequential).remove(0)
        };
        let last = self.n.min(i + 1 + GUESS_LOOK_AHEAD);
        let (fv, guess) = rayon::join(
            || field(v),
            || {
                (i + 1..last)
                    .find_map(|k| {
                        let u = self.best_move_in(k, &balls[k], Parallelism::Sequential).0;
                        (u != self.points[k] && u != v && self.needs_field(u)).then_some(u)
                    })
                    .map(|u| (u, field(u)))
            },
        );
        let mut ready: BTreeMap<VertexId, Vec<f64>> = guess.into_iter().collect();
        ready.insert(v, fv);
        ready
    }

    /// Test only: bring the reference table's columns up to the points.
    fn sync_reference(&mut self) {
        #[cfg(test)]
        if let Some(mut t) = self.reference.take() {
            t.sync(self);
            self.reference = Some(t);
        }
    }

    /// The scores of base i's candidates (`cands`, [`candidates`]) against
    /// the other current points: c_i(v) · (N − 1) under the weights.
    fn scores(&self, i: usize, cands: Cands) -> Vec<f64> {
        let mut s = vec![0.0; cands.len()];
        self.add_scores(&mut [(i, cands, &mut s[..])]);
        s
    }

    /// [`Self::scores`] for several bases at once, into `out` (zeroed):
    /// point j outer, so each field is read once for all of them; each
    /// score still sums over j in order.
    fn add_scores(&self, out: &mut [(usize, Cands, &mut [f64])]) {
        let n = self.n;
        let inv = 1.0 / self.input.target_geodesics.diameter;
        let gs = &self.input.source_geodesics.normalised;
        for j in 0..n {
            let f = self.field_ref(self.points[j]);
            for (i, cands, s) in out.iter_mut() {
                let i = *i;
                if i != j {
                    let w = self.weights.as_ref().map(|w| w[i * n + j]);
                    accumulate(s, *cands, f, gs[i * n + j], w, inv);
                }
            }
        }
    }

    /// The best move of base i within `ball` ([`pick`]); with threads, the
    /// candidates' scores are shared out in slices (each is its own sum,
    /// so the slices do not change them).
    fn best_move_in(&self, i: usize, ball: &[u32], par: Parallelism) -> (VertexId, f64) {
        let cands = candidates(self.points[i], ball);
        let at = self.cands_at(&cands);
        let all = Cands {
            ids: &cands,
            at: &at,
        };
        let threads = match par {
            Parallelism::Sequential => 1,
            Parallelism::Rayon => rayon::current_num_threads(),
        };
        let scores = if threads > 1 && cands.len() * self.n >= PARALLEL_SCORE_READS {
            let per = cands.len().div_ceil(threads);
            let mut s = vec![0.0; cands.len()];
            s.par_chunks_mut(per).enumerate().for_each(|(k, s)| {
                let c = all.slice(k * per..k * per + s.len());
                self.add_scores(&mut [(i, c, s)])
            });
            s
        } else {
            self.scores(i, all)
        };
        let best = pick(&cands, &scores);
        self.check_reference(i, ball, best);
        best
    }

    /// Test only: the move (and its gain, to the bit) is the table's.
    fn check_reference(&self, _i: usize, _ball: &[u32], _best: (VertexId, f64)) {
        #[cfg(test)]
        if let Some(t) = &self.reference {
            let r = t.best_move_in(self, _i, _ball);
            assert_eq!(
                (_best.0, _best.1.to_bits()),
                (r.0, r.1.to_bits()),
                "base {_i}: scored from the fields {_best:?}, from the table {r:?}"
            );
        }
    }

    /// [`Self::best_move_in`] for every base (`balls[i]` is base i's ball):
    /// blocks of bases whose scores fit [`SCORE_BLOCK_BYTES`] (at least one
    /// block per thread), in parallel. The blocks do not change the result.
    fn best_moves(&self, balls: &[Vec<u32>], par: Parallelism) -> Vec<(VertexId, f64)> {
        let cands: Vec<Vec<u32>> = (0..self.n)
            .map(|i| candidates(self.points[i], &balls[i]))
            .collect();
        let at: Vec<Vec<u32>> = cands.iter().map(|c| self.cands_at(c)).collect();
        let total: usize = cands.iter().map(Vec::len).sum();
        let threads = match par {
            Parallelism::Sequential => 1,
            Parallelism::Rayon => rayon::current_num_threads(),
        };
        let blocks = (total * 8)
            .div_ceil(SCORE_BLOCK_BYTES)
            .max(threads)
            .clamp(1, self.n.max(1));
        let per = self.n.div_ceil(blocks).max(1);
        let block = |b: usize| -> Vec<(VertexId, f64)> {
            let range = b * per..((b + 1) * per).min(self.n);
            let mut scores: Vec<Vec<f64>> =
                range.clone().map(|i| vec![0.0; cands[i].len()]).collect();
            let mut out: Vec<(usize, Cands, &mut [f64])> = range
                .clone()
                .zip(scores.iter_mut())
                .map(|(i, s)| {
                    let c = Cands {
                        ids: &cands[i],
                        at: &at[i],
                    };
                    (i, c, &mut s[..])
                })
                .collect();
            self.add_scores(&mut out);
            range
                .zip(&scores)
                .map(|(i, s)| pick(&cands[i], s))
                .collect()
        };
        let n_blocks = self.n.div_ceil(per);
        let moves: Vec<Vec<(VertexId, f64)>> = match par {
            Parallelism::Sequential => (0..n_blocks).map(block).collect(),
            Parallelism::Rayon => (0..n_blocks).into_par_iter().map(block).collect(),
        };
        let moves: Vec<(VertexId, f64)> = moves.into_iter().flatten().collect();
        for (i, &m) in moves.iter().enumerate() {
            self.check_reference(i, &balls[i], m);
        }
        moves
    }

    /// Base i's ball of radius `rho` read from its point's field
    /// ([`ball_in_field`]), `None` when that cannot tell it.
    fn ball_in_field(&self, i: usize, rho: f64) -> Option<Vec<u32>> {
        if self.input.solver.method() != Method::EdgeDijkstra {
            // the fields are fast marching's; balls are edge-graph ones
            return None;
        }
        let p = self.points[i];
        let field = match self.base_of[p.idx()] {
            None => FieldRef::Exact(self.exact.get(&p)?),
            Some(_) => self.field_ref(p),
        };
        let order = self
            .input
            .solver
            .adjacency()
            .cache_order()
            .map(|c| &c.order[..]);
        #[cfg(test)]
        balls::SCANNED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        ball_in_field(field, order, rho)
    }

    /// Drop fields no current point uses.
    fn prune(&mut self) {
        let used: std::collections::BTreeSet<VertexId> = self.points.iter().copied().collect();
        self.exact.retain(|v, _| used.contains(v));
        self.base_fields.retain(|v, _| used.contains(v));
    }
}

/// Refine a sparse map to vertex level (see the module docs). Each source
/// base's point moves to the vertex, within `opts.search_radius` · r · D
/// of it, that minimises its (weighted) distortion against the others;
/// rounds repeat while the objective falls by at least
/// `opts.min_relative_gain` of it, and a round that does not lower the
/// objective or would raise D_iso is discarded, so the result's D_iso is
/// never above the start's. Deterministic for any thread count.
///
/// Panics when `input.start` is not one vertex per source base.
pub fn refine(input: RefineInput, opts: &RefineOptions, par: Parallelism) -> RefinedMap {
    refine_until(input, opts, par, None)
}

/// [`refine`], stopping after the first kept round whose D_iso is at most
/// `stop_at` (when given).
fn refine_until(
    input: RefineInput,
    opts: &RefineOptions,
    par: Parallelism,
    stop_at: Option<f64>,
) -> RefinedMap {
    let t0 = Instant::now();
    let n = input.source_geodesics.n;
    assert_eq!(
        input.start.len(),
        n,
        "one start vertex per source base is needed"
    );
    let nv = input.solver.n_vertices();
    let adj = input.solver.adjacency();
    let mut st = State {
        input,
        base_of: base_index_of(input.target_bases, nv),
        n,
        exact: BTreeMap::new(),
        base_fields: BTreeMap::new(),
        points: input.start.to_vec(),
        fields_computed: 0,
        weights: weights(input.source_geodesics, input.radius, opts.weighting),
        speculation: speculation(),
        scan_balls: scan_balls(),
        rank: input.solver.field_rank(),
        #[cfg(test)]
        reference: reference::Table::new_if_enabled(nv, n),
    };
    let w = st.weights.clone();
    let objective = |d: &[f64]| objective_of(input.source_geodesics, w.as_deref(), d);
    // start fields: exact ones off the bases; base fields kept or computed
    let start = st.points.clone();
    st.ensure_fields(&start, par);

    let mut distances = st.distances();
    // The objective (D_iso under uniform weights) must fall for a round to
    // be kept, and D_iso itself must not rise: a weighted objective moves
    // points by their near matches, D_iso keeps the whole map honest.
    let d_iso_of = |d: &[f64]| map_d_iso(input.source_geodesics, d);
    let mut history = vec![objective(&distances)];
    let mut d_iso_history = vec![d_iso_of(&distances)];
    let rho = opts.search_radius * input.radius * input.target_geodesics.diameter;
    let (mut rounds, mut rounds_run) = (0, 0);
    let within = |d: f64| stop_at.is_some_and(|t| d <= t);
    while rounds_run < opts.max_rounds && !within(d_iso_history[0]) {
        rounds_run += 1;
        let before = st.points.clone();
        // The balls of the bases `idx`: each read from its point's field
        // when a pass over #V values is cheaper than the search (the first
        // ball, searched, tells its size), else searched. The same sets
        // ([`ball_in_field`]).
        let balls = |st: &State, idx: &[usize]| -> Vec<Vec<u32>> {
            let search = |ws: &mut DijkstraWorkspace, i: usize| -> Vec<u32> {
                let ball = ws.ball(adj, st.points[i].0, rho);
                ball.into_iter().map(|(v, _)| v).collect()
            };
            let Some((&first, rest)) = idx.split_first() else {
                return Vec::new();
            };
            let mut ws = DijkstraWorkspace::new(nv);
            let first = search(&mut ws, first);
            let scan = st.scan_balls && nv <= BALL_SCAN_RATIO * first.len().max(1);
            let one = |ws: &mut DijkstraWorkspace, i: usize| {
                scan.then(|| st.ball_in_field(i, rho))
                    .flatten()
                    .unwrap_or_else(|| search(ws, i))
            };
            let mut out = vec![first];
            match par {
                Parallelism::Sequential => out.extend(rest.iter().map(|&i| one(&mut ws, i))),
                Parallelism::Rayon => out.par_extend(
                    rest.par_iter()
                        .map_init(|| DijkstraWorkspace::new(nv), |ws, &i| one(ws, i)),
                ),
            }
            out
        };
        // A Jacobi round moves every point against the others' old
        // positions, and moves that each help can together hurt: such a
        // round is redone Gauss–Seidel (each move sees the ones before it),
        // up to `opts.redo_up_to` bases.
        let mut schedule = opts.schedule;
        // the balls around `before`, when a Jacobi round computed them: a
        // Gauss–Seidel redo starts from the same points
        let mut before_balls: Option<Vec<Vec<u32>>> = None;
        let accepted = loop {
            st.sync_reference();
            match schedule {
                Schedule::Jacobi => {
                    let all: Vec<usize> = (0..n).collect();
                    let b = balls(&st, &all);
                    let next: Vec<VertexId> =
                        st.best_moves(&b, par).into_iter().map(|m| m.0).collect();
                    st.ensure_fields(&next, par);
                    st.points = next;
                    before_balls = Some(b);
                }
                Schedule::Greedy => {
                    let all: Vec<usize> = (0..n).collect();
                    let b = balls(&st, &all);
                    let moves = st.best_moves(&b, par);
                    // the largest gain; ties to the lowest base index
                    let best = (0..n).filter(|&i| moves[i].0 != st.points[i]).fold(
                        None,
                        |acc: Option<usize>, i| match acc {
                            Some(a) if moves[a].1 >= moves[i].1 => Some(a),
                            _ => Some(i),
                        },
                    );
                    if let Some(i) = best {
                        let v = moves[i].0;
                        st.ensure_fields(&[v], Parallelism::Sequential);
                        st.points[i] = v;
                    }
                }
                Schedule::GaussSeidel => {
                    // base i's ball is around its point before the round
                    // (only the bases before it have moved): all at once
                    let b = match before_balls.take() {
                        Some(b) if st.points == before => b,
                        _ => balls(&st, &(0..n).collect::<Vec<_>>()),
                    };
                    st.gauss_seidel(&b, par);
                }
            }
            if st.points == before {
                break None;
            }
            let next_distances = st.distances();
            let d = objective(&next_distances);
            let d_iso = d_iso_of(&next_distances);
            if d < *history.last().expect("start recorded")
                && d_iso <= *d_iso_history.last().expect("start recorded")
            {
                break Some((d, d_iso, next_distances));
            }
            // discard the round: back to the points before it (their fields
            // are still known)
            st.points = before.clone();
            if schedule == Schedule::Jacobi && n <= opts.redo_up_to {
                schedule = Schedule::GaussSeidel;
            } else {
                break None;
            }
        };
        let Some((d, d_iso, next_distances)) = accepted else {
            break;
        };
        let last = *history.last().expect("start recorded");
        history.push(d);
        d_iso_history.push(d_iso);
        distances = next_distances;
        rounds += 1;
        st.prune();
        if d > last * (1.0 - opts.min_relative_gain) {
            break;
        }
        if within(d_iso) {
            break;
        }
    }
    let moved = moved_from(&st.points, input.start);
    RefinedMap {
        target_vertices: st.points,
        rounds,
        rounds_run,
        d_iso_history,
        objective_history: history,
        target_distances: distances,
        moved,
        fields_computed: st.fields_computed,
        time_ms: t0.elapsed().as_secs_f64() * 1e3,
        adopted: false,
    }
}

/// Most greedy polish moves [`adopt`] makes, as a share of the bases: a
/// placement that needs more is not near the D_iso bound (measured: the
/// pairs of manifests/paper.csv that were adopted needed 0–11 moves of ≈ 90).
const POLISH_MOVES_SHARE: f64 = 0.25;

/// The dense map's points as the refined map: `candidate` (one target
/// vertex per source base, e.g. the dense map read at the source bases),
/// polished by single greedy moves within `opts.polish_radius` · r of it
/// ([`Schedule::Greedy`], uniform weights, so each move lowers D_iso)
/// only until its D_iso is at most the start's (`input.start`, the EM
/// map), so that refinement still never raises D_iso. `None` when that
/// bound is not reached within ⌈N/4⌉ moves: the caller then runs the
/// distortion search ([`refine`]) instead. The histories are
/// `[start, result]`; `rounds` counts the polish moves; `moved` counts
/// points off the start. Costs one field per distinct candidate point
/// that is not a target base, and one per polish move.
///
/// Why polish only up to the start's D_iso, not to a distortion minimum:
/// the minimum is not at the truth (docs/refine.md), so the spectral
/// placement is nearer the truth than any distortion search from it, and
/// a placement just above the bound (TOSCA dog0→dog3: 0.03150 against
/// 0.03148) needs one move to satisfy it.
///
/// Panics when `candidate` or `input.start` is not one vertex per source
/// base.
pub fn adopt(
    input: RefineInput,
    candidate: &[VertexId],
    opts: &RefineOptions,
    par: Parallelism,
) -> Option<RefinedMap> {
    let t0 = Instant::now();
    let n = input.source_geodesics.n;
    assert_eq!(candidate.len(), n, "one candidate vertex per source base");
    assert_eq!(input.start.len(), n, "one start vertex per source base");
    // the start's distances come from the base geodesics: no field
    let start_distances = map_distances(
        input.solver,
        input.target_bases,
        input.target_geodesics,
        input.start,
        par,
    );
    let start_d_iso = map_d_iso(input.source_geodesics, &start_distances);
    let polish_opts = RefineOptions {
        search_radius: opts.polish_radius,
        max_rounds: (n as f64 * POLISH_MOVES_SHARE).ceil() as usize,
        min_relative_gain: 0.0,
        schedule: Schedule::Greedy,
        weighting: Weighting::Uniform,
        ..opts.clone()
    };
    let polished = refine_until(
        RefineInput {
            start: candidate,
            ..input
        },
        &polish_opts,
        par,
        Some(start_d_iso),
    );
    let d_iso = polished.d_iso();
    if d_iso > start_d_iso {
        return None;
    }
    let w = weights(input.source_geodesics, input.radius, opts.weighting);
    let objective = |d: &[f64]| objective_of(input.source_geodesics, w.as_deref(), d);
    Some(RefinedMap {
        moved: moved_from(&polished.target_vertices, input.start),
        d_iso_history: vec![start_d_iso, d_iso],
        objective_history: vec![
            objective(&start_distances),
            objective(&polished.target_distances),
        ],
        time_ms: t0.elapsed().as_secs_f64() * 1e3,
        adopted: true,
        ..polished
    })
}

/// The earlier scoring, kept as the reference the fast one is tested
/// against: a vertex-major #V × N f32 table of the current points' fields,
/// a column refilled whenever its point changes, scored row by row.
#[cfg(test)]
mod reference {
    use super::{FieldRef, State};
    use crate::mesh::VertexId;
    use std::cell::Cell;

    thread_local! {
        /// Refinements started on this thread score from the table.
        pub static ENABLED: Cell<bool> = const { Cell::new(false) };
    }

    pub struct Table {
        n: usize,
        /// `rows[v * n + j]`: normalised distance from point j to vertex v.
        rows: Vec<f32>,
        /// The point whose field column j holds.
        of: Vec<Option<VertexId>>,
    }

    /// Write a raw field, divided by the diameter (`inv` = 1 / D), into
    /// column `j` (rounded to f32 first, as kept base fields are).
    fn set_column(
        table: &mut [f32],
        n: usize,
        j: usize,
        inv: f64,
        column: impl Iterator<Item = f32>,
    ) {
        for (v, d) in column.enumerate() {
            table[v * n + j] = (d as f64 * inv) as f32;
        }
    }

    impl Table {
        pub fn new_if_enabled(nv: usize, n: usize) -> Option<Table> {
            ENABLED.get().then(|| Table {
                n,
                rows: vec![0.0; nv * n],
                of: vec![None; n],
            })
        }

        pub fn sync(&mut self, st: &State) {
            let (n, inv) = (self.n, 1.0 / st.input.target_geodesics.diameter);
            for j in 0..n {
                let p = st.points[j];
                if self.of[j] == Some(p) {
                    continue;
                }
                match st.field_ref(p) {
                    FieldRef::Rounded(f) => {
                        set_column(&mut self.rows, n, j, inv, f.iter().copied())
                    }
                    FieldRef::Exact(f) => set_column(
                        &mut self.rows,
                        n,
                        j,
                        inv,
                        (0..f.len()).map(|v| f[st.at(v)] as f32),
                    ),
                }
                self.of[j] = Some(p);
            }
        }

        pub fn best_move_in(&self, st: &State, i: usize, ball: &[u32]) -> (VertexId, f64) {
            let n = self.n;
            assert!(
                (0..n).all(|j| self.of[j] == Some(st.points[j])),
                "the reference table is behind the points"
            );
            let gs = st.input.source_geodesics.row(i);
            let score = |v: u32| -> f64 {
                let row = &self.rows[v as usize * n..(v as usize + 1) * n];
                let mut s = 0.0;
                match &st.weights {
                    None => {
                        for j in 0..n {
                            if j != i {
                                s += (gs[j] - row[j] as f64).abs();
                            }
                        }
                    }
                    Some(w) => {
                        let w = &w[i * n..(i + 1) * n];
                        for j in 0..n {
                            if j != i {
                                s += w[j] * (gs[j] - row[j] as f64).abs();
                            }
                        }
                    }
                }
                s
            };
            let cur = st.points[i];
            let mut best = (score(cur.0), cur.0);
            for &v in ball {
                let c = score(v);
                if c < best.0 || (c == best.0 && best.1 != cur.0 && v < best.1) {
                    best = (c, v);
                }
            }
            (VertexId(best.1), score(cur.0) - best.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;

    /// Run `f` with every move checked against the reference table's
    /// (`on`; else unchecked).
    fn scoring<T>(on: bool, f: impl FnOnce() -> T) -> T {
        reference::ENABLED.set(on);
        let r = f();
        reference::ENABLED.set(false);
        r
    }

    /// Equal in everything but the wall time.
    fn assert_same(a: &RefinedMap, b: &RefinedMap, what: &str) {
        let b = RefinedMap {
            time_ms: a.time_ms,
            ..b.clone()
        };
        assert_eq!(a, &b, "{what}");
    }

    /// `refine` with the plain Gauss–Seidel pass and with the speculative
    /// one, on two threads: everything but the time equal (the points,
    /// rounds, histories, distances and `fields_computed`); returns the
    /// guessed fields (taken, dropped) of the speculative runs.
    fn speculation_changes_nothing(
        input: RefineInput,
        what: &str,
        schedules: &[Schedule],
    ) -> (usize, usize) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let mut guesses = (0, 0);
        for &schedule in schedules {
            for weighting in [Weighting::Uniform, Weighting::Local { width: 1.5 }] {
                let o = RefineOptions {
                    schedule,
                    weighting,
                    ..Default::default()
                };
                let (plain, fast) = pool.install(|| {
                    spec::PLAIN.set(true);
                    let plain = refine(input, &o, Parallelism::Rayon);
                    spec::PLAIN.set(false);
                    spec::GUESSES.set((0, 0));
                    let fast = refine(input, &o, Parallelism::Rayon);
                    let (t, d) = spec::GUESSES.get();
                    guesses = (guesses.0 + t, guesses.1 + d);
                    (plain, fast)
                });
                let what = format!("{what}: {schedule:?}, {weighting:?}");
                let moves = |r: &RefinedMap| (r.fields_computed, r.rounds, r.rounds_run);
                assert_eq!(moves(&plain), moves(&fast), "{what}: fields, rounds");
                let differ: Vec<usize> = (0..plain.target_vertices.len())
                    .filter(|&i| plain.target_vertices[i] != fast.target_vertices[i])
                    .collect();
                assert!(
                    differ.is_empty(),
                    "{what}: the points of bases {differ:?} differ"
                );
                assert_same(&plain, &fast, &what);
                assert!(plain.moved > 0, "{what}: nothing moved");
            }
        }
        guesses
    }

    /// The map of `pt`'s target base nearest each source base's own
    /// vertex (the meshes share their vertex order): a start a little off
    /// the truth.
    fn nearest_base_start(
        source_bases: &[VertexId],
        target_bases: &[VertexId],
        adj: &crate::geometry::Adjacency,
    ) -> Vec<VertexId> {
        let sources: Vec<u32> = target_bases.iter().map(|v| v.0).collect();
        let (_, label) = crate::geodesic::dijkstra::multi_source(adj, &sources);
        source_bases
            .iter()
            .map(|v| target_bases[label[v.idx()] as usize])
            .collect()
    }

    /// The creature in two poses (one vertex order), sampled as a match
    /// samples them: the target's base geodesics with their fields kept
    /// and without, and a start mapping each source base to the target
    /// base nearest its own vertex on the target, a little off the truth.
    struct CreaturePair {
        pt: Prepared,
        source_sample: crate::sampling::Sample,
        source_geodesics: BaseGeodesics,
        target_sample: crate::sampling::Sample,
        kept: BaseGeodesics,
        computed: BaseGeodesics,
        start: Vec<VertexId>,
    }

    fn creature_pair() -> CreaturePair {
        let (ps, pt) = (Prepared::creature(2), Prepared::creature(5));
        let source_sample = ps.sample(Spacing::Radius(0.07));
        let source_geodesics = ps.base_geodesics(&source_sample);
        let target_sample = pt.sample(Spacing::Radius(source_sample.radius));
        let solver = GeodesicSolver::dijkstra(&pt.adjacency);
        let kept = BaseGeodesics::compute_with(
            &solver,
            &target_sample.bases,
            pt.diameter,
            true,
            Parallelism::Rayon,
        );
        let computed = BaseGeodesics {
            fields: None,
            ..kept.clone()
        };
        let start = nearest_base_start(&source_sample.bases, &target_sample.bases, &pt.adjacency);
        CreaturePair {
            pt,
            source_sample,
            source_geodesics,
            target_sample,
            kept,
            computed,
            start,
        }
    }

    #[test]
    fn speculative_gauss_seidel_moves_as_the_plain_pass_on_the_creature() {
        let CreaturePair {
            pt,
            source_sample,
            source_geodesics,
            target_sample,
            kept,
            computed,
            start,
        } = creature_pair();
        let solver = GeodesicSolver::dijkstra(&pt.adjacency);
        let mut guesses = (0, 0);
        for gt in [&computed, &kept] {
            let input = RefineInput {
                solver: &solver,
                target_bases: &target_sample.bases,
                target_geodesics: gt,
                source_geodesics: &source_geodesics,
                start: &start,
                radius: source_sample.radius,
            };
            let what = format!("creature, kept {}", gt.fields.is_some());
            let g = speculation_changes_nothing(input, &what, &[Schedule::GaussSeidel]);
            guesses = (guesses.0 + g.0, guesses.1 + g.1);
        }
        assert!(
            guesses.0 > 0,
            "no guessed field was ever taken: {guesses:?}"
        );
    }

    #[test]
    fn speculative_gauss_seidel_moves_as_the_plain_pass_on_a_real_pair() {
        let dir = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let load = |name: &str| {
            let path = dir.join(name);
            if !path.is_file() {
                eprintln!(
                    "SKIPPED: real data {} not found (set ISOCORR_DATA)",
                    path.display()
                );
                return None;
            }
            let m = crate::mesh::io::read_mesh(&path, &Default::default()).unwrap();
            Some(Prepared::new(m.mesh))
        };
        let (Some(ps), Some(pt)) = (load("tosca/dog0.off"), load("tosca/dog3.off")) else {
            return;
        };
        let source_sample = ps.sample(Spacing::Radius(0.07));
        let source_geodesics = ps.base_geodesics(&source_sample);
        let target_sample = pt.sample(Spacing::Radius(source_sample.radius));
        let solver = GeodesicSolver::dijkstra(&pt.adjacency);
        let kept = BaseGeodesics::compute_with(
            &solver,
            &target_sample.bases,
            pt.diameter,
            true,
            Parallelism::Rayon,
        );
        let start = nearest_base_start(&source_sample.bases, &target_sample.bases, &pt.adjacency);
        let input = RefineInput {
            solver: &solver,
            target_bases: &target_sample.bases,
            target_geodesics: &kept,
            source_geodesics: &source_geodesics,
            start: &start,
            radius: source_sample.radius,
        };
        // Jacobi: the default, whose refused rounds are redone Gauss–Seidel
        let guesses = speculation_changes_nothing(
            input,
            "dog0→dog3",
            &[Schedule::Jacobi, Schedule::GaussSeidel],
        );
        assert!(
            guesses.0 > 0,
            "no guessed field was ever taken: {guesses:?}"
        );
        eprintln!(
            "dog0→dog3: guessed fields taken {}, dropped {}",
            guesses.0, guesses.1
        );
    }

    #[test]
    fn fields_kept_in_a_cache_order_refine_as_the_mesh_order_did() {
        // the target graph given a cache order (the reverse of RCM, so
        // that nearly every vertex's index changes): the exact fields are
        // then kept and read in that numbering; every refinement and
        // polish must come out as with the fields in the mesh's own
        let CreaturePair {
            pt,
            source_sample,
            source_geodesics,
            target_sample,
            kept,
            computed,
            start,
        } = creature_pair();
        let own = GeodesicSolver::dijkstra(&pt.adjacency);
        assert!(own.field_rank().is_none());
        let mut order = crate::geometry::rcm_order(&pt.adjacency);
        order.reverse();
        let ordered = pt.adjacency.with_cache_order(order);
        let renumbered = GeodesicSolver::dijkstra(&ordered);
        let rank = renumbered.field_rank().expect("given one");
        assert!(
            rank.iter()
                .enumerate()
                .filter(|&(v, &r)| v != r as usize)
                .count()
                > rank.len() / 2
        );
        let mut candidate = start.clone();
        for v in candidate.iter_mut().step_by(8) {
            *v = VertexId(*pt.adjacency.row(v.idx()).0.iter().max().unwrap());
        }
        let mut moved = 0;
        for gt in [&computed, &kept] {
            let input = |solver| RefineInput {
                solver,
                target_bases: &target_sample.bases,
                target_geodesics: gt,
                source_geodesics: &source_geodesics,
                start: &start,
                radius: source_sample.radius,
            };
            for par in [Parallelism::Sequential, Parallelism::Rayon] {
                for schedule in [Schedule::Jacobi, Schedule::GaussSeidel] {
                    let o = RefineOptions {
                        schedule,
                        ..Default::default()
                    };
                    let what = format!("{schedule:?}, kept {}, {par:?}", gt.fields.is_some());
                    let want = refine(input(&own), &o, par);
                    // the scoring also checked against the table (which
                    // reads the fields through their numbering)
                    let got = scoring(true, || refine(input(&renumbered), &o, par));
                    assert_same(&want, &got, &what);
                    moved += want.moved;
                }
                let o = RefineOptions::default();
                let want = adopt(input(&own), &candidate, &o, par);
                let got = adopt(input(&renumbered), &candidate, &o, par);
                assert_eq!(want.is_some(), got.is_some());
                if let (Some(w), Some(g)) = (&want, &got) {
                    assert_same(w, g, "adopt");
                }
            }
        }
        assert!(moved > 0, "nothing moved");
    }

    #[test]
    fn scoring_from_the_fields_moves_as_the_table_did() {
        let CreaturePair {
            pt,
            source_sample,
            source_geodesics,
            target_sample,
            kept,
            computed,
            start,
        } = creature_pair();
        let solver = GeodesicSolver::dijkstra(&pt.adjacency);
        // a candidate a little off the start: every 8th point pushed two
        // edges away, for the greedy polish of `adopt`
        let mut candidate = start.clone();
        for v in candidate.iter_mut().step_by(8) {
            for _ in 0..2 {
                *v = VertexId(*pt.adjacency.row(v.idx()).0.iter().max().unwrap());
            }
        }
        let mut polished = 0;
        for gt in [&computed, &kept] {
            let input = RefineInput {
                solver: &solver,
                target_bases: &target_sample.bases,
                target_geodesics: gt,
                source_geodesics: &source_geodesics,
                start: &start,
                radius: source_sample.radius,
            };
            for schedule in [Schedule::Jacobi, Schedule::GaussSeidel] {
                for weighting in [Weighting::Uniform, Weighting::Local { width: 1.5 }] {
                    let o = RefineOptions {
                        schedule,
                        weighting,
                        ..Default::default()
                    };
                    let what = format!("{schedule:?}, {weighting:?}, kept {}", gt.fields.is_some());
                    let runs: Vec<RefinedMap> = [Parallelism::Sequential, Parallelism::Rayon]
                        .into_iter()
                        .map(|par| {
                            let fast = scoring(false, || refine(input, &o, par));
                            let checked = scoring(true, || refine(input, &o, par));
                            assert_same(&fast, &checked, &format!("{what}, {par:?}"));
                            fast
                        })
                        .collect();
                    // the guessed fields of a Gauss-Seidel pass with threads
                    // change neither the map nor the count
                    assert_same(&runs[0], &runs[1], &format!("{what}: threads"));
                    assert!(
                        runs[0].moved > 0 && runs[0].rounds > 0,
                        "{what}: nothing moved"
                    );
                }
            }
            for par in [Parallelism::Sequential, Parallelism::Rayon] {
                let o = RefineOptions::default();
                let fast = scoring(false, || adopt(input, &candidate, &o, par));
                let checked = scoring(true, || adopt(input, &candidate, &o, par));
                assert_eq!(fast.is_some(), checked.is_some());
                if let (Some(f), Some(t)) = (&fast, &checked) {
                    assert_same(f, t, "adopt");
                    polished += f.rounds;
                }
            }
        }
        assert!(polished > 0, "the greedy polish never moved");
    }

    /// Sorted, to compare balls as sets.
    fn sorted(mut b: Vec<u32>) -> Vec<u32> {
        b.sort_unstable();
        b
    }

    #[test]
    fn balls_read_from_fields_are_the_searched_sets() {
        let CreaturePair {
            pt,
            target_sample,
            kept,
            ..
        } = creature_pair();
        let rho = target_sample.radius * pt.diameter;
        let mut order = crate::geometry::rcm_order(&pt.adjacency);
        order.reverse();
        let ordered = pt.adjacency.with_cache_order(order);
        let (mut exact, mut rounded) = (0, 0);
        for adj in [&pt.adjacency, &ordered] {
            let solver = GeodesicSolver::dijkstra(adj);
            let back = adj.cache_order().map(|c| &c.order[..]);
            let sources: Vec<VertexId> = (0..adj.n_vertices() as u32)
                .step_by(37)
                .map(VertexId)
                .collect();
            let fields = distance_fields_in_cache_order(&solver, &sources, Parallelism::Rayon);
            let mut ws = DijkstraWorkspace::new(adj.n_vertices());
            let mut search = |s: VertexId, r: f64| -> Vec<u32> {
                sorted(ws.ball(adj, s.0, r).into_iter().map(|(v, _)| v).collect())
            };
            for (&s, f) in sources.iter().zip(&fields) {
                // a radius equal to some vertex's distance: that vertex is
                // in the ball (inclusive), as in the search
                let nb = adj.row(s.idx()).0[0] as usize;
                let edge = f[solver.field_rank().map_or(nb, |r| r[nb] as usize)];
                for r in [0.5 * rho, rho, 2.0 * rho, edge] {
                    let got = ball_in_field(FieldRef::Exact(f), back, r).expect("exact");
                    assert_eq!(
                        sorted(got),
                        search(s, r),
                        "exact field from {s:?}, radius {r}"
                    );
                    exact += 1;
                }
            }
            // the kept (f32) fields of the target bases, in mesh order
            for (b, &s) in target_sample.bases.iter().enumerate() {
                let f = &kept.fields.as_ref().expect("kept")[b];
                for r in [0.5 * rho, rho, 2.0 * rho] {
                    if let Some(got) = ball_in_field(FieldRef::Rounded(f), None, r) {
                        assert_eq!(
                            sorted(got),
                            search(s, r),
                            "rounded field of base {b}, radius {r}"
                        );
                        rounded += 1;
                    }
                }
                // a radius that is a value of the field, rounded: undecided
                let r = f.iter().copied().find(|&d| d > 0.0).expect("a neighbour") as f64;
                assert_eq!(ball_in_field(FieldRef::Rounded(f), None, r), None);
            }
        }
        assert!(exact > 0 && rounded > 0, "exact {exact}, rounded {rounded}");
    }

    #[test]
    fn balls_read_from_fields_refine_as_the_searched_ones() {
        let CreaturePair {
            pt,
            source_sample,
            source_geodesics,
            target_sample,
            kept,
            computed,
            start,
        } = creature_pair();
        let solver = GeodesicSolver::dijkstra(&pt.adjacency);
        let scanned = || balls::SCANNED.load(std::sync::atomic::Ordering::Relaxed);
        let before = scanned();
        for gt in [&computed, &kept] {
            let input = RefineInput {
                solver: &solver,
                target_bases: &target_sample.bases,
                target_geodesics: gt,
                source_geodesics: &source_geodesics,
                start: &start,
                radius: source_sample.radius,
            };
            for schedule in [Schedule::Jacobi, Schedule::GaussSeidel] {
                for weighting in [Weighting::Uniform, Weighting::Local { width: 1.5 }] {
                    // the default ball and a wider one (on the creature's
                    // few vertices the default ball is near the ratio at
                    // which the search is kept)
                    for (search_radius, par) in [
                        (1.0, Parallelism::Sequential),
                        (1.0, Parallelism::Rayon),
                        (2.0, Parallelism::Sequential),
                        (2.0, Parallelism::Rayon),
                    ] {
                        let o = RefineOptions {
                            schedule,
                            weighting,
                            search_radius,
                            ..Default::default()
                        };
                        let what = format!(
                            "{schedule:?}, {weighting:?}, ball {search_radius} r, kept {}, {par:?}",
                            gt.fields.is_some()
                        );
                        balls::SEARCH_ONLY.set(true);
                        let searched = refine(input, &o, par);
                        balls::SEARCH_ONLY.set(false);
                        let read = refine(input, &o, par);
                        assert_same(&searched, &read, &what);
                        assert!(searched.moved > 0, "{what}: nothing moved");
                    }
                }
            }
        }
        assert!(scanned() > before, "no ball was read from a field");
    }
}
