//! Subcommands.

use crate::{CliError, CliResult, Failure};
use clap::{Args, Parser, Subcommand, ValueEnum};
use isocorr::mesh::io::{write_atomic, write_mesh, LoadedMesh};
use isocorr::mesh::{LoadOptions, MeshWarning, TriMesh};
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::synth;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Isometric shape correspondence (Sahillioğlu & Yemez, TPAMI 2012, and beyond).
#[derive(Parser, Debug)]
#[command(name = "isocorr", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Number of worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print a mesh's counts, topology, diameter and the problems found.
    Info {
        /// Mesh file (.off, .obj, .ply).
        mesh: PathBuf,
        #[command(flatten)]
        load: LoadArgs,
    },
    /// Sample base vertices (COES) and write them as JSON.
    Sample {
        /// Mesh file (.off, .obj, .ply).
        mesh: PathBuf,
        #[command(flatten)]
        spacing: SpacingArgs,
        /// Output JSON file.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        load: LoadArgs,
    },
    /// Match SOURCE to TARGET: the paper's whole method; writes maps and measures as JSON.
    Match(Box<crate::match_cmd::MatchArgs>),
    /// Match two poses of the built-in creature (no data needed) and print the summary.
    Demo(crate::match_cmd::DemoArgs),
    /// Run every pair of a manifest; write per-pair results, summary.csv and summary.md.
    #[command(after_long_help = isocorr::harness::manifest::FORMAT)]
    Eval(crate::eval_cmd::EvalArgs),
    /// Join the outputs of `eval --shard K/N` (every K) into the output of one unsharded run.
    EvalMerge(crate::eval_cmd::MergeArgs),
    /// Draw a result: both meshes side by side, matched bases in shared colours, worst matches as lines.
    Render(crate::render_cmd::RenderArgs),
    /// Write a built-in shape with known ground truth.
    Synth {
        /// Which shape.
        shape: Shape,
        /// Pose number of the creature (0 = rest pose).
        #[arg(long, default_value_t = 0)]
        pose: u32,
        /// Output mesh (.off, .obj or .ply).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(ValueEnum, Clone, Copy, Debug)]
enum Shape {
    /// Four-legged creature (~4K vertices), pose-able with --pose.
    Creature,
    /// Flat 40×40 grid patch, 1×1.
    Plane,
    /// Open cylinder, radius 1, height 4.
    Cylinder,
    /// UV sphere of radius 1.
    Sphere,
    /// Torus (genus 1).
    Torus,
}

#[derive(Args, Debug, Clone)]
pub struct LoadArgs {
    /// Keep the largest connected component instead of refusing a mesh with
    /// several (recorded in RESULT.json; `render` loads the meshes the same way).
    #[arg(long)]
    pub(crate) largest_component: bool,
}

impl LoadArgs {
    pub fn options(&self) -> LoadOptions {
        LoadOptions {
            largest_component: self.largest_component,
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct SpacingArgs {
    /// Sampling radius r as a fraction of the geodesic diameter, in (0, 1] [default: 0.07].
    // negative numbers reach our range check instead of reading as flags
    #[arg(long, conflicts_with = "bases", allow_negative_numbers = true)]
    pub(crate) radius: Option<f64>,
    /// Target number of bases N (searches over r).
    #[arg(long)]
    pub(crate) bases: Option<usize>,
}

impl SpacingArgs {
    pub fn validated(&self) -> CliResult<Spacing> {
        isocorr::harness::options::spacing(self.radius, self.bases)
            .map_err(|e| CliError::new(Failure::BadOptions, e))
    }
}

/// The mesh a name stands for ([`isocorr::harness::named_mesh`]): a
/// built-in name, else a mesh file, with its warnings (not printed).
pub fn named_mesh(
    name: &str,
    file: &Path,
    opts: &LoadOptions,
) -> CliResult<(TriMesh, Vec<MeshWarning>)> {
    isocorr::harness::named_mesh(name, file, opts).map_err(|e| CliError::new(Failure::BadInput, e))
}

/// Read, validate and orient a mesh ([`isocorr::harness::read_oriented`]);
/// warnings are not printed (see [`warn`]), so that two meshes can load in
/// parallel and still report in order.
pub fn read(path: &Path, args: &LoadArgs) -> CliResult<LoadedMesh> {
    isocorr::harness::read_oriented(path, &args.options())
        .map_err(|e| CliError::new(Failure::BadInput, e))
}

/// Refuse an output path that cannot be written, before any work: its
/// folder must exist and take a new file, and the path must not be a
/// folder. (Checked by creating and removing a probe file beside it:
/// permission bits alone do not tell, e.g. for root or on read-only mounts.)
pub fn check_output(path: &Path) -> CliResult<()> {
    let fail = |why: String| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!(
                "cannot write {}: {why}; nothing was written",
                path.display()
            ),
        )
    };
    if path.is_dir() {
        return Err(fail("it is a folder".into()));
    }
    let name = path
        .file_name()
        .ok_or_else(|| fail("the path has no file name".into()))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if dir.exists() && !dir.is_dir() {
        return Err(fail(format!("{} is a file, not a folder", dir.display())));
    }
    if !dir.is_dir() {
        return Err(fail(format!("the folder {} does not exist", dir.display())));
    }
    let probe = dir.join(format!(
        ".{}.{}.probe",
        name.to_string_lossy(),
        std::process::id()
    ));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(fail(format!(
            "the folder {} does not take new files: {e}",
            dir.display()
        ))),
    }
}

/// [`check_output`] for each path.
pub fn check_outputs(paths: &[&Path]) -> CliResult<()> {
    paths.iter().try_for_each(|p| check_output(p))?;
    // two outputs on one path: the second would overwrite the first
    for (i, a) in paths.iter().enumerate() {
        if let Some(b) = paths[..i].iter().find(|b| same_file(a, b)) {
            return Err(CliError::new(
                Failure::BadOptions,
                anyhow::anyhow!(
                    "{} and {} are the same file: give each output its own; nothing was written",
                    b.display(),
                    a.display()
                ),
            ));
        }
    }
    Ok(())
}

/// `true` when `a` and `b` name the same file: the same path once made
/// absolute and stripped of `.` parts, or (when both exist) the same file.
fn same_file(a: &Path, b: &Path) -> bool {
    let norm = |p: &Path| {
        let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        abs.components()
            .filter(|c| !matches!(c, std::path::Component::CurDir))
            .collect::<PathBuf>()
    };
    norm(a) == norm(b)
        || matches!(
            (std::fs::canonicalize(a), std::fs::canonicalize(b)),
            (Ok(x), Ok(y)) if x == y
        )
}

/// Print a loaded mesh's warnings.
pub fn warn(path: &Path, loaded: &LoadedMesh) {
    for w in &loaded.warnings {
        eprintln!("isocorr: warning: {}: {w}", path.display());
    }
}

/// Read a mesh and print its warnings.
pub fn load(path: &Path, args: &LoadArgs) -> CliResult<LoadedMesh> {
    let loaded = read(path, args)?;
    warn(path, &loaded);
    Ok(loaded)
}

pub fn write_json(path: &Path, value: &serde_json::Value) -> CliResult<()> {
    let mut bytes =
        serde_json::to_vec_pretty(value).map_err(|e| CliError::new(Failure::Internal, e))?;
    bytes.push(b'\n');
    write_atomic(path, &bytes).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot write {}: {e}", path.display()),
        )
    })
}

/// Print to stdout; a closed pipe (`isocorr info x | head`) is not an error.
pub fn print_stdout(text: &str) -> CliResult<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(CliError::new(Failure::Io, e)),
        _ => Ok(()),
    }
}

pub fn run(cli: Cli) -> CliResult<()> {
    if let Some(n) = cli.threads {
        if n == 0 {
            return Err(CliError::new(
                Failure::BadOptions,
                anyhow::anyhow!("--threads must be at least 1"),
            ));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| CliError::new(Failure::Internal, e))?;
    }
    match cli.command {
        Command::Info { mesh, load: la } => info(&mesh, &la),
        Command::Sample {
            mesh,
            spacing,
            out,
            load: la,
        } => sample(&mesh, &spacing, &out, &la),
        Command::Match(a) => crate::match_cmd::match_command(*a),
        Command::Demo(a) => crate::match_cmd::demo_command(a),
        Command::Eval(a) => crate::eval_cmd::eval_command(a),
        Command::EvalMerge(a) => crate::eval_cmd::merge_command(a),
        Command::Render(a) => crate::render_cmd::render_command(a),
        Command::Synth { shape, pose, out } => {
            check_output(&out)?;
            let m = match shape {
                Shape::Creature => synth::creature(&synth::Pose::numbered(pose)),
                Shape::Plane => synth::plane_grid(40, 40, 1.0, 1.0),
                Shape::Cylinder => synth::cylinder(1.0, 4.0, 48, 40),
                Shape::Sphere => synth::uv_sphere(1.0, 40, 80),
                Shape::Torus => synth::torus(2.0, 0.7, 60, 30),
            };
            write_mesh(&out, &m).map_err(|e| CliError::new(Failure::Io, e))?;
            eprintln!(
                "wrote {} ({} vertices, {} faces)",
                out.display(),
                m.n_vertices(),
                m.n_faces()
            );
            Ok(())
        }
    }
}

fn info(path: &Path, la: &LoadArgs) -> CliResult<()> {
    let loaded = load(path, la)?;
    let t = &loaded.topology;
    let prepared = PreparedMesh::new(loaded.mesh, isocorr::Parallelism::Rayon);
    let (lo, hi) = prepared.mesh.bounding_box();
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(out, "{}", path.display());
    let _ = writeln!(
        out,
        "  vertices          {} ({} referenced)",
        prepared.mesh.n_vertices(),
        t.referenced_vertices
    );
    let _ = writeln!(
        out,
        "  faces             {} (triangles)",
        prepared.mesh.n_faces()
    );
    let _ = writeln!(out, "  edges             {}", t.edges);
    let _ = writeln!(
        out,
        "  boundary          {} edges in {} loop(s)",
        t.boundary_edges, t.boundary_loops
    );
    let _ = writeln!(out, "  components        {}", t.components);
    let _ = writeln!(out, "  euler char.       {}", t.euler_characteristic);
    match t.genus {
        Some(g) => {
            let _ = writeln!(out, "  genus             {g}");
        }
        None => {
            let _ = writeln!(
                out,
                "  genus             undefined (pinched vertices or inconsistent orientation)"
            );
        }
    }
    let _ = writeln!(out, "  surface area      {:.6}", prepared.area);
    let _ = writeln!(
        out,
        "  bounding box      [{:.4}, {:.4}, {:.4}] – [{:.4}, {:.4}, {:.4}]",
        lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
    );
    let _ = writeln!(
        out,
        "  mean edge length  {:.6}",
        prepared.adjacency.mean_edge_length()
    );
    let _ = writeln!(
        out,
        "  diameter          {:.6} (edge-graph geodesic, two-sweep estimate)",
        prepared.diameter_estimate
    );
    if loaded.warnings.is_empty() {
        let _ = writeln!(out, "  problems          none");
    } else {
        let _ = writeln!(out, "  problems");
        for w in &loaded.warnings {
            let _ = writeln!(out, "    - {w}");
        }
    }
    print_stdout(&out)
}

fn sample(path: &Path, spacing: &SpacingArgs, out: &Path, la: &LoadArgs) -> CliResult<()> {
    let spacing = spacing.validated()?;
    check_output(out)?;
    let loaded = load(path, la)?;
    let prepared = PreparedMesh::new(loaded.mesh, isocorr::Parallelism::Rayon);
    // The same sampling as `match`: r a fraction of the diameter refined by
    // the bases' own geodesic fields.
    let s = prepared
        .sample_and_measure(
            "the",
            spacing,
            isocorr::geodesic::Method::EdgeDijkstra,
            false,
            isocorr::Parallelism::Rayon,
            &mut |_| Ok(()),
        )
        .map_err(|e| {
            CliError::new(
                Failure::BadOptions,
                anyhow::anyhow!("{}: {e}", path.display()),
            )
        })?
        .sample;
    let neighbours: Vec<Vec<u32>> = s
        .neighbourhoods
        .iter()
        .enumerate()
        .map(|(b, w)| {
            w.iter()
                .filter(|x| x.idx() != b)
                .map(|&x| s.vertex(x).0)
                .collect()
        })
        .collect();
    let value = json!({
        "mesh": path.display().to_string(),
        "radius": s.radius,
        "diameter": s.diameter,
        "radius_absolute": s.radius * s.diameter,
        "n_bases": s.len(),
        "bases": s.bases,
        "neighbours": neighbours,
    });
    write_json(out, &value)?;
    eprintln!(
        "{}: {} bases at r = {:.4} of diameter {:.4}; wrote {}",
        path.display(),
        s.len(),
        s.radius,
        s.diameter,
        out.display()
    );
    Ok(())
}
