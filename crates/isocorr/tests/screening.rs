//! Issue 12: at large N the EM starts are screened on coarse bases and
//! only the best few run at full N. Those runs are exactly the exhaustive
//! run's for the same starts, the choice among them lands on the exhaustive
//! choice on a built-in pair, and below the threshold nothing changes.

use isocorr::hypotheses::ScreenOptions;
use isocorr::pipeline::{match_meshes, Match, MatchOptions, PreparedMesh};
use isocorr::sampling::Spacing;
use isocorr::synth::{creature, Pose};
use isocorr::Parallelism;

fn run(ps: &PreparedMesh, pt: &PreparedMesh, screen: ScreenOptions, radius: f64) -> Match {
    let mut opts = MatchOptions {
        spacing: Spacing::Radius(radius),
        refine: None,
        ..Default::default()
    };
    opts.hypotheses.screen = screen;
    match_meshes(ps, pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap()
}

#[test]
fn screened_starts_run_exactly_as_in_the_exhaustive_search_and_choose_the_same_map() {
    let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
    let pt = PreparedMesh::new(creature(&Pose::numbered(4)), Parallelism::Rayon);
    let never = ScreenOptions {
        above_bases: usize::MAX,
        ..Default::default()
    };
    let always = ScreenOptions {
        above_bases: 0,
        coarse_bases: 40,
        keep: 3,
    };
    let radius = 0.05;
    let full = run(&ps, &pt, never, radius);
    let screened = run(&ps, &pt, always, radius);
    assert!(full.confidence.screening.is_none());
    let rec = screened
        .confidence
        .screening
        .as_ref()
        .expect("screening ran");
    assert_eq!(rec.starts, full.hypotheses.len());
    assert!(rec.coarse_bases[0] < full.source_sample.len());
    assert_eq!(screened.hypotheses.len(), rec.kept.len());
    assert!(!rec.kept.is_empty() && rec.kept.len() <= 3);
    // each kept start's full-N run is the exhaustive run's, bit for bit
    for (h, &k) in screened.hypotheses.iter().zip(&rec.kept) {
        assert_eq!(h, &full.hypotheses[k], "start {k}");
    }
    // and the choice is the exhaustive one
    assert_eq!(
        screened.hypotheses[screened.confidence.chosen].start,
        full.hypotheses[full.confidence.chosen].start
    );
    assert_eq!(screened.em, full.em);
}

#[test]
fn no_screening_below_the_threshold() {
    let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
    let pt = PreparedMesh::new(creature(&Pose::numbered(3)), Parallelism::Rayon);
    let m = run(&ps, &pt, ScreenOptions::default(), 0.07);
    assert!(m.source_sample.len() <= ScreenOptions::default().above_bases);
    assert!(m.confidence.screening.is_none());
    assert_eq!(m.hypotheses.len(), m.confidence.hypotheses);
    assert!(m.hypotheses.len() > ScreenOptions::default().keep);
}
