//! Running a manifest in pieces: `--shard K/N` runs the K-th of N
//! deterministic slices of the rows, and [`merge_shards`] joins the N
//! outputs into the one an unsharded run writes.
//!
//! The slice rule: row i (0-based, in manifest order, comment and empty
//! lines not counted) belongs to shard `i % N + 1`. Round-robin rather
//! than contiguous blocks, so that the slow pairs of one part of a
//! manifest (one dataset's big meshes) spread over the shards.
//!
//! A shard's output holds `pairs/NAME.json` of its rows, `summary.csv` of
//! its rows, and `shard.json` ([`ShardRecord`]): K, N, the whole manifest's
//! rows and the run's options (so that a merge can refuse shards of other
//! manifests or options), and each of its rows' outcome (a failed row has
//! no pair file; its error is kept here) and peer scores.

use super::peers::DenseRows;
use super::summary::{Outcome, PairResult, Summary};
use super::{HarnessError, Row, RunRecord};
use crate::mesh::io::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The K-th of N slices of a manifest (1 ≤ K ≤ N).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, 1-based.
    pub index: usize,
    /// N.
    pub count: usize,
}

impl Shard {
    /// Whether row `i` (0-based, manifest order) is in this slice.
    pub fn holds(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// `K/N` with 1 ≤ K ≤ N.
    fn from_str(s: &str) -> Result<Shard, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| {
            format!("expected K/N (shard K of N, 1 ≤ K ≤ N, e.g. 2/8), got {s:?}")
        })?;
        let num = |x: &str, what: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("{what} of K/N (1 ≤ K ≤ N) is not a whole number in {s:?}"))
        };
        let (index, count) = (num(k, "K")?, num(n, "N")?);
        if count == 0 || index == 0 || index > count {
            return Err(format!(
                "shard {s:?} does not exist: K/N needs 1 ≤ K ≤ N (shards are numbered from 1)"
            ));
        }
        Ok(Shard { index, count })
    }
}

/// A shard's output could not be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No merge without folders.
    #[error("no shard folders given")]
    NoShards,
    /// A folder holds no (readable) `shard.json`.
    #[error("{}: not the output of `isocorr eval --shard K/N`: {why}", dir.display())]
    NotAShard {
        /// The folder.
        dir: PathBuf,
        /// What is wrong with its shard.json.
        why: String,
    },
    /// A shard of another manifest, other options, or another N.
    #[error("{} (shard {shard}) cannot be merged with {} (shard {first}): {what}", dir.display(), first_dir.display())]
    Mismatch {
        /// The shard that differs.
        dir: PathBuf,
        /// Its K/N.
        shard: Shard,
        /// The first shard given.
        first_dir: PathBuf,
        /// Its K/N.
        first: Shard,
        /// What differs.
        what: String,
    },
    /// Two folders are the same shard.
    #[error("{} and {} are both shard {shard}", first.display(), second.display())]
    Duplicate {
        /// K/N.
        shard: Shard,
        /// The first folder.
        first: PathBuf,
        /// The second.
        second: PathBuf,
    },
    /// Shards missing.
    #[error("shard(s) {} of {count} missing: give the folder of every shard", missing.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", "))]
    Missing {
        /// The K of each missing shard.
        missing: Vec<usize>,
        /// N.
        count: usize,
    },
    /// A row the shard finished has no whole pair file of that row.
    #[error("{}: the result of row {row:?} is missing, incomplete or of another row: run that shard again (with --resume)", file.display())]
    PairFile {
        /// The pair file.
        file: PathBuf,
        /// The row's name.
        row: String,
    },
}

/// One row's outcome as a shard records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowOutcome {
    /// The row's name.
    pub name: String,
    /// Its error, when it failed (no pair file then).
    pub error: Option<String>,
}

/// `shard.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRecord {
    /// The version that wrote it.
    pub isocorr_version: String,
    /// K/N.
    pub shard: Shard,
    /// The manifest, as given on the command line (summary.md's title).
    pub manifest: PathBuf,
    /// Every row of the manifest (all shards', in manifest order).
    pub rows: Vec<Row>,
    /// The run's options.
    pub options: RunRecord,
    /// This shard's rows, in manifest order.
    pub outcomes: Vec<RowOutcome>,
    /// Dense rows of the peers (`--peer`) over this shard's rows.
    pub peers: Vec<DenseRows>,
}

impl ShardRecord {
    fn read(dir: &Path) -> Result<ShardRecord, MergeError> {
        let file = dir.join("shard.json");
        let not = |why: String| MergeError::NotAShard {
            dir: dir.to_path_buf(),
            why,
        };
        let bytes =
            std::fs::read(&file).map_err(|e| not(format!("cannot read shard.json: {e}")))?;
        serde_json::from_slice(&bytes).map_err(|e| not(format!("shard.json: {e}")))
    }
}

/// Write a shard's record beside its pairs.
pub(crate) fn write_record(out_dir: &Path, record: &ShardRecord) -> Result<(), HarnessError> {
    let mut bytes = serde_json::to_vec_pretty(record).expect("a shard record serialises");
    bytes.push(b'\n');
    let file = out_dir.join("shard.json");
    write_atomic(&file, &bytes).map_err(|error| HarnessError::Write { file, error })
}

/// Join the outputs of `isocorr eval --shard K/N` for every K (`dirs`, in
/// any order) into `out_dir`: its `pairs/` gets every finished pair's file
/// (byte for byte), its `summary.csv` is the one the unsharded run of the
/// same manifest and options writes (rows in manifest order; timings are
/// the pairs' own, read from their files). Returns the [`Summary`] for the
/// caller's report (summary.md). Refuses shards of different manifests or
/// options, and missing or duplicate shards.
pub fn merge_shards(dirs: &[PathBuf], out_dir: &Path) -> Result<Summary, HarnessError> {
    let records = dirs
        .iter()
        .map(|d| ShardRecord::read(d).map(|r| (d, r)))
        .collect::<Result<Vec<_>, _>>()?;
    let (first_dir, first) = records.first().ok_or(MergeError::NoShards)?;
    let n = first.shard.count;
    let mut by_index: Vec<Option<(&PathBuf, &ShardRecord)>> = vec![None; n];
    for (dir, r) in &records {
        let mismatch = |what: String| MergeError::Mismatch {
            dir: dir.to_path_buf(),
            shard: r.shard,
            first_dir: first_dir.to_path_buf(),
            first: first.shard,
            what,
        };
        if r.shard.count != n {
            return Err(mismatch(format!(
                "a manifest split into {} shards, not {n}",
                r.shard.count
            ))
            .into());
        }
        if r.rows != first.rows {
            let differs = r
                .rows
                .iter()
                .zip(&first.rows)
                .find(|(a, b)| a != b)
                .map(|(a, _)| format!("row {:?} (line {}) differs", a.name, a.line))
                .unwrap_or_else(|| format!("{} rows against {}", r.rows.len(), first.rows.len()));
            return Err(
                mismatch(format!("the shards are of different manifests: {differs}")).into(),
            );
        }
        if r.options != first.options {
            return Err(mismatch(format!(
                "the shards ran with different options ({:?} against {:?})",
                r.options, first.options
            ))
            .into());
        }
        let slot = &mut by_index[r.shard.index - 1];
        if let Some((other, _)) = slot {
            return Err(MergeError::Duplicate {
                shard: r.shard,
                first: other.to_path_buf(),
                second: dir.to_path_buf(),
            }
            .into());
        }
        *slot = Some((dir, r));
    }
    let missing: Vec<usize> = (1..=n).filter(|k| by_index[k - 1].is_none()).collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing { missing, count: n }.into());
    }
    let by_index: Vec<(&PathBuf, &ShardRecord)> = by_index.into_iter().flatten().collect();
    let opts = &first.options;
    // First every check (each finished row's pair file read and parsed),
    // then the writes: a refused merge writes nothing. The files are read
    // again for copying rather than held: a manifest's pair files can add
    // up to gigabytes.
    let mut outcomes = Vec::with_capacity(first.rows.len());
    let mut copies: Vec<(PathBuf, &str)> = Vec::new();
    for (i, row) in first.rows.iter().enumerate() {
        let (dir, record) = by_index[i % n];
        let recorded = record.outcomes.iter().find(|o| o.name == row.name);
        let result = match recorded {
            Some(RowOutcome { error: Some(e), .. }) => Err(e.clone()),
            // a row the shard did not get to (it stopped early) is as
            // missing as a lost pair file
            _ => {
                let file = dir.join("pairs").join(format!("{}.json", row.name));
                let lost = || MergeError::PairFile {
                    file: file.clone(),
                    row: row.name.clone(),
                };
                let bytes = std::fs::read(&file).map_err(|_| lost())?;
                let r = PairResult::read(&bytes, &file, &opts.key(row)).ok_or_else(lost)?;
                copies.push((file, &row.name));
                Ok(r)
            }
        };
        outcomes.push(Outcome {
            row: row.clone(),
            result,
        });
    }
    let pairs_dir = out_dir.join("pairs");
    std::fs::create_dir_all(&pairs_dir).map_err(|error| HarnessError::CreateDir {
        dir: pairs_dir.clone(),
        error,
    })?;
    for (file, name) in copies {
        let bytes = std::fs::read(&file).map_err(|_| MergeError::PairFile {
            file: file.clone(),
            row: name.to_string(),
        })?;
        let to = pairs_dir.join(format!("{name}.json"));
        write_atomic(&to, &bytes).map_err(|error| HarnessError::Write { file: to, error })?;
    }
    // peers: each method's pairs in manifest order, gathered from the shards
    let mut peers: Vec<DenseRows> = first
        .peers
        .iter()
        .map(|m| DenseRows {
            method: m.method.clone(),
            pairs: Vec::new(),
        })
        .collect();
    for (i, row) in first.rows.iter().enumerate() {
        let (_, record) = by_index[i % n];
        for (m, rows) in peers.iter_mut().enumerate() {
            if let Some(p) = record
                .peers
                .get(m)
                .and_then(|r| r.pairs.iter().find(|p| p.name == row.name))
            {
                rows.pairs.push(p.clone());
            }
        }
    }
    let summary = Summary::new(first.manifest.clone(), opts.clone(), None, outcomes, peers);
    summary.write_csv(out_dir)?;
    Ok(summary)
}
