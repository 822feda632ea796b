//! `summary.md` of `isocorr eval`: per-group tables in the shape of the
//! paper's Table 2 (D_grd by stage where there is ground truth, D_iso and
//! d_iso† by stage always; Table 1 for an N sweep), the paper's Table 3 by
//! the manifest's `table3` categories, the paper's published numbers
//! beside ours, flip counts and timings. Every mean that leaves pairs out
//! says how many of how many it kept, with the all-pairs median beside it.

use isocorr::eval::MapMeasures;
pub use isocorr::harness::Table3;
use isocorr::hypotheses::Verdict;
use isocorr::pipeline::MatchMeasures;
use std::fmt::Write as _;
use std::path::Path;

/// What the report needs of one pair.
pub struct PairOutcome<'a> {
    pub name: &'a str,
    pub group: &'a str,
    /// The manifest's `bases` override (Table 1 sweeps by N).
    pub bases: Option<usize>,
    /// The manifest's `table3` category, if the pair belongs to Table 3.
    pub table3: Option<Table3>,
    /// (measures, |S|, |T|, the method's own seconds: loading to dense map,
    /// measuring against the ground truth left out) or the error.
    pub result: Result<(&'a MatchMeasures, usize, usize, f64), &'a str>,
    /// Measures of the maps from the paper's single start (EM from the
    /// best-ranked sign pattern alone), when the pair ran.
    pub single_start: Option<&'a MatchMeasures>,
    /// The result's confidence verdict, when the pair ran.
    pub verdict: Option<Verdict>,
    /// (EM starts tried, EM time for all of them in ms), when the pair ran.
    pub em: Option<(usize, f64)>,
}

/// The verdict cell of a pair: `**ambiguous**` stands out.
fn verdict_cell(v: Option<Verdict>) -> &'static str {
    match v {
        Some(Verdict::Confident) => "confident",
        Some(Verdict::Ambiguous) => "**ambiguous**",
        None => "–",
    }
}

/// One row of the paper's Table 2 (N ≈ 80, r ≈ 0.07, multiples of r), per
/// stage in [`STAGES`] order — initial one-to-one φ₀⁽⁰⁾, final one-to-one
/// φ₀*, final many-to-one φ*, and the many-to-one map of the spectral
/// method of Jain & Zhang ([10], our spectral baseline): (D_grd, d_grd†)
/// where the paper has ground truth (`None`: "n/a") and (D_iso, d_iso†).
/// Means over 10 pairs (one pair for Dog–Wolf), leaving out pairs with a
/// symmetric flip.
struct PaperRow {
    label: &'static str,
    grd: Option<[(f64, f64); 4]>,
    iso: [(f64, f64); 4],
}

/// Our stages in the order of the paper's Table 2 columns.
const STAGES: [&str; 4] = [
    "initial 1-1",
    "final 1-1",
    "final many-1",
    "spectral baseline",
];

/// The paper's Table 2 row a group stands for, by the group's name
/// (`horse_gallop`, `pjump`, `pdance`, `jump_dance`, `dog_wolf`). The
/// figures are transcribed from the OCR text of the paper, whose cells read
/// plainly ("0.73r, 7.71r"); the OCR garbles only the headings (φ₀* comes
/// out as "§*") and loses the bold marks. One cell to treat with care: the
/// spectral method's d_grd† on Horse Gallop reads 2.17 r, the same as the
/// paper's own many-to-one d_grd† beside it — a coincidence or an error in
/// the paper or its OCR; we cannot tell. The Ballerina rows have no data here.
fn paper_table2(group: &str) -> Option<PaperRow> {
    let g = group.to_ascii_lowercase();
    let jump = g.contains("pjump") || g.contains("jump");
    let dance = g.contains("pdance") || g.contains("danc");
    if jump && dance {
        Some(PaperRow {
            label: "Jumping-Dancing",
            grd: None,
            iso: [(0.51, 1.03), (0.46, 1.12), (0.37, 0.59), (0.47, 1.03)],
        })
    } else if g.contains("dog") && g.contains("wolf") {
        Some(PaperRow {
            label: "Dog-Wolf",
            grd: None,
            iso: [(0.73, 2.38), (0.69, 1.62), (0.51, 0.79), (0.65, 1.20)],
        })
    } else if g.contains("horse_gallop") || g.contains("horse gallop") || g == "hg" {
        Some(PaperRow {
            label: "Horse Gallop",
            grd: Some([(0.73, 7.71), (0.58, 2.92), (0.35, 2.17), (0.55, 2.17)]),
            iso: [(0.64, 2.75), (0.56, 1.85), (0.29, 0.87), (0.50, 1.49)],
        })
    } else if jump {
        Some(PaperRow {
            label: "Jumping Man",
            grd: Some([(0.57, 2.45), (0.52, 2.45), (0.40, 1.92), (0.52, 3.98)]),
            iso: [(0.49, 0.91), (0.28, 0.54), (0.24, 0.47), (0.38, 0.68)],
        })
    } else if dance {
        Some(PaperRow {
            label: "Dancing Man",
            grd: Some([(0.58, 7.48), (0.44, 1.88), (0.38, 1.22), (0.44, 1.41)]),
            iso: [(0.48, 2.55), (0.28, 0.82), (0.23, 0.60), (0.27, 0.77)],
        })
    } else {
        None
    }
}

/// The paper's Table 3 row of a category (many-to-one maps on the
/// Nonrigid World, i.e. TOSCA, data set; no ground truth needed): label,
/// (D_iso, d_iso†) of GMDS and of the paper's own many-to-one map, in
/// multiples of r; and the inherent distortion the paper gives for the
/// category (§9.4.2, "0.500r, 0.400r, and 0.428r", r = 0.07).
fn paper_table3(t: Table3) -> (&'static str, (f64, f64), (f64, f64), f64) {
    match t {
        Table3::AcrossHumans => ("Across humans", (0.625, 1.701), (0.407, 1.158), 0.500),
        Table3::WithinHumans => ("Within humans", (0.314, 1.139), (0.379, 0.885), 0.400),
        Table3::WithinAnimals => ("Within animals", (0.358, 1.036), (0.405, 1.231), 0.428),
    }
}

/// The paper's Table 1 (Horse Gallop, one-to-one D_grd in units of r′, the
/// radius at N = 80, and run time on a 2.53 GHz machine of 2010).
const PAPER_TABLE1: [(usize, f64, f64); 4] = [
    (40, 1.99, 1.5),
    (80, 0.58, 2.1),
    (160, 0.46, 4.0),
    (320, 0.38, 10.5),
];

/// D_grd above this many r counts as a gross error (a flip, a part swap):
/// the paper's worst unflipped final maps stay below 0.6 r on average.
const GROSS: f64 = 1.5;

fn f2(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.2}")).unwrap_or_else(|| "–".into())
}

fn d_grd(m: &MapMeasures) -> Option<f64> {
    m.ground_truth.as_ref().map(|g| g.D_grd_r)
}

fn flip(m: &MapMeasures) -> &'static str {
    match &m.flip {
        Some(f) if f.flip => "**flip**",
        Some(_) => "no",
        None => "–",
    }
}

/// The date (UTC) as YYYY-MM-DD, from the system clock.
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    // civil-from-days (H. Hinnant): days since 1970-01-01 to y-m-d
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cpu}, {} threads", rayon::current_num_threads())
}

/// Mean of the pairs' cumulative Princeton curves of one stage.
fn mean_curve<'a>(ms: impl Iterator<Item = &'a MapMeasures>) -> Option<Vec<(f64, f64)>> {
    let curves: Vec<&Vec<(f64, f64)>> = ms
        .filter_map(|m| m.ground_truth.as_ref().map(|g| &g.princeton_curve))
        .collect();
    let first = curves.first()?;
    Some(
        (0..first.len())
            .map(|k| {
                (
                    first[k].0,
                    curves.iter().map(|c| c[k].1).sum::<f64>() / curves.len() as f64,
                )
            })
            .collect(),
    )
}

/// `princeton.png`: per group, the mean cumulative Princeton curve of the
/// final many-to-one map (solid) and of the spectral baseline (dashed),
/// then the `extra` series (dense maps, [`crate::peer::plot_series`]).
/// `Ok(false)` when there is no curve at all.
pub fn princeton_plot(
    path: &Path,
    outcomes: &[PairOutcome],
    extra: Vec<isocorr_render::Series>,
) -> anyhow::Result<bool> {
    let mut groups: Vec<&str> = Vec::new();
    for o in outcomes {
        if !groups.contains(&o.group) {
            groups.push(o.group);
        }
    }
    let mut series = Vec::new();
    for g in groups {
        let ok: Vec<&MatchMeasures> = outcomes
            .iter()
            .filter(|o| o.group == g)
            .filter_map(|o| o.result.as_ref().ok().map(|r| r.0))
            .collect();
        if let Some(points) = mean_curve(ok.iter().map(|m| &m.many_to_one)) {
            series.push(isocorr_render::Series {
                label: format!("{g}: ours (many-to-one)"),
                points,
                dashed: false,
            });
        }
        if let Some(points) = mean_curve(ok.iter().map(|m| &m.spectral_baseline)) {
            series.push(isocorr_render::Series {
                label: format!("{g}: spectral baseline"),
                points,
                dashed: true,
            });
        }
    }
    series.extend(extra);
    if series.is_empty() {
        return Ok(false);
    }
    let png = isocorr_render::princeton_png(
        "Cumulative Princeton error, mean over each group's pairs",
        &series,
        900,
        600,
    )?;
    isocorr::mesh::io::write_atomic(path, &png)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(true)
}

/// The whole `summary.md`; `seconds` is the pairs' own times added up (the
/// method's, and with the measures against the ground truth; from
/// their result files, so that a merge of shards writes what one run does;
/// only the date, machine and command lines describe the writing process);
/// `plot` names the Princeton plot beside it;
/// `geodesics` says which solvers made the distances (a sentence).
pub fn summary_markdown(
    manifest: &Path,
    outcomes: &[PairOutcome],
    seconds: (f64, f64),
    plot: Option<&str>,
    geodesics: &str,
) -> String {
    let mut s = String::new();
    let failed = outcomes.iter().filter(|o| o.result.is_err()).count();
    let _ = writeln!(s, "# isocorr eval: {}\n", manifest.display());
    let _ = writeln!(
        s,
        "- date: {} (UTC), isocorr {}",
        today(),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(s, "- machine: {}", machine());
    let args: Vec<String> = std::env::args().skip(1).collect();
    let _ = writeln!(s, "- command: `isocorr {}`", args.join(" "));
    let _ = writeln!(
        s,
        "- {} pair(s), {failed} failed, {:.1} s of the method in all, {:.1} s with the measures against the ground truth (the pairs' own times added up)",
        outcomes.len(),
        seconds.0,
        seconds.1
    );
    let _ = writeln!(s, "- geodesics: {geodesics}");
    let _ = writeln!(
        s,
        "\nErrors are in multiples of the sampling radius r (geodesic distances divided by the diameter); \
         D_grd needs ground truth, the flip verdict landmarks with their symmetry. Stages: the initial \
         one-to-one map (assignment on the spectral cost), the final one-to-one and many-to-one maps of EM, \
         and the spectral baseline of Jain & Zhang (nearest neighbour in the aligned embedding), the \
         comparison of the paper's last column. *s* is the method's own time for the pair, loading to dense \
         map (measuring against the ground truth is left out; the pair file's `timings_ms` has every stage)."
    );
    if let Some(p) = plot {
        let _ = writeln!(s, "\n![Cumulative Princeton error per group]({p})");
    }
    right_map_table(&mut s, outcomes);
    let mut groups: Vec<&str> = outcomes.iter().map(|o| o.group).collect();
    groups.dedup();
    let mut seen = std::collections::BTreeSet::new();
    groups.retain(|g| seen.insert(*g));
    for group in groups {
        let rows: Vec<&PairOutcome> = outcomes.iter().filter(|o| o.group == group).collect();
        let _ = writeln!(s, "\n## {group}\n");
        if group.eq_ignore_ascii_case("table1") {
            table1(&mut s, &rows);
            continue;
        }
        let paper = paper_table2(group);
        let has_truth = rows.iter().any(|o| {
            o.result
                .as_ref()
                .is_ok_and(|(m, ..)| m.stages().iter().any(|(_, mm)| mm.ground_truth.is_some()))
        });
        if has_truth {
            grd_table(&mut s, &rows, paper.as_ref());
        }
        if paper.is_some() || !has_truth {
            iso_table(&mut s, &rows, paper.as_ref(), !has_truth);
        }
    }
    table3(&mut s, outcomes);
    s
}

/// The paper's share of TOSCA (Nonrigid World) pairs it matched free of
/// symmetric flips (§9.4.2: "about 40 %"; GMDS 27 %).
const PAPER_TOSCA_FLIP_FREE: &str = "≈ 40 %";

/// Whether a pair's final many-to-one map can be judged right or wrong:
/// it has ground truth or a landmark flip verdict.
fn checkable(m: &MatchMeasures) -> bool {
    m.many_to_one.ground_truth.is_some() || m.many_to_one.flip.is_some()
}

/// Counts of one group (or of all) for [`right_map_table`].
#[derive(Default, Clone, Copy)]
struct RightMap {
    /// Pairs that ran.
    run: usize,
    /// Of those, pairs with ground truth or landmarks.
    checked: usize,
    /// Checked pairs right from the single start.
    single_right: usize,
    /// Checked pairs right with the default options (the result).
    right: usize,
    /// [verdict][right]: checked pairs by (confident, ambiguous) × (right, wrong).
    by_verdict: [[usize; 2]; 2],
    /// Unchecked pairs by verdict (confident, ambiguous).
    unchecked: [usize; 2],
}

impl RightMap {
    fn add(&mut self, o: &PairOutcome) {
        let Ok((m, ..)) = o.result else { return };
        self.run += 1;
        let v = usize::from(o.verdict == Some(Verdict::Ambiguous));
        if !checkable(m) {
            self.unchecked[v] += 1;
            return;
        }
        self.checked += 1;
        self.single_right += usize::from(o.single_start.is_some_and(clean));
        let right = clean(m);
        self.right += usize::from(right);
        self.by_verdict[v][usize::from(!right)] += 1;
    }
}

fn share(k: usize, n: usize) -> String {
    if n == 0 {
        "–".into()
    } else {
        format!("{k}/{n} ({:.0} %)", 100.0 * k as f64 / n as f64)
    }
}

/// The table that leads the summary (issue 10): per group and overall, the
/// share of checkable pairs whose final many-to-one map is free of flips and
/// gross errors from the paper's single start and with the default options
/// (many starts), the paper's share on TOSCA beside it, and how the
/// confidence verdict lines up with right and wrong maps. The Table 1 sweep
/// (one pair at several N) is left out.
fn right_map_table(s: &mut String, outcomes: &[PairOutcome]) {
    let mut groups: Vec<&str> = Vec::new();
    for o in outcomes {
        if !groups.contains(&o.group) && !o.group.eq_ignore_ascii_case("table1") {
            groups.push(o.group);
        }
    }
    let _ = writeln!(
        s,
        "\n## The right map: pairs free of flips and gross errors, and the confidence verdict\n\n\
         A pair counts as right when its final many-to-one map has no landmark-detected flip and, where ground truth \
         exists, D_grd ≤ {GROSS} r; pairs with neither ground truth nor landmarks cannot be judged and are \
         counted apart. *Single start* is EM from the best-ranked sign pattern alone, the paper's method \
         (`--starts 1`; its maps are those of the first start of the same run); *default* is the result with \
         the default options (many starts, orientation first). The verdict is the result's `confidence.verdict`; \
         the aim is a `confident` that is never wrong.\n"
    );
    let _ = writeln!(
        s,
        "| group | pairs checked / run | right, single start | right, default | paper | confident & right | confident & wrong | ambiguous & right | ambiguous & wrong | not checkable: confident / ambiguous |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let row = |s: &mut String, label: &str, c: &RightMap, paper: &str| {
        let _ = writeln!(
            s,
            "| {label} | {} / {} | {} | {} | {paper} | {} | {} | {} | {} | {} / {} |",
            c.checked,
            c.run,
            share(c.single_right, c.checked),
            share(c.right, c.checked),
            c.by_verdict[0][0],
            if c.by_verdict[0][1] > 0 {
                format!("**{}**", c.by_verdict[0][1])
            } else {
                "0".into()
            },
            c.by_verdict[1][0],
            c.by_verdict[1][1],
            c.unchecked[0],
            c.unchecked[1],
        );
    };
    let mut total = RightMap::default();
    for g in &groups {
        let mut c = RightMap::default();
        for o in outcomes.iter().filter(|o| o.group == *g) {
            c.add(o);
            total.add(o);
        }
        let paper = if g.to_ascii_lowercase().contains("tosca") && c.checked > 0 {
            format!("*{PAPER_TOSCA_FLIP_FREE}*")
        } else {
            "–".into()
        };
        row(s, g, &c, &paper);
    }
    row(s, "**all**", &total, "–");
    s.push('\n');
    let wrong = total.checked - total.right;
    if wrong > 0 {
        let _ = writeln!(
            s,
            "- of the {wrong} wrong map(s), {} said `ambiguous`",
            total.by_verdict[1][1]
        );
    }
    let _ = writeln!(
        s,
        "- the paper's share is that of its TOSCA (Nonrigid World) pairs free of symmetric flips (GMDS: 27 %)"
    );
    // (name, starts, EM ms, the method's seconds) of every pair that ran
    let em: Vec<(&str, usize, f64, f64)> = outcomes
        .iter()
        .filter_map(|o| Some((o.name, o.em?, o.result.as_ref().ok()?.3)))
        .map(|(n, (k, ms), secs)| (n, k, ms, secs))
        .collect();
    if let Some(slowest) = em.iter().max_by(|a, b| a.2.total_cmp(&b.2)) {
        let lo = em.iter().map(|x| x.1).min().unwrap_or(0);
        let hi = em.iter().map(|x| x.1).max().unwrap_or(0);
        let ms: Vec<f64> = em.iter().map(|x| x.2).collect();
        let secs: f64 = em.iter().map(|x| x.3).sum();
        let _ = writeln!(
            s,
            "- cost of the starts: {} EM start(s) per pair; EM over all of them {:.0} ms per pair (median; most {:.0} ms, on {}), {:.0} % of the method's time over all pairs (`isocorr-bench match` times 1 start against the default)",
            if lo == hi { lo.to_string() } else { format!("{lo}–{hi}") },
            median(&ms),
            slowest.2,
            slowest.0,
            100.0 * ms.iter().sum::<f64>() / (1e3 * secs).max(f64::MIN_POSITIVE),
        );
    }
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

/// The median (the mean of the middle two for an even count); NaN for none.
pub(crate) fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// Whether a pair's final many-to-one map is fit for a mean the paper
/// would report: not a landmark-detected flip and, where ground truth
/// exists, not a gross error (D_grd > [`GROSS`] r). The paper leaves out
/// pairs with a symmetric flip; without ground truth we cannot tell them.
fn clean(m: &MatchMeasures) -> bool {
    let mm = &m.many_to_one;
    let flipped = mm.flip.as_ref().is_some_and(|f| f.flip);
    !flipped && d_grd(mm).is_none_or(|d| d <= GROSS)
}

fn pair_cell(x: (f64, f64)) -> String {
    format!("{:.2}, {:.2}", x.0, x.1)
}

fn iso(m: &MapMeasures) -> (f64, f64) {
    (m.D_iso_r, m.d_iso_max_r)
}

/// The ground-truth table of one group (D_grd by stage), the paper's row
/// beside it, and the flip, gross-error and mean-D_grd lines.
fn grd_table(s: &mut String, rows: &[&PairOutcome], paper: Option<&PaperRow>) {
    let _ = writeln!(
        s,
        "| pair | N (S/T) | D_grd initial 1-1 | D_grd final 1-1 | D_grd final many-1 | D_grd baseline | d_grd† many-1 | D_iso many-1 | D_iso baseline | Princeton mean many-1 | flip 1-1 / many-1 / baseline | single start: D_grd many-1, flip | verdict | s |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut good = Vec::new();
    let mut all = Vec::new();
    let mut partial = Vec::new();
    let mut flips = 0;
    let mut checked = 0;
    let mut gross = 0;
    for o in rows {
        match &o.result {
            Ok((m, ns, nt, secs)) => {
                let mm = &m.many_to_one;
                let _ = writeln!(
                    s,
                    "| {} | {ns}/{nt} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {} | {} / {} / {} | {} | {} | {secs:.2} |",
                    o.name,
                    f2(d_grd(&m.initial_one_to_one)),
                    f2(d_grd(&m.one_to_one)),
                    f2(d_grd(mm)),
                    f2(d_grd(&m.spectral_baseline)),
                    f2(mm.ground_truth.as_ref().map(|g| g.d_grd_max_r)),
                    mm.D_iso_r,
                    m.spectral_baseline.D_iso_r,
                    mm.ground_truth.as_ref().map(|g| format!("{:.4}", g.princeton_mean)).unwrap_or_else(|| "–".into()),
                    flip(&m.one_to_one),
                    flip(mm),
                    flip(&m.spectral_baseline),
                    o.single_start.map_or("–".into(), |ss| format!(
                        "{}, {}",
                        f2(d_grd(&ss.many_to_one)),
                        flip(&ss.many_to_one)
                    )),
                    verdict_cell(o.verdict),
                );
                if let Some(f) = &mm.flip {
                    checked += 1;
                    flips += usize::from(f.flip);
                }
                if let Some(g) = &mm.ground_truth {
                    if g.evaluated_pairs < mm.pairs {
                        partial.push(format!(
                            "{} ({} of {})",
                            o.name, g.evaluated_pairs, mm.pairs
                        ));
                    }
                }
                let flipped = mm.flip.as_ref().is_some_and(|f| f.flip);
                if let Some(d) = d_grd(mm) {
                    all.push(d);
                    if clean(m) {
                        good.push(d);
                    } else if !flipped {
                        gross += 1;
                    }
                }
            }
            Err(e) => {
                let _ = writeln!(
                    s,
                    "| {} | **failed**: {} | | | | | | | | | | | | |",
                    o.name,
                    e.replace('|', "/")
                );
            }
        }
    }
    let paper_grd = paper.and_then(|p| p.grd.map(|g| (p, g)));
    if let Some((p, g)) = paper_grd {
        let _ = writeln!(
            s,
            "| *paper: {}* | ≈80 | *{:.2}* | *{:.2}* | *{:.2}* | *{:.2}* | *{:.2}* | *{:.2}* | *{:.2}* | – | – | – | – | – |",
            p.label, g[0].0, g[1].0, g[2].0, g[3].0, g[2].1, p.iso[2].0, p.iso[3].0
        );
    }
    s.push('\n');
    if checked > 0 {
        let _ = writeln!(
            s,
            "- symmetric flips (final many-to-one, by landmarks): {flips} of {checked}"
        );
    }
    if gross > 0 {
        let _ = writeln!(
            s,
            "- gross errors (final many-to-one D_grd > {GROSS} r without a landmark-detected left/right flip{}): {gross}",
            if checked == 0 { "; no landmarks here, so flips are among them" } else { ": other symmetries or part swaps" }
        );
    }
    if !partial.is_empty() {
        let _ = writeln!(
            s,
            "- ground truth covers only part of the final many-to-one map's pairs on: {}",
            partial.join(", ")
        );
    }
    if !good.is_empty() {
        let _ = write!(
            s,
            "- mean D_grd of the final many-to-one map over the {} of {} pair(s) without a flip or gross error: {:.2} r (median over all {}: {:.2} r)",
            good.len(),
            all.len(),
            mean(&good),
            all.len(),
            median(&all)
        );
        if let Some((_, g)) = paper_grd {
            let verdict = if mean(&good) <= g[2].0 {
                "at or below"
            } else {
                "**worse than**"
            };
            let _ = write!(
                s,
                " — over those {} pair(s), {verdict} the paper's {:.2} r (its mean leaves out flipped pairs too)",
                good.len(),
                g[2].0
            );
        }
        s.push('\n');
    }
}

/// The distortion table of a group: (D_iso, d_iso†) of every stage, the
/// paper's Table 2 row beside it when there is one, and the mean of the
/// final many-to-one map. `failures` lists failed pairs here (when no
/// ground-truth table above shows them).
fn iso_table(s: &mut String, rows: &[&PairOutcome], paper: Option<&PaperRow>, failures: bool) {
    match paper {
        Some(p) => {
            let _ = writeln!(
                s,
                "\nIsometric distortion by stage, beside the paper's Table 2 row *{}* (D_iso, d_iso† in multiples of r; the paper's last column is the spectral method of Jain & Zhang, our spectral baseline):\n",
                p.label
            );
        }
        None => {
            let _ = writeln!(
                s,
                "Isometric distortion by stage (D_iso, d_iso† in multiples of r; no ground truth here):\n"
            );
        }
    }
    let _ = writeln!(
        s,
        "| pair | N (S/T) | {} | flip many-1 | verdict | s |",
        STAGES.map(|st| format!("D_iso, d_iso† {st}")).join(" | ")
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    let mut used: Vec<(f64, f64)> = Vec::new();
    let mut all: Vec<f64> = Vec::new();
    let mut truth = false;
    for o in rows {
        match &o.result {
            Ok((m, ns, nt, secs)) => {
                let cells = m.paper_stages().map(|(_, mm)| pair_cell(iso(mm)));
                let _ = writeln!(
                    s,
                    "| {} | {ns}/{nt} | {} | {} | {} | {secs:.2} |",
                    o.name,
                    cells.join(" | "),
                    flip(&m.many_to_one),
                    verdict_cell(o.verdict)
                );
                truth |= m.many_to_one.ground_truth.is_some() || m.many_to_one.flip.is_some();
                all.push(m.many_to_one.D_iso_r);
                if clean(m) {
                    used.push(iso(&m.many_to_one));
                }
            }
            Err(e) if failures => {
                let _ = writeln!(
                    s,
                    "| {} | **failed**: {} | | | | | | | |",
                    o.name,
                    e.replace('|', "/")
                );
            }
            Err(_) => {}
        }
    }
    if let Some(p) = paper {
        let _ = writeln!(
            s,
            "| *paper: {}* | ≈80 | {} | – | – | – |",
            p.label,
            p.iso.map(|x| format!("*{}*", pair_cell(x))).join(" | ")
        );
    }
    if used.is_empty() {
        return;
    }
    let d: Vec<f64> = used.iter().map(|x| x.0).collect();
    let dmax: Vec<f64> = used.iter().map(|x| x.1).collect();
    let _ = write!(
        s,
        "\n- final many-to-one over {} of {} pair(s){}: mean D_iso {:.2} r, mean d_iso† {:.2} r (median D_iso over all {}: {:.2} r)",
        used.len(),
        all.len(),
        if truth {
            " (without a flip or gross error)"
        } else {
            " (no ground truth here, so flips cannot be told and every pair counts)"
        },
        mean(&d),
        mean(&dmax),
        all.len(),
        median(&all),
    );
    if let Some(p) = paper {
        let _ = write!(
            s,
            " — the paper's {:.2} r, {:.2} r over its pairs without a symmetric flip",
            p.iso[2].0, p.iso[2].1
        );
    }
    s.push('\n');
}

/// The paper's Table 3: per category, the mean D_iso and d_iso† of the
/// final many-to-one maps beside the paper's (ours and GMDS's). Nothing
/// when no pair names a category.
fn table3(s: &mut String, outcomes: &[PairOutcome]) {
    if outcomes.iter().all(|o| o.table3.is_none()) {
        return;
    }
    let _ = writeln!(
        s,
        "\n## Table 3: many-to-one distortion by category (TOSCA, the paper's Nonrigid World)\n\n\
         D_iso and d_iso† of the final many-to-one map in multiples of r, no ground truth needed. The paper's \
         means are over the pairs that neither it nor GMDS matched with a symmetric flip (its method matched \
         about 40 % of its pairs free of flips, GMDS 27 %); ours leave out pairs with a landmark-detected flip or, where ground truth exists, a \
         gross error (D_grd > {GROSS} r); across humans there is no ground truth, so every pair counts. The last \
         column is the isometric distortion the paper gives as inherent in each category (§9.4.2; 0.035, 0.028 and \
         0.030 of the diameter, r = 0.07).\n"
    );
    let _ = writeln!(
        s,
        "| category | pairs in mean / run / listed | ours: D_iso, d_iso† | ours: median D_iso, all pairs | paper, ours: D_iso, d_iso† | paper, GMDS: D_iso, d_iso† | paper: inherent D_iso |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for cat in Table3::ALL {
        let listed: Vec<&PairOutcome> = outcomes.iter().filter(|o| o.table3 == Some(cat)).collect();
        if listed.is_empty() {
            continue;
        }
        let run: Vec<&MatchMeasures> = listed
            .iter()
            .filter_map(|o| o.result.as_ref().ok().map(|r| r.0))
            .collect();
        let used: Vec<(f64, f64)> = run
            .iter()
            .filter(|m| clean(m))
            .map(|m| iso(&m.many_to_one))
            .collect();
        let all: Vec<f64> = run.iter().map(|m| m.many_to_one.D_iso_r).collect();
        let (label, gmds, theirs, inherent) = paper_table3(cat);
        let ours = if used.is_empty() {
            "–".to_string()
        } else {
            format!(
                "{:.3}, {:.3}",
                mean(&used.iter().map(|x| x.0).collect::<Vec<_>>()),
                mean(&used.iter().map(|x| x.1).collect::<Vec<_>>())
            )
        };
        let med = if all.is_empty() {
            "–".to_string()
        } else {
            format!("{:.3}", median(&all))
        };
        let _ = writeln!(
            s,
            "| {label} (`{}`) | {} / {} / {} | {ours} | {med} | *{:.3}, {:.3}* | *{:.3}, {:.3}* | *{inherent:.3}* |",
            cat.name(),
            used.len(),
            run.len(),
            listed.len(),
            theirs.0,
            theirs.1,
            gmds.0,
            gmds.1,
        );
    }
}

/// Table 1: one-to-one D_grd against N, in units of r′ (the radius of the
/// N = 80 row), beside the paper's.
fn table1(s: &mut String, rows: &[&PairOutcome]) {
    let radius = |m: &MapMeasures| m.D_iso / m.D_iso_r;
    let r80 = rows
        .iter()
        .filter(|o| o.bases == Some(80))
        .find_map(|o| o.result.as_ref().ok().map(|(m, ..)| radius(&m.one_to_one)));
    let _ = writeln!(s, "| pair | N asked | N (S/T) | r | D_grd final 1-1 (r′) | paper D_grd 1-1 (r′) | s | paper s |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for o in rows {
        let paper = PAPER_TABLE1.iter().find(|p| Some(p.0) == o.bases);
        match &o.result {
            Ok((m, ns, nt, secs)) => {
                let g = m.one_to_one.ground_truth.as_ref().map(|g| g.D_grd);
                let _ = writeln!(
                    s,
                    "| {} | {} | {ns}/{nt} | {:.4} | {} | {} | {secs:.2} | {} |",
                    o.name,
                    o.bases.map(|b| b.to_string()).unwrap_or_else(|| "–".into()),
                    radius(&m.one_to_one),
                    f2(g.zip(r80).map(|(g, r)| g / r)),
                    f2(paper.map(|p| p.1)),
                    f2(paper.map(|p| p.2)),
                );
            }
            Err(e) => {
                let _ = writeln!(
                    s,
                    "| {} | **failed**: {} | | | | | | |",
                    o.name,
                    e.replace('|', "/")
                );
            }
        }
    }
    if r80.is_none() {
        let _ = writeln!(s, "\n(no row with bases = 80: r′ unknown)");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use isocorr::eval::{FlipVerdict, GroundTruthMeasures};

    /// Measures of one map: D_iso and d_iso† in multiples of r (r = 0.07),
    /// D_grd in multiples of r when known, a flip verdict when given.
    fn map(d_iso_r: f64, d_grd_r: Option<f64>, flipped: Option<bool>) -> MapMeasures {
        let r = 0.07;
        MapMeasures {
            pairs: 80,
            distinct_targets: 70,
            D_iso: d_iso_r * r,
            d_iso_max: 3.0 * d_iso_r * r,
            D_iso_r: d_iso_r,
            d_iso_max_r: 3.0 * d_iso_r,
            ground_truth: d_grd_r.map(|g| GroundTruthMeasures {
                evaluated_pairs: 80,
                D_grd: g * r,
                d_grd_max: 4.0 * g * r,
                D_grd_r: g,
                d_grd_max_r: 4.0 * g,
                princeton_mean: g * r / 2.0,
                princeton_le_005: 0.5,
                princeton_le_010: 0.7,
                princeton_le_025: 0.9,
                princeton_curve: vec![(0.0, 0.0), (0.25, 0.9)],
            }),
            flip: flipped.map(|f| FlipVerdict {
                landmarks_asym: 10,
                landmarks_closer_to_mirror: if f { 8 } else { 1 },
                flip: f,
                landmark_err_mean: 0.1,
            }),
        }
    }

    fn measures(d_iso_r: f64, d_grd_r: Option<f64>, flipped: Option<bool>) -> MatchMeasures {
        MatchMeasures {
            initial_one_to_one: map(d_iso_r + 0.2, d_grd_r.map(|g| g + 0.2), flipped),
            one_to_one: map(d_iso_r + 0.1, d_grd_r.map(|g| g + 0.1), flipped),
            many_to_one: map(d_iso_r, d_grd_r, flipped),
            spectral_baseline: map(d_iso_r + 0.3, d_grd_r.map(|g| g + 0.3), flipped),
            refined: None,
            dense: None,
        }
    }

    fn outcome<'a>(
        name: &'a str,
        group: &'a str,
        table3: Option<Table3>,
        m: &'a MatchMeasures,
    ) -> PairOutcome<'a> {
        PairOutcome {
            name,
            group,
            bases: None,
            table3,
            result: Ok((m, 80, 80, 1.0)),
            single_start: Some(m),
            verdict: Some(Verdict::Confident),
            em: Some((64, 100.0)),
        }
    }

    fn line_with<'a>(md: &'a str, needle: &str) -> &'a str {
        md.lines()
            .find(|l| l.contains(needle))
            .unwrap_or_else(|| panic!("no line with {needle:?} in\n{md}"))
    }

    #[test]
    fn the_verdict_against_the_paper_states_its_count_and_the_all_pairs_median() {
        // Horse Gallop as on main: 2 good pairs of 5, three gross errors
        let ms: Vec<MatchMeasures> = [0.30, 0.38, 2.16, 2.38, 2.36]
            .iter()
            .map(|&g| measures(0.3, Some(g), None))
            .collect();
        let names = ["a", "b", "c", "d", "e"];
        let outs: Vec<PairOutcome> = ms
            .iter()
            .zip(names)
            .map(|(m, n)| outcome(n, "horse_gallop", None, m))
            .collect();
        let md = summary_markdown(Path::new("m.csv"), &outs, (1.0, 1.5), None, "test");
        let line = line_with(&md, "the paper's 0.35 r");
        assert!(line.contains("2 of 5 pair(s)"), "{line}");
        assert!(line.contains("at or below"), "{line}");
        // median of 0.30 0.38 2.16 2.36 2.38
        assert!(line.contains("median over all 5: 2.16 r"), "{line}");
        assert!(
            line.contains("mean D_grd") && line.contains(": 0.34 r"),
            "{line}"
        );
    }

    #[test]
    fn hybrid_groups_get_the_papers_distortion_row_and_no_empty_ground_truth_table() {
        let ms = [measures(0.40, None, None), measures(0.50, None, None)];
        let outs = vec![
            outcome("jd1", "jump_dance", None, &ms[0]),
            outcome("dw1", "dog_wolf", None, &ms[1]),
        ];
        let md = summary_markdown(Path::new("m.csv"), &outs, (1.0, 1.5), None, "test");
        assert!(
            !md.contains("D_grd initial 1-1"),
            "no ground truth, no D_grd table:\n{md}"
        );
        assert!(
            !md.contains("Jumping Man"),
            "jump_dance is the hybrid row:\n{md}"
        );
        let row = line_with(&md, "*paper: Jumping-Dancing*");
        assert!(
            row.contains("*0.51, 1.03* | *0.46, 1.12* | *0.37, 0.59* | *0.47, 1.03*"),
            "{row}"
        );
        let row = line_with(&md, "*paper: Dog-Wolf*");
        assert!(
            row.contains("*0.73, 2.38* | *0.69, 1.62* | *0.51, 0.79* | *0.65, 1.20*"),
            "{row}"
        );
        // ours beside it, every stage: D_iso, d_iso† = (x, 3x)
        let ours = line_with(&md, "| jd1 |");
        assert!(
            ours.contains("| 0.60, 1.80 | 0.50, 1.50 | 0.40, 1.20 | 0.70, 2.10 |"),
            "{ours}"
        );
        let mean = line_with(&md, "the paper's 0.37 r, 0.59 r");
        assert!(
            mean.contains("1 of 1 pair(s)") && mean.contains("every pair counts"),
            "{mean}"
        );
    }

    #[test]
    fn a_group_without_ground_truth_or_paper_row_gets_the_distortion_table() {
        let m = measures(0.5, None, None);
        let outs = vec![outcome("dm", "tosca_across_humans", None, &m)];
        let md = summary_markdown(Path::new("m.csv"), &outs, (1.0, 1.5), None, "test");
        assert!(!md.contains("D_grd initial 1-1"), "{md}");
        assert!(!md.contains("*paper:"), "{md}");
        let ours = line_with(&md, "| dm |");
        assert!(
            ours.contains("| 0.70, 2.10 | 0.60, 1.80 | 0.50, 1.50 | 0.80, 2.40 |"),
            "{ours}"
        );
        let mean = line_with(&md, "final many-to-one over 1 of 1 pair(s)");
        assert!(mean.contains("mean D_iso 0.50 r"), "{mean}");
    }

    #[test]
    fn ground_truth_groups_show_the_papers_baseline_and_distortion_figures_too() {
        let m = measures(0.3, Some(0.3), None);
        let outs = vec![outcome("p", "pjump", None, &m)];
        let md = summary_markdown(Path::new("m.csv"), &outs, (1.0, 1.5), None, "test");
        let grd = line_with(&md, "*paper: Jumping Man* | ≈80 | *0.57*");
        assert!(
            grd.contains("*0.57* | *0.52* | *0.40* | *0.52* | *1.92* | *0.24* | *0.38*"),
            "{grd}"
        );
        let iso = line_with(&md, "*paper: Jumping Man* | ≈80 | *0.49, 0.91*");
        assert!(iso.contains("*0.24, 0.47* | *0.38, 0.68*"), "{iso}");
    }

    #[test]
    fn table3_means_leave_out_flips_and_gross_errors_and_stand_beside_gmds() {
        let ms = [
            measures(0.40, Some(0.5), Some(false)), // within animals, counted
            measures(0.60, Some(0.5), Some(false)), // counted
            measures(2.00, Some(2.5), Some(true)),  // flipped: left out
            measures(0.30, Some(7.0), Some(false)), // gross error: left out
            measures(0.50, None, None),             // across humans: no truth, counted
        ];
        let outs = vec![
            outcome("cat", "tosca", Some(Table3::WithinAnimals), &ms[0]),
            outcome("dog", "tosca", Some(Table3::WithinAnimals), &ms[1]),
            outcome("wolf", "tosca", Some(Table3::WithinAnimals), &ms[2]),
            outcome("horse", "tosca", Some(Table3::WithinAnimals), &ms[3]),
            outcome("dm", "across", Some(Table3::AcrossHumans), &ms[4]),
            PairOutcome {
                name: "broken",
                group: "across",
                bases: None,
                table3: Some(Table3::AcrossHumans),
                result: Err("no such file"),
                single_start: None,
                verdict: None,
                em: None,
            },
        ];
        let md = summary_markdown(Path::new("m.csv"), &outs, (1.0, 1.5), None, "test");
        assert!(md.contains("## Table 3"), "{md}");
        let animals = line_with(&md, "| Within animals");
        // mean of 0.40 and 0.60 (d_iso† = 3×): 0.5, 1.5; median of all four: (0.4+0.6)/2
        assert!(
            animals.contains("| 2 / 4 / 4 | 0.500, 1.500 | 0.500 |"),
            "{animals}"
        );
        assert!(
            animals.contains("*0.405, 1.231* | *0.358, 1.036* | *0.428*"),
            "{animals}"
        );
        let across = line_with(&md, "| Across humans");
        assert!(across.contains("| 1 / 1 / 2 | 0.500, 1.500 |"), "{across}");
        assert!(
            across.contains("*0.407, 1.158* | *0.625, 1.701* | *0.500*"),
            "{across}"
        );
        assert!(!md.contains("| Within humans"), "no pair, no row");
    }

    #[test]
    fn no_table3_without_a_category_and_bad_names_are_refused() {
        let m = measures(0.3, Some(0.3), None);
        let md = summary_markdown(
            Path::new("m.csv"),
            &[outcome("p", "g", None, &m)],
            (1.0, 1.5),
            None,
            "test",
        );
        assert!(!md.contains("Table 3"));
        assert_eq!(Table3::parse("within_humans"), Ok(Table3::WithinHumans));
        assert!(Table3::parse("within_cats")
            .unwrap_err()
            .contains("within_cats"));
    }

    #[test]
    fn the_right_map_table_counts_before_and_after_and_the_verdicts_per_group_and_overall() {
        fn pair<'a>(
            name: &'a str,
            group: &'a str,
            after: &'a MatchMeasures,
            before: &'a MatchMeasures,
            v: Verdict,
        ) -> PairOutcome<'a> {
            PairOutcome {
                single_start: Some(before),
                verdict: Some(v),
                ..outcome(name, group, None, after)
            }
        }
        let right = &measures(0.3, Some(0.5), Some(false));
        let flipped = &measures(0.3, Some(2.5), Some(true));
        let gross = &measures(0.3, Some(7.0), None);
        let unchecked = &measures(0.4, None, None);
        use Verdict::{Ambiguous as A, Confident as C};
        let outs = vec![
            // tosca: a flip fixed, a right pair kept, a flip left and said ambiguous,
            // a gross error called confident
            pair("t1", "tosca", right, flipped, C),
            pair("t2", "tosca", right, right, C),
            pair("t3", "tosca", flipped, flipped, A),
            pair("t4", "tosca", gross, right, C),
            // no ground truth, no landmarks: not checkable
            pair("x1", "tosca_across_humans", unchecked, unchecked, A),
            // faust: right but ambiguous
            PairOutcome {
                em: Some((72, 400.0)),
                ..pair("f1", "faust", right, gross, A)
            },
            // the N sweep stays out of the table
            pair("s1", "table1", gross, gross, A),
            PairOutcome {
                name: "broken",
                group: "faust",
                bases: None,
                table3: None,
                result: Err("no such file"),
                single_start: None,
                verdict: None,
                em: None,
            },
        ];
        let md = summary_markdown(Path::new("m.csv"), &outs, (1.0, 1.5), None, "test");
        let tosca = line_with(&md, "| tosca | ");
        assert_eq!(
            tosca,
            "| tosca | 4 / 4 | 2/4 (50 %) | 2/4 (50 %) | *≈ 40 %* | 2 | **1** | 0 | 1 | 0 / 0 |"
        );
        let across = line_with(&md, "| tosca_across_humans | ");
        assert_eq!(
            across,
            "| tosca_across_humans | 0 / 1 | – | – | – | 0 | 0 | 0 | 0 | 0 / 1 |"
        );
        let faust = line_with(&md, "| faust | ");
        assert_eq!(
            faust,
            "| faust | 1 / 1 | 0/1 (0 %) | 1/1 (100 %) | – | 0 | 0 | 1 | 0 | 0 / 0 |"
        );
        let all = line_with(&md, "| **all** | ");
        assert_eq!(
            all,
            "| **all** | 5 / 6 | 2/5 (40 %) | 3/5 (60 %) | – | 2 | **1** | 1 | 1 | 0 / 1 |"
        );
        assert!(!md.contains("| table1 | "), "{md}");
        // 7 pairs ran, 1 s each: six with 64 starts and 100 ms of EM, f1
        // with 72 starts and 400 ms: 1000 ms of EM in 7 s
        let cost = line_with(&md, "cost of the starts");
        assert!(
            cost.contains("64–72 EM start(s) per pair; EM over all of them 100 ms per pair (median; most 400 ms, on f1), 14 % of the method's time over all pairs"),
            "{cost}"
        );
        assert!(
            line_with(&md, "wrong map(s)").contains("of the 2 wrong map(s), 1 said `ambiguous`")
        );
        // the right-map table leads: before the first group's table
        assert!(md.find("## The right map").unwrap() < md.find("## tosca").unwrap());
        // and each pair's row shows the single start and the verdict
        let t1 = line_with(&md, "| t1 |");
        assert!(
            t1.ends_with("| 2.50, **flip** | confident | 1.00 |"),
            "{t1}"
        );
        let x1 = line_with(&md, "| x1 |");
        assert!(x1.ends_with("| – | **ambiguous** | 1.00 |"), "{x1}");
    }
}
