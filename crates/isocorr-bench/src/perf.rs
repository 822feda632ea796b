//! `isocorr-bench perf` (issue 12 items 1 and 4): every stage and the whole
//! `match` over mesh sizes and base counts, each run in a child process
//! whose peak memory is read from `wait4`, with the numpy/scipy peers timed
//! in the same run on the same input, the bound each stage is compared
//! with, the issue's targets met or missed, and `docs/performance.md`.
//!
//! Children: the release CLI (`isocorr match`, as a user runs it), this
//! binary again (`isocorr-bench perf-child …`: one stage alone, one JSON
//! line on stdout) and the peers (`peers/scipy/peer.py`,
//! `../shared/tools/reference.py`) in a venv the bench sets up itself
//! (`target/bench-py`). Nothing here asserts a time.

use isocorr::assign::min_cost_assignment;
use isocorr::em::distortion_cost;
use isocorr::geodesic::{distance_fields, BaseGeodesics};
use isocorr::geometry::Adjacency;
use isocorr::mesh::io::{read_mesh, write_atomic, write_mesh};
use isocorr::mesh::{LoadOptions, TriMesh, VertexId};
use isocorr::Parallelism;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The repository root (this crate is `crates/isocorr-bench`).
fn root() -> PathBuf {
    let r = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    r.canonicalize().unwrap_or(r)
}

fn median(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// Median wall time of `reps` calls, ms.
fn time_ms<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut t: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(f());
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    median(&mut t)
}

/// Scaling exponent b of `y ≈ a·x^b`: least squares of ln y on ln x over
/// the finite, positive points (NaN with fewer than two distinct x).
pub fn fit_exponent(points: &[(f64, f64)]) -> f64 {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    if p.len() < 2 || sxx <= 1e-12 {
        return f64::NAN;
    }
    sxy / sxx
}

// ---------------------------------------------------------------- children

/// One child process, measured from outside.
#[derive(Debug, Clone)]
struct Measured {
    /// Wall time, seconds (spawn to exit).
    wall_s: f64,
    /// Peak resident set, MiB (`wait4`'s ru_maxrss; at the kill when it
    /// timed out, from /proc).
    peak_mib: f64,
    /// Exit code (None: killed).
    code: Option<i32>,
    timed_out: bool,
    stdout: String,
    stderr: String,
}

impl Measured {
    fn ok(&self) -> bool {
        self.code == Some(0) && !self.timed_out
    }
    /// The last stdout line as JSON (a perf-child's or a peer's answer).
    fn json(&self) -> Option<Value> {
        self.stdout
            .lines()
            .rev()
            .find(|l| l.starts_with('{'))
            .and_then(|l| serde_json::from_str(l).ok())
    }
}

fn vm_hwm_mib(pid: i32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Run `cmd` with its output in files under `scratch`, killing it after
/// `timeout`, through a middleman (this binary as `perf-child measure`):
/// Linux carries a process's peak memory over `exec` into the new
/// program's `ru_maxrss` (and std spawns with vfork semantics, so the
/// spawner's own peak counts), so a child started by the bench directly
/// would report at least the bench's peak. The middleman is small; what
/// it starts starts clean.
fn run_measured(cmd: &mut Command, scratch: &Path, timeout: Duration) -> Measured {
    let (out_p, err_p) = (scratch.join("child.stdout"), scratch.join("child.stderr"));
    let mut middle = Command::new(std::env::current_exe().expect("own path"));
    middle
        .arg("perf-child")
        .arg("measure")
        .arg(timeout.as_millis().to_string())
        .arg(&out_p)
        .arg(&err_p)
        .arg("--")
        .arg(cmd.get_program())
        .args(cmd.get_args());
    let failed = |why: String| Measured {
        wall_s: f64::NAN,
        peak_mib: f64::NAN,
        code: None,
        timed_out: false,
        stdout: String::new(),
        stderr: why,
    };
    let answer = match middle.stdin(Stdio::null()).output() {
        Ok(o) => o,
        Err(e) => return failed(format!("could not start the middleman for {cmd:?}: {e}")),
    };
    let Some(v) = String::from_utf8_lossy(&answer.stdout)
        .lines()
        .last()
        .and_then(|l| serde_json::from_str::<Value>(l).ok())
    else {
        return failed(format!(
            "the middleman for {cmd:?} gave no answer: {}",
            String::from_utf8_lossy(&answer.stderr)
        ));
    };
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    Measured {
        wall_s: v["wall_s"].as_f64().unwrap_or(f64::NAN),
        peak_mib: v["peak_mib"].as_f64().unwrap_or(f64::NAN),
        code: v["code"].as_i64().map(|c| c as i32),
        timed_out: v["timed_out"].as_bool().unwrap_or(false),
        stdout: read(&out_p),
        stderr: read(&err_p),
    }
}

/// The middleman's own work: spawn `program args` with its output in the
/// two files, reap it with `wait4` (std's `Child::wait` drops the child's
/// resource usage), polled so that the timeout needs no second thread.
fn measure_direct(
    program: &str,
    args: &[String],
    out_p: &Path,
    err_p: &Path,
    timeout: Duration,
) -> Measured {
    let spawn = || -> std::io::Result<std::process::Child> {
        Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(out_p)?)
            .stderr(std::fs::File::create(err_p)?)
            .spawn()
    };
    let t = Instant::now();
    let child = match spawn() {
        Ok(c) => c,
        Err(e) => {
            return Measured {
                wall_s: f64::NAN,
                peak_mib: f64::NAN,
                code: None,
                timed_out: false,
                stdout: String::new(),
                stderr: format!("could not start {program}: {e}"),
            }
        }
    };
    let pid = child.id() as i32;
    let mut status = 0;
    // SAFETY: rusage is plain data; zeroed is a valid value.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let mut timed_out = false;
    let mut peak_at_kill = f64::NAN;
    loop {
        // SAFETY: wait4 on our own child's pid with valid out-pointers.
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut ru) };
        if r == pid || r < 0 {
            break;
        }
        if t.elapsed() > timeout && !timed_out {
            timed_out = true;
            peak_at_kill = vm_hwm_mib(pid);
            // SAFETY: signalling our own, not yet reaped, child.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let wall_s = t.elapsed().as_secs_f64();
    let maxrss = ru.ru_maxrss as f64 / 1024.0;
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    Measured {
        wall_s,
        peak_mib: if timed_out {
            peak_at_kill.max(maxrss)
        } else {
            maxrss
        },
        code: libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status)),
        timed_out,
        stdout: read(out_p),
        stderr: read(err_p),
    }
}

/// This binary again, as `perf-child KIND ARGS…`.
fn child_cmd(args: &[&str]) -> Command {
    let mut c = Command::new(std::env::current_exe().expect("own path"));
    c.arg("perf-child").args(args);
    c
}

// ------------------------------------------------------------- child mode

fn write_raw<T: Copy>(path: &Path, xs: &[T], to_le: impl Fn(T) -> Vec<u8>) {
    let mut b = Vec::with_capacity(std::mem::size_of_val(xs));
    for &x in xs {
        b.extend(to_le(x));
    }
    std::fs::write(path, b).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn f64s(path: &Path, xs: &[f64]) {
    write_raw(path, xs, |x| x.to_le_bytes().to_vec());
}

fn u32s(path: &Path, xs: &[u32]) {
    write_raw(path, xs, |x| x.to_le_bytes().to_vec());
}

/// As f64 whatever the stored precision (edge lengths may become f32).
fn widen<T: Copy + Into<f64>>(xs: &[T]) -> impl Iterator<Item = f64> + '_ {
    xs.iter().map(|&x| x.into())
}

fn load(path: &str) -> TriMesh {
    read_mesh(Path::new(path), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
        .mesh
}

/// `n` sources spread evenly over the vertex order (the same ids on two
/// meshes of one connectivity, so the identity is their true map).
fn spread(nv: usize, n: usize) -> Vec<VertexId> {
    (0..n).map(|k| VertexId((k * nv / n) as u32)).collect()
}

/// `perf-child …`: one stage alone in this process; prints one JSON line.
pub fn child(args: &[String]) {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = match a.as_slice() {
        // measure TIMEOUT_MS STDOUT STDERR -- PROGRAM ARGS…: the middleman
        // of `run_measured`
        ["measure", ms, out_p, err_p, "--", program, ..] => {
            let m = measure_direct(
                program,
                &args[6..],
                Path::new(out_p),
                Path::new(err_p),
                Duration::from_millis(ms.parse().expect("timeout ms")),
            );
            if m.code.is_none() && !m.timed_out {
                eprintln!("{}", m.stderr);
            }
            json!({"wall_s": m.wall_s, "peak_mib": m.peak_mib, "code": m.code, "timed_out": m.timed_out})
        }
        // load PATH REPS: the loader against reading the bytes alone
        ["load", path, reps] => {
            let reps: usize = reps.parse().expect("reps");
            let bytes = std::fs::metadata(path).expect("file").len();
            let read_ms = time_ms(reps, || std::fs::read(path).expect("read").len());
            let load_ms = time_ms(reps, || load(path));
            let m = load(path);
            json!({"vertices": m.n_vertices(), "faces": m.n_faces(), "bytes": bytes,
                   "read_ms": read_ms, "load_ms": load_ms})
        }
        // dijkstra PATH N DIR REPS: N full fields (scipy's work), one thread
        // and all; the pipeline's BaseGeodesics; the graph for the peer
        ["dijkstra", path, n, dir, reps] => {
            let (n, reps): (usize, usize) = (n.parse().expect("N"), reps.parse().expect("reps"));
            let dir = Path::new(dir);
            let m = load(path);
            let adj = Adjacency::from_mesh(&m);
            let nv = adj.n_vertices();
            let src = spread(nv, n);
            let one_ms = time_ms(reps, || {
                distance_fields(&adj, &src, Parallelism::Sequential)
            });
            let all_ms = time_ms(reps, || distance_fields(&adj, &src, Parallelism::Rayon));
            let bases_ms = time_ms(reps, || {
                BaseGeodesics::compute(&adj, &src, 0.0, false, Parallelism::Rayon)
            });
            let fields = distance_fields(&adj, &src, Parallelism::Rayon);
            let ours: Vec<f64> = fields
                .iter()
                .flat_map(|f| src.iter().map(move |s| f[s.idx()]))
                .collect();
            let (mut nb, mut len) = (Vec::new(), Vec::new());
            for v in 0..nv {
                let (ns, ls) = adj.row(v);
                nb.extend_from_slice(ns);
                len.extend(widen(ls));
            }
            u32s(&dir.join("graph_offsets.u32"), &adj.offsets);
            u32s(&dir.join("graph_neighbours.u32"), &nb);
            f64s(&dir.join("graph_lengths.f64"), &len);
            u32s(
                &dir.join("sources.u32"),
                &src.iter().map(|s| s.0).collect::<Vec<_>>(),
            );
            f64s(&dir.join("ours_bases.f64"), &ours);
            let meta = json!({"vertices": nv, "edges": nb.len(), "sources": n});
            std::fs::write(dir.join("meta.json"), meta.to_string()).expect("meta");
            json!({"vertices": nv, "edges": nb.len(), "one_thread_ms": one_ms,
                   "all_threads_ms": all_ms, "base_geodesics_ms": bases_ms,
                   "threads": rayon::current_num_threads()})
        }
        // kernels SOURCE TARGET N DIR REPS: the E-step and the assignment on
        // N spread bases of a pair with identity truth, under the true map
        ["kernels", sp, tp, n, dir, reps] => {
            let (n, reps): (usize, usize) = (n.parse().expect("N"), reps.parse().expect("reps"));
            let dir = Path::new(dir);
            let (ms, mt) = (load(sp), load(tp));
            let (adj_s, adj_t) = (Adjacency::from_mesh(&ms), Adjacency::from_mesh(&mt));
            let src = spread(ms.n_vertices().min(mt.n_vertices()), n);
            let gs = BaseGeodesics::compute(&adj_s, &src, 0.0, false, Parallelism::Rayon);
            let gt = BaseGeodesics::compute(&adj_t, &src, 0.0, false, Parallelism::Rayon);
            let pairs: Vec<(usize, usize)> = (0..n).map(|i| (i, i)).collect();
            let estep_ms = time_ms(reps, || {
                distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon)
            });
            let cost = distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon);
            let assign_ms = time_ms(reps, || min_cost_assignment(&cost).expect("finite"));
            let assigned = min_cost_assignment(&cost).expect("finite");
            let total: f64 = assigned.iter().map(|&(i, j)| cost.get(i, j)).sum();
            f64s(&dir.join("gs.f64"), &gs.normalised);
            f64s(&dir.join("gt.f64"), &gt.normalised);
            let flat: Vec<u32> = pairs
                .iter()
                .flat_map(|&(i, j)| [i as u32, j as u32])
                .collect();
            u32s(&dir.join("pairs.u32"), &flat);
            f64s(&dir.join("cost.f64"), &cost.data);
            let meta = json!({"source_bases": n, "target_bases": n, "pairs": n,
                              "rows": cost.rows, "cols": cost.cols});
            std::fs::write(dir.join("meta.json"), meta.to_string()).expect("meta");
            json!({"estep_ms": estep_ms, "assign_ms": assign_ms, "total_cost": total})
        }
        _ => {
            eprintln!("perf-child: unknown arguments {a:?}");
            std::process::exit(2);
        }
    };
    println!("{out}");
}

// ------------------------------------------------------------- the setup

/// 1 → 4 midpoint subdivision: each edge gets its midpoint (numbered in
/// order of first appearance over the faces, so two meshes of one
/// connectivity keep one vertex order and the identity stays their truth).
pub fn subdivide(m: &TriMesh) -> TriMesh {
    let mut positions = m.positions.clone();
    let mut mid = std::collections::HashMap::with_capacity(3 * m.n_faces() / 2);
    let mut faces = Vec::with_capacity(4 * m.n_faces());
    for f in &m.faces {
        let mut e = [0u32; 3];
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            e[k] = *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (m.positions[a as usize], m.positions[b as usize]);
                positions.push([
                    0.5 * (p[0] + q[0]),
                    0.5 * (p[1] + q[1]),
                    0.5 * (p[2] + q[2]),
                ]);
                (positions.len() - 1) as u32
            });
        }
        // e[k] is the midpoint of edge (f[k], f[k+1])
        faces.push([f[0], e[0], e[2]]);
        faces.push([f[1], e[1], e[0]]);
        faces.push([f[2], e[2], e[1]]);
        faces.push([e[0], e[1], e[2]]);
    }
    TriMesh { positions, faces }
}

/// The venv of the peers (`target/bench-py`, numpy and scipy pinned in
/// `peers/scipy/requirements.txt`), made when missing or stale. `None`
/// (said on stderr) when it cannot be made: the bench then runs without peers.
fn python_env(root: &Path) -> Option<PathBuf> {
    let venv = root.join("target/bench-py");
    let py = venv.join("bin/python");
    let req = root.join("peers/scipy/requirements.txt");
    let stamp = venv.join(".requirements");
    let want = std::fs::read(&req).ok()?;
    if !py.is_file() || std::fs::read(&stamp).ok().as_deref() != Some(&want[..]) {
        eprintln!(
            "perf: setting up the peers' Python in {} (pip install -r {})",
            venv.display(),
            req.display()
        );
        let ok = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .is_ok_and(|s| s.success())
            && Command::new(venv.join("bin/pip"))
                .args(["install", "--quiet", "--disable-pip-version-check", "-r"])
                .arg(&req)
                .status()
                .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("perf: could not set up numpy/scipy (python3 -m venv + pip failed); continuing WITHOUT the peers");
            return None;
        }
        let _ = std::fs::write(&stamp, &want);
    }
    Some(py)
}

/// The release CLI next to this binary, built (or found up to date) by
/// cargo first so that it is this tree's code.
fn cli_binary(root: &Path) -> Option<PathBuf> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let built = Command::new(cargo)
        .args(["build", "--release", "--quiet", "-p", "isocorr-cli"])
        .current_dir(root)
        .status()
        .is_ok_and(|s| s.success());
    if !built {
        eprintln!("perf: `cargo build --release -p isocorr-cli` failed; using the binary as it is");
    }
    let exe = std::env::current_exe().ok()?.parent()?.join("isocorr");
    exe.is_file().then_some(exe)
}

/// The scratch directory; removed (with the subdivided meshes and the
/// peers' input files) when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The machine: CPU model, logical cores, MHz, AVX-512 or not.
fn machine() -> (String, usize, f64, bool) {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |k: &str| {
        info.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split(':').nth(1))
            .map(|s| s.trim().to_string())
    };
    let cores = info.lines().filter(|l| l.starts_with("processor")).count();
    let mhz = field("cpu MHz")
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::NAN);
    let avx512 = field("flags").is_some_and(|f| f.split(' ').any(|x| x == "avx512f"));
    (
        field("model name").unwrap_or_else(|| "unknown".into()),
        cores,
        mhz,
        avx512,
    )
}

/// Read bandwidth of one thread over 256 MiB (GB/s), best of 3.
fn read_bandwidth_gbs() -> f64 {
    let v: Vec<f64> = (0..(32 << 20)).map(|i| i as f64).collect();
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        // eight accumulators so the adds do not serialise
        let mut acc = [0.0f64; 8];
        for c in v.chunks_exact(8) {
            for k in 0..8 {
                acc[k] += c[k];
            }
        }
        std::hint::black_box(acc);
        best = best.min(t.elapsed().as_secs_f64());
    }
    (v.len() * 8) as f64 / best / 1e9
}

/// A child's JSON answer, or `None` after writing its table row as
/// failed (`| label | failed: last stderr line |`).
fn json_or_failed_row(m: &Measured, doc: &mut String, label: &str) -> Option<Value> {
    let v = m.json();
    if v.is_none() {
        out(
            doc,
            format!(
                "| {label} | failed: {} |",
                m.stderr.lines().last().unwrap_or("")
            ),
        );
    }
    v
}

fn out(s: &mut String, line: impl AsRef<str>) {
    println!("{}", line.as_ref());
    s.push_str(line.as_ref());
    s.push('\n');
}

fn f(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

// ------------------------------------------------------------- pipeline runs

/// One `isocorr match` case.
struct MatchCase {
    label: String,
    source: PathBuf,
    target: PathBuf,
    bases: Option<usize>,
    reps: usize,
    timeout_s: u64,
}

/// What a case measured: the median run by wall time.
#[derive(Default)]
struct MatchRun {
    wall_s: f64,
    peak_mib: f64,
    estimate_mib: f64,
    vertices: f64,
    bases: (usize, usize),
    stages: Vec<(String, f64)>,
    timed_out: bool,
    failed: Option<String>,
}

/// The stage columns: the method's stages as the result file names them
/// (`harness::result::METHOD_STAGES`), but for the dense map, which the
/// bench's matches do not make.
fn stages() -> Vec<&'static str> {
    isocorr::harness::result::METHOD_STAGES
        .into_iter()
        .filter(|s| *s != "dense")
        .collect()
}

fn run_match(cli: &Path, case: &MatchCase, scratch: &Path) -> MatchRun {
    let res = scratch.join("result.json");
    let mut runs = Vec::new();
    for _ in 0..case.reps.max(1) {
        let _ = std::fs::remove_file(&res);
        let mut cmd = Command::new(cli);
        cmd.arg("match")
            .arg(&case.source)
            .arg(&case.target)
            .arg("--out")
            .arg(&res)
            .arg("-q");
        if let Some(n) = case.bases {
            cmd.args(["--bases", &n.to_string()]);
        }
        let m = run_measured(&mut cmd, scratch, Duration::from_secs(case.timeout_s));
        // the last estimate (a diameter round may restate it): "N MiB for
        // S × T bases on VS + VT vertices (…)"; known even for a killed run
        let line = m
            .stderr
            .lines()
            .filter_map(|l| l.strip_prefix("isocorr: memory: about "))
            .next_back()
            .unwrap_or("");
        let w: Vec<&str> = line.split_whitespace().collect();
        let num = |k: usize| {
            w.get(k)
                .and_then(|x| x.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        let estimate = num(0);
        let line_bases = (num(3), num(5));
        let line_vertices = num(8);
        let mut r = MatchRun {
            wall_s: m.wall_s,
            peak_mib: m.peak_mib,
            estimate_mib: estimate,
            timed_out: m.timed_out,
            vertices: line_vertices,
            bases: (line_bases.0 as usize, line_bases.1 as usize),
            ..Default::default()
        };
        if m.ok() {
            let v: Value = std::fs::read_to_string(&res)
                .ok()
                .and_then(|s| serde_json::from_str(&s).ok())
                .unwrap_or(Value::Null);
            let n = |side: &str| v[side]["bases"].as_array().map_or(0, |a| a.len());
            r.bases = (n("source"), n("target"));
            r.vertices = v["source"]["vertices"].as_f64().unwrap_or(f64::NAN);
            r.stages = stages()
                .iter()
                .map(|s| {
                    (
                        s.to_string(),
                        v["timings_ms"][s].as_f64().unwrap_or(f64::NAN),
                    )
                })
                .collect();
        } else if !m.timed_out {
            r.failed = Some(format!(
                "exit {:?}: {}",
                m.code,
                m.stderr.lines().last().unwrap_or("")
            ));
        }
        let stop = !m.ok();
        runs.push(r);
        if stop {
            break;
        }
    }
    let peak = runs.iter().map(|r| r.peak_mib).fold(f64::NAN, f64::max);
    runs.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
    let mut r = runs.swap_remove(runs.len() / 2);
    r.peak_mib = peak;
    r
}

fn stage_ms(r: &MatchRun, s: &str) -> f64 {
    r.stages
        .iter()
        .find(|(n, _)| n == s)
        .map_or(f64::NAN, |x| x.1)
}

/// Paper's stages: sampling + geodesics + spectral + EM.
fn paper_ms(r: &MatchRun) -> f64 {
    ["sampling", "geodesics", "spectral", "em"]
        .iter()
        .map(|s| stage_ms(r, s))
        .sum()
}

fn match_table(
    doc: &mut String,
    runs: &[(MatchCase, MatchRun)],
    x_name: &str,
    x_of: impl Fn(&MatchCase, &MatchRun) -> f64,
) {
    out(doc, format!("| case | V | N (S/T) | wall ms | {} | paper's stages ms | peak MiB | estimate MiB | estimate / peak |", stages().iter().map(|s| format!("{s} ms")).collect::<Vec<_>>().join(" | ")));
    out(
        doc,
        format!(
            "|---|---|---|---|{}---|---|---|---|",
            "---|".repeat(stages().len())
        ),
    );
    for (c, r) in runs {
        let wall = if r.timed_out {
            format!("> {} (killed)", c.timeout_s * 1000)
        } else if let Some(e) = &r.failed {
            format!("failed ({e})")
        } else {
            f(r.wall_s * 1e3, 0)
        };
        // a killed run's peak is a lower bound
        let ratio = format!(
            "{}{}",
            if r.timed_out { "≤ " } else { "" },
            f(r.estimate_mib / r.peak_mib, 2)
        );
        let peak = if r.timed_out {
            format!("≥ {}", f(r.peak_mib, 0))
        } else {
            f(r.peak_mib, 0)
        };
        out(
            doc,
            format!(
                "| {} | {} | {}/{} | {wall} | {} | {} | {peak} | {} | {} |",
                c.label,
                f(r.vertices, 0),
                r.bases.0,
                r.bases.1,
                stages()
                    .iter()
                    .map(|s| f(stage_ms(r, s), 0))
                    .collect::<Vec<_>>()
                    .join(" | "),
                f(paper_ms(r), 0),
                f(r.estimate_mib, 0),
                ratio,
            ),
        );
    }
    let ok: Vec<&(MatchCase, MatchRun)> =
        runs.iter().filter(|(_, r)| !r.stages.is_empty()).collect();
    let exp = |y: &dyn Fn(&MatchRun) -> f64| {
        f(
            fit_exponent(
                &ok.iter()
                    .map(|(c, r)| (x_of(c, r), y(r)))
                    .collect::<Vec<_>>(),
            ),
            2,
        )
    };
    out(
        doc,
        format!(
            "| exponent in {x_name} (finished runs) | | | {} | {} | {} | {} | | |",
            exp(&|r| r.wall_s),
            stages()
                .iter()
                .map(|s| exp(&|r| stage_ms(r, s)))
                .collect::<Vec<_>>()
                .join(" | "),
            exp(&paper_ms),
            exp(&|r| r.peak_mib),
        ),
    );
}

// ------------------------------------------------------------- the bench

/// Options of `perf`.
struct PerfOptions {
    /// Skip the big cases (N = 1000/3000, the subdivided pair) and repeat
    /// less: a check of the bench itself, not a measurement.
    quick: bool,
    /// Where the report goes (`docs/performance.md`, or
    /// `target/performance-quick.md` with `--quick`, which is no record;
    /// `-`: nowhere).
    out: PathBuf,
}

fn parse_options(args: &[String]) -> PerfOptions {
    let mut o = PerfOptions {
        quick: false,
        out: root().join("docs/performance.md"),
    };
    let mut explicit_out = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--quick" => o.quick = true,
            "--out" => {
                o.out = PathBuf::from(it.next().expect("--out PATH"));
                explicit_out = true;
            }
            other => {
                eprintln!("perf: unknown option {other:?} (try --quick, --out PATH)");
                std::process::exit(2);
            }
        }
    }
    if o.quick && !explicit_out {
        o.out = root().join("target/performance-quick.md");
    }
    o
}

pub fn run(args: &[String]) {
    let opts = parse_options(args);
    let started = Instant::now();
    let root = root();
    let data = crate::data_dir();
    let Some(cli) = cli_binary(&root) else {
        eprintln!("perf: no release isocorr binary next to this one; run `cargo build --release -p isocorr-cli`");
        std::process::exit(1);
    };
    let py = python_env(&root);
    let peer = root.join("peers/scipy/peer.py");
    let reference = root.join("../shared/tools/reference.py");
    let mesh = |rel: &str| data.join(rel);
    for rel in [
        "tosca/dog0.off",
        "tosca/dog3.off",
        "tosca/michael0.off",
        "tosca/michael2.off",
    ] {
        if !mesh(rel).is_file() {
            eprintln!("perf: {} not found (set ISOCORR_DATA)", mesh(rel).display());
            std::process::exit(1);
        }
    }
    let scratch =
        Scratch(std::env::temp_dir().join(format!("isocorr-perf-{}", std::process::id())));
    std::fs::create_dir_all(&scratch.0).expect("scratch dir");
    let sc = scratch.0.as_path();
    let mut doc = String::new();

    // --- header: machine, date, commit, command
    let (model, cores, mhz, avx512) = machine();
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .current_dir(&root)
            .output()
            .ok()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default()
    };
    let commit = git(&["rev-parse", "--short", "HEAD"]);
    let dirty = !git(&["status", "--porcelain", "--untracked-files=no"]).is_empty();
    let date = Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M UTC"])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    let bandwidth = read_bandwidth_gbs();
    let lanes = if avx512 { 8.0 } else { 4.0 };
    out(&mut doc, "# Performance (`isocorr-bench perf`)");
    out(&mut doc, "");
    out(&mut doc, "Generated by the bench; do not edit by hand. Times move by up to 2× between runs on this kind of shared machine: judge by the ratios to the peers, which are timed in the same run on the same input.");
    out(&mut doc, "");
    out(
        &mut doc,
        format!(
            "- command: `cargo run --release -p isocorr-bench -- perf{}`",
            if opts.quick { " --quick" } else { "" }
        ),
    );
    out(
        &mut doc,
        format!(
            "- date: {date}; commit: {commit}{}",
            if dirty {
                " (with uncommitted changes)"
            } else {
                ""
            }
        ),
    );
    out(&mut doc, format!("- machine: {model}, {cores} logical cores, {} MHz, {}; one-thread read bandwidth {} GB/s (measured here)", f(mhz, 0), if avx512 { "AVX-512" } else { "no AVX-512" }, f(bandwidth, 1)));
    out(
        &mut doc,
        format!(
            "- peers: {}",
            match &py {
                Some(p) => {
                    let v = Command::new(p)
                        .args([
                            "-c",
                            "import numpy, scipy; print(numpy.__version__, scipy.__version__)",
                        ])
                        .output()
                        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
                        .unwrap_or_default();
                    format!("numpy / scipy {v} in target/bench-py (peers/scipy/requirements.txt)")
                }
                None => "NONE (the Python environment could not be set up)".into(),
            }
        ),
    );
    out(&mut doc, "- every figure is one child process: wall from spawn to exit, peak = the child's peak resident set (wait4); stage times are the CLI's own `timings_ms`");
    out(&mut doc, "");

    // --- the meshes the bench makes
    let sub = |rel: &str, name: &str| -> Option<PathBuf> {
        let p = sc.join(name);
        write_mesh(&p, &subdivide(&load(mesh(rel).to_str()?))).ok()?;
        Some(p)
    };
    let (sub0, sub2) = if opts.quick {
        (None, None)
    } else {
        (
            sub("tosca/michael0.off", "michael0-sub.off"),
            sub("tosca/michael2.off", "michael2-sub.off"),
        )
    };
    let dog = load(mesh("tosca/dog0.off").to_str().unwrap());
    let (dog_obj, dog_ply) = (sc.join("dog0.obj"), sc.join("dog0.ply"));
    write_mesh(&dog_obj, &dog).expect("dog0.obj");
    write_mesh(&dog_ply, &dog).expect("dog0.ply");
    drop(dog);

    // --- loading
    out(&mut doc, "## Loading");
    out(&mut doc, "");
    out(&mut doc, "Bound: the file's bytes over the speed of reading them (from the page cache, `read ms`); `load / read` is how far parsing and validation are from it. One child per mesh, median of 5 loads.");
    out(&mut doc, "");
    out(
        &mut doc,
        "| mesh | V | F | file MiB | load ms | read ms | load MB/s | load / read | peak MiB |",
    );
    out(&mut doc, "|---|---|---|---|---|---|---|---|---|");
    let mut load_cases: Vec<(String, PathBuf)> = [
        "tosca/wolf0.off",
        "tosca/centaur0.off",
        "tosca/dog0.off",
        "tosca/michael0.off",
    ]
    .iter()
    .map(|r| (r.to_string(), mesh(r)))
    .collect();
    load_cases.push(("dog0 as OBJ (written by the bench)".into(), dog_obj.clone()));
    load_cases.push((
        "dog0 as binary PLY (written by the bench)".into(),
        dog_ply.clone(),
    ));
    if let Some(p) = &sub0 {
        load_cases.push(("michael0 subdivided (OFF)".into(), p.clone()));
    }
    let mut load_points = Vec::new();
    let mut dog_loads = Vec::new();
    for (name, p) in &load_cases {
        if !p.is_file() {
            eprintln!("skipped {} (not found)", p.display());
            continue;
        }
        let m = run_measured(
            &mut child_cmd(&["load", p.to_str().unwrap(), "5"]),
            sc,
            Duration::from_secs(60),
        );
        let Some(v) = json_or_failed_row(&m, &mut doc, &name.to_string()) else {
            continue;
        };
        let g = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let (bytes, load_ms, read_ms) = (g("bytes"), g("load_ms"), g("read_ms"));
        out(
            &mut doc,
            format!(
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |",
                g("vertices"),
                g("faces"),
                f(bytes / (1 << 20) as f64, 1),
                f(load_ms, 1),
                f(read_ms, 2),
                f(bytes / 1e6 / (load_ms / 1e3), 0),
                f(load_ms / read_ms, 0),
                f(m.peak_mib, 0)
            ),
        );
        if name.starts_with("tosca/") || name.starts_with("michael0 sub") {
            load_points.push((g("vertices"), load_ms));
        }
        if name.contains("dog0") {
            dog_loads.push((name.clone(), load_ms));
        }
    }
    out(
        &mut doc,
        format!(
            "| exponent in V (OFF files) | | | | {} | | | | |",
            f(fit_exponent(&load_points), 2)
        ),
    );
    out(&mut doc, "");

    // --- geodesics against scipy's Dijkstra
    let n_src = 100;
    out(
        &mut doc,
        "## Geodesics: Dijkstra from 100 sources, against scipy",
    );
    out(&mut doc, "");
    out(&mut doc, "The same edge graph (ours, written out as CSR) and the same 100 sources (spread over the vertex order) for scipy's C `dijkstra(indices=…)`; both compute full fields. Bound: a binary-heap Dijkstra is O(E + V log V) per field, so `ns / (V log₂V)` per field should stay flat with size. `ours 1 thread` is the fair ratio (scipy uses one); `ours, all threads` is what the pipeline gets; `base geodesics` is the pipeline's own routine (BaseGeodesics, only the base-to-base rows kept). max |Δ| compares scipy's source-to-source distances with ours.");
    out(&mut doc, "");
    out(&mut doc, "| mesh | V | directed edges | ours 1 thread ms/field | scipy ms/field | scipy / ours (1 thread) | ours, all threads, 100 fields ms | base geodesics (100 bases) ms | ours ns / (V log₂V) | scipy ns / (V log₂V) | max abs Δ | peak MiB ours / scipy |");
    out(
        &mut doc,
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    );
    let mut geo_rows: Vec<(String, PathBuf)> = [
        "tosca/wolf0.off",
        "tosca/centaur0.off",
        "tosca/dog0.off",
        "tosca/michael0.off",
    ]
    .iter()
    .map(|r| (r.to_string(), mesh(r)))
    .collect();
    if let Some(p) = &sub0 {
        geo_rows.push(("michael0 subdivided".into(), p.clone()));
    }
    let (mut ours_pts, mut scipy_pts) = (Vec::new(), Vec::new());
    let mut dog_geo_ratio = f64::NAN;
    for (name, p) in &geo_rows {
        let d = sc.join("dijkstra");
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        let reps = if opts.quick { "1" } else { "3" };
        let m = run_measured(
            &mut child_cmd(&[
                "dijkstra",
                p.to_str().unwrap(),
                &n_src.to_string(),
                d.to_str().unwrap(),
                reps,
            ]),
            sc,
            Duration::from_secs(120),
        );
        let Some(v) = json_or_failed_row(&m, &mut doc, &name.to_string()) else {
            continue;
        };
        let g = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let nv = g("vertices");
        let vlogv = nv * nv.log2();
        let ours = g("one_thread_ms") / n_src as f64;
        let (mut scipy, mut diff, mut speak) = (f64::NAN, f64::NAN, f64::NAN);
        if let Some(py) = &py {
            let pr = if nv > 100_000.0 || opts.quick {
                "1"
            } else {
                "3"
            };
            let pm = run_measured(
                Command::new(py)
                    .arg(&peer)
                    .args(["dijkstra", d.to_str().unwrap(), pr]),
                sc,
                Duration::from_secs(300),
            );
            match pm.json() {
                Some(pv) => {
                    let mut s: Vec<f64> = pv["seconds"]
                        .as_array()
                        .map(|a| a.iter().filter_map(Value::as_f64).collect())
                        .unwrap_or_default();
                    scipy = median(&mut s) * 1e3 / n_src as f64;
                    diff = pv["max_abs_diff"].as_f64().unwrap_or(f64::NAN);
                    speak = pm.peak_mib;
                }
                None => eprintln!("perf: scipy dijkstra failed: {}", pm.stderr),
            }
        }
        out(
            &mut doc,
            format!(
                "| {name} | {nv} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} / {} |",
                g("edges"),
                f(ours, 3),
                f(scipy, 3),
                f(scipy / ours, 2),
                f(g("all_threads_ms"), 1),
                f(g("base_geodesics_ms"), 1),
                f(ours * 1e6 / vlogv, 2),
                f(scipy * 1e6 / vlogv, 2),
                if diff.is_finite() {
                    format!("{diff:.1e}")
                } else {
                    "—".into()
                },
                f(m.peak_mib, 0),
                f(speak, 0)
            ),
        );
        ours_pts.push((nv, ours));
        scipy_pts.push((nv, scipy));
        if name == "tosca/dog0.off" {
            dog_geo_ratio = scipy / ours;
        }
    }
    out(
        &mut doc,
        format!(
            "| exponent in V (per field) | | | {} | {} | | | | | | | |",
            f(fit_exponent(&ours_pts), 2),
            f(fit_exponent(&scipy_pts), 2)
        ),
    );
    out(&mut doc, "");

    // --- E-step and assignment against numpy / scipy
    out(
        &mut doc,
        "## E-step and assignment at N bases, against scipy",
    );
    out(&mut doc, "");
    out(&mut doc, format!("TOSCA dog0 → dog3, N bases spread over the vertex order (the same ids on both: the identity is the true map), base-to-base Dijkstra matrices, the E-step under the true map (N pairs). The peers read the same matrices from files. E-step bounds: compute, N³ |a−b| accumulations at one {}-lane f64 vector op per cycle per core ({cores} cores × {} MHz); memory, reading both gathered N × N inputs and writing the N × N output once at the measured bandwidth. Assignment: scipy's `linear_sum_assignment` (the same shortest-augmenting-path algorithm `lsap` ports) on our E-step cost, compared by total cost.", lanes, f(mhz, 0)));
    out(&mut doc, "");
    out(&mut doc, "| N | E-step ours ms (all threads) | scipy cdist ms (one thread) | scipy / ours | compute bound ms | memory bound ms | max abs Δ | assignment ours ms | scipy ms | ours / scipy | same total cost | peak MiB |");
    out(
        &mut doc,
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    );
    let ns_list: &[usize] = if opts.quick {
        &[100, 300]
    } else {
        &[100, 300, 1000]
    };
    let (mut e_pts, mut a_pts) = (Vec::new(), Vec::new());
    let (mut estep_1000, mut assign_ratio_1000) = (f64::NAN, f64::NAN);
    for &n in ns_list {
        let d = sc.join("kernels");
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        let reps = if n >= 1000 { "3" } else { "5" };
        let m = run_measured(
            &mut child_cmd(&[
                "kernels",
                mesh("tosca/dog0.off").to_str().unwrap(),
                mesh("tosca/dog3.off").to_str().unwrap(),
                &n.to_string(),
                d.to_str().unwrap(),
                reps,
            ]),
            sc,
            Duration::from_secs(300),
        );
        let Some(v) = json_or_failed_row(&m, &mut doc, &n.to_string()) else {
            continue;
        };
        let (e_ms, a_ms, total) = (
            v["estep_ms"].as_f64().unwrap_or(f64::NAN),
            v["assign_ms"].as_f64().unwrap_or(f64::NAN),
            v["total_cost"].as_f64().unwrap_or(f64::NAN),
        );
        let nf = n as f64;
        let compute = nf.powi(3) / (lanes * cores as f64 * mhz * 1e6) * 1e3;
        let memory = 3.0 * nf * nf * 8.0 / (bandwidth * 1e9) * 1e3;
        let (mut np_ms, mut diff, mut sp_ms, mut same) =
            (f64::NAN, f64::NAN, f64::NAN, "—".to_string());
        if let Some(py) = &py {
            let secs = |pv: &Value| {
                let mut s: Vec<f64> = pv["seconds"]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_f64).collect())
                    .unwrap_or_default();
                median(&mut s) * 1e3
            };
            let er = if n >= 1000 { "1" } else { "3" };
            let pe = run_measured(
                Command::new(py)
                    .arg(&peer)
                    .args(["estep", d.to_str().unwrap(), er]),
                sc,
                Duration::from_secs(300),
            );
            if let Some(pv) = pe.json() {
                np_ms = secs(&pv);
                diff = pv["max_abs_diff"].as_f64().unwrap_or(f64::NAN);
            } else {
                eprintln!("perf: scipy E-step (cdist) failed: {}", pe.stderr);
            }
            let pl = run_measured(
                Command::new(py)
                    .arg(&peer)
                    .args(["lsap", d.to_str().unwrap(), reps]),
                sc,
                Duration::from_secs(300),
            );
            if let Some(pv) = pl.json() {
                sp_ms = secs(&pv);
                let theirs = pv["total_cost"].as_f64().unwrap_or(f64::NAN);
                same = if (theirs - total).abs() <= 1e-9 * total.abs().max(1.0) {
                    "yes".into()
                } else {
                    format!("no ({total:.6} vs {theirs:.6})")
                };
            } else {
                eprintln!("perf: scipy lsap failed: {}", pl.stderr);
            }
        }
        out(
            &mut doc,
            format!(
                "| {n} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {same} | {} |",
                f(e_ms, 2),
                f(np_ms, 1),
                f(np_ms / e_ms, 1),
                f(compute, 2),
                f(memory, 2),
                if diff.is_finite() {
                    format!("{diff:.1e}")
                } else {
                    "—".into()
                },
                f(a_ms, 2),
                f(sp_ms, 2),
                f(a_ms / sp_ms, 2),
                f(m.peak_mib, 0)
            ),
        );
        e_pts.push((nf, e_ms));
        a_pts.push((nf, a_ms));
        if n == 1000 {
            estep_1000 = e_ms;
            assign_ratio_1000 = a_ms / sp_ms;
        }
    }
    out(
        &mut doc,
        format!(
            "| exponent in N | {} | | | 3 | 2 | | {} | | | | |",
            f(fit_exponent(&e_pts), 2),
            f(fit_exponent(&a_pts), 2)
        ),
    );
    out(&mut doc, "");

    // --- the whole match over sizes
    let case =
        |label: &str, a: PathBuf, b: PathBuf, bases: Option<usize>, reps: usize, timeout_s: u64| {
            MatchCase {
                label: label.into(),
                source: a,
                target: b,
                bases,
                reps,
                timeout_s,
            }
        };
    let q = |n: usize| if opts.quick { 1 } else { n };
    let mut sizes = vec![
        case(
            "wolf0 → wolf1",
            mesh("tosca/wolf0.off"),
            mesh("tosca/wolf1.off"),
            None,
            q(3),
            60,
        ),
        case(
            "centaur0 → centaur3",
            mesh("tosca/centaur0.off"),
            mesh("tosca/centaur3.off"),
            None,
            q(3),
            60,
        ),
        case(
            "dog0 → dog3",
            mesh("tosca/dog0.off"),
            mesh("tosca/dog3.off"),
            None,
            q(5),
            60,
        ),
        case(
            "michael0 → michael2",
            mesh("tosca/michael0.off"),
            mesh("tosca/michael2.off"),
            None,
            q(3),
            60,
        ),
    ];
    if let (Some(a), Some(b)) = (&sub0, &sub2) {
        sizes.push(case(
            "michael0 → michael2 subdivided",
            a.clone(),
            b.clone(),
            None,
            1,
            30,
        ));
    }
    let size_runs: Vec<(MatchCase, MatchRun)> = sizes
        .into_iter()
        .filter(|c| c.source.is_file() && c.target.is_file())
        .map(|c| {
            eprintln!("perf: match {}", c.label);
            let r = run_match(&cli, &c, sc);
            (c, r)
        })
        .collect();
    out(
        &mut doc,
        "## The whole `isocorr match` over mesh sizes (default options)",
    );
    out(&mut doc, "");
    out(&mut doc, format!("The release CLI as a user runs it (`isocorr match A B --out r.json -q`), median wall of the repeats ({} for dog, {} for the others, 1 for the subdivided pair), its `timings_ms` stages (the paper's stages = sampling + geodesics + spectral + EM), the peak resident memory of the process, and the estimate `match` printed before allocating (`memory: about N MiB …`: meshes, fields and matrices; not the program itself, ≈ 5 MiB). The subdivided pair is michael0/michael2 with every triangle split 1 → 4 at edge midpoints (made by the bench in a temp dir, removed after).", q(5), q(3)));
    out(&mut doc, "");
    match_table(&mut doc, &size_runs, "V", |_, r| r.vertices);
    out(&mut doc, "");

    // --- over N on michael
    let mut n_cases = vec![case(
        "--bases 300",
        mesh("tosca/michael0.off"),
        mesh("tosca/michael2.off"),
        Some(300),
        1,
        60,
    )];
    if !opts.quick {
        n_cases.push(case(
            "--bases 1000",
            mesh("tosca/michael0.off"),
            mesh("tosca/michael2.off"),
            Some(1000),
            1,
            30,
        ));
        n_cases.push(case(
            "--bases 3000",
            mesh("tosca/michael0.off"),
            mesh("tosca/michael2.off"),
            Some(3000),
            1,
            // 4× the target, so that a run that completes is seen to
            240,
        ));
    }
    let n_runs: Vec<(MatchCase, MatchRun)> = n_cases
        .into_iter()
        .map(|c| {
            eprintln!("perf: match michael {}", c.label);
            let r = run_match(&cli, &c, sc);
            (c, r)
        })
        .collect();
    out(
        &mut doc,
        "## The whole `isocorr match` over N (TOSCA michael0 → michael2, 52K vertices)",
    );
    out(&mut doc, "");
    out(&mut doc, "One run each; a run past its time limit (6× its target for 1000, 4× for 3000: 30 s and 240 s; 60 s for 300) is killed and shown as `> limit` with the peak it had reached (its estimate is still shown: it is printed before the allocation). The default-N row is in the table above.");
    out(&mut doc, "");
    match_table(&mut doc, &n_runs, "N (source bases)", |_, r| {
        r.bases.0 as f64
    });
    out(&mut doc, "");

    // --- the reference implementation end to end
    out(
        &mut doc,
        "## End to end against the reference (`../shared/tools/reference.py`, numpy/scipy)",
    );
    out(&mut doc, "");
    let dog_run = size_runs
        .iter()
        .find(|(c, _)| c.label == "dog0 → dog3")
        .map(|(_, r)| r);
    let mut ref_ratio = f64::NAN;
    match (&py, reference.is_file(), dog_run) {
        (Some(py), true, Some(ours)) => {
            let mut walls = Vec::new();
            let mut peak = f64::NAN;
            let mut fail = None;
            for _ in 0..q(2) {
                let m = run_measured(
                    Command::new(py)
                        .arg(&reference)
                        .arg(mesh("tosca/dog0.off"))
                        .arg(mesh("tosca/dog3.off"))
                        .arg(sc.join("reference.json")),
                    sc,
                    Duration::from_secs(300),
                );
                if !m.ok() {
                    fail = Some(m.stderr.lines().last().unwrap_or("").to_string());
                    break;
                }
                walls.push(m.wall_s);
                peak = peak.max(m.peak_mib);
            }
            if let Some(e) = fail {
                out(&mut doc, format!("reference.py failed: {e}"));
            } else {
                let theirs = median(&mut walls);
                ref_ratio = theirs / ours.wall_s;
                out(&mut doc, format!("TOSCA dog0 → dog3, default options on both, wall from outside (median of {} reference run(s); ours from the table above).", walls.len()));
                out(&mut doc, "");
                out(&mut doc, "| | wall ms | peak MiB |");
                out(&mut doc, "|---|---|---|");
                out(
                    &mut doc,
                    format!(
                        "| isocorr match | {} | {} |",
                        f(ours.wall_s * 1e3, 0),
                        f(ours.peak_mib, 0)
                    ),
                );
                out(
                    &mut doc,
                    format!("| reference.py | {} | {} |", f(theirs * 1e3, 0), f(peak, 0)),
                );
                out(
                    &mut doc,
                    format!("| reference / ours | {} | |", f(ref_ratio, 1)),
                );
            }
        }
        (None, _, _) => out(&mut doc, "skipped: no Python environment for the peers"),
        (_, false, _) => out(
            &mut doc,
            format!("skipped: {} is absent", reference.display()),
        ),
        (_, _, None) => out(&mut doc, "skipped: no dog0 → dog3 run of ours"),
    }
    out(&mut doc, "");

    // --- targets
    out(&mut doc, "## The issue's targets (issue 12)");
    out(&mut doc, "");
    out(&mut doc, "| work | target | measured | verdict |");
    out(&mut doc, "|---|---|---|---|");
    let verdict_at_least = |x: f64, want: f64| {
        if !x.is_finite() {
            "not measured".to_string()
        } else if x >= want {
            "met".into()
        } else {
            format!("missed by {:.1}×", want / x)
        }
    };
    let verdict_at_most = |x: f64, want: f64| {
        if !x.is_finite() {
            "not measured".to_string()
        } else if x <= want {
            "met".into()
        } else {
            format!("missed by {:.1}×", x / want)
        }
    };
    let both = |a: String, b: String| {
        if a == "met" && b == "met" {
            "met".to_string()
        } else {
            format!("{a}; {b}")
        }
    };
    fn find<'a>(runs: &'a [(MatchCase, MatchRun)], label: &str) -> Option<(u64, &'a MatchRun)> {
        runs.iter()
            .find(|(c, _)| c.label == label)
            .map(|(c, r)| (c.timeout_s, r))
    }
    out(
        &mut doc,
        format!(
            "| `match` dog0 → dog3, default options | ≥ 25× faster than reference.py | {}× | {} |",
            f(ref_ratio, 1),
            verdict_at_least(ref_ratio, 25.0)
        ),
    );
    if let Some(r) = dog_run {
        out(
            &mut doc,
            format!(
                "| the paper's stages alone, dog0 → dog3 | ≤ 100 ms | {} ms | {} |",
                f(paper_ms(r), 0),
                verdict_at_most(paper_ms(r), 100.0)
            ),
        );
    }
    let big =
        |runs: &[(MatchCase, MatchRun)], label: &str, secs: f64, mib: f64| -> (String, String) {
            match find(runs, label) {
                None => ("not run".into(), "not measured".into()),
                Some((limit, r)) if r.timed_out => (
                    format!("killed at {limit} s, peak ≥ {} MiB", f(r.peak_mib, 0)),
                    format!("missed by > {:.1}×", limit as f64 / secs),
                ),
                Some((_, r)) if r.failed.is_some() => (r.failed.clone().unwrap(), "failed".into()),
                Some((_, r)) => (
                    format!("{} s, {} MiB", f(r.wall_s, 2), f(r.peak_mib, 0)),
                    both(
                        verdict_at_most(r.wall_s, secs),
                        verdict_at_most(r.peak_mib, mib),
                    ),
                ),
            }
        };
    let (m, v) = big(&n_runs, "--bases 1000", 5.0, 1024.0);
    out(
        &mut doc,
        format!("| `match` michael, `--bases 1000` | ≤ 5 s, ≤ 1 GiB | {m} | {v} |"),
    );
    let (m, v) = big(&n_runs, "--bases 3000", 60.0, f64::INFINITY);
    let stated = find(&n_runs, "--bases 3000").is_some_and(|(_, r)| r.estimate_mib.is_finite());
    out(&mut doc, format!("| `match` michael, `--bases 3000` | completes, ≤ 60 s, memory stated before allocating | {m}; estimate {} | {v}{} |", find(&n_runs, "--bases 3000").map_or("—".into(), |(_, r)| format!("{} MiB", f(r.estimate_mib, 0))), if stated || find(&n_runs, "--bases 3000").is_none() { "" } else { "; no estimate printed" }));
    let (m, v) = big(&size_runs, "michael0 → michael2 subdivided", 3.0, 2048.0);
    out(&mut doc, format!("| `match` on the subdivided michael pair (≈ 210K vertices), default N | ≤ 3 s, ≤ 2 GiB | {m} | {v} |"));
    for (name, ms) in &dog_loads {
        out(
            &mut doc,
            format!(
                "| loading {name} (25K vertices) | ≤ 10 ms | {} ms | {} |",
                f(*ms, 1),
                verdict_at_most(*ms, 10.0)
            ),
        );
    }
    out(&mut doc, format!("| geodesics from N sources, dog0 | ≥ 2× faster than scipy's Dijkstra (one thread each) | {}× | {} |", f(dog_geo_ratio, 2), verdict_at_least(dog_geo_ratio, 2.0)));
    out(
        &mut doc,
        format!(
            "| one E-step at N = 1000 | ≤ 100 ms | {} ms | {} |",
            f(estep_1000, 1),
            verdict_at_most(estep_1000, 100.0)
        ),
    );
    out(
        &mut doc,
        format!(
            "| assignment at N = 1000 | ≤ 1.5× scipy's linear_sum_assignment | {}× | {} |",
            f(assign_ratio_1000, 2),
            verdict_at_most(assign_ratio_1000, 1.5)
        ),
    );
    out(&mut doc, "");
    out(
        &mut doc,
        format!("The bench took {:.0} s.", started.elapsed().as_secs_f64()),
    );

    if opts.out.as_os_str() != "-" {
        match write_atomic(&opts.out, doc.as_bytes()) {
            Ok(()) => eprintln!("perf: wrote {}", opts.out.display()),
            Err(e) => {
                eprintln!("perf: {}: {e}", opts.out.display());
                std::process::exit(1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = 3·x² is fitted as 2, y = x^0.5 as 0.5; one point is no fit.
    #[test]
    fn the_exponent_is_the_log_log_slope() {
        let sq: Vec<(f64, f64)> = [1.0, 2.0, 5.0, 10.0]
            .iter()
            .map(|&x| (x, 3.0 * x * x))
            .collect();
        assert!((fit_exponent(&sq) - 2.0).abs() < 1e-12);
        let rt: Vec<(f64, f64)> = [4.0, 9.0, 100.0]
            .iter()
            .map(|&x: &f64| (x, x.sqrt()))
            .collect();
        assert!((fit_exponent(&rt) - 0.5).abs() < 1e-12);
        assert!(fit_exponent(&[(2.0, 1.0)]).is_nan());
        // non-finite points (a killed run) are left out
        assert!((fit_exponent(&[(1.0, 1.0), (2.0, 4.0), (3.0, f64::NAN)]) - 2.0).abs() < 1e-12);
    }

    /// 1 → 4 subdivision: V + E vertices, 4F faces, every old edge split,
    /// and two copies of one connectivity get one vertex order.
    #[test]
    fn subdivision_splits_every_edge_once() {
        let m = isocorr::synth::creature(&isocorr::synth::Pose::rest());
        let s = subdivide(&m);
        let mut edges = std::collections::HashSet::new();
        for f in &m.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                edges.insert((a.min(b), a.max(b)));
            }
        }
        assert_eq!(s.n_vertices(), m.n_vertices() + edges.len());
        assert_eq!(s.n_faces(), 4 * m.n_faces());
        // a corner face keeps its old vertex and two midpoints of its edges
        let f0 = m.faces[0];
        let c = s.faces[0];
        assert_eq!(c[0], f0[0]);
        let mid = |a: u32, b: u32| {
            let (p, q) = (m.positions[a as usize], m.positions[b as usize]);
            [
                0.5 * (p[0] + q[0]),
                0.5 * (p[1] + q[1]),
                0.5 * (p[2] + q[2]),
            ]
        };
        assert_eq!(s.positions[c[1] as usize], mid(f0[0], f0[1]));
        assert_eq!(s.positions[c[2] as usize], mid(f0[2], f0[0]));
        // a moved copy of the same connectivity subdivides to the same faces
        let mut moved = m.clone();
        moved.positions.iter_mut().for_each(|p| p[0] += 1.0);
        assert_eq!(subdivide(&moved).faces, s.faces);
    }

    /// The child's peak is read: a child that touches 64 MiB peaks above
    /// it, `true` stays small, a sleeper is killed at the timeout.
    #[test]
    fn a_child_peak_is_measured() {
        let d = std::env::temp_dir().join(format!("isocorr-perf-test-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let (o, e) = (d.join("o"), d.join("e"));
        let run = |p: &str, args: &[&str], t| {
            let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
            measure_direct(p, &args, &o, &e, t)
        };
        let m = run(
            "python3",
            &["-c", "b = bytearray(64 << 20); print('{}')"],
            Duration::from_secs(60),
        );
        let small = run("true", &[], Duration::from_secs(60));
        let killed = run("sleep", &["30"], Duration::from_millis(200));
        let _ = std::fs::remove_dir_all(&d);
        assert!(m.ok(), "{m:?}");
        assert!(m.peak_mib > 64.0, "{m:?}");
        assert!(small.peak_mib < 32.0, "{small:?}");
        assert!(
            killed.timed_out && killed.code.is_none() && killed.wall_s < 10.0,
            "{killed:?}"
        );
    }
}
