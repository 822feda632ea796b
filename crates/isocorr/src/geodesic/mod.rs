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

#[cfg(test)]
mod tests {
    use super::dijkstra::{multi_source, single_source};
    use super::*;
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
        let seq = distance_fields(&adj, &sources, Parallelism::Sequential);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let par = pool.install(|| distance_fields(&adj, &sources, Parallelism::Rayon));
            assert!(seq
                .iter()
                .flatten()
                .zip(par.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits()));
            let g1 = BaseGeodesics::compute(&adj, &sources, 1.0, true, Parallelism::Sequential);
            let g2 = pool
                .install(|| BaseGeodesics::compute(&adj, &sources, 1.0, true, Parallelism::Rayon));
            assert_eq!(g1.normalised, g2.normalised);
            assert_eq!(g1.fields, g2.fields);
            assert_eq!(g1.diameter.to_bits(), g2.diameter.to_bits());
        }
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
