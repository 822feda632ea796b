//! Where the EM stage's time goes at the default N (issue 12, docs/scale.md
//! session 11): the match once (for its bases, geodesics and W), then the
//! EM stage's parts one by one on one thread, best of REPS each (CPU time) — the base
//! frames (oriented normals), the start list (sign searches), every start's
//! EM (written out as `em::driver` runs it, without the memo) phase by
//! phase — its E-steps, assignments, greedy refinements, D_iso sums and
//! handedness, each replayed alone on the inputs recorded in one pass — the
//! library's `run_all` (with the memo), the choice, and the part-swap
//! search (without its vertex-level judge). Every figure is the main
//! thread's CPU time (all of it runs on one thread), not wall time.
//!
//! ```text
//! cargo run --release -p isocorr --example em_phases -- SOURCE TARGET [REPS]
//! ```

use isocorr::distortion::total_distortion;
use isocorr::em::{assign_fixed, distortion_cost, refine_fixed, EmOptions, Sums};
use isocorr::geometry::oriented_vertex_normals;
use isocorr::hypotheses::{
    all_starts, base_triangles, choose, handedness, run_all, BaseFrames, Problem, Steering,
};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, TriMesh};
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::sampling::Sample;
use isocorr::spectral::{embed, initial_cost, pattern_signs};
use isocorr::Parallelism;

/// This thread's CPU time so far, ms (`/proc/thread-self/schedstat`, in
/// ns): the machine is shared, so phases are timed in CPU time, not wall.
fn cpu_now() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |ns| ns * 1e-6)
}

/// A CPU-time stopwatch (see [`cpu_now`]).
#[derive(Clone, Copy)]
struct CpuClock(f64);

impl CpuClock {
    fn now() -> Self {
        CpuClock(cpu_now())
    }
}

fn ms(t: CpuClock) -> f64 {
    cpu_now() - t.0
}

fn frames(mesh: &TriMesh, sample: &Sample) -> BaseFrames {
    let (normals, _) = oriented_vertex_normals(mesh);
    BaseFrames {
        points: sample
            .bases
            .iter()
            .map(|b| mesh.positions[b.idx()])
            .collect(),
        normals: sample.bases.iter().map(|b| normals[b.idx()]).collect(),
    }
}

/// The inputs each phase of every start's EM saw, recorded in one pass
/// so that each phase can be replayed alone and timed as a whole batch
/// (the CPU clock ticks in milliseconds; one call is ≈ 0.1 ms).
#[derive(Default)]
struct Recorded {
    /// Starts run.
    starts: usize,
    /// Costs the assignments ran on.
    assign: Vec<isocorr::cost::CostMatrix>,
    /// Maps the greedy refinements started from.
    greedy: Vec<Vec<usize>>,
    /// Maps the E-steps ran under.
    e_step: Vec<Vec<(usize, usize)>>,
    /// Maps whose D_iso was summed.
    d_iso: Vec<Vec<(usize, usize)>>,
}

/// One start's EM as `em::driver::run_memo` runs it (no anchors, no memo),
/// recording each phase's input.
fn one_start(p: &Problem, d0: isocorr::cost::CostMatrix, em: &EmOptions, rec: &mut Recorded) {
    let (gs, gt) = (p.gs, p.gt);
    let pairs = |m: &[usize]| -> Vec<(usize, usize)> { m.iter().copied().enumerate().collect() };
    let m_step = |cost: isocorr::cost::CostMatrix, rec: &mut Recorded| {
        let o2o = assign_fixed(&cost, &[]).unwrap();
        let mut target_of: Vec<usize> = (0..cost.rows).map(|i| cost.argmin_in_row(i)).collect();
        for &(s, t) in &o2o {
            target_of[s] = t;
        }
        rec.assign.push(cost);
        rec.greedy.push(target_of.clone());
        refine_fixed(
            gs,
            gt,
            p.source_nbhd,
            p.target_nbhd,
            &mut target_of,
            &[],
            em.max_greedy_sweeps,
            Sums::Simd,
        );
        rec.d_iso.push(o2o);
        target_of
    };
    rec.starts += 1;
    let mut m2o = m_step(d0, rec);
    rec.d_iso.push(pairs(&m2o));
    let mut best = total_distortion(gs, gt, &pairs(&m2o));
    for _ in 0..em.max_iters {
        rec.e_step.push(pairs(&m2o));
        let cost = distortion_cost(gs, gt, &pairs(&m2o), Parallelism::Sequential);
        let next = m_step(cost, rec);
        rec.d_iso.push(pairs(&next));
        let d = total_distortion(gs, gt, &pairs(&next));
        if d >= best {
            break;
        }
        best = d;
        m2o = next;
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (a, b, reps) = match args.as_slice() {
        [a, b] => (a, b, 5),
        [a, b, r] => (a, b, r.parse().expect("REPS is a number")),
        _ => {
            eprintln!("usage: em_phases SOURCE TARGET [REPS]");
            std::process::exit(2);
        }
    };
    let load = |p: &str| {
        let m = read_mesh(p.as_ref(), &LoadOptions::default())
            .unwrap_or_else(|e| {
                eprintln!("{e}");
                std::process::exit(3)
            })
            .mesh;
        PreparedMesh::new(m, Parallelism::Sequential)
    };
    let (ps, pt) = (load(a), load(b));
    let opts = MatchOptions::default();
    let mut em_stage = f64::INFINITY;
    let mut m = None;
    for _ in 0..reps {
        let r = match_meshes(&ps, &pt, &opts, Parallelism::Sequential, &mut |_| {}).expect("match");
        em_stage = em_stage.min(r.timings.em);
        m = Some(r);
    }
    let m = m.unwrap();
    println!(
        "{} × {} bases; the match's EM stage (one thread, wall, best of {reps}): {em_stage:.2} ms",
        m.source_sample.len(),
        m.target_sample.len()
    );
    // CPU ms per call of f: calls repeated until 40 ms have passed (the
    // clock advances in scheduler ticks), best of reps such rounds
    let best = |f: &mut dyn FnMut()| {
        (0..reps)
            .map(|_| {
                let t = CpuClock::now();
                let mut calls = 0;
                while calls == 0 || ms(t) < 40.0 {
                    f();
                    calls += 1;
                }
                ms(t) / calls as f64
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (gs, gt) = (&m.source_geodesics, &m.target_geodesics);
    let (es, et) = (
        embed(gs, &opts.spectral).unwrap(),
        embed(gt, &opts.spectral).unwrap(),
    );
    let mut fr = None;
    let t_frames = best(&mut || {
        fr = Some((
            frames(&ps.mesh, &m.source_sample),
            frames(&pt.mesh, &m.target_sample),
        ))
    });
    let (sf, tf) = fr.unwrap();
    let steering = Steering::default();
    let p = Problem {
        gs,
        gt,
        source_nbhd: &m.source_sample.neighbourhoods,
        target_nbhd: &m.target_sample.neighbourhoods,
        es: &es,
        et: &et,
        source_frames: &sf,
        target_frames: &tf,
        radius: m.source_sample.radius,
        steering: &steering,
    };
    let mut list = Vec::new();
    let t_starts = best(&mut || list = all_starts(&es, &et, &opts.hypotheses, &steering));
    let triangles = base_triangles(p.source_nbhd);
    let mut rec = Recorded::default();
    for &(start, _) in &list {
        let es2;
        let e = match start.exchange {
            Some(k) => {
                let mut s = es.clone();
                for i in 0..s.n {
                    s.coords.swap(i * s.dims + k, i * s.dims + k + 1);
                }
                s.eigenvalues.swap(k, k + 1);
                es2 = s;
                &es2
            }
            None => &es,
        };
        let d0 = initial_cost(e, &et, &pattern_signs(start.pattern, e.dims.min(et.dims)));
        one_start(&p, d0, &opts.em, &mut rec);
    }
    // each phase alone, all its calls back to back: CPU ms per pass, best of reps
    let t_assign = best(&mut || {
        for c in &rec.assign {
            std::hint::black_box(assign_fixed(c, &[]).unwrap());
        }
    });
    let t_greedy = best(&mut || {
        for m in &rec.greedy {
            let mut t = m.clone();
            refine_fixed(
                gs,
                gt,
                p.source_nbhd,
                p.target_nbhd,
                &mut t,
                &[],
                opts.em.max_greedy_sweeps,
                Sums::Simd,
            );
            std::hint::black_box(t);
        }
    });
    let t_e_step = best(&mut || {
        for m in &rec.e_step {
            std::hint::black_box(distortion_cost(gs, gt, m, Parallelism::Sequential));
        }
    });
    let t_d_iso = best(&mut || {
        for m in &rec.d_iso {
            std::hint::black_box(total_distortion(gs, gt, m));
        }
    });
    let t_hand = best(&mut || {
        for m in &rec.greedy {
            std::hint::black_box(handedness(&triangles, &sf, &tf, m));
        }
    });
    let mut hyps = Vec::new();
    let t_run_all =
        best(&mut || hyps = run_all(&p, &list, &opts.em, Parallelism::Sequential).unwrap());
    let t_choose = best(&mut || {
        let _ = choose(&p, &hyps, false, Parallelism::Sequential);
    });
    let c = choose(&p, &hyps, false, Parallelism::Sequential).chosen;
    let t_swap = best(&mut || {
        let _ = isocorr::hypotheses::swap::part_swap(
            &p,
            &hyps[c].em,
            hyps[c].D_iso,
            &opts.em,
            &opts.hypotheses.swap,
            None,
            Parallelism::Sequential,
        )
        .unwrap();
    });
    println!("frames (oriented normals, both meshes)  {t_frames:8.2} ms");
    println!(
        "start list ({} starts)                  {t_starts:8.2} ms",
        list.len()
    );
    println!(
        "every start's EM, no memo, by phase ({} starts):",
        rec.starts
    );
    println!(
        "  assignments ({:4})                    {t_assign:8.2} ms",
        rec.assign.len()
    );
    println!(
        "  greedy refinements ({:4})             {t_greedy:8.2} ms",
        rec.greedy.len()
    );
    println!(
        "  E-steps ({:4})                        {t_e_step:8.2} ms",
        rec.e_step.len()
    );
    println!(
        "  D_iso sums ({:4})                     {t_d_iso:8.2} ms",
        rec.d_iso.len()
    );
    println!(
        "  handedness ({:4})                     {t_hand:8.2} ms",
        rec.greedy.len()
    );
    println!("run_all (memo, scoring)                 {t_run_all:8.2} ms");
    println!("choose (base margins)                   {t_choose:8.2} ms");
    println!("part-swap search, no judge              {t_swap:8.2} ms");
}
