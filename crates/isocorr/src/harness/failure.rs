//! What kind of failure a failed match is: the options, the input, a
//! resource limit, or a bug. `isocorr match` turns the kind into its exit
//! code and the Python bindings into an exception class, from this one
//! table, so that the same failure is reported the same way by both.

use crate::assign::AssignError;
use crate::dense::DenseError;
use crate::pipeline::MatchError;
use crate::sampling::SamplingError;
use crate::spectral::SpectralError;

/// The kind of a failure, as a caller reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// Something unexpected: a bug in isocorr.
    Internal,
    /// The options asked for what these meshes cannot give.
    BadOptions,
    /// An input (a mesh, a map the user gave) is unusable.
    BadInput,
    /// The run would need more memory than allowed.
    ResourceLimit,
}

/// The kind of a failed match. Written out per error, with no catch-all,
/// so that a new error of the pipeline needs a decision here.
pub fn failure_kind(e: &MatchError) -> FailureKind {
    match e {
        // the options asked for what these meshes cannot give
        MatchError::Sampling { source, .. } => match source {
            SamplingError::BadRadius(_)
            | SamplingError::TooManyBases { .. }
            | SamplingError::TooFewBases(_) => FailureKind::BadOptions,
        },
        MatchError::Spectral { source, .. } => match source {
            SpectralError::TooFewBases { .. } | SpectralError::BadDims(_) => {
                FailureKind::BadOptions
            }
            // valid input should always decompose: a bug
            SpectralError::NoConvergence => FailureKind::Internal,
        },
        // costs come from finite geodesics: a NaN is a bug
        MatchError::Assign(AssignError::NonFinite { .. }) => FailureKind::Internal,
        MatchError::ResourceLimit { .. } => FailureKind::ResourceLimit,
        // the user's init map or anchors do not fit these meshes' bases
        MatchError::Steering { .. } => FailureKind::BadInput,
        MatchError::Dense(d) => match d {
            DenseError::EmptyMesh { .. } => FailureKind::BadInput,
            DenseError::TooFewSeeds { .. } | DenseError::Options(_) => FailureKind::BadOptions,
            // seeds come from the pipeline and factorisations of valid
            // meshes succeed: a bug
            DenseError::SeedOutOfRange { .. } | DenseError::Eigen { .. } => FailureKind::Internal,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_match_failure_has_its_kind() {
        let spectral = |source| MatchError::Spectral {
            mesh: "source",
            source,
        };
        let cases = [
            (
                MatchError::Assign(AssignError::NonFinite {
                    row: 0,
                    col: 1,
                    value: f64::NAN,
                }),
                FailureKind::Internal,
            ),
            (
                spectral(SpectralError::NoConvergence),
                FailureKind::Internal,
            ),
            (
                spectral(SpectralError::BadDims(30)),
                FailureKind::BadOptions,
            ),
            (
                spectral(SpectralError::TooFewBases { dims: 6, bases: 4 }),
                FailureKind::BadOptions,
            ),
            (
                MatchError::Sampling {
                    mesh: "target",
                    source: SamplingError::TooManyBases {
                        requested: 10,
                        vertices: 3,
                    },
                },
                FailureKind::BadOptions,
            ),
            (
                MatchError::ResourceLimit {
                    needed_mib: 2,
                    limit_mib: 1,
                    source_bases: 9,
                    target_bases: 9,
                },
                FailureKind::ResourceLimit,
            ),
            (
                MatchError::Steering {
                    file: "marks.txt".into(),
                    source: crate::hypotheses::SteeringError::AnchorsCollide {
                        first_line: 1,
                        line: 2,
                        side: "source",
                        base_vertex: 7,
                    },
                },
                FailureKind::BadInput,
            ),
            (
                MatchError::Dense(DenseError::Options("k".into())),
                FailureKind::BadOptions,
            ),
        ];
        for (e, want) in cases {
            assert_eq!(failure_kind(&e), want, "{e}");
        }
    }
}
