//! The `isocorr` command line: arguments → validated plan → run. Glue only;
//! every stage lives in the `isocorr` library.

mod commands;
mod eval_cmd;
mod match_cmd;
mod peer;
mod render_cmd;
mod report;

use clap::Parser;
use std::process::ExitCode;

/// Exit codes (documented in the README).
#[derive(Debug, Clone, Copy)]
pub enum Failure {
    /// Something unexpected (a bug): 1.
    Internal = 1,
    /// Bad command-line options: 2 (also clap's own usage errors).
    BadOptions = 2,
    /// A mesh or other input file is unreadable or invalid: 3.
    BadInput = 3,
    /// An output could not be written: 4.
    Io = 4,
    /// The run would exceed a resource limit (memory): 5.
    ResourceLimit = 5,
}

/// An error with its exit code.
#[derive(Debug)]
pub struct CliError {
    pub failure: Failure,
    pub error: anyhow::Error,
}

impl CliError {
    pub fn new(failure: Failure, error: impl Into<anyhow::Error>) -> Self {
        CliError {
            failure,
            error: error.into(),
        }
    }
}

pub type CliResult<T> = Result<T, CliError>;

/// A result file that cannot be used is bad input (exit 3).
impl From<isocorr::harness::ResultFileError> for CliError {
    fn from(e: isocorr::harness::ResultFileError) -> Self {
        CliError::new(Failure::BadInput, e)
    }
}

/// The exit code of a harness failure: a bad manifest or shard folders
/// are bad input, options out of range bad options, an unwritable output
/// an I/O failure. Messages are the library's, one line, no cause chain.
impl From<isocorr::harness::HarnessError> for CliError {
    fn from(e: isocorr::harness::HarnessError) -> Self {
        use isocorr::harness::HarnessError as H;
        let failure = match &e {
            H::Manifest(_) | H::Merge(_) => Failure::BadInput,
            H::Options(_) => Failure::BadOptions,
            H::CreateDir { .. } | H::Write { .. } => Failure::Io,
        };
        CliError::new(failure, anyhow::anyhow!("{e}"))
    }
}

fn main() -> ExitCode {
    let cli = commands::Cli::parse();
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One readable line, then the causes.
            eprintln!("isocorr: error: {}", e.error);
            for cause in e.error.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(e.failure as u8)
        }
    }
}
