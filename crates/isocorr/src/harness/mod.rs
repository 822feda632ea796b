//! The evaluation harness: a manifest of pairs run through the pipeline,
//! each pair's result written as a file, and the run summarised
//! (`summary.csv`), whole or in shards that merge into the same output.
//! `isocorr eval` and `eval-merge` are glue over this module, and the
//! Python bindings can call it the same way.
//!
//! | part | module |
//! |---|---|
//! | the meshes a row names (files, built-in shapes) | [`input`] |
//! | what kind of failure a failed match is | [`failure`] |
//! | the manifest and its rows | [`manifest`] |
//! | the method's settings as numbers, checked | [`options`] |
//! | one pair's result JSON ([`match_pair`], shared with `isocorr match`) | [`result`] |
//! | a result file read back and checked | [`result_file`] |
//! | the row runner, resume ([`run_manifest`]) | [`runner`] |
//! | outcomes and summary.csv | [`summary`] |
//! | other methods' dense maps scored beside ours | [`peers`] |
//! | `--shard K/N` and the merge | [`shard`] |
//!
//! This sits above [`crate::pipeline`] (it runs it) and [`crate::eval`]
//! (it records its measures); nothing in the library below imports it.
//! summary.md and the Princeton plot stay with the caller (the CLI's
//! `report.rs`): they need the renderer, which depends on this library,
//! and are views of [`Summary`] with no numbers of their own.

pub mod failure;
pub mod input;
pub mod manifest;
pub mod options;
pub mod peers;
pub mod result;
pub mod result_file;
pub mod runner;
pub mod shard;
pub mod summary;

pub use failure::{failure_kind, FailureKind};
pub use input::{named_mesh, orient, read_oriented, InputError, BUILTIN_CREATURE};
pub use manifest::{Manifest, ManifestError, Row, Table3};
pub use options::{MethodSettings, SettingsError};
pub use peers::{parse_peer, DensePair, DenseRows, DenseScore, Peer};
pub use result::{
    coverage_warning, dense_vertex_map, match_pair, result_map, result_vertex_map, PairError,
    PairInput, PairRequest, PairRun, Timing,
};
pub use result_file::{ResultFile, ResultFileError, ResultMap};
pub use runner::{default_data_dir, run_manifest, Progress, RunOptions, RunRecord};
pub use shard::{merge_shards, MergeError, Shard, ShardRecord};
pub use summary::{Outcome, PairResult, Summary, CSV_HEADER};

use std::path::PathBuf;

/// A run or merge that could not start or finish (a single pair's failure
/// is not one: it is that row's [`Outcome`]).
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// The manifest is unreadable or has a bad line.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// Run options out of range or that do not go together.
    #[error("{0}")]
    Options(String),
    /// The output folder cannot be made.
    #[error("cannot create {}: {error}", dir.display())]
    CreateDir {
        /// The folder.
        dir: PathBuf,
        /// Why (not a `#[source]`: the message holds it).
        error: std::io::Error,
    },
    /// An output file cannot be written.
    #[error("cannot write {}: {error}", file.display())]
    Write {
        /// The file.
        file: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// Shard outputs that do not merge.
    #[error(transparent)]
    Merge(#[from] MergeError),
}
