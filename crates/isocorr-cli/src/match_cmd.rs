//! `isocorr match` and `isocorr demo`: run the pipeline, write RESULT.json
//! (and the CSV map), print a one-screen summary.

use crate::commands::{check_outputs, print_stdout, read, warn, write_json, LoadArgs, SpacingArgs};
use crate::{CliError, CliResult, Failure};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use isocorr::eval::{read_vertex_pairs, GroundTruth, Landmarks, MapMeasures};
use isocorr::geodesic::Method;
use isocorr::harness::result::off_bases;
use isocorr::harness::{
    dense_vertex_map, failure_kind, match_pair, result_map, result_vertex_map, FailureKind,
    MethodSettings, PairInput, PairRequest, PairRun, ResultFile, Timing,
};
use isocorr::mesh::io::{write_atomic, write_mesh};
use isocorr::mesh::{LoadOptions, TriMesh, VertexMap};
use isocorr::pipeline::{Match, MatchError, MatchMeasures, MatchOptions, Stage};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options shared by `match` and `demo`.
#[derive(Args, Debug, Clone)]
pub struct MethodArgs {
    #[command(flatten)]
    pub(crate) spacing: SpacingArgs,
    /// Spectral embedding dimension M, at most 20 (2^M sign patterns are tried).
    #[arg(long, default_value_t = 6)]
    pub(crate) dims: usize,
    /// Most EM iterations after the spectral start.
    #[arg(long, default_value_t = 20)]
    pub(crate) max_iters: usize,
    /// Accept mirror-image (orientation-reversing) maps: choose among the
    /// EM hypotheses by D_iso alone. By default orientation-preserving maps
    /// come first, so that left stays left.
    #[arg(long)]
    pub(crate) allow_reflection: bool,
    /// EM starts from sign patterns of the spectral alignment, best-ranked
    /// first (at most 2^dims; exchanges of close eigenvectors come on top).
    /// 1 is the paper's single start. Above 300 bases on either mesh they
    /// are screened on a coarse sampling first (see --no-screen).
    #[arg(long, default_value_t = 64)]
    pub(crate) starts: usize,
    /// Run every EM start at full size whatever the number of bases. By
    /// default, above 300 bases on either mesh, all starts run EM on a
    /// coarse subset of about 100 bases and only the 4 best run at full
    /// size (docs/scale.md): tens of times faster at 1000 bases, and it
    /// may choose another start than the full search would.
    #[arg(long)]
    pub(crate) no_screen: bool,
    /// Geodesics of the method itself: `dijkstra` (edge graph, the paper)
    /// or `fmm` (fast marching: closer to surface geodesics, slower).
    #[arg(long, default_value = "dijkstra", value_parser = parse_method)]
    pub(crate) geodesics: Method,
    /// Geodesics of the ground-truth measures (D_grd, Princeton error, flip
    /// check): `fmm` (default, as published curves use) or `dijkstra`.
    #[arg(long, default_value = "fmm", value_parser = parse_method)]
    pub(crate) truth_geodesics: Method,
    /// Skip the vertex-level refinement after EM: the result is then the
    /// paper's many-to-one map between bases.
    #[arg(long)]
    pub(crate) no_refine: bool,
    /// No progress display.
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Refuse runs whose memory estimate (meshes, distance fields, base
    /// matrices, refinement, dense map) is over this many MiB (exit code
    /// 5). The estimate is printed on stderr (`memory: about N MiB …`)
    /// before the large buffers are allocated.
    #[arg(long, default_value_t = 16384)]
    pub(crate) memory_limit_mib: usize,
}

#[derive(Args, Debug)]
pub struct MatchArgs {
    /// Source mesh (.off, .obj, .ply).
    source: PathBuf,
    /// Target mesh (.off, .obj, .ply).
    target: PathBuf,
    /// Output JSON with the maps and measures.
    #[arg(long)]
    out: PathBuf,
    /// Ground truth: `identity` (same vertex order) or a file of
    /// `source_vertex target_vertex` lines (0-based).
    #[arg(long)]
    ground_truth: Option<String>,
    /// Also write the result map (see `result_map` in the JSON) as
    /// `source_vertex,target_vertex` lines.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Also compute the dense map (every source vertex → a target vertex:
    /// Laplace–Beltrami eigenpairs and ZoomOut seeded by the EM
    /// many-to-one map) and write it here as `source_vertex,target_vertex`
    /// lines, one per source vertex in source order (also `maps.dense` in
    /// the JSON). The refined map is then read from it at the source bases
    /// (polished up to the EM map's D_iso) instead of the distortion search.
    #[arg(long)]
    dense: Option<PathBuf>,
    /// Also draw the many-to-one map as a PNG (like `isocorr render`).
    #[arg(long)]
    png: Option<PathBuf>,
    /// Also write the interactive 3D page (like `isocorr render --html`).
    #[arg(long)]
    html: Option<PathBuf>,
    /// Source landmarks (`.pid`: a 0-based vertex id first on each line), for the flip check.
    #[arg(long, requires = "symmetry", requires = "ground_truth")]
    landmarks: Option<PathBuf>,
    /// Their left/right symmetry (`.sym.info`: `i j` lines swap landmarks i and j).
    #[arg(long, requires = "landmarks")]
    symmetry: Option<PathBuf>,
    /// Refine this map (`source_vertex target_vertex` lines, as for
    /// --ground-truth; e.g. another tool's output): carried to the bases, it
    /// is one more EM start competing with the others; the result says
    /// whether it won (`confidence.init_won`).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Landmark pairs to hold fixed (`source_vertex target_vertex` lines,
    /// e.g. nose, hands, feet): carried to the nearest bases, never moved
    /// by EM; hypotheses that contradict them are discarded. Anchors
    /// overrule handedness: with them, a low-handedness (e.g. mirror-image)
    /// map is not called ambiguous, since the anchors chose it.
    #[arg(long)]
    anchors: Option<PathBuf>,
    #[command(flatten)]
    method: MethodArgs,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "isocorr-demo")]
    out: PathBuf,
    /// Source pose of the built-in creature.
    #[arg(long, default_value_t = 1)]
    source_pose: u32,
    /// Target pose of the built-in creature.
    #[arg(long, default_value_t = 4)]
    target_pose: u32,
    #[command(flatten)]
    method: MethodArgs,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse::<Method>().map_err(|e| e.to_string())
}

impl MethodArgs {
    /// The method's settings as the library takes them.
    pub(crate) fn settings(&self) -> MethodSettings {
        MethodSettings {
            radius: self.spacing.radius,
            bases: self.spacing.bases,
            dims: self.dims,
            max_iters: self.max_iters,
            allow_reflection: self.allow_reflection,
            starts: self.starts,
            geodesics: self.geodesics,
            truth_geodesics: self.truth_geodesics,
            refine: !self.no_refine,
            memory_limit_mib: self.memory_limit_mib,
            screen: !self.no_screen,
        }
    }

    pub(crate) fn options(&self, keep_target_fields: bool) -> CliResult<MatchOptions> {
        self.settings()
            .match_options(keep_target_fields)
            .map_err(|e| CliError::new(Failure::BadOptions, e))
    }
}

/// The exit code of a failed match, from the library's kind of it
/// ([`failure_kind`], which the Python bindings share).
pub(crate) fn failure_of(e: &MatchError) -> Failure {
    match failure_kind(e) {
        FailureKind::Internal => Failure::Internal,
        FailureKind::BadOptions => Failure::BadOptions,
        FailureKind::BadInput => Failure::BadInput,
        FailureKind::ResourceLimit => Failure::ResourceLimit,
    }
}

/// Run one pair ([`match_pair`]) with a spinner naming the stage, print
/// the ground truth's coverage warning, and give the exit code of a failure.
fn run_pair(request: PairRequest, quiet: bool) -> CliResult<PairRun> {
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new_spinner();
        b.set_style(
            ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}")
                .expect("valid template"),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(100));
        b
    };
    let label = request.truth_label.to_string();
    let run = match_pair(request, &mut |stage: Stage| match stage {
        // stated before the big buffers are allocated (issue 12), even when quiet
        Stage::Memory(estimate) => bar.suspend(|| eprintln!("isocorr: memory: {estimate}")),
        stage => bar.set_message(stage.name()),
    });
    bar.finish_and_clear();
    let run = run.map_err(|e| CliError::new(failure_of(&e.error), anyhow::anyhow!("{e}")))?;
    if let Some(w) = &run.coverage_warning {
        eprintln!("isocorr: warning: {label}: {w}");
    }
    Ok(run)
}

pub fn fmt_measures(name: &str, m: &MapMeasures) -> String {
    let mut s = format!(
        "  {name:<20} {:>5} pairs  D_iso {:.3} r  d_iso† {:.3} r",
        m.pairs, m.D_iso_r, m.d_iso_max_r
    );
    if let Some(g) = &m.ground_truth {
        s += &format!(
            "  D_grd {:.3} r  d_grd† {:.3} r  Princeton {:.4} (≤0.25: {:.0} %) over {} of {} pairs",
            g.D_grd_r,
            g.d_grd_max_r,
            g.princeton_mean,
            100.0 * g.princeton_le_025,
            g.evaluated_pairs,
            m.pairs
        );
    }
    if let Some(f) = &m.flip {
        s += &format!("  {}", if f.flip { "FLIPPED" } else { "not flipped" });
    }
    s + "\n"
}

fn summary(value: &serde_json::Value, m: &Match, measures: &MatchMeasures, out: &Path) -> String {
    let mut s = String::new();
    s += &format!(
        "isocorr match: {} → {}\n",
        value["source"]["path"].as_str().unwrap_or(""),
        value["target"]["path"].as_str().unwrap_or("")
    );
    s += &format!(
        "  bases                {} source, {} target at r = {:.4}\n",
        m.source_sample.len(),
        m.target_sample.len(),
        m.radius()
    );
    let c = &m.confidence;
    let (result_name, result_measures) = match &measures.refined {
        Some(r) => ("the refined many-to-one map", r),
        None => ("the many-to-one map", &measures.many_to_one),
    };
    s += &format!(
        "  RESULT               {result_name} (\"result_map\": \"{}\"): {} — {}\n",
        result_map(m),
        match c.verdict {
            isocorr::hypotheses::Verdict::Confident => "confident",
            isocorr::hypotheses::Verdict::Ambiguous => "AMBIGUOUS",
        },
        c.reason
    );
    s += &fmt_measures(
        if measures.refined.is_some() {
            "result (refined)"
        } else {
            "result (many-to-one)"
        },
        result_measures,
    );
    s += &format!(
        "  hypotheses           {} EM start(s), {} distinct map(s), {} orientation-preserving; chosen #{} (D_iso {:.3} r, handedness {}); {}\n",
        c.hypotheses,
        c.distinct_maps,
        c.orientation_preserving,
        c.chosen,
        c.D_iso_r,
        c.handedness.map_or("n/a".into(), |h| format!("{h:.2}")),
        match &c.runner_up {
            Some(ru) => format!(
                "runner-up #{} D_iso {:.3} r, handedness {}, {:.1} r away",
                ru.index,
                ru.D_iso_r,
                ru.handedness.map_or("n/a".into(), |h| format!("{h:.2}")),
                ru.distance_r
            ),
            None => "no substantially different runner-up".into(),
        }
    );
    if let Some(sc) = &c.screening {
        s += &format!(
            "  screening            {} starts ran EM on {} × {} coarse bases ({} distinct coarse map(s)); the {} best ran at full size (docs/scale.md)\n",
            sc.starts,
            sc.coarse_bases[0],
            sc.coarse_bases[1],
            sc.distinct_coarse_maps,
            sc.kept.len()
        );
    }
    // the part-swap search (docs/right-map.md), whenever it replaced the
    // choice or its vertex-level judge was asked: a choice decided by a few
    // per cent of refined D_iso is worth a user's look
    if let Some(ps) = c
        .part_swap
        .as_ref()
        .filter(|p| p.accepted || p.judged_r.is_some())
    {
        s += &format!(
            "  part swap            {}: {}\n",
            if ps.accepted {
                "REPLACED the choice (two regions' images exchanged)"
            } else {
                "judged, not taken"
            },
            ps.reason
        );
    }
    // the near-tie judge (docs/right-map.md), whenever it had contenders:
    // like the part swap, a choice made on a few per cent of refined D_iso
    if let Some(nt) = &c.near_ties {
        s += &format!(
            "  near ties            {} near-tied map(s) refined to vertices, {}: {}\n",
            nt.contenders.len(),
            if nt.replaced {
                "REPLACED the choice"
            } else {
                "choice kept"
            },
            nt.reason
        );
    }
    if let Some(won) = c.init_won {
        s += &format!(
            "  init map             hypothesis #{}: {}\n",
            c.init_hypothesis.unwrap_or(0),
            if won {
                "chosen (EM from it found the best map)"
            } else {
                "not chosen (another hypothesis ranked better)"
            }
        );
    }
    if c.anchors > 0 {
        s += &format!(
            "  anchors              {} held fixed; {} of {} hypotheses discarded for contradicting them\n",
            c.anchors, c.discarded_by_anchors, c.hypotheses
        );
    }
    let shaky = c.base_margins_r.iter().filter(|&&x| x < 0.1).count();
    s += &format!(
        "  per-base confidence  {shaky} of {} base(s) have an alternative target within 0.1 r of d_iso (base_margins_r in the result)\n",
        c.base_margins_r.len()
    );
    let tried = m.em.iterations.len() - 1;
    let kept =
        m.em.iterations
            .iter()
            .skip(1)
            .filter(|i| i.accepted)
            .count();
    s += &format!(
        "  EM (chosen start)    {tried} iteration(s) after its start, {kept} kept (EM stops when D_iso of the many-to-one map no longer falls)\n"
    );
    if let Some(d) = &m.dense {
        s += &match &measures.dense {
            Some(dm) => format!(
                "  dense map            {} source vertices  Princeton {:.4} (≤0.25: {:.0} %)  D_grd {:.3} r over {} vertices{}\n",
                d.target_of.len(),
                dm.ground_truth.princeton_mean,
                100.0 * dm.ground_truth.princeton_le_025,
                dm.ground_truth.D_grd_r,
                dm.evaluated_vertices,
                if dm.far_exact {
                    String::new()
                } else {
                    format!(
                        " ({} far vertices, their mean estimated from {} sampled)",
                        dm.far_vertices, dm.far_sampled
                    )
                }
            ),
            None => format!(
                "  dense map            {} source vertices (no ground truth to measure it)\n",
                d.target_of.len()
            ),
        };
    }
    if let Some(r) = &m.refined {
        // adopted: the points are the dense map's at the source bases,
        // but for the polish moves that keep D_iso at most the start's
        let how = if r.adopted && r.rounds == 0 {
            ", taken from the dense map".to_string()
        } else if r.adopted {
            format!(
                ", taken from the dense map with {} polish move(s) to keep D_iso at most the start's",
                r.rounds
            )
        } else {
            format!(" in {} round(s)", r.rounds)
        };
        s += &format!(
            "  refinement           {} of {} point(s) moved ({} now off the target's bases){}; D_iso {:.3} → {:.3} r\n",
            r.moved,
            r.target_vertices.len(),
            off_bases(m, r),
            how,
            r.d_iso_history.first().copied().unwrap_or(0.0) / m.radius(),
            r.d_iso_history.last().copied().unwrap_or(0.0) / m.radius(),
        );
    }
    s += "  other maps (for study):\n";
    s += &fmt_measures("initial one-to-one", &measures.initial_one_to_one);
    s += &fmt_measures("final one-to-one", &measures.one_to_one);
    s += &fmt_measures("final many-to-one", &measures.many_to_one);
    s += &fmt_measures("spectral baseline", &measures.spectral_baseline);
    let t = &value["timings_ms"];
    s += &format!(
        "  time                 {:.0} ms (load {:.0}, prepare {:.0}, sampling {:.0}, geodesics {:.0}, spectral {:.0}, EM {:.0} for all starts, refine {:.0}{}{})\n",
        t["total"].as_f64().unwrap_or(0.0),
        t["load"].as_f64().unwrap_or(0.0),
        t["prepare"].as_f64().unwrap_or(0.0),
        t["sampling"].as_f64().unwrap_or(0.0),
        t["geodesics"].as_f64().unwrap_or(0.0),
        t["spectral"].as_f64().unwrap_or(0.0),
        t["em"].as_f64().unwrap_or(0.0),
        t["refine"].as_f64().unwrap_or(0.0),
        match (&m.dense, t["dense"].as_f64(), t["dense_tie_break"].as_f64()) {
            (Some(_), Some(f), Some(tb)) if tb > 0.0 => {
                format!(", dense {f:.0} of which the tie-break's runner-up {tb:.0}")
            }
            (Some(_), Some(f), _) => format!(", dense {f:.0}"),
            _ => String::new(),
        },
        match (t["truth_fields"].as_f64(), t["measures"].as_f64()) {
            (Some(f), Some(me)) if f + me > 0.0 => format!(
                "; measuring against the ground truth by {} {:.0}",
                value["options"]["truth_geodesic"].as_str().unwrap_or("?"),
                f + me
            ),
            _ => String::new(),
        }
    );
    for w in value["warnings"].as_array().into_iter().flatten() {
        s += &format!("  WARNING              {}\n", w.as_str().unwrap_or(""));
    }
    s += &format!("  wrote                {}\n", out.display());
    s
}

fn write_csv(path: &Path, map: &VertexMap) -> CliResult<()> {
    let mut s = String::from("source_vertex,target_vertex\n");
    for (a, b) in &map.pairs {
        s += &format!("{a},{b}\n");
    }
    write_atomic(path, s.as_bytes()).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot write {}: {e}", path.display()),
        )
    })
}

pub fn match_command(a: MatchArgs) -> CliResult<()> {
    let start = Instant::now();
    let opts_probe = a.method.options(false)?; // validate options before loading
                                               // every output, before any work: a failure late in the run must not
                                               // leave some outputs written and others not
    let outputs: Vec<&Path> = std::iter::once(&a.out)
        .chain(&a.csv)
        .chain(&a.dense)
        .chain(&a.png)
        .chain(&a.html)
        .map(PathBuf::as_path)
        .collect();
    check_outputs(&outputs)?;
    let (source, target) = rayon::join(|| read(&a.source, &a.load), || read(&a.target, &a.load));
    // the source's error first, whichever thread finished first
    let (source, target) = (source?, target?);
    warn(&a.source, &source);
    warn(&a.target, &target);
    let (source_warnings, target_warnings) = (source.warnings, target.warnings);
    let (source, target) = (source.mesh, target.mesh);
    let truth = match a.ground_truth.as_deref() {
        None => None,
        Some("identity") => Some(
            GroundTruth::check_identity(&source, &target)
                .map_err(|e| CliError::new(Failure::BadInput, e))?,
        ),
        Some(file) => Some(
            GroundTruth::from_file(Path::new(file), &source, &target)
                .map_err(|e| CliError::new(Failure::BadInput, e))?,
        ),
    };
    let load_ms = start.elapsed().as_secs_f64() * 1e3;
    let pairs = |file: &Option<PathBuf>, kind| {
        file.as_deref()
            .map(|f| read_vertex_pairs(f, &source, &target, kind))
            .transpose()
            .map_err(|e| CliError::new(Failure::BadInput, e))
    };
    let (init, anchors) = (pairs(&a.init, "init map")?, pairs(&a.anchors, "anchors")?);
    let opts = MatchOptions {
        keep_target_fields: truth.is_some(),
        dense: a.dense.is_some().then(Default::default),
        hypotheses: isocorr::hypotheses::HypothesisOptions {
            init,
            init_file: a.init.clone(),
            anchors: anchors.unwrap_or_default(),
            anchors_file: a.anchors.clone(),
            ..opts_probe.hypotheses
        },
        ..opts_probe
    };
    let label = a.ground_truth.clone().unwrap_or_else(|| "none".into());
    let landmarks = match (&a.landmarks, &a.symmetry) {
        (Some(pid), Some(sym)) => Some(
            Landmarks::from_files(pid, sym, source.n_vertices())
                .map_err(|e| CliError::new(Failure::BadInput, e))?,
        ),
        _ => None,
    };
    let PairRun {
        value,
        matched: m,
        measures,
        ..
    } = run_pair(
        PairRequest {
            source: PairInput {
                path: &a.source,
                mesh: source,
                warnings: source_warnings,
            },
            target: PairInput {
                path: &a.target,
                mesh: target,
                warnings: target_warnings,
            },
            load: a.load.options(),
            truth,
            truth_label: &label,
            landmarks: landmarks.as_ref(),
            options: &opts,
            timing: Timing {
                load: load_ms,
                total: start,
            },
        },
        a.method.quiet,
    )?;
    write_json(&a.out, &value)?;
    if let Some(csv) = &a.csv {
        write_csv(csv, &result_vertex_map(&m))?;
    }
    if let (Some(file), Some(d)) = (&a.dense, &m.dense) {
        write_csv(file, &dense_vertex_map(d))?;
    }
    let rf = ResultFile::check(&value, &a.out)?;
    if let Some(png) = &a.png {
        use crate::render_cmd::{render_result, MapChoice, UpChoice, ViewChoice};
        // with ground truth, the error panel too
        let truth = value["pair_errors"][result_map(&m)]["d_grd"].is_array();
        render_result(
            &rf,
            &a.out,
            if m.refined.is_some() {
                MapChoice::Refined
            } else {
                MapChoice::ManyToOne
            },
            png,
            (1600, 800),
            ViewChoice::Auto,
            UpChoice::Auto,
            truth,
            None,
        )?;
    }
    if let Some(html) = &a.html {
        crate::render_cmd::render_html(&rf, &a.out, html, None)?;
    }
    print_stdout(&summary(&value, &m, &measures, &a.out))
}

pub fn demo_command(a: DemoArgs) -> CliResult<()> {
    let start = Instant::now();
    // the demo shows every map, the dense one included
    let opts = MatchOptions {
        dense: Some(Default::default()),
        ..a.method.options(true)?
    };
    std::fs::create_dir_all(&a.out).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot create {}: {e}", a.out.display()),
        )
    })?;
    let build =
        |pose: u32| -> TriMesh { isocorr::synth::creature(&isocorr::synth::Pose::numbered(pose)) };
    let (source, target) = (build(a.source_pose), build(a.target_pose));
    let sp = a.out.join("source.off");
    let tp = a.out.join("target.off");
    write_mesh(&sp, &source).map_err(|e| CliError::new(Failure::Io, e))?;
    write_mesh(&tp, &target).map_err(|e| CliError::new(Failure::Io, e))?;
    let load_ms = start.elapsed().as_secs_f64() * 1e3;
    let input = |path, mesh| PairInput {
        path,
        mesh,
        warnings: Vec::new(),
    };
    let PairRun {
        value,
        matched: m,
        measures,
        ..
    } = run_pair(
        PairRequest {
            source: input(&sp, source),
            target: input(&tp, target),
            load: LoadOptions::default(),
            truth: Some(GroundTruth::Identity),
            truth_label: "identity",
            landmarks: None,
            options: &opts,
            timing: Timing {
                load: load_ms,
                total: start,
            },
        },
        a.method.quiet,
    )?;
    let out = a.out.join("result.json");
    write_json(&out, &value)?;
    {
        use crate::render_cmd::{render_result, MapChoice, UpChoice, ViewChoice};
        let rf = ResultFile::check(&value, &out)?;
        render_result(
            &rf,
            &out,
            if m.refined.is_some() {
                MapChoice::Refined
            } else {
                MapChoice::ManyToOne
            },
            &a.out.join("result.png"),
            (1600, 800),
            ViewChoice::Auto,
            UpChoice::Auto,
            true,
            None,
        )?;
        crate::render_cmd::render_html(&rf, &out, &a.out.join("result.html"), None)?;
    }
    write_csv(
        &a.out.join("many_to_one.csv"),
        &m.vertex_map(&m.em.many_to_one),
    )?;
    write_csv(&a.out.join("result_map.csv"), &result_vertex_map(&m))?;
    if let Some(d) = &m.dense {
        write_csv(&a.out.join("dense.csv"), &dense_vertex_map(d))?;
    }
    print_stdout(&format!(
        "Built-in creature, pose {} → pose {} (same vertex order: ground truth = identity)\n{}",
        a.source_pose,
        a.target_pose,
        summary(&value, &m, &measures, &out)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use isocorr::sampling::SamplingError;
    use isocorr::spectral::SpectralError;
    use isocorr::spectral::MAX_DIMS;

    /// One failure of each kind (the kinds are the library's,
    /// `harness::failure`) and the exit code it gives.
    #[test]
    fn each_kind_of_failure_has_its_exit_code() {
        let cases = [
            (
                MatchError::Spectral {
                    mesh: "source",
                    source: SpectralError::NoConvergence,
                },
                1,
            ),
            (
                MatchError::Sampling {
                    mesh: "target",
                    source: SamplingError::TooManyBases {
                        requested: 10,
                        vertices: 3,
                    },
                },
                2,
            ),
            (
                MatchError::Steering {
                    file: "marks.txt".into(),
                    source: isocorr::hypotheses::SteeringError::AnchorsCollide {
                        first_line: 1,
                        line: 2,
                        side: "source",
                        base_vertex: 7,
                    },
                },
                3,
            ),
            (
                MatchError::ResourceLimit {
                    needed_mib: 2,
                    limit_mib: 1,
                    source_bases: 9,
                    target_bases: 9,
                },
                5,
            ),
        ];
        for (e, code) in cases {
            assert_eq!(failure_of(&e) as u8, code, "{e}");
        }
    }

    #[test]
    fn dims_are_limited_by_the_library_alone() {
        let args = |dims| MethodArgs {
            spacing: SpacingArgs {
                radius: None,
                bases: None,
            },
            dims,
            max_iters: 20,
            allow_reflection: false,
            starts: 64,
            no_screen: false,
            geodesics: Method::EdgeDijkstra,
            truth_geodesics: Method::FastMarching,
            no_refine: false,
            quiet: true,
            memory_limit_mib: 16384,
        };
        assert!(args(MAX_DIMS).options(false).is_ok());
        assert!(args(13).options(false).is_ok());
        assert!(args(MAX_DIMS + 1).options(false).is_err());
        assert!(args(0).options(false).is_err());
    }
}
