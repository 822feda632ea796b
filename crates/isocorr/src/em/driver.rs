//! The EM loop (SPEC §7): start from the spectral cost d⁰, then alternate
//! E-step and M-step while D_iso of the many-to-one map decreases.

use super::{distortion_cost, refine_fixed, EmOptions};
use crate::assign::{min_cost_assignment, AssignError};
use crate::cost::CostMatrix;
use crate::distortion::total_distortion;
use crate::geodesic::BaseGeodesics;
use crate::mesh::{BaseId, BaseMap};
use crate::Parallelism;

/// One EM iteration's record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct Iteration {
    /// D_iso of the iteration's one-to-one (assignment) map.
    pub D_iso_one_to_one: f64,
    /// D_iso of the iteration's many-to-one (greedy) map.
    pub D_iso_many_to_one: f64,
    /// Greedy sweeps run.
    pub greedy_sweeps: usize,
    /// `false` for the last iteration when it did not lower D_iso (its maps
    /// are then discarded and the previous ones kept).
    pub accepted: bool,
}

/// What EM produced.
#[derive(Debug, Clone, PartialEq)]
pub struct EmResult {
    /// φ₀⁽⁰⁾: the assignment on the spectral cost d⁰.
    pub initial_one_to_one: BaseMap,
    /// φ₀*: the last bipartite result, i.e. the assignment on the E-step
    /// cost of the final many-to-one map φ* (SPEC §7). When EM stops because
    /// an iteration's greedy step no longer lowered D_iso, that iteration's
    /// assignment is φ₀* even though its many-to-one map is discarded; when
    /// it stops at the iteration cap, one more E-step and assignment on φ*
    /// give it.
    pub one_to_one: BaseMap,
    /// φ*: the last accepted iteration's greedy many-to-one map.
    pub many_to_one: BaseMap,
    /// Iteration 0 (from d⁰) first.
    pub iterations: Vec<Iteration>,
}

fn to_map(pairs: &[(usize, usize)]) -> BaseMap {
    BaseMap::new(
        pairs
            .iter()
            .map(|&(s, t)| (BaseId(s as u32), BaseId(t as u32)))
            .collect(),
    )
}

/// What one M-step produced.
struct MStep {
    /// The assignment's (source, target) pairs.
    one_to_one: Vec<(usize, usize)>,
    /// The greedy many-to-one map: target of every source.
    target_of: Vec<usize>,
    /// Greedy sweeps run.
    sweeps: usize,
}

/// Minimum-cost assignment with the `fixed` (source, target) pairs imposed:
/// they are taken as given and the rest is solved on the cost without
/// their rows and columns, so no other source takes a fixed target. Pairs
/// sorted by row. `fixed` must name each row and each column at most once.
pub fn assign_fixed(
    cost: &CostMatrix,
    fixed: &[(usize, usize)],
) -> Result<Vec<(usize, usize)>, AssignError> {
    if fixed.is_empty() {
        return min_cost_assignment(cost);
    }
    let (mut row_taken, mut col_taken) = (vec![false; cost.rows], vec![false; cost.cols]);
    for &(s, t) in fixed {
        row_taken[s] = true;
        col_taken[t] = true;
    }
    let rows: Vec<usize> = (0..cost.rows).filter(|&i| !row_taken[i]).collect();
    let cols: Vec<usize> = (0..cost.cols).filter(|&j| !col_taken[j]).collect();
    let mut pairs = fixed.to_vec();
    if !rows.is_empty() && !cols.is_empty() {
        let reduced = CostMatrix {
            rows: rows.len(),
            cols: cols.len(),
            data: rows
                .iter()
                .flat_map(|&i| cols.iter().map(move |&j| cost.get(i, j)))
                .collect(),
        };
        pairs.extend(
            min_cost_assignment(&reduced)?
                .into_iter()
                .map(|(a, b)| (rows[a], cols[b])),
        );
    }
    pairs.sort_unstable();
    Ok(pairs)
}

/// The M-step on a cost: assignment, completion, greedy refinement, with
/// the `fixed` pairs held where they are.
fn m_step(
    cost: &CostMatrix,
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    fixed: &Fixed,
    opts: &EmOptions,
) -> Result<MStep, AssignError> {
    let one_to_one = assign_fixed(cost, &fixed.pairs)?;
    // Sources left unmatched (|S| > |T|) get their cheapest target.
    let mut target_of: Vec<usize> = (0..cost.rows).map(|i| cost.argmin_in_row(i)).collect();
    for &(s, t) in &one_to_one {
        target_of[s] = t;
    }
    let sweeps = refine_fixed(
        gs,
        gt,
        source_nbhd,
        target_nbhd,
        &mut target_of,
        &fixed.rows,
        opts.max_greedy_sweeps,
    );
    Ok(MStep {
        one_to_one,
        target_of,
        sweeps,
    })
}

/// Pairs held fixed through EM, and the same as a per-source flag.
struct Fixed {
    pairs: Vec<(usize, usize)>,
    rows: Vec<bool>,
}

/// Where EM starts.
#[derive(Debug, Clone, Copy)]
pub enum EmStart<'a> {
    /// From an initial cost (|S| × |T|, e.g. the spectral d⁰): iteration 0
    /// is the M-step on it.
    Cost(&'a CostMatrix),
    /// From a complete many-to-one map (`target_of[s]` for every source
    /// base, e.g. a user's map carried to the bases): iteration 0 is that
    /// map itself (its `D_iso_one_to_one` that of the assignment on its
    /// E-step cost, which is also φ₀⁽⁰⁾), so EM can only lower its D_iso.
    Map(&'a [usize]),
}

/// Run EM from the initial cost `d0` (|S| × |T|, row = source base).
/// `source_nbhd` / `target_nbhd` are the base neighbourhoods W.
/// Deterministic for any thread count.
pub fn run(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    d0: &CostMatrix,
    opts: &EmOptions,
    par: Parallelism,
) -> Result<EmResult, AssignError> {
    run_steered(
        gs,
        gt,
        source_nbhd,
        target_nbhd,
        EmStart::Cost(d0),
        &[],
        opts,
        par,
    )
}

/// [`run`] from any [`EmStart`], with the `fixed` (source base, target
/// base) pairs (user anchors; each source and each target at most once)
/// kept in every map: the assignment takes them as given and the greedy
/// refinement never moves them. A start map's entries for fixed sources
/// are overridden by them.
#[allow(clippy::too_many_arguments)]
pub fn run_steered(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    start: EmStart,
    fixed: &[(usize, usize)],
    opts: &EmOptions,
    par: Parallelism,
) -> Result<EmResult, AssignError> {
    let mut rows = vec![false; gs.n];
    for &(s, _) in fixed {
        rows[s] = true;
    }
    let fixed = Fixed {
        pairs: fixed.to_vec(),
        rows,
    };
    let (o2o, m2o, sweeps) = match start {
        EmStart::Cost(d0) => {
            let MStep {
                one_to_one,
                target_of,
                sweeps,
            } = m_step(d0, gs, gt, source_nbhd, target_nbhd, &fixed, opts)?;
            (one_to_one, target_of, sweeps)
        }
        EmStart::Map(map) => {
            let mut m2o = map.to_vec();
            for &(s, t) in &fixed.pairs {
                m2o[s] = t;
            }
            let pairs: Vec<(usize, usize)> = m2o.iter().copied().enumerate().collect();
            let o2o = assign_fixed(&distortion_cost(gs, gt, &pairs, par), &fixed.pairs)?;
            (o2o, m2o, 0)
        }
    };
    let mut best_m2o_pairs: Vec<(usize, usize)> = m2o.iter().copied().enumerate().collect();
    let mut best_d = total_distortion(gs, gt, &best_m2o_pairs);
    let initial = to_map(&o2o);
    let mut iterations = vec![Iteration {
        D_iso_one_to_one: total_distortion(gs, gt, &o2o),
        D_iso_many_to_one: best_d,
        greedy_sweeps: sweeps,
        accepted: true,
    }];
    // φ₀*: the assignment on the E-step cost of the current φ*; `None` until
    // an iteration has computed it for the φ* that ends up final.
    let mut final_o2o: Option<Vec<(usize, usize)>> = None;
    for _ in 0..opts.max_iters {
        let cost = distortion_cost(gs, gt, &best_m2o_pairs, par);
        let MStep {
            one_to_one: o2o,
            target_of: m2o,
            sweeps,
        } = m_step(&cost, gs, gt, source_nbhd, target_nbhd, &fixed, opts)?;
        let pairs: Vec<(usize, usize)> = m2o.iter().copied().enumerate().collect();
        let d = total_distortion(gs, gt, &pairs);
        let accepted = d < best_d;
        iterations.push(Iteration {
            D_iso_one_to_one: total_distortion(gs, gt, &o2o),
            D_iso_many_to_one: d,
            greedy_sweeps: sweeps,
            accepted,
        });
        if !accepted {
            // This assignment was computed on the cost of the final φ*.
            final_o2o = Some(o2o);
            break;
        }
        best_d = d;
        best_m2o_pairs = pairs;
    }
    let final_o2o = match final_o2o {
        Some(o2o) => o2o,
        // Stopped at the cap (or max_iters = 0): the bipartite step on φ*'s cost.
        None => assign_fixed(&distortion_cost(gs, gt, &best_m2o_pairs, par), &fixed.pairs)?,
    };
    Ok(EmResult {
        initial_one_to_one: initial,
        one_to_one: to_map(&final_o2o),
        many_to_one: to_map(&best_m2o_pairs),
        iterations,
    })
}
