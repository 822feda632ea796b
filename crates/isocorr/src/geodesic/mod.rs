//! Geodesic distances on a mesh (SPEC §3, §5).
//!
//! The reference solver is Dijkstra on the edge graph ([`dijkstra`]), as in
//! the paper; it over-estimates true surface geodesics. A more accurate
//! solver (fast marching, exact) will sit beside it as another [`Method`]
//! variant; everything above this module asks for distances through
//! [`distance_fields`] and [`BaseGeodesics`], never through Dijkstra itself.

pub mod dijkstra;

use crate::geometry::Adjacency;
use crate::mesh::VertexId;
use crate::Parallelism;
use rayon::prelude::*;

pub use dijkstra::DijkstraWorkspace;

/// Which geodesic solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Dijkstra on the edge graph, edge length = Euclidean length (the paper).
    #[default]
    EdgeDijkstra,
}

/// Full distance field from each source, in order: `fields[k][v]` is the
/// distance from `sources[k]` to vertex `v` (`f64::INFINITY` when
/// unreachable). Identical results for any thread count.
pub fn distance_fields(adj: &Adjacency, sources: &[VertexId], par: Parallelism) -> Vec<Vec<f64>> {
    let n = adj.n_vertices();
    match par {
        Parallelism::Sequential => {
            let mut ws = DijkstraWorkspace::new(n);
            sources
                .iter()
                .map(|&s| ws.field(adj, s.0).to_vec())
                .collect()
        }
        Parallelism::Rayon => sources
            .par_iter()
            .map_init(
                || DijkstraWorkspace::new(n),
                |ws, &s| ws.field(adj, s.0).to_vec(),
            )
            .collect(),
    }
}

/// Estimate of the geodesic diameter by two sweeps (SPEC §3): the farthest
/// vertex `a` from `start`, then the farthest `b` from `a`; returns
/// `(a, b, d(a, b))`. A lower bound on the true diameter of the edge graph.
pub fn two_sweep_diameter(adj: &Adjacency, start: VertexId) -> (VertexId, VertexId, f64) {
    let mut ws = DijkstraWorkspace::new(adj.n_vertices());
    let far = |field: &[f64]| {
        let mut best = (0u32, 0.0);
        for (v, &d) in field.iter().enumerate() {
            if d.is_finite() && d > best.1 {
                best = (v as u32, d);
            }
        }
        best
    };
    let (a, _) = far(ws.field(adj, start.0));
    let (b, d) = far(ws.field(adj, a));
    (VertexId(a), VertexId(b), d)
}

/// The first vertex that has an edge (a deterministic start for sweeps).
pub fn first_connected_vertex(adj: &Adjacency) -> Option<VertexId> {
    (0..adj.n_vertices())
        .find(|&v| adj.offsets[v + 1] > adj.offsets[v])
        .map(|v| VertexId(v as u32))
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
        let n = bases.len();
        let run = |ws: &mut DijkstraWorkspace, s: VertexId| {
            let f = ws.field(adj, s.0);
            let row: Vec<f64> = bases.iter().map(|b| f[b.idx()]).collect();
            let max = f
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .fold(0.0, f64::max);
            let kept = keep_fields.then(|| f.iter().map(|&d| d as f32).collect::<Vec<f32>>());
            (row, max, kept)
        };
        let per_base: Vec<(Vec<f64>, f64, Option<Vec<f32>>)> = match par {
            Parallelism::Sequential => {
                let mut ws = DijkstraWorkspace::new(adj.n_vertices());
                bases.iter().map(|&s| run(&mut ws, s)).collect()
            }
            Parallelism::Rayon => bases
                .par_iter()
                .map_init(
                    || DijkstraWorkspace::new(adj.n_vertices()),
                    |ws, &s| run(ws, s),
                )
                .collect(),
        };
        let diameter = per_base
            .iter()
            .map(|p| p.1)
            .fold(diameter_estimate, f64::max);
        let mut normalised = vec![0.0; n * n];
        for i in 0..n {
            for j in i + 1..n {
                // Dijkstra from i and from j may differ in the last bits;
                // take the one from the lower index so the matrix is symmetric.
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
