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
