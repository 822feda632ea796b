//! Minimum-cost linear assignment on a dense, possibly rectangular cost
//! matrix. No mesh types here: rows and columns are plain indices.
//!
//! The solver is `sap` (private): SciPy's `linear_sum_assignment` (shortest
//! augmenting paths) as the `lsap` crate ports it, with its inner loop in
//! SIMD and the same result bit for bit (`lsap` is the reference its tests
//! compare with); this module is the small interface the EM step calls, so
//! the solver can be swapped.

mod sap;

pub use crate::cost::CostMatrix;

/// The assignment could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignError {
    /// A cost is NaN or infinite (row, column).
    #[error("cost matrix entry ({row}, {col}) is {value}; costs must be finite")]
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// The value.
        value: f64,
    },
}

/// Minimum-cost assignment: every row of the smaller side is matched to a
/// distinct column (when rows > cols, only `cols` rows are matched).
/// Returns `(row, col)` pairs sorted by row.
pub fn min_cost_assignment(cost: &CostMatrix) -> Result<Vec<(usize, usize)>, AssignError> {
    if let Some(k) = cost.data.iter().position(|c| !c.is_finite()) {
        return Err(AssignError::NonFinite {
            row: k / cost.cols,
            col: k % cost.cols,
            value: cost.data[k],
        });
    }
    if cost.rows == 0 || cost.cols == 0 {
        return Ok(Vec::new());
    }
    // finite costs (checked above): a complete bipartite graph always has
    // an assignment
    Ok(sap::solve(cost.rows, cost.cols, &cost.data))
}

/// Total cost of a set of pairs.
pub fn assignment_cost(cost: &CostMatrix, pairs: &[(usize, usize)]) -> f64 {
    pairs.iter().map(|&(i, j)| cost.get(i, j)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exhaustive minimum over all injective maps of the smaller side.
    fn brute_force(c: &CostMatrix) -> f64 {
        fn rec(
            c: &CostMatrix,
            transpose: bool,
            i: usize,
            used: &mut Vec<bool>,
            acc: f64,
            best: &mut f64,
        ) {
            let (n, m) = if transpose {
                (c.cols, c.rows)
            } else {
                (c.rows, c.cols)
            };
            if i == n {
                *best = best.min(acc);
                return;
            }
            for j in 0..m {
                if !used[j] {
                    used[j] = true;
                    let v = if transpose { c.get(j, i) } else { c.get(i, j) };
                    rec(c, transpose, i + 1, used, acc + v, best);
                    used[j] = false;
                }
            }
        }
        let transpose = c.rows > c.cols;
        let mut best = f64::INFINITY;
        let m = if transpose { c.rows } else { c.cols };
        rec(c, transpose, 0, &mut vec![false; m], 0.0, &mut best);
        best
    }

    /// A small deterministic generator, so the test needs no RNG crate.
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn matches_brute_force_on_small_rectangular_cases() {
        let mut s = 7u64;
        for rows in 1..=6 {
            for cols in 1..=6 {
                for _ in 0..5 {
                    let c = CostMatrix::from_fn(rows, cols, |_, _| {
                        (lcg(&mut s) * 100.0).round() / 10.0
                    });
                    let pairs = min_cost_assignment(&c).unwrap();
                    assert_eq!(pairs.len(), rows.min(cols));
                    let mut cols_used: Vec<usize> = pairs.iter().map(|p| p.1).collect();
                    cols_used.sort();
                    cols_used.dedup();
                    assert_eq!(cols_used.len(), pairs.len(), "a column used twice");
                    let got = assignment_cost(&c, &pairs);
                    let best = brute_force(&c);
                    assert!(
                        (got - best).abs() < 1e-9,
                        "{rows}×{cols}: {got} vs brute force {best}"
                    );
                }
            }
        }
    }

    #[test]
    fn refuses_non_finite_costs() {
        let mut c = CostMatrix::from_fn(3, 3, |i, j| (i + j) as f64);
        c.data[4] = f64::NAN;
        assert!(matches!(
            min_cost_assignment(&c),
            Err(AssignError::NonFinite { row: 1, col: 1, .. })
        ));
    }
}
