//! EM from many starts, and the choice among them (issue 10, SPEC §10).
//!
//! Isometry alone cannot tell left from right on a bilaterally symmetric
//! shape, and the spectral start's single best sign pattern often lands on
//! the mirror-image map. Orientation can tell them apart: a reflection
//! reverses the surface's handedness, an articulated pose change keeps it.
//! So EM runs from every start in [`starts`] (the ranked sign patterns, plus
//! exchanges of eigenvectors whose eigenvalues are close), each result is
//! scored by [`handedness`], and [`choose`] keeps the orientation-preserving
//! map with the lowest D_iso. Ground truth is never looked at. Two
//! vertex-level judges may then revise the choice: near-tied hypotheses
//! that place a part elsewhere are refined and compared ([`near_ties`]),
//! and exchanges of two regions' images are tried ([`swap`]).
//!
//! Users can steer the search ([`steer`]): a map of their own (`--init`)
//! runs as one more hypothesis, from that map, and competes in the same
//! choice; anchors (`--anchors`) are held fixed in every EM run, and a
//! hypothesis whose map contradicts them (see [`anchor_conflicts`]) is
//! discarded from the choice.
//!
//! Units: D_iso and geodesics are normalised by the mesh diameter; `r` is
//! the sampling radius as a fraction of the same diameter.

pub mod near_ties;
pub mod screen;
pub mod steer;
pub mod swap;
pub use screen::{ScreenOptions, Screening};
pub use steer::{carry_anchors, carry_init, Steering, SteeringError, VertexPair};

use crate::assign::AssignError;
use crate::distortion::total_distortion;
use crate::em::{distortion_cost, EmOptions, EmResult, EmStart};
use crate::geodesic::BaseGeodesics;
use crate::geometry::{cross, dot, sub};
use crate::mesh::{BaseId, BaseMap};
use crate::spectral::{align_signs, initial_cost, pattern_signs, Embedding};
use crate::Parallelism;
use rayon::prelude::*;

/// Options of the multi-start search.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HypothesisOptions {
    /// Sign patterns tried, best-ranked first (`align_signs(..).ranked`);
    /// capped at 2^M. Default 64: all of them at M = 6 (measured on the
    /// real pairs, see docs/bench: fewer leave flips that all 64 fix).
    pub sign_patterns: usize,
    /// Two consecutive eigenvectors count as exchangeable when their
    /// eigenvalues differ by less than this fraction of the larger, on
    /// either mesh (default 0.05).
    pub exchange_gap: f64,
    /// Sign patterns tried for each exchange, best-ranked first (default 8).
    pub exchange_patterns: usize,
    /// Accept orientation-reversing (mirror) maps: choose by D_iso alone
    /// (default `false`).
    pub allow_reflection: bool,
    /// A user's map (vertex pairs, e.g. another tool's output; need not
    /// cover every vertex) to refine: carried to the bases
    /// ([`carry_init`]), it is one more EM start ([`StartFrom::Init`]).
    /// Not serialised (it may hold a pair per vertex): record its file.
    #[serde(skip)]
    pub init: Option<Vec<VertexPair>>,
    /// The file `init` came from, named in errors and recorded.
    pub init_file: Option<std::path::PathBuf>,
    /// User landmark pairs, carried to the nearest bases
    /// ([`carry_anchors`]) and held fixed in every EM run; they also give
    /// one more start ([`StartFrom::Anchors`]). Empty: none.
    pub anchors: Vec<VertexPair>,
    /// The file `anchors` came from, named in errors and recorded.
    pub anchors_file: Option<std::path::PathBuf>,
    /// Screening of the starts on coarse bases at large N ([`screen`]).
    pub screen: ScreenOptions,
    /// The part-swap search after the choice ([`swap`]).
    pub swap: swap::SwapOptions,
    /// The vertex-level judge of near-tied hypotheses, after the choice and
    /// before the part-swap search ([`near_ties`]).
    pub near_ties: near_ties::NearTieOptions,
}

impl Default for HypothesisOptions {
    fn default() -> Self {
        HypothesisOptions {
            sign_patterns: 64,
            exchange_gap: 0.05,
            exchange_patterns: 8,
            allow_reflection: false,
            init: None,
            init_file: None,
            anchors: Vec::new(),
            anchors_file: None,
            screen: ScreenOptions::default(),
            swap: swap::SwapOptions::default(),
            near_ties: near_ties::NearTieOptions::default(),
        }
    }
}

/// What an EM start comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StartFrom {
    /// A sign pattern of the spectral alignment (the paper's start).
    Spectral,
    /// The user's `--init` map carried to the bases: EM starts from that
    /// map itself.
    Init,
    /// The user's anchors alone: EM starts from the cost of d_iso under the
    /// partial map of the anchors (each base placed by its geodesic
    /// distances to the landmarks).
    Anchors,
    /// The part-swap search ([`swap`]): the chosen map with the images of
    /// two balls of source bases exchanged, then EM. Never in a start
    /// list; added to the hypotheses only when it replaced the choice, with
    /// the pattern, exchange and sign cost of the map it came from.
    PartSwap,
}

/// Where one EM run started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Start {
    /// What it comes from.
    pub from: StartFrom,
    /// Sign pattern (bit k set: source coordinate k negated); 0 unless
    /// `from` is [`StartFrom::Spectral`].
    pub pattern: u32,
    /// `Some(k)`: source coordinates k and k + 1 exchanged before the signs.
    pub exchange: Option<usize>,
}

/// One EM run's result and its scores.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct Hypothesis {
    /// Its start.
    pub start: Start,
    /// The start's sign cost `Σ_i min_j ‖ŝ_i − t̂_j‖` (0 for starts not
    /// from the spectral alignment).
    pub sign_cost: f64,
    /// The EM maps from that start.
    pub em: EmResult,
    /// D_iso of its many-to-one map (normalised).
    pub D_iso: f64,
    /// Share of source base triangles whose image keeps its orientation
    /// (see [`handedness`]); `None` when no triangle could be scored.
    pub handedness: Option<f64>,
    /// How many anchors its map contradicts (see [`anchor_conflicts`]); a
    /// hypothesis with any is discarded from the choice. 0 without anchors.
    pub anchor_conflicts: usize,
}

impl Hypothesis {
    /// Orientation-preserving: handedness above one half.
    pub fn preserves_orientation(&self) -> bool {
        self.handedness.is_some_and(|h| h > 0.5)
    }
}

/// Positions and unit normals (from consistently oriented faces) of one
/// mesh's bases: `points[b]`, `normals[b]` for base b.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseFrames {
    /// Base positions, mesh units.
    pub points: Vec<[f64; 3]>,
    /// Unit vertex normals at the bases.
    pub normals: Vec<[f64; 3]>,
}

/// Everything the starts share.
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a> {
    /// Source base geodesics.
    pub gs: &'a BaseGeodesics,
    /// Target base geodesics.
    pub gt: &'a BaseGeodesics,
    /// Source base neighbourhoods W.
    pub source_nbhd: &'a [Vec<BaseId>],
    /// Target base neighbourhoods W.
    pub target_nbhd: &'a [Vec<BaseId>],
    /// Source embedding.
    pub es: &'a Embedding,
    /// Target embedding.
    pub et: &'a Embedding,
    /// Source base frames.
    pub source_frames: &'a BaseFrames,
    /// Target base frames.
    pub target_frames: &'a BaseFrames,
    /// Sampling radius r (fraction of the diameter).
    pub radius: f64,
    /// The user's init map and anchors on the bases (default: none).
    pub steering: &'a Steering,
}

/// The starts to try, in order: the best `sign_patterns` sign patterns,
/// then for each exchangeable pair of coordinates (see
/// [`HypothesisOptions::exchange_gap`]) its best `exchange_patterns`.
/// Each comes with its sign cost.
pub fn starts(es: &Embedding, et: &Embedding, opts: &HypothesisOptions) -> Vec<(Start, f64)> {
    let al = align_signs(es, et);
    let mut out: Vec<(Start, f64)> = al
        .ranked
        .iter()
        .take(opts.sign_patterns.max(1))
        .map(|&(pattern, cost)| {
            (
                Start {
                    from: StartFrom::Spectral,
                    pattern,
                    exchange: None,
                },
                cost,
            )
        })
        .collect();
    let m = es.dims.min(et.dims);
    let close = |l: &[f64], k: usize| (l[k] - l[k + 1]).abs() < opts.exchange_gap * l[k].abs();
    for k in 0..m.saturating_sub(1) {
        if opts.exchange_patterns == 0 || !(close(&es.eigenvalues, k) || close(&et.eigenvalues, k))
        {
            continue;
        }
        let swapped = exchange(es, k);
        let al = align_signs(&swapped, et);
        for &(pattern, cost) in al.ranked.iter().take(opts.exchange_patterns) {
            out.push((
                Start {
                    from: StartFrom::Spectral,
                    pattern,
                    exchange: Some(k),
                },
                cost,
            ));
        }
    }
    out
}

/// The starts of [`starts`], then one from the init map and one from the
/// anchors when the steering has them (sign cost 0).
pub fn all_starts(
    es: &Embedding,
    et: &Embedding,
    opts: &HypothesisOptions,
    steering: &Steering,
) -> Vec<(Start, f64)> {
    let mut out = starts(es, et, opts);
    let extra = |from| Start {
        from,
        pattern: 0,
        exchange: None,
    };
    if steering.init.is_some() {
        out.push((extra(StartFrom::Init), 0.0));
    }
    if !steering.anchors.is_empty() {
        out.push((extra(StartFrom::Anchors), 0.0));
    }
    out
}

/// An anchor's base is contradicted by a map when the target the map
/// itself prefers for it — the cheapest in its row of the E-step cost
/// under the map, i.e. where the rest of the map would put it were it not
/// held fixed — lies farther than this many r from the anchor's target.
/// Two r, not one: neighbouring bases lie about 1–2 r apart, so a
/// preference for the next base over is agreement up to the sampling, and a
/// mirror image or a swapped limb puts the preference many r away.
pub const ANCHOR_TOLERANCE_R: f64 = 2.0;

/// How many `anchors` ((source base, target base)) the many-to-one map
/// `target_of` contradicts (see [`ANCHOR_TOLERANCE_R`]).
pub fn anchor_conflicts(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    target_of: &[usize],
    anchors: &[(usize, usize)],
    radius: f64,
) -> usize {
    let pairs: Vec<(usize, usize)> = target_of.iter().copied().enumerate().collect();
    anchors
        .iter()
        .filter(|&&(s, t)| {
            let preferred = (0..gt.n)
                .map(|j| (crate::distortion::d_iso(gs, gt, &pairs, s, j), j))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .map_or(t, |(_, j)| j);
            gt.get(preferred, t) > ANCHOR_TOLERANCE_R * radius
        })
        .count()
}

/// The embedding with coordinates k and k + 1 exchanged.
fn exchange(e: &Embedding, k: usize) -> Embedding {
    let mut s = e.clone();
    for i in 0..s.n {
        s.coords.swap(i * s.dims + k, i * s.dims + k + 1);
    }
    s.eigenvalues.swap(k, k + 1);
    s
}

/// Triangles (a, b, c), a < b < c, of mutually neighbouring source bases
/// (each in the others' W).
pub fn base_triangles(nbhd: &[Vec<BaseId>]) -> Vec<[usize; 3]> {
    let has = |x: usize, y: usize| nbhd[x].binary_search(&BaseId(y as u32)).is_ok();
    let mut out = Vec::new();
    for (a, w) in nbhd.iter().enumerate() {
        for &b in w.iter().filter(|b| b.idx() > a) {
            for &c in w.iter().filter(|c| c.idx() > b.idx()) {
                if has(b.idx(), c.idx()) {
                    out.push([a, b.idx(), c.idx()]);
                }
            }
        }
    }
    out
}

/// Sign of the triangle's orientation about its mean normal: +1, −1, or 0
/// when degenerate.
fn orientation(f: &BaseFrames, t: [usize; 3]) -> f64 {
    let [a, b, c] = t.map(|i| f.points[i]);
    let n = [0, 1, 2].map(|k| f.normals[t[0]][k] + f.normals[t[1]][k] + f.normals[t[2]][k]);
    let v = dot(cross(sub(b, a), sub(c, a)), n);
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Handedness of a many-to-one map `target_of` (target base of each source
/// base): over the source `triangles` whose three images are distinct and
/// neither triangle is degenerate, the share whose image has the same
/// orientation (triple product of its edge vectors with the mean vertex
/// normal) as the source triangle. ≈ 0.8 for correct maps, ≈ 0.1–0.2 for
/// mirror images (SPEC §10). `None` when no triangle counts.
pub fn handedness(
    triangles: &[[usize; 3]],
    source: &BaseFrames,
    target: &BaseFrames,
    target_of: &[usize],
) -> Option<f64> {
    let (mut kept, mut counted) = (0usize, 0usize);
    for &t in triangles {
        let img = t.map(|i| target_of[i]);
        if img[0] == img[1] || img[1] == img[2] || img[0] == img[2] {
            continue;
        }
        let (so, to) = (orientation(source, t), orientation(target, img));
        if so == 0.0 || to == 0.0 {
            continue;
        }
        counted += 1;
        kept += usize::from(so == to);
    }
    (counted > 0).then(|| kept as f64 / counted as f64)
}

/// Run EM from every start (in parallel under `par`; each run is itself
/// sequential) and score each result. The list is in start order and is the
/// same for any thread count.
pub fn run_all(
    p: &Problem,
    starts: &[(Start, f64)],
    em: &EmOptions,
    par: Parallelism,
) -> Result<Vec<Hypothesis>, AssignError> {
    let triangles = base_triangles(p.source_nbhd);
    let anchors = &p.steering.anchors;
    // starts whose EM trajectories meet share the rest of the work
    let memo = crate::em::Memo::default();
    // Above the E-step's threshold each run's E-steps share their rows out
    // too: with a few starts of unequal length on the pool (the screened
    // full-N runs), a thread that has finished its starts takes E-step
    // rows of the ones still running instead of idling. Each entry is
    // computed alone, so the results are the same (docs/scale.md).
    let inner =
        if par == Parallelism::Rayon && p.gs.n.max(p.gt.n) > crate::em::PARALLEL_E_STEP_ABOVE {
            Parallelism::Rayon
        } else {
            Parallelism::Sequential
        };
    let one = |&(start, sign_cost): &(Start, f64)| -> Result<Hypothesis, AssignError> {
        let run = |from: EmStart| {
            crate::em::run_memo(
                p.gs,
                p.gt,
                p.source_nbhd,
                p.target_nbhd,
                from,
                anchors,
                em,
                inner,
                Some(&memo),
            )
        };
        let em = match start.from {
            StartFrom::Spectral => {
                let es = match start.exchange {
                    Some(k) => exchange(p.es, k),
                    None => p.es.clone(),
                };
                let signs = pattern_signs(start.pattern, es.dims.min(p.et.dims));
                run(EmStart::Cost(&initial_cost(&es, p.et, &signs)))?
            }
            StartFrom::Init => match &p.steering.init {
                Some(map) => run(EmStart::Map(map))?,
                None => unreachable!("an init start comes only with an init map"),
            },
            StartFrom::Anchors => run(EmStart::Cost(&distortion_cost(
                p.gs,
                p.gt,
                anchors,
                Parallelism::Sequential,
            )))?,
            StartFrom::PartSwap => {
                unreachable!("part-swap hypotheses come from swap::part_swap, not from a start")
            }
        };
        let target_of: Vec<usize> = em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
        let pairs: Vec<(usize, usize)> = target_of.iter().copied().enumerate().collect();
        Ok(Hypothesis {
            start,
            sign_cost,
            D_iso: total_distortion(p.gs, p.gt, &pairs),
            handedness: handedness(&triangles, p.source_frames, p.target_frames, &target_of),
            anchor_conflicts: anchor_conflicts(p.gs, p.gt, &target_of, anchors, p.radius),
            em,
        })
    };
    match par {
        Parallelism::Sequential => starts.iter().map(one).collect(),
        Parallelism::Rayon => starts.par_iter().map(one).collect(),
    }
}

/// Hypothesis indices, best first: those that contradict no anchor before
/// the rest (the discarded, ranked only for when every hypothesis is),
/// then orientation-preserving before the rest (unless `allow_reflection`),
/// then by D_iso, then the user's init start before the others (so that
/// when EM from the init map reaches the best map, the report credits the
/// init), then by start index. A total order, so the choice does not
/// depend on the order runs finished in.
pub fn ranking(hyps: &[Hypothesis], allow_reflection: bool) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..hyps.len()).collect();
    idx.sort_by(|&a, &b| {
        let pa = !allow_reflection && !hyps[a].preserves_orientation();
        let pb = !allow_reflection && !hyps[b].preserves_orientation();
        (hyps[a].anchor_conflicts > 0)
            .cmp(&(hyps[b].anchor_conflicts > 0))
            .then(pa.cmp(&pb))
            .then(hyps[a].D_iso.total_cmp(&hyps[b].D_iso))
            .then(
                (hyps[a].start.from != StartFrom::Init)
                    .cmp(&(hyps[b].start.from != StartFrom::Init)),
            )
            .then(a.cmp(&b))
    });
    idx
}

/// Mean normalised target geodesic between the targets two many-to-one maps
/// give each source base.
pub fn map_distance(gt: &BaseGeodesics, a: &BaseMap, b: &BaseMap) -> f64 {
    let n = a.pairs.len().max(1);
    a.pairs
        .iter()
        .zip(&b.pairs)
        .map(|(x, y)| gt.get(x.1.idx(), y.1.idx()))
        .sum::<f64>()
        / n as f64
}

/// Two maps are "substantially different" when their targets lie on average
/// more than this many r apart: beyond the spacing of the bases, so not a
/// local reshuffle of neighbouring bases but another placement of parts.
pub const DIFFERENT_MAPS_R: f64 = 1.0;

/// A runner-up whose D_iso exceeds the chosen one's by less than this many
/// r makes the choice `ambiguous`. One constant for every dataset: on the
/// 48 real pairs of manifests/paper.csv the two that still end in a gross
/// error have runner-ups within 0.01 r, correct maps mostly beyond 0.03 r.
pub const AMBIGUOUS_MARGIN_R: f64 = 0.02;

/// A chosen map whose handedness is below this is `ambiguous` (correct maps
/// score ≈ 0.8, mirror images ≈ 0.1–0.2).
pub const CONFIDENT_HANDEDNESS: f64 = 0.65;

/// The runner-up's scores.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct RunnerUp {
    /// Its index in the hypothesis list.
    pub index: usize,
    /// Its start.
    pub start: Start,
    /// Its many-to-one D_iso / r.
    pub D_iso_r: f64,
    /// Its handedness.
    pub handedness: Option<f64>,
    /// Mean target geodesic between its map and the chosen one, / r.
    pub distance_r: f64,
}

/// `confident` or `ambiguous`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// No competitor comes close and the orientation is clear.
    Confident,
    /// The reason says why not.
    Ambiguous,
}

/// How sure the choice is (issue 10, item 3).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct Confidence {
    /// Hypotheses (EM runs) tried.
    pub hypotheses: usize,
    /// Distinct many-to-one maps among them.
    pub distinct_maps: usize,
    /// How many preserve orientation.
    pub orientation_preserving: usize,
    /// The chosen one's index in the hypothesis list.
    pub chosen: usize,
    /// Its start.
    pub chosen_start: Start,
    /// Index of the hypothesis from the user's `--init` map, if given.
    pub init_hypothesis: Option<usize>,
    /// Whether that hypothesis's map is the chosen one, or the chosen map
    /// is the part-swap search's repair of it (`None` without an init map).
    pub init_won: Option<bool>,
    /// Anchors held fixed (on distinct bases).
    pub anchors: usize,
    /// Hypotheses discarded for contradicting an anchor.
    pub discarded_by_anchors: usize,
    /// Its many-to-one D_iso / r.
    pub D_iso_r: f64,
    /// Its handedness.
    pub handedness: Option<f64>,
    /// The best-ranked hypothesis whose map lies more than
    /// [`DIFFERENT_MAPS_R`] r (mean target geodesic) from the chosen one.
    pub runner_up: Option<RunnerUp>,
    /// The verdict.
    pub verdict: Verdict,
    /// Why.
    pub reason: String,
    /// Per source base, in r: how much higher d_iso is at the base's best
    /// alternative target (the cheapest target more than r from its own,
    /// under the chosen map) than at its own. Small or negative: shaky.
    /// (Recomputed for the new choice when the dense maps overturn it.)
    pub base_margins_r: Vec<f64>,
    /// When a dense map was made from both the sparse choice and its
    /// runner-up (an `ambiguous` verdict, issue 11): how the two dense maps
    /// compared and which won. `None` when no such comparison ran.
    pub dense_decision: Option<DenseDecision>,
    /// When the starts were screened on coarse bases (large N, see
    /// [`screen`]): what that did. The hypotheses are then the kept starts'
    /// only. Absent from the JSON when no screening ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screening: Option<Screening>,
    /// What the part-swap search ([`swap`]) did, when it ran; absent from
    /// the JSON otherwise. When it replaced the choice, `chosen` is the
    /// hypothesis it added (start `part_swap`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub part_swap: Option<swap::SwapReport>,
    /// What the near-tie judge ([`near_ties`]) did, when it had contenders
    /// to judge; absent from the JSON otherwise. When a contender replaced
    /// the choice, `chosen` is that contender.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub near_ties: Option<near_ties::NearTieReport>,
}

/// Ground-truth-free scores of one dense map (see
/// [`crate::dense::select`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DenseScores {
    /// Hypothesis whose (refined) map seeded the dense map.
    pub hypothesis: usize,
    /// Share of source faces whose image keeps its orientation
    /// ([`crate::dense::select::dense_handedness`]).
    pub handedness: Option<f64>,
    /// Mean |g_S − g_T| over base pairs and their dense images, / r
    /// ([`crate::dense::select::sampled_distortion`]).
    pub distortion_r: f64,
}

/// The dense-level decision between the sparse choice and its runner-up.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DenseDecision {
    /// The rule that decided, in words.
    pub criterion: &'static str,
    /// Scores of the dense map from the sparse choice.
    pub sparse_choice: DenseScores,
    /// Scores of the dense map from the runner-up.
    pub runner_up: DenseScores,
    /// The winner's hypothesis index (now `Confidence::chosen`).
    pub winner: usize,
    /// Whether the runner-up won, so that every map of the result (EM,
    /// refined, dense) is now the runner-up's.
    pub overturned: bool,
}

impl Confidence {
    /// Record `decision`; when it overturned the sparse choice, the chosen
    /// and runner-up records trade places (so that `chosen` indexes the
    /// hypothesis every map of the result comes from) and the reason says
    /// so. The verdict stays as the sparse evidence left it; the caller
    /// recomputes `base_margins_r` for the new choice.
    pub fn record_dense_decision(&mut self, hyps: &[Hypothesis], decision: DenseDecision) {
        if decision.overturned {
            if let Some(ru) = self.runner_up.as_mut() {
                let old = self.chosen;
                let (old_start, old_d, old_h) = (self.chosen_start, self.D_iso_r, self.handedness);
                self.chosen = ru.index;
                self.chosen_start = ru.start;
                self.D_iso_r = ru.D_iso_r;
                self.handedness = ru.handedness;
                *ru = RunnerUp {
                    index: old,
                    start: old_start,
                    D_iso_r: old_d,
                    handedness: old_h,
                    distance_r: ru.distance_r,
                };
                self.init_won = self
                    .init_won
                    .map(|_| hyps[self.chosen].start.from == StartFrom::Init);
            }
            // the sparse reason compared the old choice with its runner-up;
            // after the swap say which way it went, in the new roles
            self.reason = format!(
                "the sparse choice #{} (now the runner-up) was overturned for #{} by the dense maps ({}); before: {}",
                decision.sparse_choice.hypothesis, decision.runner_up.hypothesis, decision.criterion, self.reason
            );
        }
        self.dense_decision = Some(decision);
    }
}

/// The choice and its confidence.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// Index of the chosen hypothesis.
    pub chosen: usize,
    /// The report.
    pub confidence: Confidence,
}

/// Choose among `hyps` (see [`ranking`]) and say how sure the choice is.
/// `hyps` must not be empty.
pub fn choose(
    p: &Problem,
    hyps: &[Hypothesis],
    allow_reflection: bool,
    par: Parallelism,
) -> Choice {
    choice_of(
        p,
        hyps,
        ranking(hyps, allow_reflection),
        allow_reflection,
        par,
    )
}

/// [`choose`] with `hyps[c]` chosen whatever the ranking says (the part-swap
/// search's accepted map); the runner-up is sought down the ranking as
/// usual.
pub fn choose_given(
    p: &Problem,
    hyps: &[Hypothesis],
    c: usize,
    allow_reflection: bool,
    par: Parallelism,
) -> Choice {
    let mut order = ranking(hyps, allow_reflection);
    order.retain(|&i| i != c);
    order.insert(0, c);
    choice_of(p, hyps, order, allow_reflection, par)
}

/// The choice of `order[0]` (order: a ranking of `hyps`) and its confidence.
fn choice_of(
    p: &Problem,
    hyps: &[Hypothesis],
    order: Vec<usize>,
    allow_reflection: bool,
    par: Parallelism,
) -> Choice {
    let c = order[0];
    let h = &hyps[c];
    let r = p.radius;
    let discarded = hyps.iter().filter(|h| h.anchor_conflicts > 0).count();
    // a discarded hypothesis is no competitor (unless the chosen one is too)
    let competes = |i: usize| hyps[i].anchor_conflicts == 0 || h.anchor_conflicts > 0;
    let runner_up = order
        .iter()
        .skip(1)
        .filter(|&&i| competes(i))
        .find_map(|&i| {
            let d = map_distance(p.gt, &h.em.many_to_one, &hyps[i].em.many_to_one);
            (d > DIFFERENT_MAPS_R * r).then(|| RunnerUp {
                index: i,
                start: hyps[i].start,
                D_iso_r: hyps[i].D_iso / r,
                handedness: hyps[i].handedness,
                distance_r: d / r,
            })
        });
    let mut maps: Vec<&BaseMap> = hyps.iter().map(|h| &h.em.many_to_one).collect();
    maps.sort_by(|a, b| a.pairs.cmp(&b.pairs));
    maps.dedup();
    let preserving = hyps.iter().filter(|h| h.preserves_orientation()).count();
    let hand = h.handedness.unwrap_or(0.0);
    let (verdict, reason) = if h.anchor_conflicts > 0 {
        (
            Verdict::Ambiguous,
            format!(
                "every hypothesis contradicts the anchors (the chosen map, {} of {} anchors); check the anchor pairs",
                h.anchor_conflicts,
                p.steering.anchors.len()
            ),
        )
    } else if !allow_reflection && !h.preserves_orientation() && p.steering.anchors.is_empty() {
        (
            Verdict::Ambiguous,
            format!("no hypothesis preserves orientation (the chosen map's handedness is {hand:.2}); the result may be a mirror image"),
        )
    } else if !allow_reflection && hand < CONFIDENT_HANDEDNESS && p.steering.anchors.is_empty() {
        (
            Verdict::Ambiguous,
            format!("the chosen map's handedness {hand:.2} is below {CONFIDENT_HANDEDNESS}: parts may be swapped"),
        )
    } else if hyps.len() < 2 {
        // One start gives no evidence either way: a wrong map that keeps
        // orientation would look exactly like this.
        (
            Verdict::Ambiguous,
            format!("only one hypothesis was tried (--starts 1), so no other map was compared (handedness {hand:.2})"),
        )
    } else if let Some(ru) = runner_up.as_ref().filter(|ru| {
        (allow_reflection || ru.handedness.is_some_and(|x| x > 0.5))
            && ru.D_iso_r - h.D_iso / r < AMBIGUOUS_MARGIN_R
    }) {
        (
            Verdict::Ambiguous,
            format!(
                "a different map ({:.2} r away on average) distorts about as little: D_iso {:.3} r against {:.3} r",
                ru.distance_r,
                ru.D_iso_r,
                h.D_iso / r
            ),
        )
    } else {
        (
            Verdict::Confident,
            match &runner_up {
                Some(ru) => format!(
                    "handedness {hand:.2}; the best different map distorts more (D_iso {:.3} r against {:.3} r){}",
                    ru.D_iso_r,
                    h.D_iso / r,
                    if allow_reflection || ru.handedness.is_some_and(|x| x > 0.5) { "" } else { " or is a mirror image" }
                ),
                None if discarded > 0 => format!("handedness {hand:.2}; every hypothesis that agrees with the anchors found this map ({discarded} contradicting them discarded)"),
                None => format!("handedness {hand:.2}; every hypothesis found this map"),
            },
        )
    };
    Choice {
        chosen: c,
        confidence: Confidence {
            hypotheses: hyps.len(),
            distinct_maps: maps.len(),
            orientation_preserving: preserving,
            chosen: c,
            chosen_start: h.start,
            init_hypothesis: hyps.iter().position(|h| h.start.from == StartFrom::Init),
            // the init won when the chosen map is the init start's own map,
            // also when another route (the part-swap search) reached it
            init_won: hyps
                .iter()
                .find(|h| h.start.from == StartFrom::Init)
                .map(|i| h.start.from == StartFrom::Init || i.em.many_to_one == h.em.many_to_one),
            anchors: p.steering.anchors.len(),
            discarded_by_anchors: discarded,
            D_iso_r: h.D_iso / r,
            handedness: h.handedness,
            runner_up,
            verdict,
            reason,
            base_margins_r: base_margins(p, &h.em.many_to_one, par),
            dense_decision: None,
            screening: None,
            part_swap: None,
            near_ties: None,
        },
    }
}

/// Per source base: (d_iso at its best target more than r from its own −
/// d_iso at its own) / r, under `map` (many-to-one). One E-step's work.
pub fn base_margins(p: &Problem, map: &BaseMap, par: Parallelism) -> Vec<f64> {
    margins_of(p.gs, p.gt, p.radius, map, par)
}

/// [`base_margins`] from the source and target base geodesics `gs`, `gt`
/// and the sampling radius (fraction of the diameter).
pub fn margins_of(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    radius: f64,
    map: &BaseMap,
    par: Parallelism,
) -> Vec<f64> {
    let pairs: Vec<(usize, usize)> = map.pairs.iter().map(|q| (q.0.idx(), q.1.idx())).collect();
    let cost = distortion_cost(gs, gt, &pairs, par);
    pairs
        .iter()
        .map(|&(s, t)| {
            let own = cost.get(s, t);
            let alt = (0..cost.cols)
                .filter(|&j| gt.get(t, j) > radius)
                .map(|j| cost.get(s, j))
                .fold(f64::INFINITY, f64::min);
            if alt.is_finite() {
                (alt - own) / radius
            } else {
                f64::INFINITY
            }
        })
        .collect()
}
