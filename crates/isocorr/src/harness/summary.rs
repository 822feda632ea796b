//! What a run gives: each row's outcome, read back from its pair file,
//! and `summary.csv`. Every number here comes from the pair files (a
//! pair's seconds are its own `timings_ms.total`), so a fresh run, a
//! resumed one and a merge of shards write the same bytes.

use super::peers::{csv_rows, DensePair, DenseRows, DenseScore};
use super::result_file::ResultFile;
use super::{HarnessError, Row, RunRecord, Shard};
use crate::eval::MapMeasures;
use crate::hypotheses::Verdict;
use crate::mesh::io::write_atomic;
use crate::pipeline::MatchMeasures;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What one finished pair gives the summary (all of it from its file).
#[derive(Debug, Clone, PartialEq)]
pub struct PairResult {
    /// Measures of the result (the chosen hypothesis's maps).
    pub measures: MatchMeasures,
    /// Measures of the maps EM reached from the first start alone: the
    /// paper's single start, what `--starts 1` gives.
    pub single_start: MatchMeasures,
    /// The confidence verdict of the result.
    pub verdict: Verdict,
    /// EM hypotheses (starts) tried.
    pub hypotheses: usize,
    /// EM time for all of them, ms.
    pub em_ms: f64,
    /// |S|, |T|.
    pub bases: (usize, usize),
    /// The pair's time, loading to measures (`timings_ms.total`), s.
    pub seconds: f64,
    /// The method's own time (loading to dense map; measuring against the
    /// ground truth left out), s.
    pub method_seconds: f64,
}

/// The method's own time of a result file's `timings_ms`, in seconds:
/// every stage from loading to the dense map, measurement left out.
fn method_seconds(t: &serde_json::Value) -> f64 {
    super::result::METHOD_STAGES
        .iter()
        .filter_map(|k| t[*k].as_f64())
        .sum::<f64>()
        / 1e3
}

fn verdict_of(v: &serde_json::Value) -> Option<Verdict> {
    match v.as_str()? {
        "confident" => Some(Verdict::Confident),
        "ambiguous" => Some(Verdict::Ambiguous),
        _ => None,
    }
}

impl PairResult {
    /// A pair file's bytes (`file` names it), if whole, valid and made
    /// from the row whose [`Row::key`] is `key`.
    pub fn read(bytes: &[u8], file: &Path, key: &serde_json::Value) -> Option<PairResult> {
        let v: serde_json::Value = serde_json::from_slice(bytes).ok()?;
        if v.get("eval_row")? != key {
            return None;
        }
        ResultFile::check(&v, file).ok()?;
        let measures =
            |x: &serde_json::Value| serde_json::from_value::<MatchMeasures>(x.clone()).ok();
        let n = |side: &str| v[side]["bases"].as_array().map(Vec::len);
        Some(PairResult {
            measures: measures(v.get("measures")?)?,
            single_start: measures(v.get("single_start")?.get("measures")?)?,
            verdict: verdict_of(&v["confidence"]["verdict"])?,
            hypotheses: v["confidence"]["hypotheses"].as_u64()? as usize,
            em_ms: v["timings_ms"]["em"].as_f64()?,
            bases: (n("source")?, n("target")?),
            seconds: v["timings_ms"]["total"].as_f64()? / 1e3,
            method_seconds: method_seconds(&v["timings_ms"]),
        })
    }
}

/// One row and what it gave: its result, or why it failed.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The manifest row.
    pub row: Row,
    /// Its result, or the error (one line, naming the files).
    pub result: Result<PairResult, String>,
}

/// A run's (or a merge's) outcome.
#[derive(Debug, Clone)]
pub struct Summary {
    /// The manifest, as given.
    pub manifest: PathBuf,
    /// The options that shaped the results.
    pub options: RunRecord,
    /// The slice run, for a shard.
    pub shard: Option<Shard>,
    /// The rows run, in manifest order.
    pub outcomes: Vec<Outcome>,
    /// Dense maps scored: isocorr's own (from the pair files), then each
    /// peer's, over the rows with ground truth.
    pub dense: Vec<DenseRows>,
}

/// The summary.csv header; [`Summary::csv`] writes its lines.
pub const CSV_HEADER: &str = "name,group,stage,source_bases,target_bases,D_iso_r,d_iso_max_r,D_grd_r,d_grd_max_r,princeton_mean,princeton_le_0.25,flip,verdict,hypotheses,single_start_D_iso_r,single_start_D_grd_r,single_start_flip,seconds,error,method\n";

fn cell(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.6}")).unwrap_or_default()
}

/// The verdict as result.json spells it.
pub fn verdict_name(v: Verdict) -> &'static str {
    match v {
        Verdict::Confident => "confident",
        Verdict::Ambiguous => "ambiguous",
    }
}

/// One summary.csv line: of stage `stage` of a finished pair (`Some`:
/// the result's measures of that stage and the single start's), or of a
/// failed one (`None`, with its error).
fn csv_row(
    s: &mut String,
    row: &Row,
    stage: &str,
    m: Option<(&PairResult, &MapMeasures, Option<&MapMeasures>)>,
    err: &str,
) {
    let of =
        |mm: Option<&MapMeasures>, f: &dyn Fn(&MapMeasures) -> Option<f64>| cell(mm.and_then(f));
    let opt = |f: &dyn Fn(&MapMeasures) -> Option<f64>| of(m.map(|m| m.1), f);
    let single = |f: &dyn Fn(&MapMeasures) -> Option<f64>| of(m.and_then(|m| m.2), f);
    let known = |f: &dyn Fn(&PairResult) -> String| m.map(|m| f(m.0)).unwrap_or_default();
    let flip = |mm: Option<&MapMeasures>| {
        mm.and_then(|m| m.flip.as_ref())
            .map(|f| f.flip.to_string())
            .unwrap_or_default()
    };
    let d_grd = |m: &MapMeasures| m.ground_truth.as_ref().map(|g| g.D_grd_r);
    let _ = writeln!(
        s,
        "{},{},{stage},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},isocorr",
        row.name,
        row.group,
        known(&|r| r.bases.0.to_string()),
        known(&|r| r.bases.1.to_string()),
        opt(&|m| Some(m.D_iso_r)),
        opt(&|m| Some(m.d_iso_max_r)),
        opt(&d_grd),
        opt(&|m| m.ground_truth.as_ref().map(|g| g.d_grd_max_r)),
        opt(&|m| m.ground_truth.as_ref().map(|g| g.princeton_mean)),
        opt(&|m| m.ground_truth.as_ref().map(|g| g.princeton_le_025)),
        flip(m.map(|m| m.1)),
        known(&|r| verdict_name(r.verdict).to_string()),
        known(&|r| r.hypotheses.to_string()),
        single(&|m| Some(m.D_iso_r)),
        single(&d_grd),
        flip(m.and_then(|m| m.2)),
        known(&|r| format!("{:.3}", r.seconds)),
        err.replace([',', '\n'], ";"),
    );
}

impl Summary {
    /// A summary of `outcomes`; `peers` are the peers' dense rows, which
    /// follow isocorr's own (taken from the outcomes).
    pub(crate) fn new(
        manifest: PathBuf,
        options: RunRecord,
        shard: Option<Shard>,
        outcomes: Vec<Outcome>,
        peers: Vec<DenseRows>,
    ) -> Summary {
        let ours: Vec<DensePair> = outcomes
            .iter()
            .filter_map(|o| {
                let r = o.result.as_ref().ok()?;
                Some(DensePair {
                    name: o.row.name.clone(),
                    group: o.row.group.clone(),
                    result: Ok(DenseScore {
                        measures: r.measures.dense.clone()?,
                        seconds: Some(r.method_seconds),
                    }),
                })
            })
            .collect();
        let mut dense = Vec::new();
        if !ours.is_empty() {
            dense.push(DenseRows {
                method: "isocorr".into(),
                pairs: ours,
            });
        }
        dense.extend(peers);
        Summary {
            manifest,
            options,
            shard,
            outcomes,
            dense,
        }
    }

    /// Rows that failed.
    pub fn failed(&self) -> usize {
        self.outcomes.iter().filter(|o| o.result.is_err()).count()
    }

    /// Dense maps (peers') that could not be scored.
    pub fn dense_failed(&self) -> usize {
        self.dense
            .iter()
            .flat_map(|m| &m.pairs)
            .filter(|p| p.result.is_err())
            .count()
    }

    /// The pairs' own times added up, s (not the run's wall time: with
    /// `jobs` > 1 pairs overlap; for a merge, the shards' pairs').
    pub fn pair_seconds(&self) -> f64 {
        self.sum_of(|r| r.seconds)
    }

    /// The method's own times of the pairs added up, s: [`Self::pair_seconds`]
    /// without measuring the maps against the ground truth.
    pub fn method_seconds(&self) -> f64 {
        self.sum_of(|r| r.method_seconds)
    }

    fn sum_of(&self, f: impl Fn(&PairResult) -> f64) -> f64 {
        self.outcomes
            .iter()
            .filter_map(|o| o.result.as_ref().ok())
            .map(f)
            .sum()
    }

    /// The text of summary.csv: [`CSV_HEADER`], then per row one line per
    /// stage of the result (one `failed` line for a failed row), then the
    /// dense rows of each method.
    pub fn csv(&self) -> String {
        let mut csv = String::from(CSV_HEADER);
        for o in &self.outcomes {
            match &o.result {
                Ok(r) => {
                    let single = r.single_start.stages();
                    for (stage, mm) in r.measures.stages() {
                        let single = single.iter().find(|(s, _)| *s == stage).map(|x| x.1);
                        csv_row(&mut csv, &o.row, stage, Some((r, mm, single)), "");
                    }
                }
                Err(e) => csv_row(&mut csv, &o.row, "failed", None, e),
            }
        }
        csv_rows(&mut csv, &self.dense);
        csv
    }

    /// Write `out_dir/summary.csv` (atomically).
    pub fn write_csv(&self, out_dir: &Path) -> Result<(), HarnessError> {
        let file = out_dir.join("summary.csv");
        write_atomic(&file, self.csv().as_bytes())
            .map_err(|error| HarnessError::Write { file, error })
    }
}
