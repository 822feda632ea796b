//! `isocorr eval MANIFEST --out DIR [--shard K/N]` and `isocorr eval-merge
//! DIR... --out DIR`: glue over [`isocorr::harness`] (which runs the rows,
//! writes `pairs/`, `summary.csv` and a shard's `shard.json`); here the
//! arguments, the progress bar, `summary.md` with `princeton.png` (they
//! need the renderer, see `report.rs`) and the lines on stdout.

use crate::commands::print_stdout;
use crate::match_cmd::fmt_measures;
use crate::{CliError, CliResult, Failure};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use isocorr::eval::MapMeasures;
use isocorr::geodesic::Method;
use isocorr::harness::{
    default_data_dir, merge_shards, run_manifest, Manifest, Outcome, Peer, Progress, RunOptions,
    Shard, Summary,
};
use isocorr::mesh::io::write_atomic;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Manifest CSV (format below, under MANIFEST FORMAT).
    manifest: PathBuf,
    /// Output folder: pairs/<name>.json, summary.csv, summary.md.
    #[arg(long)]
    out: PathBuf,
    /// Pairs run at once, each on its own --threads threads (jobs x threads in all).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Data folder for `$ISOCORR_DATA/` paths [default: $ISOCORR_DATA, else ../shared/data].
    #[arg(long)]
    data: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Skip pairs whose `pairs/<name>.json` is already complete and was made
    /// from the same manifest row (after an interrupted run: results are
    /// written atomically, so a file that is there is whole); rows whose
    /// cells changed are run again.
    #[arg(long)]
    resume: bool,
    /// Run only shard K of N (1 ≤ K ≤ N): the rows i (0-based, manifest
    /// order) with i % N = K - 1. The folder also gets shard.json; join the
    /// N folders with `isocorr eval-merge` (docs/scale-out.md).
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Geodesics of the method for every pair: `dijkstra` (the paper) or `fmm`.
    #[arg(long, default_value = "dijkstra", value_parser = parse_method)]
    geodesics: Method,
    /// Geodesics of the ground-truth measures: `fmm` (default) or `dijkstra`.
    #[arg(long, default_value = "fmm", value_parser = parse_method)]
    truth_geodesics: Method,
    /// Score another method's dense maps too (repeatable): NAME=DIR reads
    /// DIR/<pair>/dense.csv (`source_vertex,target_vertex`, one line per
    /// source vertex in source order) and DIR/<pair>/peer.json (seconds)
    /// for every pair with ground truth, e.g. pyfm=OUT of peers/pyfm/run.sh.
    #[arg(long = "peer", value_name = "NAME=DIR", value_parser = isocorr::harness::parse_peer)]
    peers: Vec<Peer>,
    /// No dense maps (by default every pair with ground truth also gets
    /// isocorr's dense map, scored over all its vertices; the refined map
    /// of such a pair is then read from it, as with `match --dense`).
    #[arg(long)]
    no_dense: bool,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The output folders of `isocorr eval --shard K/N`, one for every K (any order).
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// Output folder: pairs/, summary.csv and summary.md as one unsharded run writes them.
    #[arg(long)]
    out: PathBuf,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse::<Method>().map_err(|e| e.to_string())
}

fn parse_shard(s: &str) -> Result<Shard, String> {
    s.parse()
}

fn solver_name(m: Method) -> &'static str {
    match m {
        Method::EdgeDijkstra => "edge-graph Dijkstra (`dijkstra`)",
        Method::FastMarching => "fast marching (`fmm`)",
    }
}

/// summary.md's table of the refined map beside the many-to-one map it
/// started from (pairs with ground truth), with medians.
fn refined_section(outcomes: &[Outcome]) -> String {
    use std::fmt::Write as _;
    let rows: Vec<(&str, &MapMeasures, &MapMeasures)> = outcomes
        .iter()
        .filter_map(|o| {
            let r = o.result.as_ref().ok()?;
            let refined = r.measures.refined.as_ref()?;
            (refined.ground_truth.is_some() && !o.row.name.starts_with("table1-")).then_some((
                o.row.name.as_str(),
                &r.measures.many_to_one,
                refined,
            ))
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## The refined map (vertex level) beside the many-to-one map it starts from\n\n\
         D_iso and D_grd in multiples of r; Princeton: mean error / √area over the source bases. \
         Table 1's sweep rows are left out (one pair at four N).\n\n\
         | pair | D_iso many-1 | D_iso refined | D_grd many-1 | D_grd refined | Princeton many-1 | Princeton refined |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let g = |m: &MapMeasures| {
        m.ground_truth
            .as_ref()
            .map(|g| (g.D_grd_r, g.princeton_mean))
    };
    let mut cols: [Vec<f64>; 6] = Default::default();
    for (name, a, b) in &rows {
        let (ga, gb) = (
            g(a).unwrap_or((f64::NAN, f64::NAN)),
            g(b).unwrap_or((f64::NAN, f64::NAN)),
        );
        let v = [a.D_iso_r, b.D_iso_r, ga.0, gb.0, ga.1, gb.1];
        for (c, x) in cols.iter_mut().zip(v) {
            c.push(x);
        }
        let _ = writeln!(
            s,
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} |",
            v[0], v[1], v[2], v[3], v[4], v[5]
        );
    }
    let m: Vec<f64> = cols.iter().map(|c| crate::report::median(c)).collect();
    let _ = writeln!(
        s,
        "| **median over {} pairs** | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} |",
        rows.len(),
        m[0],
        m[1],
        m[2],
        m[3],
        m[4],
        m[5]
    );
    s
}

pub fn eval_command(a: EvalArgs) -> CliResult<()> {
    let manifest = Manifest::read(&a.manifest).map_err(isocorr::harness::HarnessError::from)?;
    if a.jobs == 0 {
        return Err(CliError::new(
            Failure::BadOptions,
            anyhow::anyhow!("--jobs must be at least 1"),
        ));
    }
    let opts = RunOptions {
        jobs: a.jobs,
        data_dir: a.data.clone().unwrap_or_else(default_data_dir),
        resume: a.resume,
        geodesics: a.geodesics,
        truth_geodesics: a.truth_geodesics,
        dense: !a.no_dense,
        shard: a.shard,
        peers: a.peers.clone(),
    };
    let total = manifest
        .rows
        .iter()
        .enumerate()
        .filter(|(i, _)| a.shard.is_none_or(|s| s.holds(*i)))
        .count();
    let bar = if a.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} pairs, {elapsed} elapsed, about {eta} left  {msg}",
        )
        .expect("valid template"),
    );
    let started = Instant::now();
    let summary = run_manifest(&manifest, &opts, &a.out, &|p| match p {
        Progress::PairDone { name, .. } => {
            bar.inc(1);
            bar.set_message(name.to_string());
        }
        Progress::Warning { text, .. } => bar.suspend(|| eprintln!("isocorr: warning: {text}")),
        Progress::PairStarted { .. } => {}
    })?;
    bar.finish_and_clear();
    report(&summary, &a.out, started)
}

pub fn merge_command(a: MergeArgs) -> CliResult<()> {
    let started = Instant::now();
    let summary = merge_shards(&a.shards, &a.out)?;
    report(&summary, &a.out, started)
}

/// summary.md and princeton.png beside the harness's summary.csv, the
/// lines on stdout, and the exit code of failed pairs.
fn report(summary: &Summary, out: &Path, started: Instant) -> CliResult<()> {
    let write = |name: &str, text: &str| {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes()).map_err(|e| {
            CliError::new(
                Failure::Io,
                anyhow::anyhow!("cannot write {}: {e}", p.display()),
            )
        })
    };
    let dense = &summary.dense;
    let view = outcomes_view(&summary.outcomes);
    let plot = match crate::report::princeton_plot(
        &out.join("princeton.png"),
        &view,
        crate::peer::plot_series(dense),
    ) {
        Ok(written) => written.then_some("princeton.png"),
        Err(e) => {
            eprintln!("isocorr: warning: no Princeton plot: {e}");
            None
        }
    };
    let md =
        crate::report::summary_markdown(
            &summary.manifest,
            &view,
            (summary.method_seconds(), summary.pair_seconds()),
            plot,
            &format!(
                "the method's base-to-base distances by {}, the ground-truth errors (D_grd, Princeton, flip check) by {} on the target",
                solver_name(summary.options.geodesics),
                solver_name(summary.options.truth_geodesics)
            ),
        );
    let md = md + &refined_section(&summary.outcomes) + &crate::peer::markdown_section(dense);
    write("summary.md", &md)?;
    let outcomes = &summary.outcomes;
    let failed = summary.failed();
    let dense_failed = summary.dense_failed();
    let mut files = String::from("summary.csv, summary.md");
    if summary.shard.is_some() {
        files += ", shard.json";
    }
    let mut text = format!(
        "isocorr eval{}: {} pair(s), {} failed, {:.1} s; wrote {}/{files} and pairs/\n",
        summary
            .shard
            .map(|s| format!(" (shard {s})"))
            .unwrap_or_default(),
        outcomes.len(),
        failed,
        started.elapsed().as_secs_f64(),
        out.display()
    );
    for o in outcomes {
        match &o.result {
            // the result map: refined, else the many-to-one map
            Ok(r) => {
                text += &fmt_measures(
                    &o.row.name,
                    r.measures
                        .refined
                        .as_ref()
                        .unwrap_or(&r.measures.many_to_one),
                )
            }
            Err(e) => {
                text += &format!(
                    "  {:<20} FAILED (manifest line {}): {e}\n",
                    o.row.name, o.row.line
                )
            }
        }
    }
    text += &crate::peer::stdout_lines(dense);
    print_stdout(&text)?;
    if dense_failed > 0 {
        return Err(CliError::new(
            Failure::BadInput,
            anyhow::anyhow!(
                "{dense_failed} dense map(s) of --peer could not be scored (see {}/summary.md)",
                out.display()
            ),
        ));
    }
    if failed > 0 {
        return Err(CliError::new(
            Failure::BadInput,
            anyhow::anyhow!(
                "{failed} of {} pair(s) failed (see {}/summary.md)",
                outcomes.len(),
                out.display()
            ),
        ));
    }
    Ok(())
}

/// The outcomes as the report reads them.
fn outcomes_view(outcomes: &[Outcome]) -> Vec<crate::report::PairOutcome<'_>> {
    outcomes
        .iter()
        .map(|o| crate::report::PairOutcome {
            name: &o.row.name,
            group: &o.row.group,
            bases: o.row.bases,
            table3: o.row.table3,
            single_start: o.result.as_ref().ok().map(|r| &r.single_start),
            verdict: o.result.as_ref().ok().map(|r| r.verdict),
            em: o.result.as_ref().ok().map(|r| (r.hypotheses, r.em_ms)),
            result: o
                .result
                .as_ref()
                .map(|r| (&r.measures, r.bases.0, r.bases.1, r.method_seconds))
                .map_err(|e| e.as_str()),
        })
        .collect()
}
