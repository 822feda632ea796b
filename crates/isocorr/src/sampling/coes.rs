//! COES sampling (SPEC §4).

use crate::geodesic::dijkstra::{multi_source, DijkstraWorkspace};
use crate::geometry::Adjacency;
use crate::mesh::{BaseId, VertexId};

/// How densely to sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Spacing {
    /// Sampling radius r as a fraction of the geodesic diameter (the
    /// paper's default is 0.07, giving N ≈ 80).
    Radius(f64),
    /// A target number of bases N, met by searching over r.
    Bases(usize),
}

impl Default for Spacing {
    fn default() -> Self {
        Spacing::Radius(0.07)
    }
}

/// Why sampling could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SamplingError {
    /// The radius is not a positive finite fraction.
    #[error(
        "sampling radius must be a positive number (a fraction of the geodesic diameter), got {0}"
    )]
    BadRadius(f64),
    /// More bases asked for than the mesh has vertices.
    #[error("asked for {requested} bases but the mesh has only {vertices} vertices; ask for fewer bases")]
    TooManyBases {
        /// Requested N.
        requested: usize,
        /// Vertices available.
        vertices: usize,
    },
    /// Fewer than two bases asked for.
    #[error("asked for {0} bases; at least 2 are needed")]
    TooFewBases(usize),
}

/// The bases sampled on one mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Mesh vertex of each base, in sampling order (highest curvature first).
    pub bases: Vec<VertexId>,
    /// Sampling radius r as a fraction of `diameter`.
    pub radius: f64,
    /// The geodesic diameter the radius was scaled by (two-sweep estimate).
    pub diameter: f64,
    /// W(s) for each base: itself plus the bases whose geodesic Voronoi cells
    /// touch its cell, sorted by base id.
    pub neighbourhoods: Vec<Vec<BaseId>>,
}

impl Sample {
    /// Number of bases N.
    pub fn len(&self) -> usize {
        self.bases.len()
    }

    /// `true` when there are no bases.
    pub fn is_empty(&self) -> bool {
        self.bases.is_empty()
    }

    /// Mesh vertex of base `b`.
    pub fn vertex(&self, b: BaseId) -> VertexId {
        self.bases[b.idx()]
    }

    /// Sample a mesh: COES at the given spacing, then base neighbourhoods.
    pub fn new(
        adj: &Adjacency,
        curvature: &[f64],
        referenced: &[bool],
        diameter: f64,
        spacing: Spacing,
    ) -> Result<Self, SamplingError> {
        let (radius, bases) = match spacing {
            Spacing::Radius(r) => (r, coes(adj, curvature, referenced, r * diameter)?),
            Spacing::Bases(n) => coes_with_count(adj, curvature, referenced, diameter, n)?,
        };
        let neighbourhoods = base_neighbourhoods(adj, &bases);
        Ok(Sample {
            bases,
            radius,
            diameter,
            neighbourhoods,
        })
    }
}

/// Vertices by curvature, largest first, ties by index.
fn curvature_order(curvature: &[f64], referenced: &[bool]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..curvature.len() as u32)
        .filter(|&v| referenced[v as usize])
        .collect();
    order.sort_by(|&a, &b| {
        curvature[b as usize]
            .total_cmp(&curvature[a as usize])
            .then(a.cmp(&b))
    });
    order
}

fn coes_ordered(adj: &Adjacency, order: &[u32], radius_abs: f64) -> Vec<VertexId> {
    let mut marked = vec![false; adj.n_vertices()];
    let mut ws = DijkstraWorkspace::new(adj.n_vertices());
    let mut bases = Vec::new();
    for &v in order {
        if marked[v as usize] {
            continue;
        }
        bases.push(VertexId(v));
        ws.for_each_in_ball(adj, v, radius_abs, |u, _| marked[u as usize] = true);
    }
    bases
}

/// COES with an absolute radius (SPEC §4): walk the vertices by curvature,
/// largest first; each unmarked one becomes a base and marks every vertex
/// within `radius_abs` of it. Bases end up more than `radius_abs` apart and
/// every referenced vertex lies within `radius_abs` of a base.
pub fn coes(
    adj: &Adjacency,
    curvature: &[f64],
    referenced: &[bool],
    radius_abs: f64,
) -> Result<Vec<VertexId>, SamplingError> {
    if !(radius_abs.is_finite() && radius_abs > 0.0) {
        return Err(SamplingError::BadRadius(radius_abs));
    }
    Ok(coes_ordered(
        adj,
        &curvature_order(curvature, referenced),
        radius_abs,
    ))
}

/// COES meeting a target number of bases: bisection on r (geometric, over
/// [0.001, 1]) until N equals the target or r stops changing; returns the r
/// (fraction of `diameter`) whose N came closest (the larger N on a tie)
/// and its bases. N(r) is not strictly monotone, so N may miss by a few.
pub fn coes_with_count(
    adj: &Adjacency,
    curvature: &[f64],
    referenced: &[bool],
    diameter: f64,
    target: usize,
) -> Result<(f64, Vec<VertexId>), SamplingError> {
    let n_ref = referenced.iter().filter(|&&u| u).count();
    if target < 2 {
        return Err(SamplingError::TooFewBases(target));
    }
    if target > n_ref {
        return Err(SamplingError::TooManyBases {
            requested: target,
            vertices: n_ref,
        });
    }
    let order = curvature_order(curvature, referenced);
    let (mut lo, mut hi) = (1e-3f64, 1.0f64);
    let mut best: Option<(usize, f64, Vec<VertexId>)> = None;
    for _ in 0..60 {
        let r = (lo * hi).sqrt();
        let bases = coes_ordered(adj, &order, r * diameter);
        let n = bases.len();
        let better = match &best {
            None => true,
            Some((bn, _, _)) => {
                let (d, bd) = (n.abs_diff(target), bn.abs_diff(target));
                d < bd || (d == bd && n > *bn)
            }
        };
        if better {
            best = Some((n, r, bases));
        }
        if n == target || hi / lo < 1.0 + 1e-9 {
            break;
        }
        if n > target {
            lo = r;
        } else {
            hi = r;
        }
    }
    let (_, r, bases) = best.expect("at least one bisection step ran");
    Ok((r, bases))
}

/// W(s) for every base (SPEC §4): s itself plus the bases whose geodesic
/// Voronoi cells (one multi-source Dijkstra) share an edge with s's cell.
pub fn base_neighbourhoods(adj: &Adjacency, bases: &[VertexId]) -> Vec<Vec<BaseId>> {
    let src: Vec<u32> = bases.iter().map(|b| b.0).collect();
    let (_, label) = multi_source(adj, &src);
    let mut w: Vec<Vec<BaseId>> = (0..bases.len()).map(|b| vec![BaseId(b as u32)]).collect();
    for u in 0..adj.n_vertices() {
        let lu = label[u];
        if lu == u32::MAX {
            continue;
        }
        for &v in adj.row(u).0 {
            let lv = label[v as usize];
            if lv != lu && lv != u32::MAX {
                w[lu as usize].push(BaseId(lv));
            }
        }
    }
    for n in &mut w {
        n.sort_unstable();
        n.dedup();
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::synth;

    /// The two COES invariants, checked with independent Dijkstra runs.
    pub(crate) fn check_invariants(p: &Prepared, s: &Sample) {
        let radius = s.radius * s.diameter;
        let fields =
            crate::geodesic::distance_fields(&p.adjacency, &s.bases, crate::Parallelism::Rayon);
        for (i, f) in fields.iter().enumerate() {
            for (j, b) in s.bases.iter().enumerate() {
                if i != j {
                    assert!(
                        f[b.idx()] > radius,
                        "bases {i} and {j} are {} apart, r·diam = {radius}",
                        f[b.idx()]
                    );
                }
            }
        }
        for v in 0..p.mesh.n_vertices() {
            if p.referenced[v] {
                let near = fields.iter().map(|f| f[v]).fold(f64::INFINITY, f64::min);
                assert!(
                    near <= radius,
                    "vertex {v} is {near} from every base, r·diam = {radius}"
                );
            }
        }
    }

    #[test]
    fn invariants_and_sweep_on_the_creature() {
        let p = Prepared::creature(1);
        let mut last = usize::MAX;
        for r in [0.05, 0.07, 0.10, 0.14] {
            let s = p.sample(Spacing::Radius(r));
            check_invariants(&p, &s);
            assert!(
                s.len() < last,
                "N did not fall at r = {r}: {} after {last}",
                s.len()
            );
            last = s.len();
        }
    }

    #[test]
    fn sampling_is_deterministic() {
        let p = Prepared::creature(3);
        assert_eq!(
            p.sample(Spacing::Radius(0.07)),
            p.sample(Spacing::Radius(0.07))
        );
    }

    #[test]
    fn target_count_is_met_closely() {
        let p = Prepared::creature(2);
        for n in [20, 80, 200] {
            let s = p.sample(Spacing::Bases(n));
            assert!(
                s.len().abs_diff(n) <= (n / 20).max(2),
                "asked {n}, got {}",
                s.len()
            );
            check_invariants(&p, &s);
        }
        assert!(matches!(
            Sample::new(
                &p.adjacency,
                &p.curvature,
                &p.referenced,
                p.diameter,
                Spacing::Bases(1_000_000)
            ),
            Err(SamplingError::TooManyBases { .. })
        ));
    }

    #[test]
    fn neighbourhoods_are_symmetric_and_contain_themselves() {
        let p = Prepared::new(synth::creature(&synth::Pose::rest()));
        let s = p.sample(Spacing::Radius(0.07));
        for (b, w) in s.neighbourhoods.iter().enumerate() {
            assert!(w.contains(&BaseId(b as u32)));
            assert!(w.len() >= 2, "base {b} has no neighbour");
            for n in w {
                assert!(s.neighbourhoods[n.idx()].contains(&BaseId(b as u32)));
            }
        }
    }
}
