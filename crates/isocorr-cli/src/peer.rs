//! Dense maps in `isocorr eval`'s report: the summary.md section and the
//! princeton.png series of isocorr's own dense maps and of the peers'
//! (`--peer NAME=DIR`, e.g. pyFM written by `peers/pyfm/run.sh`), and
//! their lines on stdout. The scoring itself, and the summary.csv rows,
//! are the library's ([`isocorr::harness::peers`]).

use isocorr::harness::{DenseRows, DenseScore};
use std::fmt::Write as _;

fn median(mut xs: Vec<f64>) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    Some(if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    })
}

/// The summary.md section of the dense maps: per pair and method, the
/// Princeton mean over all vertices, the share ≤ 0.25 and the seconds;
/// medians last. Empty when there are none.
pub fn markdown_section(methods: &[DenseRows]) -> String {
    let mut s = String::new();
    let Some(first) = methods.first() else {
        return s;
    };
    let _ = writeln!(s, "\n## Dense maps, over all vertices\n");
    let _ = writeln!(
        s,
        "Every source vertex with a known true target, its error the geodesic distance on the target \
         (truth solver) from the true to the matched vertex; Princeton = mean error / √area. \
         Peers' maps come from their own runs (`--peer`); seconds are their own timings.\n"
    );
    let mut head = String::from("| pair | group |");
    let mut rule = String::from("|---|---|");
    for m in methods {
        let _ = write!(head, " {0} Princeton | {0} ≤ 0.25 | {0} s |", m.method);
        rule.push_str("---:|---:|---:|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    let mut sampled = false;
    let mut errors = Vec::new();
    for (k, p) in first.pairs.iter().enumerate() {
        let mut line = format!("| {} | {} |", p.name, p.group);
        for m in methods {
            match m.pairs.get(k).map(|q| &q.result) {
                Some(Ok(r)) => {
                    let g = &r.measures.ground_truth;
                    let mark = if r.measures.far_exact {
                        ""
                    } else {
                        sampled = true;
                        "≈"
                    };
                    let secs = r.seconds.map(|x| format!("{x:.1}")).unwrap_or_default();
                    let _ = write!(
                        line,
                        " {mark}{:.4} | {:.1} % | {secs} |",
                        g.princeton_mean,
                        100.0 * g.princeton_le_025
                    );
                }
                Some(Err(e)) => {
                    errors.push(e.clone());
                    line.push_str(" failed | | |");
                }
                None => line.push_str(" | | |"),
            }
        }
        let _ = writeln!(s, "{line}");
    }
    // medians over the pairs every method scored, so that they compare
    let shared: Vec<&str> = methods
        .first()
        .map(|m| {
            m.pairs
                .iter()
                .filter(|p| p.result.is_ok())
                .map(|p| p.name.as_str())
                .filter(|n| {
                    methods
                        .iter()
                        .all(|o| o.pairs.iter().any(|q| q.name == *n && q.result.is_ok()))
                })
                .collect()
        })
        .unwrap_or_default();
    let mut line = format!(
        "| **median over the {} pairs every method scored** | |",
        shared.len()
    );
    for m in methods {
        let ok: Vec<&DenseScore> = m
            .pairs
            .iter()
            .filter(|p| shared.contains(&p.name.as_str()))
            .filter_map(|p| p.result.as_ref().ok())
            .collect();
        let f = |x: Option<f64>, w: &dyn Fn(f64) -> String| x.map(w).unwrap_or_default();
        let _ = write!(
            line,
            " {} | {} | {} |",
            f(
                median(
                    ok.iter()
                        .map(|r| r.measures.ground_truth.princeton_mean)
                        .collect()
                ),
                &|x| format!("{x:.4}")
            ),
            f(
                median(
                    ok.iter()
                        .map(|r| r.measures.ground_truth.princeton_le_025)
                        .collect()
                ),
                &|x| format!("{:.1} %", 100.0 * x)
            ),
            f(
                median(ok.iter().filter_map(|r| r.seconds).collect()),
                &|x| format!("{x:.1}")
            ),
        );
    }
    let _ = writeln!(s, "{line}");
    // the first method (isocorr's own, when it ran) against each other one
    if let Some((first, others)) = methods.split_first() {
        for o in others {
            let score = |m: &DenseRows, n: &str| {
                m.pairs
                    .iter()
                    .find(|p| p.name == n)
                    .and_then(|p| p.result.as_ref().ok())
                    .map(|r| r.measures.ground_truth.princeton_mean)
            };
            let both: Vec<(f64, f64)> = shared
                .iter()
                .filter_map(|n| Some((score(first, n)?, score(o, n)?)))
                .collect();
            let at_least = both.iter().filter(|(a, b)| a <= b).count();
            let _ = writeln!(
                s,
                "\n{} is at least as good as {} (Princeton mean over all vertices) on {at_least} of {} shared pairs.",
                first.method,
                o.method,
                both.len()
            );
        }
    }
    if sampled {
        let _ = writeln!(
            s,
            "\n≈: more vertices were far (error above 0.25) than were measured exactly; a uniform \
             sample of them stands for the rest in the mean (the ≤ 0.25 share and the curve are exact)."
        );
    }
    for e in errors {
        let _ = writeln!(s, "\n- {e}");
    }
    s
}

/// princeton.png series: per method, the mean cumulative curve over its
/// scored pairs.
pub fn plot_series(methods: &[DenseRows]) -> Vec<isocorr_render::Series> {
    methods
        .iter()
        .filter_map(|m| {
            let curves: Vec<&Vec<(f64, f64)>> = m
                .pairs
                .iter()
                .filter_map(|p| p.result.as_ref().ok())
                .map(|r| &r.measures.ground_truth.princeton_curve)
                .collect();
            let first = curves.first()?;
            let points = (0..first.len())
                .map(|k| {
                    let mean = curves.iter().map(|c| c[k].1).sum::<f64>() / curves.len() as f64;
                    (first[k].0, mean)
                })
                .collect();
            Some(isocorr_render::Series {
                label: format!("{}: dense, all vertices ({} pairs)", m.method, curves.len()),
                points,
                dashed: false,
            })
        })
        .collect()
}

/// Lines of the run's stdout report for the dense rows.
pub fn stdout_lines(methods: &[DenseRows]) -> String {
    let mut s = String::new();
    for m in methods {
        for p in &m.pairs {
            match &p.result {
                Ok(r) => {
                    let d = &r.measures;
                    let far = if d.far_exact {
                        format!("{} far, all exact", d.far_vertices)
                    } else {
                        format!(
                            "{} far, mean estimated from {} sampled",
                            d.far_vertices, d.far_sampled
                        )
                    };
                    let _ = writeln!(
                        s,
                        "  {:<20} {} dense: Princeton {:.4} (≤0.25: {:.1} %) over {} vertices, {far}{}",
                        p.name,
                        m.method,
                        d.ground_truth.princeton_mean,
                        100.0 * d.ground_truth.princeton_le_025,
                        d.evaluated_vertices,
                        r.seconds
                            .map(|x| format!(", {x:.1} s"))
                            .unwrap_or_default()
                    );
                }
                Err(e) => {
                    let _ = writeln!(s, "  {:<20} {} dense FAILED: {e}", p.name, m.method);
                }
            }
        }
    }
    s
}
