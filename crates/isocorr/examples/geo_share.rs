//! Scratch probe (Session 11): how much of each base's field the
//! base-to-base matrix needs. `cargo run --release -p isocorr --example geo_share -- MESH [N]`
use isocorr::geodesic::dijkstra::DijkstraWorkspace;
use isocorr::geodesic::Method;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::Parallelism;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mesh = read_mesh(args[0].as_ref(), &LoadOptions::default())
        .unwrap()
        .mesh;
    let spacing = match args.get(1) {
        Some(n) => Spacing::Bases(n.parse().unwrap()),
        None => Spacing::Radius(0.07),
    };
    let p = PreparedMesh::new(mesh, Parallelism::Rayon);
    let sm = p
        .sample_and_measure(
            "m",
            spacing,
            Method::EdgeDijkstra,
            false,
            Parallelism::Rayon,
            &mut |_| Ok(()),
        )
        .unwrap();
    let bases = &sm.sample.bases;
    let est = sm.sample.diameter;
    let adj = &p.adjacency;
    let nv = adj.n_vertices();
    let mut ws = DijkstraWorkspace::new(nv);
    let n = bases.len();
    let mut fields = Vec::new();
    for b in bases {
        fields.push(ws.field(adj, b.0).to_vec());
    }
    let ecc: Vec<f64> = fields
        .iter()
        .map(|f| {
            f.iter()
                .copied()
                .filter(|d| d.is_finite())
                .fold(0.0, f64::max)
        })
        .collect();
    // share settled by the time every later base is
    let mut share = 0.0;
    let mut share_all = 0.0;
    for (i, f) in fields.iter().enumerate() {
        let r = bases[i + 1..]
            .iter()
            .map(|b| f[b.idx()])
            .fold(0.0, f64::max);
        let rall = bases.iter().map(|b| f[b.idx()]).fold(0.0, f64::max);
        share += f.iter().filter(|&&d| d <= r).count() as f64 / nv as f64;
        share_all += f.iter().filter(|&&d| d <= rall).count() as f64 / nv as f64;
    }
    // fields that must be full: greedy, largest bound first
    let bnd = |d: f64, e: f64| (d + e) * (1.0 + 8.0 * (nv as f64 + 1.0) * f64::EPSILON);
    let mut bound = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    let mut full = 0;
    let mut truncated_share = 0.0;
    loop {
        let next = (0..n)
            .filter(|&j| !done[j])
            .max_by(|&a, &b| bound[a].total_cmp(&bound[b]).then(b.cmp(&a)));
        let Some(j) = next else { break };
        done[j] = true;
        if bound[j] <= est {
            let r = (j + 1..n)
                .map(|k| fields[j][bases[k].idx()])
                .fold(0.0, f64::max);
            truncated_share += fields[j].iter().filter(|&&d| d <= r).count() as f64 / nv as f64;
            continue;
        }
        full += 1;
        truncated_share += 1.0;
        for k in 0..n {
            bound[k] = bound[k].min(bnd(fields[j][bases[k].idx()], ecc[j]));
        }
    }
    println!(
        "{} V {nv} N {n} est {est:.5} max ecc {:.5}: share needed (later bases) {:.3}, (all bases) {:.3}; full fields by bound {full}, work with truncation {:.3}",
        args[0],
        ecc.iter().copied().fold(0.0, f64::max),
        share / n as f64,
        share_all / n as f64,
        truncated_share / n as f64
    );
}
