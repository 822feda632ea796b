//! Several edge-graph distance fields at once, one source per SIMD lane.
//!
//! Draft: experiment (see the ignored `lanes_bench` test).

use crate::geometry::Adjacency;
use pulp::{Arch, Simd, WithSimd};

/// Sweep orders tried by the experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Order {
    /// Vertex index order.
    Index,
    /// Breadth-first (hop) order from the batch's first source.
    Bfs,
    /// Dijkstra (distance) order from the batch's first source.
    Dist,
}

/// How many f64 lanes the machine's widest SIMD has (8 with AVX-512).
pub fn lane_count() -> usize {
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

/// The edge graph renumbered in breadth-first order from a root, so that a
/// sweep in index order reads the distances nearly sequentially.
#[derive(Debug, Clone)]
pub struct LaneGraph {
    /// new index -> vertex
    pub perm: Vec<u32>,
    /// vertex -> new index
    pub inv: Vec<u32>,
    /// CSR in new indices
    pub adj: Adjacency,
}

impl LaneGraph {
    /// Renumber `adj` breadth-first from `root` (then from the lowest unseen vertex).
    pub fn new(adj: &Adjacency, root: u32) -> Self {
        let n = adj.n_vertices();
        let mut seen = vec![false; n];
        let mut order = Vec::with_capacity(n);
        seen[root as usize] = true;
        order.push(root);
        let mut head = 0;
        let mut next_unseen = 0;
        loop {
            while head < order.len() {
                let u = order[head];
                head += 1;
                for &v in adj.row(u as usize).0 {
                    if !seen[v as usize] {
                        seen[v as usize] = true;
                        order.push(v);
                    }
                }
            }
            while next_unseen < n && seen[next_unseen] {
                next_unseen += 1;
            }
            if next_unseen == n {
                break;
            }
            seen[next_unseen] = true;
            order.push(next_unseen as u32);
        }
        let mut inv = vec![0u32; n];
        for (i, &v) in order.iter().enumerate() {
            inv[v as usize] = i as u32;
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(adj.neighbours.len());
        let mut lengths = Vec::with_capacity(adj.neighbours.len());
        offsets.push(0u32);
        for &v in &order {
            let (nb, len) = adj.row(v as usize);
            neighbours.extend(nb.iter().map(|&u| inv[u as usize]));
            lengths.extend_from_slice(len);
            offsets.push(neighbours.len() as u32);
        }
        let mut a = adj.clone();
        a.offsets = offsets;
        a.neighbours = neighbours;
        a.lengths = lengths;
        LaneGraph {
            perm: order,
            inv,
            adj: a,
        }
    }

    /// Fields from up to [`lane_count`] sources, in original numbering.
    pub fn fields(&self, ws: &mut LaneWorkspace, sources: &[u32]) -> Vec<Vec<f64>> {
        let lanes = lane_count();
        let n = self.adj.n_vertices();
        let src: Vec<u32> = sources.iter().map(|&s| self.inv[s as usize]).collect();
        ws.run(&self.adj, &src, None);
        (0..sources.len())
            .map(|k| {
                (0..n)
                    .map(|v| ws.dist[self.inv[v] as usize * lanes + k])
                    .collect()
            })
            .collect()
    }
}

/// Reusable buffers for [`LaneWorkspace::fields`].
#[derive(Debug, Clone, Default)]
pub struct LaneWorkspace {
    /// #V × lanes distances, vertex-major.
    dist: Vec<f64>,
    /// #V flags: to be processed.
    flag: Vec<u8>,
    order: Vec<u32>,
    /// Vertex processings of the last run.
    pub processed: usize,
    pub order_ms: f64,
    /// Sweeps of the last run.
    pub sweeps: usize,
}

struct Sweeps<'a> {
    adj: &'a Adjacency,
    order: &'a [u32],
    dist: &'a mut [f64],
    flag: &'a mut [u8],
    pending: usize,
}

impl WithSimd for Sweeps<'_> {
    type Output = (usize, usize);

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> (usize, usize) {
        let Sweeps {
            adj,
            order,
            dist,
            flag,
            mut pending,
        } = self;
        let (dist, rest) = S::as_mut_simd_f64s(dist);
        debug_assert!(rest.is_empty());
        let n = order.len();
        let mut processed = 0;
        let mut sweeps = 0;
        let mut forward = true;
        let _ = pending;
        loop {
            sweeps += 1;
            let before = processed;
            for i in 0..n {
                let v = if forward { order[i] } else { order[n - 1 - i] } as usize;
                if flag[v] == 0 {
                    continue;
                }
                flag[v] = 0;
                processed += 1;
                let (nb, len) = adj.row(v);
                let dv = dist[v];
                for (&u, &w) in nb.iter().zip(len) {
                    let u = u as usize;
                    let cand = simd.add_f64s(dv, simd.splat_f64s(w));
                    let du = dist[u];
                    let better = simd.less_than_f64s(cand, du);
                    dist[u] = simd.min_f64s(cand, du);
                    let m = simd.select_u64s(better, simd.splat_u64s(1), simd.splat_u64s(0));
                    let any = pulp::bytemuck::cast_slice::<S::u64s, u64>(core::slice::from_ref(&m))
                        .iter()
                        .fold(0, |a, &x| a | x);
                    flag[u] |= (any != 0) as u8;
                }
            }
            if processed == before {
                break;
            }
            forward = !forward;
        }
        (processed, sweeps)
    }
}

impl LaneWorkspace {
    /// Fields from up to [`lane_count`] sources: `out[k][v]`.
    pub fn fields(&mut self, adj: &Adjacency, sources: &[u32], order: Order) -> Vec<Vec<f64>> {
        self.run(adj, sources, Some(order));
        let lanes = lane_count();
        let n = adj.n_vertices();
        (0..sources.len())
            .map(|k| (0..n).map(|v| self.dist[v * lanes + k]).collect())
            .collect()
    }

    fn run(&mut self, adj: &Adjacency, sources: &[u32], order: Option<Order>) {
        let lanes = lane_count();
        assert!(sources.len() <= lanes);
        let n = adj.n_vertices();
        self.dist.clear();
        self.dist.resize(n * lanes, f64::INFINITY);
        self.flag.clear();
        self.flag.resize(n, 0);
        let mut pending = 0;
        for (k, &s) in sources.iter().enumerate() {
            self.dist[s as usize * lanes + k] = 0.0;
            let f = &mut self.flag[s as usize];
            pending += usize::from(*f == 0);
            *f = 1;
        }
        self.order.clear();
        let t0 = std::time::Instant::now();
        match order.unwrap_or(Order::Index) {
            Order::Dist => {
                let f = super::dijkstra::single_source(adj, sources[0]);
                self.order.extend(0..n as u32);
                self.order
                    .sort_by(|&a, &b| f[a as usize].total_cmp(&f[b as usize]));
            }
            Order::Index => self.order.extend(0..n as u32),
            Order::Bfs => {
                let mut seen = vec![false; n];
                if let Some(&s) = sources.first() {
                    seen[s as usize] = true;
                    self.order.push(s);
                }
                let mut head = 0;
                loop {
                    while head < self.order.len() {
                        let u = self.order[head];
                        head += 1;
                        for &v in adj.row(u as usize).0 {
                            if !seen[v as usize] {
                                seen[v as usize] = true;
                                self.order.push(v);
                            }
                        }
                    }
                    match seen.iter().position(|s| !s) {
                        Some(v) => {
                            seen[v] = true;
                            self.order.push(v as u32);
                        }
                        None => break,
                    }
                }
            }
        }
        let t_order = t0.elapsed().as_secs_f64() * 1e3;
        let (p, s) = Arch::new().dispatch(Sweeps {
            adj,
            order: &self.order,
            dist: &mut self.dist,
            flag: &mut self.flag,
            pending,
        });
        self.processed = p;
        self.order_ms = t_order;
        self.sweeps = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesic::dijkstra::{single_source, DijkstraWorkspace};
    use crate::mesh::TriMesh;
    use std::time::Instant;

    fn data(name: &str) -> Option<TriMesh> {
        let dir = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let path = dir.join(name);
        if !path.is_file() {
            eprintln!("SKIPPED: {} not found", path.display());
            return None;
        }
        Some(
            crate::mesh::io::read_mesh(&path, &Default::default())
                .unwrap()
                .mesh,
        )
    }

    #[test]
    #[ignore]
    fn lanes_bench() {
        for name in ["tosca/wolf0.off", "tosca/dog0.off", "tosca/michael0.off"] {
            let Some(m) = data(name) else { continue };
            let adj = Adjacency::from_mesh(&m);
            let n = adj.n_vertices();
            let l = lane_count();
            // sources: spread (every n/64-th), and close (a BFS ball)
            let spread: Vec<u32> = (0..l as u32).map(|k| k * (n as u32 / l as u32)).collect();
            let mut ws = DijkstraWorkspace::new(n);
            let f0 = ws.field(&adj, n as u32 / 3).to_vec();
            let mut byd: Vec<u32> = (0..n as u32).collect();
            byd.sort_by(|&a, &b| f0[a as usize].total_cmp(&f0[b as usize]));
            let close: Vec<u32> = (0..l).map(|k| byd[k * 40]).collect();
            let t = Instant::now();
            let reps = 8;
            for _ in 0..reps {
                for &s in &spread {
                    ws.field(&adj, s);
                }
            }
            let dj = t.elapsed().as_secs_f64() * 1e3 / (reps * l) as f64;
            println!("{name}: V {n}, lanes {l}, dijkstra {dj:.3} ms/field");
            let (a, _, _) = crate::geodesic::two_sweep_diameter(&adj, crate::mesh::VertexId(0));
            let t = Instant::now();
            let g = LaneGraph::new(&adj, a.0);
            let build = t.elapsed().as_secs_f64() * 1e3;
            println!("  lane graph build {build:.3} ms");
            for (what, src) in [("spread", &spread), ("close", &close)] {
                let want: Vec<Vec<f64>> = src.iter().map(|&s| single_source(&adj, s)).collect();
                let mut lw = LaneWorkspace::default();
                for (gname, g) in [
                    ("global", g.clone()),
                    ("batch", LaneGraph::new(&adj, src[0])),
                ] {
                    let got = g.fields(&mut lw, src);
                    assert!(got
                        .iter()
                        .flatten()
                        .zip(want.iter().flatten())
                        .all(|(a, b)| a.to_bits() == b.to_bits()));
                    let t = Instant::now();
                    for _ in 0..reps {
                        g.fields(&mut lw, src);
                    }
                    let ms = t.elapsed().as_secs_f64() * 1e3 / (reps * l) as f64;
                    println!(
                        "  {what} permuted {gname}: {ms:.3} ms/field ({:.2}x), per processing {:.1} ns, processed/V {:.2}, sweeps {}",
                        dj / ms, ms * l as f64 * 1e6 / lw.processed as f64,
                        lw.processed as f64 / n as f64,
                        lw.sweeps
                    );
                }
                for order in [Order::Bfs] {
                    let mut lw = LaneWorkspace::default();
                    let got = lw.fields(&adj, src, order);
                    assert!(got
                        .iter()
                        .flatten()
                        .zip(want.iter().flatten())
                        .all(|(a, b)| a.to_bits() == b.to_bits()));
                    let t = Instant::now();
                    for _ in 0..reps {
                        lw.fields(&adj, src, order);
                    }
                    let ms = t.elapsed().as_secs_f64() * 1e3 / (reps * l) as f64;
                    println!(
                        "  {what} {order:?}: {ms:.3} ms/field ({:.2}x), order {:.3} ms, per processing {:.1} ns, processed/V {:.2}, sweeps {}",
                        dj / ms, lw.order_ms, (ms * l as f64 - lw.order_ms) * 1e6 / lw.processed as f64,
                        lw.processed as f64 / n as f64,
                        lw.sweeps
                    );
                }
            }
        }
    }
}
