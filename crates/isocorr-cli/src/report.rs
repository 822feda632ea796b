//! `summary.md` of `isocorr eval`: per-group tables in the shape of the
//! paper's Table 2 (and Table 1 for an N sweep), the paper's published
//! numbers beside ours, flip counts and timings.

use isocorr::eval::MapMeasures;
use isocorr::pipeline::MatchMeasures;
use std::fmt::Write as _;
use std::path::Path;

/// What the report needs of one pair.
pub struct PairOutcome<'a> {
    pub name: &'a str,
    pub group: &'a str,
    /// The manifest's `bases` override (Table 1 sweeps by N).
    pub bases: Option<usize>,
    /// (measures, |S|, |T|, seconds) or the error.
    pub result: Result<(&'a MatchMeasures, usize, usize, f64), &'a str>,
}

/// The paper's Table 2 (N ≈ 80, multiples of r): D_grd of the initial
/// one-to-one, final one-to-one and final many-to-one maps, d_grd† and
/// D_iso of the final many-to-one map.
struct PaperRow {
    label: &'static str,
    d_grd: [f64; 3],
    d_grd_max: f64,
    d_iso: f64,
}

fn paper_table2(group: &str) -> Option<PaperRow> {
    let g = group.to_ascii_lowercase();
    if g.contains("horse_gallop") || g.contains("horse gallop") || g == "hg" {
        Some(PaperRow {
            label: "Horse Gallop",
            d_grd: [0.73, 0.58, 0.35],
            d_grd_max: 2.17,
            d_iso: 0.29,
        })
    } else if g.contains("pjump") || g.contains("jump") {
        Some(PaperRow {
            label: "Jumping Man",
            d_grd: [0.57, 0.52, 0.40],
            d_grd_max: 1.92,
            d_iso: 0.24,
        })
    } else if g.contains("pdance") || g.contains("danc") {
        Some(PaperRow {
            label: "Dancing Man",
            d_grd: [0.58, 0.44, 0.38],
            d_grd_max: 1.22,
            d_iso: 0.23,
        })
    } else {
        None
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
/// final many-to-one map (solid) and of the spectral baseline (dashed).
/// `Ok(false)` when no pair had ground truth.
pub fn princeton_plot(path: &Path, outcomes: &[PairOutcome]) -> anyhow::Result<bool> {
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

/// The whole `summary.md`; `plot` names the Princeton plot beside it.
pub fn summary_markdown(
    manifest: &Path,
    outcomes: &[PairOutcome],
    seconds: f64,
    plot: Option<&str>,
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
        "- {} pair(s), {failed} failed, {seconds:.1} s in all",
        outcomes.len()
    );
    let _ = writeln!(
        s,
        "\nErrors are in multiples of the sampling radius r (geodesic distances divided by the diameter); \
         D_grd needs ground truth, the flip verdict landmarks with their symmetry. Stages: the initial \
         one-to-one map (assignment on the spectral cost), the final one-to-one and many-to-one maps of EM, \
         and the spectral baseline of Jain & Zhang (nearest neighbour in the aligned embedding), the \
         comparison of the paper's last column."
    );
    if let Some(p) = plot {
        let _ = writeln!(s, "\n![Cumulative Princeton error per group]({p})");
    }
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
        let _ = writeln!(
            s,
            "| pair | N (S/T) | D_grd initial 1-1 | D_grd final 1-1 | D_grd final many-1 | D_grd baseline | d_grd† many-1 | D_iso many-1 | D_iso baseline | Princeton mean many-1 | flip 1-1 / many-1 / baseline | s |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
        let mut unflipped = Vec::new();
        let mut flips = 0;
        let mut checked = 0;
        let mut gross = 0;
        for o in &rows {
            match &o.result {
                Ok((m, ns, nt, secs)) => {
                    let mm = &m.many_to_one;
                    let _ = writeln!(
                        s,
                        "| {} | {ns}/{nt} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {} | {} / {} / {} | {secs:.2} |",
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
                    );
                    if let Some(f) = &mm.flip {
                        checked += 1;
                        flips += usize::from(f.flip);
                    }
                    // good: neither a landmark-detected flip nor a gross error
                    let flipped = mm.flip.as_ref().is_some_and(|f| f.flip);
                    match d_grd(mm) {
                        Some(d) if !flipped && d <= GROSS => unflipped.push(d),
                        Some(_) if !flipped => gross += 1,
                        _ => {}
                    }
                }
                Err(e) => {
                    let _ = writeln!(
                        s,
                        "| {} | **failed**: {} | | | | | | | | | | |",
                        o.name,
                        e.replace('|', "/")
                    );
                }
            }
        }
        let paper = paper_table2(group);
        if let Some(p) = &paper {
            let _ = writeln!(
                s,
                "| *paper: {}* | ≈80 | *{:.2}* | *{:.2}* | *{:.2}* | – | *{:.2}* | *{:.2}* | – | – | – | – |",
                p.label, p.d_grd[0], p.d_grd[1], p.d_grd[2], p.d_grd_max, p.d_iso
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
        if !unflipped.is_empty() {
            let mean = unflipped.iter().sum::<f64>() / unflipped.len() as f64;
            let _ = write!(
                s,
                "- mean D_grd of the final many-to-one map over the {} pair(s) without a flip or gross error: {mean:.2} r",
                unflipped.len()
            );
            if let Some(p) = &paper {
                let verdict = if mean <= p.d_grd[2] {
                    "at or below"
                } else {
                    "**worse than**"
                };
                let _ = write!(s, " — {verdict} the paper's {:.2} r", p.d_grd[2]);
            }
            s.push('\n');
        }
    }
    s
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
