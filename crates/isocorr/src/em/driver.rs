//! The EM loop (SPEC §7): start from the spectral cost d⁰, then alternate
//! E-step and M-step while D_iso of the many-to-one map decreases.

use super::{distortion_cost, refine_fixed, EmOptions, Sums};
use crate::assign::{min_cost_assignment, AssignError};
use crate::cost::CostMatrix;
use crate::distortion::total_distortion;
use crate::geodesic::BaseGeodesics;
use crate::mesh::{BaseId, BaseMap};
use crate::Parallelism;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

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
#[allow(clippy::too_many_arguments)]
fn m_step(
    cost: &CostMatrix,
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    fixed: &Fixed,
    opts: &EmOptions,
    memo: Option<&Memo>,
) -> Result<MStep, AssignError> {
    let one_to_one = assign_fixed(cost, &fixed.pairs)?;
    // Sources left unmatched (|S| > |T|) get their cheapest target.
    let mut target_of: Vec<usize> = (0..cost.rows).map(|i| cost.argmin_in_row(i)).collect();
    for &(s, t) in &one_to_one {
        target_of[s] = t;
    }
    // the greedy result is a function of the map it starts from
    let known = memo.and_then(|m| {
        let hit = m.greedy.lock().unwrap().get(&target_of).cloned();
        if hit.is_some() {
            m.hits[0].fetch_add(1, Ordering::Relaxed);
        }
        hit
    });
    let (target_of, sweeps) = match known {
        Some(done) => done,
        None => {
            let key = memo.map(|_| target_of.clone());
            let sweeps = refine_fixed(
                gs,
                gt,
                source_nbhd,
                target_nbhd,
                &mut target_of,
                &fixed.rows,
                opts.max_greedy_sweeps,
                Sums::Simd,
            );
            if let (Some(m), Some(key)) = (memo, key) {
                m.greedy
                    .lock()
                    .unwrap()
                    .insert(key, (target_of.clone(), sweeps));
            }
            (target_of, sweeps)
        }
    };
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
    run_memo(
        gs,
        gt,
        source_nbhd,
        target_nbhd,
        start,
        fixed,
        opts,
        par,
        None,
    )
}

/// What runs of EM on one problem (the same geodesics, neighbourhoods,
/// fixed pairs and options) can share: EM is a deterministic function of
/// the map it has reached, so two starts whose trajectories meet need the
/// rest computed once. Filled in whatever order the runs finish; every
/// entry is what the run would compute itself, so results do not depend on
/// that order.
#[derive(Debug, Default)]
pub struct Memo {
    /// The greedy refinement's result (map, sweeps) from each map it was
    /// started from.
    greedy: Mutex<HashMap<Vec<usize>, Refined>>,
    /// The rest of EM from each accepted many-to-one map.
    rest: Mutex<HashMap<Vec<usize>, Rest>>,
    /// Lookups answered from the memo (greedy, rest).
    hits: [AtomicUsize; 2],
}

impl Memo {
    /// Lookups answered so far: (greedy refinements, rests of EM).
    pub fn hits(&self) -> (usize, usize) {
        (
            self.hits[0].load(Ordering::Relaxed),
            self.hits[1].load(Ordering::Relaxed),
        )
    }
}

/// A greedy refinement's result: the map and the sweeps run.
type Refined = (Vec<usize>, usize);

/// EM from an accepted many-to-one map φ* on: the iterations after it,
/// the final many-to-one map and φ₀*.
#[derive(Debug, Clone)]
struct Rest {
    iterations: Vec<Iteration>,
    many_to_one: Vec<(usize, usize)>,
    final_o2o: Vec<(usize, usize)>,
    /// Iterations it was allowed.
    budget: usize,
    /// It ended because an iteration no longer lowered D_iso (not at the
    /// cap), so it is the same for any budget of at least its length.
    converged: bool,
}

impl Rest {
    fn fits(&self, budget: usize) -> bool {
        if self.converged {
            self.iterations.len() <= budget
        } else {
            self.budget == budget
        }
    }
}

/// [`run_steered`] sharing work with other runs on the same problem
/// through `memo` (results identical to running without it).
#[allow(clippy::too_many_arguments)]
pub fn run_memo(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    start: EmStart,
    fixed: &[(usize, usize)],
    opts: &EmOptions,
    par: Parallelism,
    memo: Option<&Memo>,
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
            } = m_step(d0, gs, gt, source_nbhd, target_nbhd, &fixed, opts, memo)?;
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
    let best_d = total_distortion(gs, gt, &m2o.iter().copied().enumerate().collect::<Vec<_>>());
    let initial = to_map(&o2o);
    let mut iterations = vec![Iteration {
        D_iso_one_to_one: total_distortion(gs, gt, &o2o),
        D_iso_many_to_one: best_d,
        greedy_sweeps: sweeps,
        accepted: true,
    }];
    let ctx = Ctx {
        gs,
        gt,
        source_nbhd,
        target_nbhd,
        fixed: &fixed,
        opts,
        par,
        memo,
    };
    let rest = ctx.rest(m2o, opts.max_iters)?;
    iterations.extend(rest.iterations);
    Ok(EmResult {
        initial_one_to_one: initial,
        one_to_one: to_map(&rest.final_o2o),
        many_to_one: to_map(&rest.many_to_one),
        iterations,
    })
}

/// The problem an EM run works on.
struct Ctx<'a> {
    gs: &'a BaseGeodesics,
    gt: &'a BaseGeodesics,
    source_nbhd: &'a [Vec<BaseId>],
    target_nbhd: &'a [Vec<BaseId>],
    fixed: &'a Fixed,
    opts: &'a EmOptions,
    par: Parallelism,
    memo: Option<&'a Memo>,
}

impl Ctx<'_> {
    /// EM on from the accepted map `m2o` (target of every source) with at
    /// most `budget` more iterations: alternate E-step and M-step while
    /// D_iso decreases.
    fn rest(&self, m2o: Vec<usize>, budget: usize) -> Result<Rest, AssignError> {
        if let Some(m) = self.memo {
            if let Some(r) = m.rest.lock().unwrap().get(&m2o).filter(|r| r.fits(budget)) {
                m.hits[1].fetch_add(1, Ordering::Relaxed);
                return Ok(r.clone());
            }
        }
        let (gs, gt) = (self.gs, self.gt);
        let pairs: Vec<(usize, usize)> = m2o.iter().copied().enumerate().collect();
        let rest = if budget == 0 {
            // Stopped at the cap (or max_iters = 0): the bipartite step on φ*'s cost.
            Rest {
                iterations: Vec::new(),
                final_o2o: assign_fixed(
                    &distortion_cost(gs, gt, &pairs, self.par),
                    &self.fixed.pairs,
                )?,
                many_to_one: pairs,
                budget,
                converged: false,
            }
        } else {
            let best_d = total_distortion(gs, gt, &pairs);
            let cost = distortion_cost(gs, gt, &pairs, self.par);
            let MStep {
                one_to_one: o2o,
                target_of: next,
                sweeps,
            } = m_step(
                &cost,
                gs,
                gt,
                self.source_nbhd,
                self.target_nbhd,
                self.fixed,
                self.opts,
                self.memo,
            )?;
            let next_pairs: Vec<(usize, usize)> = next.iter().copied().enumerate().collect();
            let d = total_distortion(gs, gt, &next_pairs);
            let accepted = d < best_d;
            let it = Iteration {
                D_iso_one_to_one: total_distortion(gs, gt, &o2o),
                D_iso_many_to_one: d,
                greedy_sweeps: sweeps,
                accepted,
            };
            if accepted {
                let mut r = self.rest(next, budget - 1)?;
                r.iterations.insert(0, it);
                r.budget = budget;
                r
            } else {
                // This assignment was computed on the cost of the final φ*.
                Rest {
                    iterations: vec![it],
                    many_to_one: pairs,
                    final_o2o: o2o,
                    budget,
                    converged: true,
                }
            }
        };
        if let Some(m) = self.memo {
            m.rest.lock().unwrap().insert(m2o, rest.clone());
        }
        Ok(rest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;
    use crate::spectral::{align_signs, embed, initial_cost, pattern_signs};

    #[test]
    fn runs_sharing_a_memo_give_what_each_gives_alone() {
        let (ps, pt) = (Prepared::creature(1), Prepared::creature(4));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.08)),
            pt.sample(Spacing::Radius(0.08)),
        );
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        let opts = crate::spectral::SpectralOptions::default();
        let (es, et) = (embed(&gs, &opts).unwrap(), embed(&gt, &opts).unwrap());
        let al = align_signs(&es, &et);
        // a short cap too, so that rests cut by the cap meet other budgets
        for max_iters in [20, 2] {
            let em = EmOptions {
                max_iters,
                ..Default::default()
            };
            let memo = Memo::default();
            for &(p, _) in al.ranked.iter().take(64) {
                let d0 = initial_cost(&es, &et, &pattern_signs(p, es.dims));
                let run = |memo| {
                    run_memo(
                        &gs,
                        &gt,
                        &ss.neighbourhoods,
                        &st.neighbourhoods,
                        EmStart::Cost(&d0),
                        &[],
                        &em,
                        Parallelism::Sequential,
                        memo,
                    )
                    .unwrap()
                };
                assert_eq!(run(Some(&memo)), run(None), "pattern {p}, cap {max_iters}");
            }
            let (greedy, rest) = memo.hits();
            assert!(
                greedy + rest > 0,
                "cap {max_iters}: the memo was never used"
            );
        }
    }
}
