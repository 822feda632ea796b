//! Scratch probe (Session 10): the bucket-queue Dijkstra's memory layout on
//! a large graph. `cargo run --release -p isocorr --example dijkstra_layout -- MESH`
use isocorr::geodesic::dijkstra::{DijkstraWorkspace, Queue};
use isocorr::geometry::Adjacency;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use std::time::Instant;

#[derive(Clone, Copy)]
#[repr(C)]
struct Edge {
    len: f64,
    to: u32,
    _pad: u32,
}

/// interleaved dist/done, optional AoS edges, power-of-two buckets
fn field_v<const AOS: bool, const POW2: bool, const SORT: bool>(
    adj: &Adjacency,
    edges: &[Edge],
    s: u32,
    width: f64,
    state: &mut Vec<[f64; 2]>,
    buckets: &mut Vec<Vec<u32>>,
) {
    let n = adj.n_vertices();
    state.clear();
    state.resize(n, [f64::INFINITY, f64::NAN]);
    let inv = 1.0 / width;
    let need = (adj.max_edge_length() * inv) as usize + 2;
    let nb = if POW2 { need.next_power_of_two() } else { need };
    let mask = nb - 1;
    if buckets.len() < nb {
        buckets.resize_with(nb, Vec::new);
    }
    for b in buckets.iter_mut() {
        b.clear();
    }
    state[s as usize][0] = 0.0;
    buckets[0].push(s);
    let mut queued = 1usize;
    let mut k = 0usize;
    while queued > 0 {
        let slot = if POW2 { k & mask } else { k % nb };
        if SORT && buckets[slot].len() > 1 {
            buckets[slot].sort_unstable_by(|a, b| b.cmp(a));
        }
        while let Some(u) = buckets[slot].pop() {
            queued -= 1;
            let st = &mut state[u as usize];
            let d = st[0];
            if st[1] == d {
                continue;
            }
            st[1] = d;
            let (a, b) = (
                adj.offsets[u as usize] as usize,
                adj.offsets[u as usize + 1] as usize,
            );
            if AOS {
                for e in &edges[a..b] {
                    let nd = d + e.len;
                    let vs = &mut state[e.to as usize];
                    if nd < vs[0] {
                        vs[0] = nd;
                        let q = (nd * inv) as usize;
                        buckets[if POW2 { q & mask } else { q % nb }].push(e.to);
                        queued += 1;
                    }
                }
            } else {
                for (&v, &w) in adj.neighbours[a..b].iter().zip(&adj.lengths[a..b]) {
                    let nd = d + w;
                    let vs = &mut state[v as usize];
                    if nd < vs[0] {
                        vs[0] = nd;
                        let q = (nd * inv) as usize;
                        buckets[if POW2 { q & mask } else { q % nb }].push(v);
                        queued += 1;
                    }
                }
            }
        }
        k += 1;
    }
}

/// distance alone (8 B per vertex), `done` as one bit per vertex (set when
/// processed, cleared when improved); rows SoA or packed 12 B records
fn field_bits<const PACK: bool>(
    adj: &Adjacency,
    packed: &[[u32; 3]],
    s: u32,
    width: f64,
    dist: &mut Vec<f64>,
    bits: &mut Vec<u64>,
    buckets: &mut Vec<Vec<u32>>,
) {
    let n = adj.n_vertices();
    dist.clear();
    dist.resize(n, f64::INFINITY);
    bits.clear();
    bits.resize(n.div_ceil(64), 0);
    let dist = &mut dist[..];
    let bits = &mut bits[..];
    let inv = 1.0 / width;
    let need = (adj.max_edge_length() * inv) as usize + 2;
    let mask = need.next_power_of_two() - 1;
    if buckets.len() <= mask {
        buckets.resize_with(mask + 1, Vec::new);
    }
    for b in buckets.iter_mut() {
        b.clear();
    }
    dist[s as usize] = 0.0;
    buckets[0].push(s);
    let mut queued = 1usize;
    let mut k = 0usize;
    while queued > 0 {
        let slot = k & mask;
        while let Some(u) = buckets[slot].pop() {
            queued -= 1;
            let (w, b) = (u as usize / 64, 1u64 << (u % 64));
            if bits[w] & b != 0 {
                continue;
            }
            bits[w] |= b;
            let d = dist[u as usize];
            let (a, e) = (
                adj.offsets[u as usize] as usize,
                adj.offsets[u as usize + 1] as usize,
            );
            if PACK {
                for r in &packed[a..e] {
                    let v = r[0];
                    let len = f64::from_bits(r[1] as u64 | (r[2] as u64) << 32);
                    let nd = d + len;
                    if nd < dist[v as usize] {
                        dist[v as usize] = nd;
                        bits[v as usize / 64] &= !(1u64 << (v % 64));
                        buckets[(nd * inv) as usize & mask].push(v);
                        queued += 1;
                    }
                }
            } else {
                for (&v, &len) in adj.neighbours[a..e].iter().zip(&adj.lengths[a..e]) {
                    let nd = d + len;
                    if nd < dist[v as usize] {
                        dist[v as usize] = nd;
                        bits[v as usize / 64] &= !(1u64 << (v % 64));
                        buckets[(nd * inv) as usize & mask].push(v);
                        queued += 1;
                    }
                }
            }
        }
        k += 1;
    }
}

fn main() {
    let path = std::env::args().nth(1).expect("MESH");
    let m = read_mesh(std::path::Path::new(&path), &LoadOptions::default())
        .unwrap()
        .mesh;
    let adj0 = Adjacency::from_mesh(&m);
    let adj = match adj0.cache_order() {
        Some(c) => &c.graph,
        None => &adj0,
    };
    let n = adj.n_vertices();
    let q = Queue::for_graph(adj);
    let Queue::Buckets { width } = q else {
        panic!("heap")
    };
    let edges: Vec<Edge> = adj
        .neighbours
        .iter()
        .zip(&adj.lengths)
        .map(|(&to, &len)| Edge { len, to, _pad: 0 })
        .collect();
    let sources: Vec<u32> = (0..12).map(|k| ((k * n) / 12) as u32).collect();
    let mut ws = DijkstraWorkspace::new(n);
    let want: Vec<Vec<f64>> = sources
        .iter()
        .map(|&s| ws.plain_field_with(adj, s, q).to_vec())
        .collect();
    let mut state = Vec::new();
    let mut buckets = Vec::new();
    type F = fn(&Adjacency, &[Edge], u32, f64, &mut Vec<[f64; 2]>, &mut Vec<Vec<u32>>);
    let vs: [(&str, F); 6] = [
        ("soa", field_v::<false, false, false>),
        ("soa pow2", field_v::<false, true, false>),
        ("aos", field_v::<true, false, false>),
        ("aos pow2", field_v::<true, true, false>),
        ("soa pow2 sorted", field_v::<false, true, true>),
        ("aos pow2 sorted", field_v::<true, true, true>),
    ];
    for (name, f) in vs {
        for (s, w) in sources.iter().zip(&want) {
            f(adj, &edges, *s, width, &mut state, &mut buckets);
            assert!(
                state
                    .iter()
                    .zip(w)
                    .all(|(a, b)| a[0].to_bits() == b.to_bits()),
                "{name}"
            );
        }
    }
    let packed: Vec<[u32; 3]> = adj
        .neighbours
        .iter()
        .zip(&adj.lengths)
        .map(|(&to, &len)| [to, len.to_bits() as u32, (len.to_bits() >> 32) as u32])
        .collect();
    let (mut dist, mut bits) = (Vec::new(), Vec::new());
    type G =
        fn(&Adjacency, &[[u32; 3]], u32, f64, &mut Vec<f64>, &mut Vec<u64>, &mut Vec<Vec<u32>>);
    let gs: [(&str, G); 2] = [
        ("bits soa", field_bits::<false>),
        ("bits packed12", field_bits::<true>),
    ];
    for (name, g) in gs {
        for (s, w) in sources.iter().zip(&want) {
            g(adj, &packed, *s, width, &mut dist, &mut bits, &mut buckets);
            assert!(
                dist.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{name}"
            );
        }
    }
    let mut gbest = [f64::INFINITY; 2];
    let mut best = [f64::INFINITY; 7];
    for _ in 0..5 {
        let t = Instant::now();
        for &s in &sources {
            std::hint::black_box(ws.plain_field_with(adj, s, q));
        }
        best[0] = best[0].min(t.elapsed().as_secs_f64() * 1e3 / 12.0);
        for (k, (_, f)) in vs.iter().enumerate() {
            let t = Instant::now();
            for &s in &sources {
                f(adj, &edges, s, width, &mut state, &mut buckets);
                std::hint::black_box(&state);
            }
            best[k + 1] = best[k + 1].min(t.elapsed().as_secs_f64() * 1e3 / 12.0);
        }
        for (k, (_, g)) in gs.iter().enumerate() {
            let t = Instant::now();
            for &s in &sources {
                g(adj, &packed, s, width, &mut dist, &mut bits, &mut buckets);
                std::hint::black_box(&dist);
            }
            gbest[k] = gbest[k].min(t.elapsed().as_secs_f64() * 1e3 / 12.0);
        }
    }
    for (k, (name, _)) in gs.iter().enumerate() {
        println!("{name} {:.2} ms", gbest[k]);
    }
    println!("n {n} width {width} library {:.2} ms", best[0]);
    for (k, (name, _)) in vs.iter().enumerate() {
        println!("{name} {:.2} ms", best[k + 1]);
    }
}
