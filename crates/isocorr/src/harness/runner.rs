//! The manifest runner: every row (or a shard's slice of them) matched,
//! each result written atomically to `pairs/NAME.json`, rows already
//! finished kept under `resume`, failures kept going past, then the dense
//! maps of peers scored and `summary.csv` written.

use super::input::{named_mesh, BUILTIN_CREATURE};
use super::peers::{score_peers, LoadedPair, PairSpec, Peer};
use super::result::{match_pair, PairInput, PairRequest, Timing};
use super::shard::{write_record, RowOutcome, ShardRecord};
use super::summary::{Outcome, PairResult, Summary};
use super::{HarnessError, Manifest, MethodSettings, Row, Shard};
use crate::eval::{GroundTruth, Landmarks};
use crate::geodesic::Method;
use crate::mesh::io::write_atomic;
use crate::mesh::{LoadOptions, MeshWarning, TriMesh};
use crate::pipeline::{Match, MatchMeasures, PreparedMesh};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// How to run a manifest.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Pairs run at once, at least 1. Each runs on its own pool of the
    /// caller's thread count (`jobs` x that many threads in all), one
    /// pair after another.
    pub jobs: usize,
    /// The folder `$ISOCORR_DATA/` paths point into ([`default_data_dir`]).
    pub data_dir: PathBuf,
    /// Keep pairs whose `pairs/NAME.json` is whole and made from the same
    /// row and options; run the others.
    pub resume: bool,
    /// Geodesics of the method (default edge-graph Dijkstra).
    pub geodesics: Method,
    /// Geodesics of the ground-truth measures (default fast marching).
    pub truth_geodesics: Method,
    /// A dense map for every pair with ground truth (default true).
    pub dense: bool,
    /// Run only this slice of the rows (and write `shard.json`).
    pub shard: Option<Shard>,
    /// Other methods' dense maps to score beside ours.
    pub peers: Vec<Peer>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            jobs: 1,
            data_dir: default_data_dir(),
            resume: false,
            geodesics: Method::EdgeDijkstra,
            truth_geodesics: Method::FastMarching,
            dense: true,
            shard: None,
            peers: Vec::new(),
        }
    }
}

/// `$ISOCORR_DATA` when set, else `../shared/data`.
pub fn default_data_dir() -> PathBuf {
    std::env::var_os("ISOCORR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/data"))
}

/// The options that shape a run's results, as `shard.json` records them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunRecord {
    /// [`RunOptions::geodesics`].
    pub geodesics: Method,
    /// [`RunOptions::truth_geodesics`].
    pub truth_geodesics: Method,
    /// [`RunOptions::dense`].
    pub dense: bool,
    /// [`RunOptions::peers`].
    pub peers: Vec<Peer>,
}

impl RunRecord {
    /// A row's `eval_row` under these options.
    pub fn key(&self, row: &Row) -> serde_json::Value {
        row.key(self.geodesics, self.truth_geodesics, self.dense)
    }
}

impl RunOptions {
    /// The options recorded with the results.
    pub fn record(&self) -> RunRecord {
        RunRecord {
            geodesics: self.geodesics,
            truth_geodesics: self.truth_geodesics,
            dense: self.dense,
            peers: self.peers.clone(),
        }
    }
}

/// What [`run_manifest`] tells its caller as it goes (from worker threads).
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// A row started (before its resume check): at most `jobs` rows are
    /// between this and their [`Progress::PairDone`] at once.
    PairStarted {
        /// The row's name.
        name: &'a str,
    },
    /// A row finished (ran, was kept by `resume`, or failed).
    PairDone {
        /// The row's name.
        name: &'a str,
        /// Rows finished so far.
        done: usize,
        /// Rows this run has.
        total: usize,
    },
    /// Something the user should see now (also in the pair's result).
    Warning {
        /// The row's name.
        pair: &'a str,
        /// The warning, naming its file.
        text: &'a str,
    },
}

/// Where manifest paths point.
struct Resolver {
    manifest_dir: PathBuf,
    data: PathBuf,
}

impl Resolver {
    fn path(&self, p: &str) -> PathBuf {
        match p.strip_prefix("$ISOCORR_DATA/") {
            Some(rest) => self.data.join(rest),
            None => self.manifest_dir.join(p),
        }
    }
    /// The mesh a manifest cell names, its warnings, and the name to
    /// record for it.
    fn mesh(
        &self,
        p: &str,
        opts: &LoadOptions,
    ) -> Result<(TriMesh, Vec<MeshWarning>, String), String> {
        let file = self.path(p);
        let shown = if p.starts_with(BUILTIN_CREATURE) {
            p.to_string()
        } else {
            file.display().to_string()
        };
        named_mesh(p, &file, opts)
            .map(|(m, w)| (m, w, shown))
            .map_err(|e| e.to_string())
    }
}

/// Run a manifest's rows (the slice of `opts.shard`, else all) into
/// `out_dir`: `pairs/NAME.json` per finished row, `summary.csv`, and for a
/// shard `shard.json`. A row's failure is its outcome, not the run's: the
/// run fails only when it cannot start or write its outputs.
///
/// ```no_run
/// use isocorr::harness::{run_manifest, Manifest, RunOptions};
/// let manifest = Manifest::read("manifests/creature.csv".as_ref()).unwrap();
/// let summary = run_manifest(&manifest, &RunOptions::default(), "out".as_ref(), &|_| {}).unwrap();
/// print!("{}", summary.csv());
/// ```
pub fn run_manifest(
    manifest: &Manifest,
    opts: &RunOptions,
    out_dir: &Path,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Summary, HarnessError> {
    if opts.jobs == 0 {
        return Err(HarnessError::Options("--jobs must be at least 1".into()));
    }
    let rows: Vec<&Row> = manifest
        .rows
        .iter()
        .enumerate()
        .filter(|(i, _)| opts.shard.is_none_or(|s| s.holds(*i)))
        .map(|(_, r)| r)
        .collect();
    let res = Resolver {
        manifest_dir: manifest.dir(),
        data: opts.data_dir.clone(),
    };
    let record = opts.record();
    let pairs_dir = out_dir.join("pairs");
    std::fs::create_dir_all(&pairs_dir).map_err(|error| HarnessError::CreateDir {
        dir: pairs_dir.clone(),
        error,
    })?;
    // `jobs` drivers, plain threads, each with its own pool of the caller's
    // thread count (`--threads`, `threads=`), so that every pair runs on
    // that many threads whatever `jobs` is, and one pair at a time per
    // pool. Rows must not be handed to a pool from a rayon worker or share
    // one pool: a rayon thread waiting for its job runs other queued jobs
    // meanwhile, so every row got queued at once (`--jobs 1` ran up to
    // `threads` pairs together) and a worker waiting inside one pair's
    // stage ran a whole other pair there, its time booked to that stage
    // (session 8: EM 22.6 s on pjump50-pdance150, 0.04-0.45 s alone).
    let threads = rayon::current_num_threads();
    let pools = (0..opts.jobs.min(rows.len()))
        .map(|_| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| {
                    HarnessError::Options(format!(
                        "cannot start {} job(s) of {threads} thread(s): {e}",
                        opts.jobs
                    ))
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let drive = |pool: &rayon::ThreadPool| {
        let mut mine = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(row) = rows.get(i) else {
                return mine;
            };
            // A panic in one pair is that pair's failure, not the run's.
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| run_row(row, &res, &record, out_dir, opts.resume, progress))
            }))
            .unwrap_or_else(|_| Err("internal error (panic) while matching this pair".into()));
            progress(Progress::PairDone {
                name: &row.name,
                done: done.fetch_add(1, Ordering::Relaxed) + 1,
                total: rows.len(),
            });
            mine.push((
                i,
                Outcome {
                    row: (*row).clone(),
                    result,
                },
            ));
        }
    };
    let mut finished: Vec<(usize, Outcome)> = std::thread::scope(|scope| {
        let drivers: Vec<_> = pools.iter().map(|p| scope.spawn(|| drive(p))).collect();
        drivers
            .into_iter()
            // a driver catches its pairs' panics; one from `progress` is the caller's
            .flat_map(|d| d.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    finished.sort_by_key(|(i, _)| *i);
    let outcomes: Vec<Outcome> = finished.into_iter().map(|(_, o)| o).collect();
    let peers = if opts.peers.is_empty() {
        Vec::new()
    } else {
        score_peers(
            &opts.peers,
            &dense_specs(&rows, &res, out_dir),
            opts.geodesics,
            opts.truth_geodesics,
        )
    };
    if let Some(shard) = opts.shard {
        write_record(
            out_dir,
            &ShardRecord {
                isocorr_version: env!("CARGO_PKG_VERSION").into(),
                shard,
                manifest: manifest.path.clone(),
                rows: manifest.rows.clone(),
                options: record.clone(),
                outcomes: outcomes
                    .iter()
                    .map(|o| RowOutcome {
                        name: o.row.name.clone(),
                        error: o.result.as_ref().err().cloned(),
                    })
                    .collect(),
                peers: peers.clone(),
            },
        )?;
    }
    let summary = Summary::new(manifest.path.clone(), record, opts.shard, outcomes, peers);
    summary.write_csv(out_dir)?;
    Ok(summary)
}

/// Measures of the maps from the first start, the paper's single start:
/// [`crate::hypotheses::starts`] puts the best-ranked sign pattern
/// (no exchange) first, the one start that `--starts 1` runs, and EM from
/// it is deterministic, so its maps are those of a `--starts 1` run
/// (a test compares the two) without a second match. The spectral
/// baseline does not depend on the start. When the first start was
/// chosen its maps are the result's, so its measures are too; otherwise
/// they are measured here, on the meshes as the match prepared them.
fn single_start(
    m: &Match,
    measures: &MatchMeasures,
    (ps, pt): &(PreparedMesh, PreparedMesh),
    truth: Option<&GroundTruth>,
    landmarks: Option<&Landmarks>,
) -> MatchMeasures {
    if m.confidence.chosen == 0 {
        return measures.clone();
    }
    let em = &m.hypotheses[0].em;
    let f = |map| m.measure(map, ps, pt, truth, landmarks);
    MatchMeasures {
        initial_one_to_one: f(&em.initial_one_to_one),
        one_to_one: f(&em.one_to_one),
        many_to_one: f(&em.many_to_one),
        spectral_baseline: measures.spectral_baseline.clone(),
        // the single start is not refined: its row of `refined` stays empty
        refined: None,
        dense: None,
    }
}

/// The row's ground truth on the loaded meshes.
fn ground_truth(
    row: &Row,
    res: &Resolver,
    sm: &TriMesh,
    tm: &TriMesh,
) -> Result<Option<GroundTruth>, String> {
    Ok(match row.ground_truth.as_str() {
        "none" => None,
        "identity" => Some(GroundTruth::check_identity(sm, tm).map_err(|e| e.to_string())?),
        file => Some(GroundTruth::from_file(&res.path(file), sm, tm).map_err(|e| e.to_string())?),
    })
}

/// The pairs with ground truth, for scoring dense maps.
fn dense_specs<'a>(rows: &[&'a Row], res: &'a Resolver, out_dir: &Path) -> Vec<PairSpec<'a>> {
    rows.iter()
        .filter(|r| r.ground_truth != "none")
        .map(|&row| PairSpec {
            name: &row.name,
            group: &row.group,
            load: Box::new(move || {
                let opts = LoadOptions {
                    largest_component: row.largest_component,
                };
                let (sm, tm) = rayon::join(
                    || res.mesh(&row.source, &opts),
                    || res.mesh(&row.target, &opts),
                );
                let ((source, ..), (target, ..)) = (sm?, tm?);
                let truth = ground_truth(row, res, &source, &target)?
                    .ok_or_else(|| "no ground truth".to_string())?;
                Ok(LoadedPair {
                    source,
                    target,
                    truth,
                })
            }),
            result_file: out_dir.join("pairs").join(format!("{}.json", row.name)),
            radius: row.radius,
        })
        .collect()
}

fn run_row(
    row: &Row,
    res: &Resolver,
    record: &RunRecord,
    out_dir: &Path,
    resume: bool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<PairResult, String> {
    progress(Progress::PairStarted { name: &row.name });
    let file = out_dir.join("pairs").join(format!("{}.json", row.name));
    let key = record.key(row);
    if resume {
        let done = std::fs::read(&file)
            .ok()
            .and_then(|b| PairResult::read(&b, &file, &key));
        if let Some(done) = done {
            return Ok(done);
        }
    }
    let start = Instant::now();
    let load_opts = LoadOptions {
        largest_component: row.largest_component,
    };
    let (sm, tm) = rayon::join(
        || res.mesh(&row.source, &load_opts),
        || res.mesh(&row.target, &load_opts),
    );
    let ((sm, sw, sp), (tm, tw, tp)) = (sm?, tm?);
    let truth = ground_truth(row, res, &sm, &tm)?;
    let landmarks = match (&row.landmarks, &row.symmetry) {
        (Some(l), Some(y)) => Some(
            Landmarks::from_files(&res.path(l), &res.path(y), sm.n_vertices())
                .map_err(|e| e.to_string())?,
        ),
        (None, None) => None,
        _ => return Err("'landmarks' and 'symmetry' go together".into()),
    };
    let load = start.elapsed().as_secs_f64() * 1e3;
    let settings = MethodSettings {
        radius: row.radius,
        bases: row.bases,
        dims: row.dims.unwrap_or(6),
        max_iters: row.max_iters.unwrap_or(20),
        allow_reflection: row.allow_reflection,
        starts: row.starts.unwrap_or(64),
        geodesics: record.geodesics,
        truth_geodesics: record.truth_geodesics,
        ..MethodSettings::default()
    };
    let opts = crate::pipeline::MatchOptions {
        dense: (record.dense && truth.is_some()).then(Default::default),
        ..settings
            .match_options(truth.is_some())
            .map_err(|e| e.to_string())?
    };
    let (sp, tp) = (PathBuf::from(sp), PathBuf::from(tp));
    let truth_kept = truth.clone();
    let run = match_pair(
        PairRequest {
            source: PairInput {
                path: &sp,
                mesh: sm,
                warnings: sw,
            },
            target: PairInput {
                path: &tp,
                mesh: tm,
                warnings: tw,
            },
            load: load_opts,
            truth,
            truth_label: &row.ground_truth,
            landmarks: landmarks.as_ref(),
            options: &opts,
            timing: Timing { load, total: start },
        },
        &mut |_| {},
    )
    .map_err(|e| e.to_string())?;
    if let Some(w) = &run.coverage_warning {
        progress(Progress::Warning {
            pair: &row.name,
            text: &format!("{}: {w}", row.ground_truth),
        });
    }
    let (mut value, m) = (run.value, run.matched);
    let single = single_start(
        &m,
        &run.measures,
        &run.prepared,
        truth_kept.as_ref(),
        landmarks.as_ref(),
    );
    value["single_start"] = serde_json::json!({
        "hypothesis": 0,
        "start": m.hypotheses[0].start,
        "measures": single,
    });
    value["eval_row"] = key.clone();
    let mut bytes = serde_json::to_vec_pretty(&value).map_err(|e| e.to_string())?;
    bytes.push(b'\n');
    write_atomic(&file, &bytes).map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    // read back from the very bytes written, as a resume or a merge reads
    // them, so that all three give the same summary
    PairResult::read(&bytes, &file, &key)
        .ok_or_else(|| format!("internal error: {} does not read back", file.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// What a run showed of its rows' timing.
    struct Seen {
        /// The most rows between their start and done at once.
        most_at_once: usize,
        /// The rows in the order they finished.
        done: Vec<String>,
        /// The pairs' own times (`timings_ms.total`) added up, s.
        pair_seconds: f64,
        /// The run's wall time, s.
        wall: f64,
    }

    fn run(manifest: &Manifest, jobs: usize, threads: usize, out: &Path) -> Seen {
        let state = Mutex::new((0usize, 0usize, Vec::new()));
        let opts = RunOptions {
            jobs,
            dense: false,
            ..RunOptions::default()
        };
        let start = Instant::now();
        let summary = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                run_manifest(manifest, &opts, out, &|p| {
                    let mut s = state.lock().unwrap();
                    match p {
                        Progress::PairStarted { .. } => {
                            s.0 += 1;
                            s.1 = s.1.max(s.0);
                        }
                        Progress::PairDone { name, .. } => {
                            s.0 -= 1;
                            s.2.push(name.to_string());
                        }
                        Progress::Warning { .. } => {}
                    }
                })
            })
            .unwrap();
        let wall = start.elapsed().as_secs_f64();
        assert_eq!(summary.failed(), 0);
        let (_, most_at_once, done) = state.into_inner().unwrap();
        Seen {
            most_at_once,
            done,
            pair_seconds: summary.pair_seconds(),
            wall,
        }
    }

    /// `jobs` bounds the rows in flight, and a pair's times are its own.
    /// Session 8's eval (`--jobs 1`) had every row queued on the thread
    /// pool at once: a worker waiting inside one pair's stage took up
    /// another whole pair, so that stage's time held the other pair's
    /// (EM 22.6 s on pjump50-pdance150, 0.04-0.45 s alone). With one job
    /// the rows run one after another, so the pairs' own times add up to
    /// no more than the run's wall time and they finish in manifest order.
    #[test]
    fn rows_in_flight_are_bounded_by_jobs_and_pair_times_do_not_overlap() {
        let mut text = String::from("name,source,target,ground_truth\n");
        for (a, b) in [(1, 2), (1, 3), (2, 4), (3, 4)] {
            text += &format!("c{a}-{b},builtin:creature:{a},builtin:creature:{b},none\n");
        }
        let manifest = Manifest::parse(&text, Path::new("m.csv")).unwrap();
        let names: Vec<String> = manifest.rows.iter().map(|r| r.name.clone()).collect();
        let out = std::env::temp_dir().join(format!("isocorr-runner-jobs-{}", std::process::id()));
        for (jobs, threads) in [(1, 2), (1, 3), (2, 2)] {
            let seen = run(
                &manifest,
                jobs,
                threads,
                &out.join(format!("j{jobs}t{threads}")),
            );
            let case = format!("--jobs {jobs}, {threads} threads");
            assert!(
                seen.most_at_once <= jobs,
                "{case}: {} rows ran at once",
                seen.most_at_once
            );
            if jobs == 1 {
                assert_eq!(seen.done, names, "{case}: finishing order");
                assert!(
                    seen.pair_seconds <= seen.wall,
                    "{case}: the pairs' times add up to {:.3} s in a {:.3} s run",
                    seen.pair_seconds,
                    seen.wall
                );
            }
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}
