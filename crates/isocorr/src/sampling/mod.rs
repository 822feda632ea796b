//! Base vertex sampling: COES (curvature-oriented evenly spaced, SPEC §4)
//! and the base neighbourhoods W(s) the greedy step uses.

mod coes;
#[cfg(test)]
pub(crate) mod testing;

pub use coes::{base_neighbourhoods, coes, coes_with_count, Sample, SamplingError, Spacing};
