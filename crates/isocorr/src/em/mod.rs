//! EM iterations of the paper (SPEC §7): the E-step builds the |S| × |T|
//! distortion cost under the previous map; the M-step matches (minimum-cost
//! assignment) and then refines greedily into a many-to-one map; repeat
//! while D_iso decreases.

mod driver;
mod e_step;
mod greedy;

pub use driver::{assign_fixed, run, run_memo, run_steered, EmResult, EmStart, Iteration, Memo};
pub use e_step::{distortion_cost, distortion_cost_plain};
pub use greedy::{refine, refine_fixed, Sums};

/// Bases (on the larger mesh) above which the multi-start search runs
/// each start's E-steps in parallel as well as the starts themselves
/// (`hypotheses::run_all`). At N ≈ 90 an E-step is ≈ 0.1 ms and 64 starts
/// keep every thread busy; at 3000 an E-step is seconds and the few
/// screened starts end at very different times. The threshold of the
/// start screening, so default matches run as before.
pub const PARALLEL_E_STEP_ABOVE: usize = 300;

/// Options of the EM iterations.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EmOptions {
    /// Most EM iterations after the spectral start (the paper needs at most
    /// five; default 20).
    pub max_iters: usize,
    /// Most sweeps of the greedy refinement per iteration (it stops earlier
    /// as soon as a sweep changes nothing; default 100).
    pub max_greedy_sweeps: usize,
}

impl Default for EmOptions {
    fn default() -> Self {
        EmOptions {
            max_iters: 20,
            max_greedy_sweeps: 100,
        }
    }
}
