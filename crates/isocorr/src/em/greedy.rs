//! Greedy many-to-one refinement (SPEC §7, M-step part 2).

#[cfg(test)]
use crate::distortion::d_iso;
use crate::geodesic::BaseGeodesics;
use crate::mesh::BaseId;
use pulp::{Arch, Simd, WithSimd};

/// Refine a complete map (`target_of[s]` for every source base s) in place
/// and return the number of sweeps run.
///
/// For each source s_i (in order) with target t_j, the candidates are the
/// target neighbourhoods W(t_r) of the targets of its source neighbours
/// W(s_i); the best candidate t_n replaces t_j when its d_iso is lower, and
/// then every other source matched to t_n takes the freed t_j if that
/// lowers its d_iso. d_iso always uses the current map. Each accepted move
/// lowers D_iso (it changes D_iso by 2/|φ| times the change of that pair's
/// d_iso), so sweeps stop as soon as one changes nothing.
pub fn refine(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    target_of: &mut [usize],
    max_sweeps: usize,
) -> usize {
    refine_fixed(
        gs,
        gt,
        source_nbhd,
        target_nbhd,
        target_of,
        &[],
        max_sweeps,
        Sums::Simd,
    )
}

/// How [`refine_fixed`] adds up its d_iso sums: the same terms in the same
/// order either way, so the same map and sweeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sums {
    /// `pulp`'s SIMD path where the machine has one, else its scalar loop
    /// (what EM uses).
    Simd,
    /// The scalar loop alone (`pulp`'s `Scalar`, no SIMD transposes): for
    /// the bench and `examples/em_probe.rs`, which time the two.
    Scalar,
}

/// [`refine`] that never moves a source s with `fixed[s]` (user anchors):
/// it is neither refined itself nor handed a freed target by the swap-back
/// rule, though it still shapes everyone else's d_iso. `fixed` may be
/// shorter than the map (missing entries: free).
///
/// Every d_iso is computed as [`crate::distortion::d_iso`] computes it (the same terms added
/// in the same order, so bit for bit the same), but from `Gathered`, a
/// table of the current map's target geodesics kept up to date move by
/// move, and for up to `LANES` candidates at once: contiguous reads and
/// independent sums instead of one gathered, serial sum per candidate
/// (`refine_fixed_plain`, in the tests, is the reference it must equal).
/// `sums` picks how the sums are added; the map and sweeps are the same.
#[allow(clippy::too_many_arguments)]
pub fn refine_fixed(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    target_of: &mut [usize],
    fixed: &[bool],
    max_sweeps: usize,
    sums: Sums,
) -> usize {
    let is_fixed = |s: usize| fixed.get(s).copied().unwrap_or(false);
    let ns = target_of.len();
    let mut table = Gathered::new(gt, target_of);
    table.simd = sums == Sums::Simd;
    let mut candidates: Vec<usize> = Vec::new();
    let mut marks = CandidateMarks::new(gt.n);
    let mut ds: Vec<f64> = Vec::new();
    let mut settled = Settled::new(gs, gt, ns);
    let mut sweeps = 0;
    // A move must win by more than rounding noise, so sweeps terminate.
    const EPS: f64 = 1e-13;
    while sweeps < max_sweeps {
        sweeps += 1;
        let mut changed = false;
        for i in 0..ns {
            if is_fixed(i) || settled.still_stays(i, &source_nbhd[i]) {
                continue;
            }
            let tj = target_of[i];
            // the current target first, then the candidates in order
            marks.collect(
                tj,
                source_nbhd[i]
                    .iter()
                    .flat_map(|sp| &target_nbhd[target_of[sp.idx()]])
                    .map(|t| t.idx()),
                &mut candidates,
            );
            table.d_iso_many(gs.row(i), i, &candidates, &mut ds);
            let current = ds[0];
            let mut best = (tj, current);
            for (&t, &d) in candidates[1..].iter().zip(&ds[1..]) {
                if d < best.1 {
                    best = (t, d);
                }
            }
            let (tn, dn) = best;
            if tn == tj || dn >= current - EPS {
                // i stays: it moves only once the lowest other candidate
                // falls below current − EPS
                let lowest = candidates[1..]
                    .iter()
                    .zip(&ds[1..])
                    .filter(|&(&t, _)| t != tj)
                    .fold(f64::INFINITY, |a, (_, &d)| a.min(d));
                settled.stays(i, lowest - (current - EPS));
                continue;
            }
            target_of[i] = tn;
            settled.moved(gt, i, tj, tn);
            table.set(i, tn);
            changed = true;
            for (sp, t) in target_of.iter_mut().enumerate() {
                if sp != i && !is_fixed(sp) && *t == tn {
                    table.d_iso_many(gs.row(sp), sp, &[tj, tn], &mut ds);
                    if ds[0] < ds[1] - EPS {
                        *t = tj;
                        settled.moved(gt, sp, tn, tj);
                        table.set(sp, tj);
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    sweeps
}

/// A source's candidate targets as [`refine_fixed`] scores them: its
/// current target, then the targets of its candidate list sorted and
/// without repeats (the current one may appear again there). One bit per
/// target base, set for each listed target and read out word by word in
/// increasing order, cleared as it is read: the list `sort_unstable` +
/// `dedup` gave, without the sort, which at the default N (≈ 50 listed
/// targets per source, many repeated) was a third of the greedy step.
struct CandidateMarks {
    bits: Vec<u64>,
}

impl CandidateMarks {
    fn new(targets: usize) -> Self {
        CandidateMarks {
            bits: vec![0; targets.div_ceil(64)],
        }
    }

    /// `out` = `current`, then the distinct `listed` targets in increasing
    /// order. Every listed target must be below the count given to `new`.
    fn collect(
        &mut self,
        current: usize,
        listed: impl Iterator<Item = usize>,
        out: &mut Vec<usize>,
    ) {
        out.clear();
        out.push(current);
        for t in listed {
            self.bits[t / 64] |= 1 << (t % 64);
        }
        for (w, word) in self.bits.iter_mut().enumerate() {
            let mut b = std::mem::take(word);
            while b != 0 {
                out.push(w * 64 + b.trailing_zeros() as usize);
                b &= b - 1;
            }
        }
    }
}

/// Which sources' greedy decision cannot have changed since it was last
/// made (so [`refine_fixed`] skips them; the result is the same map, as
/// `refine_fixed_plain` in the tests checks).
///
/// A source i that stayed had every other candidate's d_iso at least
/// `current − EPS + margin`. Moving pair l from target m to m′ changes any
/// d_iso(i, t) by at most δ = max_t |g_T(t, m) − g_T(t, m′)| / (|S| − 1)
/// (one of its |S| − 1 terms), so after moves whose δ sum to A every value
/// is within A of what it was, and i still stays while margin > 2A (+ the
/// rounding of both sums). Its candidate set must also be unchanged: no
/// source in W(s_i) (nor i itself) has moved since. In the late sweeps,
/// where a few pairs move per sweep, most sources are settled and their
/// N-term sums over every candidate are not redone.
struct Settled {
    /// Moves made so far (a clock).
    clock: u64,
    /// Σ δ over the moves so far.
    drift: f64,
    /// Clock of each source's last move (0: never).
    moved_at: Vec<u64>,
    /// Per source, when it last stayed: (clock, drift, margin).
    stayed: Vec<Option<(u64, f64, f64)>>,
    /// Bound on the rounding of one d_iso (a sum of |S| − 1 terms, each at
    /// most the largest source plus the largest target geodesic), times 4
    /// for the two values compared, then and now.
    slack: f64,
    count: f64,
}

impl Settled {
    fn new(gs: &BaseGeodesics, gt: &BaseGeodesics, ns: usize) -> Self {
        // eight running maxima, so that it vectorises (`f64::max` is a
        // serial chain); a maximum is the same in any order
        let max = |g: &BaseGeodesics| {
            let mut m = [0.0f64; 8];
            let chunks = g.normalised.chunks_exact(8);
            let tail = chunks
                .remainder()
                .iter()
                .fold(0.0f64, |a, &x| a.max(x.abs()));
            for c in chunks {
                for (mk, &x) in m.iter_mut().zip(c) {
                    let x = x.abs();
                    if x > *mk {
                        *mk = x;
                    }
                }
            }
            m.iter().fold(tail, |a, &x| a.max(x))
        };
        let term = max(gs) + max(gt);
        Settled {
            clock: 0,
            drift: 0.0,
            moved_at: vec![0; ns],
            stayed: vec![None; ns],
            // (n − 1) ε Σ|x| bounds a recursive sum's error; 4 sums, and
            // a factor 4 more for the divisions and the bound's own sums
            slack: 16.0 * ns as f64 * f64::EPSILON * term.max(f64::MIN_POSITIVE),
            count: ns.saturating_sub(1).max(1) as f64,
        }
    }

    /// Source l moved from target `from` to `to`.
    fn moved(&mut self, gt: &BaseGeodesics, l: usize, from: usize, to: usize) {
        let change = gt
            .row(from)
            .iter()
            .zip(gt.row(to))
            .fold(0.0f64, |a, (&x, &y)| a.max((x - y).abs()));
        self.clock += 1;
        // rounded up: the running bound must not fall short by a rounding,
        // of the increment (the factor) or of the sum (`round_up`: a large
        // total could otherwise absorb a small increment)
        self.drift = round_up(self.drift + change / self.count * (1.0 + 1e-12));
        self.moved_at[l] = self.clock;
        self.stayed[l] = None;
    }

    /// Source i stayed with this `margin` (the lowest other candidate's
    /// d_iso above `current − EPS`; infinite when it has none).
    fn stays(&mut self, i: usize, margin: f64) {
        self.stayed[i] = Some((self.clock, self.drift, margin));
    }

    /// Whether source i (neighbourhood `nbhd`) would stay again.
    fn still_stays(&self, i: usize, nbhd: &[BaseId]) -> bool {
        let Some((at, drift, margin)) = self.stayed[i] else {
            return false;
        };
        if at == self.clock {
            return true;
        }
        // the drift since, and the bound itself, rounded up
        margin > round_up(2.0 * round_up(self.drift - drift) + self.slack)
            && nbhd.iter().all(|s| self.moved_at[s.idx()] <= at)
    }
}

/// At least the next float above `x` for a normal `x` ≥ 0 (0 stays 0:
/// exact): x + 2εx is at least two ulps above x before rounding, so one
/// after. (`f64::next_up` needs Rust 1.86; the workspace's MSRV is 1.85.)
#[inline]
fn round_up(x: f64) -> f64 {
    x + x * (2.0 * f64::EPSILON)
}

/// Candidates whose d_iso [`Gathered::d_iso_many`] sums side by side:
/// independent chains of adds hide the add latency that a single serial
/// sum waits on. (16, four AVX2 chains instead of two, measured no faster
/// on dog at 1000 bases: 461 against 363 ms, load ≈ 8.)
const LANES: usize = 8;

/// `g_T(t, m_l)` for every target base t and every pair (l, m_l) of a
/// complete map, row-major by t (|T| × |S|): row t is what d_iso(·, t)
/// reads, contiguous. Kept equal to the current map row by row, when a row
/// is read: [`Gathered::set`] only logs the move, and a row takes the
/// moves logged since it was last read just before it is summed. Written
/// at once, a move was one element in each of |T| rows, |T| cache lines
/// apart (≈ 4 % of a match at 3000 bases); now each move is written only
/// into the rows read after it, while they are read anyway. The values
/// summed are the same: g_T is exactly symmetric, so `g_T(t, m)` read from
/// row t is `g_T(m, t)` of row m.
struct Gathered<'g> {
    gt: &'g BaseGeodesics,
    ns: usize,
    data: Vec<f64>,
    /// Moves in order: (source l, its new target m).
    log: Vec<(u32, u32)>,
    /// Per target row: how many of `log`'s moves it holds.
    applied: Vec<usize>,
    arch: Arch,
    /// Sum with [`SumsOf8`]'s SIMD path where the machine has it (else
    /// its scalar loop).
    simd: bool,
}

impl<'g> Gathered<'g> {
    fn new(gt: &'g BaseGeodesics, target_of: &[usize]) -> Self {
        let ns = target_of.len();
        let mut data = vec![0.0; gt.n * ns];
        for (t, row) in data.chunks_exact_mut(ns.max(1)).enumerate().take(gt.n) {
            let g = gt.row(t);
            for (x, &m) in row.iter_mut().zip(target_of) {
                *x = g[m];
            }
        }
        Gathered {
            gt,
            ns,
            data,
            log: Vec::new(),
            applied: vec![0; gt.n],
            arch: Arch::new(),
            simd: true,
        }
    }

    /// Source `l` now maps to `m`: column l becomes `g_T(·, m)`, in each
    /// row when it is next read.
    fn set(&mut self, l: usize, m: usize) {
        self.log.push((l as u32, m as u32));
    }

    /// Bring row `t` up to the current map.
    #[inline]
    fn refresh(&mut self, t: usize) {
        let done = self.applied[t];
        if done == self.log.len() {
            return;
        }
        let g = self.gt.row(t);
        let row = &mut self.data[t * self.ns..(t + 1) * self.ns];
        for &(l, m) in &self.log[done..] {
            row[l as usize] = g[m as usize];
        }
        self.applied[t] = self.log.len();
    }

    /// `out[q] = d_iso(s, targets[q])` under the map, `rs` = row s of the
    /// source geodesics: Σ over l ≠ s in order of |g_S(s, l) − g_T(t, m_l)|
    /// over |S| − 1, as [`crate::distortion::d_iso`] adds them.
    fn d_iso_many(&mut self, rs: &[f64], s: usize, targets: &[usize], out: &mut Vec<f64>) {
        for &t in targets {
            self.refresh(t);
        }
        let ns = self.ns;
        out.clear();
        let count = ns - 1;
        for group in targets.chunks(LANES) {
            let mut acc = [0.0f64; LANES];
            if group.len() <= LANES / 2 {
                // a short last group: half the lanes, half the work (each
                // lane's sum is the same serial sum at any width)
                let mut half = [0.0f64; LANES / 2];
                self.sums(rs, s, group, &mut half);
                acc[..LANES / 2].copy_from_slice(&half);
            } else {
                self.sums(rs, s, group, &mut acc);
            }
            out.extend(acc[..group.len()].iter().map(|&a| {
                if count == 0 {
                    0.0
                } else {
                    a / count as f64
                }
            }));
        }
    }

    /// `acc[q]` = the sum of d_iso(s, group[q]) (up to R targets; missing
    /// lanes repeat the first target and are left for the caller to drop).
    fn sums<const R: usize>(&self, rs: &[f64], s: usize, group: &[usize], acc: &mut [f64; R]) {
        let ns = self.ns;
        let rows: [&[f64]; R] = std::array::from_fn(|q| {
            let t = group.get(q).copied().unwrap_or(group[0]);
            &self.data[t * ns..(t + 1) * ns]
        });
        let op = SumsOf { rs, s, rows, acc };
        if self.simd {
            self.arch.dispatch(op)
        } else {
            pulp::Scalar::new().vectorize(op)
        }
    }
}

/// `acc[q] += |rs[l] − rows[q][l]|` for l < s, then l > s, in order: the
/// R serial sums of [`Gathered::d_iso_many`], one per lane (R a multiple
/// of 4). With four f64 lanes (AVX2) the rows are read four elements at a
/// time and transposed in registers (`deinterleave_shfl_f64s`, a 4 × 4
/// transpose per four rows), so lane q of the accumulators still adds row
/// q's terms one by one in order of l: the same sums bit for bit, with a
/// quarter of the arithmetic instructions of the scalar loop and no scalar
/// gathers (the compiler's own code loads one element per row and l).
/// Other widths run the scalar loop. A `pulp` kernel: closures do not
/// inherit the target features (see `dense::zoomout::Descend`).
struct SumsOf<'a, const R: usize> {
    rs: &'a [f64],
    s: usize,
    rows: [&'a [f64]; R],
    acc: &'a mut [f64; R],
}

impl<const R: usize> WithSimd for SumsOf<'_, R> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let SumsOf { rs, s, rows, acc } = self;
        let ns = rs.len();
        let ranges = [0..s.min(ns), (s + 1).min(ns)..ns];
        if S::F64_LANES != 4 || R % 4 != 0 || R > 16 || R == 0 {
            // l < s, then l > s: two plain ranges vectorise better than a chain
            for range in ranges {
                for l in range {
                    let x = rs[l];
                    for q in 0..R {
                        acc[q] += (x - rows[q][l]).abs();
                    }
                }
            }
            return;
        }
        // macros, not closures, so that everything inlines into the
        // target-feature context
        macro_rules! load4 {
            ($q:expr, $l:expr) => {
                S::as_simd_f64s(&rows[$q][$l..$l + 4]).0[0]
            };
        }
        let zero = simd.splat_f64s(0.0);
        // chain g: rows 4g..4g + 4
        let mut ch = [zero; 4];
        let chains = R / 4;
        for range in ranges {
            let mut l = range.start;
            while l + 4 <= range.end {
                let x = [
                    simd.splat_f64s(rs[l]),
                    simd.splat_f64s(rs[l + 1]),
                    simd.splat_f64s(rs[l + 2]),
                    simd.splat_f64s(rs[l + 3]),
                ];
                for g in 0..chains {
                    // t[k] = (rows[4g][l + k], …, rows[4g + 3][l + k])
                    let t: [S::f64s; 4] = simd.deinterleave_shfl_f64s([
                        load4!(4 * g, l),
                        load4!(4 * g + 1, l),
                        load4!(4 * g + 2, l),
                        load4!(4 * g + 3, l),
                    ]);
                    for k in 0..4 {
                        ch[g] = simd.add_f64s(ch[g], simd.abs_f64s(simd.sub_f64s(x[k], t[k])));
                    }
                }
                l += 4;
            }
            for l in l..range.end {
                let x = simd.splat_f64s(rs[l]);
                for g in 0..chains {
                    let c = simd.partial_load_f64s(&[
                        rows[4 * g][l],
                        rows[4 * g + 1][l],
                        rows[4 * g + 2][l],
                        rows[4 * g + 3][l],
                    ]);
                    ch[g] = simd.add_f64s(ch[g], simd.abs_f64s(simd.sub_f64s(x, c)));
                }
            }
        }
        let (out, _) = S::as_mut_simd_f64s(&mut acc[..]);
        out.copy_from_slice(&ch[..chains]);
    }
}

/// [`refine_fixed`] written plainly from `d_iso` on the pair list: the
/// reference the fast version must reproduce exactly.
#[cfg(test)]
pub(crate) fn refine_fixed_plain(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    target_of: &mut [usize],
    fixed: &[bool],
    max_sweeps: usize,
) -> usize {
    let is_fixed = |s: usize| fixed.get(s).copied().unwrap_or(false);
    let ns = target_of.len();
    let mut pairs: Vec<(usize, usize)> = target_of.iter().copied().enumerate().collect();
    let mut candidates: Vec<usize> = Vec::new();
    let mut sweeps = 0;
    const EPS: f64 = 1e-13;
    while sweeps < max_sweeps {
        sweeps += 1;
        let mut changed = false;
        for i in 0..ns {
            if is_fixed(i) {
                continue;
            }
            let tj = pairs[i].1;
            candidates.clear();
            for sp in &source_nbhd[i] {
                let tr = pairs[sp.idx()].1;
                candidates.extend(target_nbhd[tr].iter().map(|t| t.idx()));
            }
            candidates.sort_unstable();
            candidates.dedup();
            let current = d_iso(gs, gt, &pairs, i, tj);
            let mut best = (tj, current);
            for &t in &candidates {
                let d = d_iso(gs, gt, &pairs, i, t);
                if d < best.1 {
                    best = (t, d);
                }
            }
            let (tn, dn) = best;
            if tn == tj || dn >= current - EPS {
                continue;
            }
            pairs[i].1 = tn;
            changed = true;
            for sp in 0..ns {
                if sp != i
                    && !is_fixed(sp)
                    && pairs[sp].1 == tn
                    && d_iso(gs, gt, &pairs, sp, tj) < d_iso(gs, gt, &pairs, sp, tn) - EPS
                {
                    pairs[sp].1 = tj;
                }
            }
        }
        if !changed {
            break;
        }
    }
    for (t, p) in target_of.iter_mut().zip(&pairs) {
        *t = p.1;
    }
    sweeps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;

    /// D_iso of a complete map `target_of` (paper eq. 1).
    fn total(gs: &BaseGeodesics, gt: &BaseGeodesics, target_of: &[usize]) -> f64 {
        let pairs: Vec<(usize, usize)> = target_of.iter().copied().enumerate().collect();
        let sum: f64 = pairs
            .iter()
            .map(|&(s, t)| d_iso(gs, gt, &pairs, s, t))
            .sum();
        sum / pairs.len() as f64
    }

    #[test]
    fn candidate_marks_list_what_sort_and_dedup_list() {
        // target counts around the 64-bit words; one set of marks used in
        // turn for many lists, so a mark left behind would show
        let mut s = 7u64;
        let mut rnd = |n: usize| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) % n as u64) as usize
        };
        for nt in [1, 2, 63, 64, 65, 130, 200] {
            let mut marks = CandidateMarks::new(nt);
            let mut out = Vec::new();
            for round in 0..50 {
                let len = rnd(3 * nt + 1);
                let listed: Vec<usize> = (0..len).map(|_| rnd(nt)).collect();
                let current = rnd(nt);
                marks.collect(current, listed.iter().copied(), &mut out);
                let mut want = listed.clone();
                want.sort_unstable();
                want.dedup();
                want.insert(0, current);
                assert_eq!(out, want, "{nt} targets, round {round}");
            }
        }
    }

    /// Six bases evenly spaced on a segment, 0.2 apart: g(a, b) = |a − b|/5.
    fn segment() -> BaseGeodesics {
        let n = 6;
        BaseGeodesics {
            n,
            normalised: (0..n * n)
                .map(|k| (k / n).abs_diff(k % n) as f64 / 5.0)
                .collect(),
            diameter: 1.0,
            fields: None,
        }
    }

    /// Neighbourhoods along the segment ({b−1, b, b+1}), then `overrides`.
    fn nbhd(overrides: &[(usize, &[u32])]) -> Vec<Vec<BaseId>> {
        let mut w: Vec<Vec<BaseId>> = (0..6u32)
            .map(|b| (b.saturating_sub(1)..=(b + 1).min(5)).map(BaseId).collect())
            .collect();
        for &(b, list) in overrides {
            w[b] = list.iter().copied().map(BaseId).collect();
        }
        w
    }

    #[test]
    fn greedy_follows_the_candidate_set_and_the_swap_back_rule() {
        // Source and target are the same segment, so the identity has
        // D_iso = 0; each case starts from a map that is wrong in one place
        // and restricts W so that SPEC §7's rule leads to one outcome.
        let g = segment();
        let d = |map: &[usize], s: usize, t: usize| {
            let pairs: Vec<(usize, usize)> = map.iter().copied().enumerate().collect();
            d_iso(&g, &g, &pairs, s, t)
        };
        struct Case {
            name: &'static str,
            ws: Vec<Vec<BaseId>>,
            wt: Vec<Vec<BaseId>>,
            start: Vec<usize>,
            want: Vec<usize>,
        }
        let cases = [
            // s1 and s2 swapped. W(s2) = {s2} and W(t1) = {t1}: s2 alone can
            // never leave t1. s1 takes t1 (candidate through W(t2) ∋ t1),
            // and only the swap-back hands the freed t2 to s2.
            Case {
                name: "swap-back",
                ws: nbhd(&[(2, &[2])]),
                wt: nbhd(&[(1, &[1])]),
                start: vec![0, 2, 1, 3, 4, 5],
                want: vec![0, 1, 2, 3, 4, 5],
            },
            // s3 on t5 (shared with s5; t3 free). T'(s3) = W(t5) = {t4, t5}:
            // t3 (d_iso 0) is no candidate, so s3 takes t4, the best of T'.
            // s4, matched to t4, is offered t5 and declines (t5 is worse
            // for it), so the map stays many-to-one.
            Case {
                name: "restricted candidates, swap-back declined",
                ws: nbhd(&[(3, &[3])]),
                wt: nbhd(&[(4, &[4, 5]), (5, &[4, 5])]),
                start: vec![0, 1, 2, 5, 4, 5],
                want: vec![0, 1, 2, 4, 4, 5],
            },
            // s3 on t5 with W(t5) = {t5}: the way out is the target of its
            // neighbour s2, whose W(t2) = {t2, t3} holds t3.
            Case {
                name: "candidates through a neighbour's target",
                ws: nbhd(&[(3, &[2, 3])]),
                wt: nbhd(&[(5, &[5]), (2, &[2, 3])]),
                start: vec![0, 1, 2, 5, 4, 5],
                want: vec![0, 1, 2, 3, 4, 5],
            },
        ];
        // The premises the outcomes rest on, from d_iso itself.
        let s1_moved = [0, 1, 1, 3, 4, 5];
        assert!(
            d(&s1_moved, 2, 2) < d(&s1_moved, 2, 1),
            "s2 prefers the freed t2"
        );
        let s3_moved = [0, 1, 2, 4, 4, 5];
        assert!(d(&s3_moved, 4, 5) > d(&s3_moved, 4, 4), "s4 keeps t4");
        let start = [0, 1, 2, 5, 4, 5];
        assert!(d(&start, 3, 4) < d(&start, 3, 5) && d(&start, 3, 3) < d(&start, 3, 4));
        for c in cases {
            let mut map = c.start.clone();
            let sweeps = refine(&g, &g, &c.ws, &c.wt, &mut map, 100);
            assert_eq!(map, c.want, "{}", c.name);
            assert!(
                sweeps >= 2,
                "{}: the last sweep must find nothing to do",
                c.name
            );
            assert!(total(&g, &g, &map) < total(&g, &g, &c.start), "{}", c.name);
        }
    }

    #[test]
    fn the_gathered_table_gives_d_iso_bit_for_bit() {
        let (ps, pt) = (Prepared::creature(2), Prepared::creature(5));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.08)),
            pt.sample(Spacing::Radius(0.08)),
        );
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        let mut map: Vec<usize> = (0..gs.n).map(|i| (i * 7 + 2) % gt.n).collect();
        let mut table = Gathered::new(&gt, &map);
        let mut ds = Vec::new();
        for round in 0..gs.n {
            // move one to four pairs (one of them twice, sometimes), as
            // the greedy step does, then read a third of the rows (so the
            // others fall several rounds behind) or, every tenth round,
            // all of them, and check every entry read
            for k in 0..=round % 4 {
                let (l, m) = ((round * 5 + k * k) % gs.n, (round * 3 + k) % gt.n);
                map[l] = m;
                table.set(l, m);
            }
            let targets: Vec<usize> = (0..gt.n)
                .filter(|t| round % 10 == 0 || t % 3 == round % 3)
                .collect();
            let pairs: Vec<(usize, usize)> = map.iter().copied().enumerate().collect();
            let s = round * 11 % gs.n;
            table.d_iso_many(gs.row(s), s, &targets, &mut ds);
            for (&t, d) in targets.iter().zip(&ds) {
                let plain = d_iso(&gs, &gt, &pairs, s, t);
                assert_eq!(d.to_bits(), plain.to_bits(), "round {round}, ({s}, {t})");
            }
            // every length of the last group (full, and short ones summed
            // four lanes wide)
            for len in 1..=targets.len().min(2 * LANES + 1) {
                table.d_iso_many(gs.row(s), s, &targets[..len], &mut ds);
                for (&t, d) in targets[..len].iter().zip(&ds) {
                    let plain = d_iso(&gs, &gt, &pairs, s, t);
                    assert_eq!(d.to_bits(), plain.to_bits(), "round {round}, {len} targets");
                }
            }
        }
    }

    #[test]
    fn the_gathered_table_gives_the_plain_greedy_exactly() {
        // the built-in pair at two spacings, random and nearly right
        // starts, with and without fixed sources
        for (radius, seed) in [(0.1, 3u64), (0.07, 5)] {
            let (ps, pt) = (Prepared::creature(1), Prepared::creature(4));
            let (ss, st) = (
                ps.sample(Spacing::Radius(radius)),
                pt.sample(Spacing::Radius(radius)),
            );
            let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
            let mut s = seed;
            for trial in 0..6 {
                let start: Vec<usize> = (0..ss.len())
                    .map(|i| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        if trial % 2 == 0 {
                            (s >> 33) as usize % st.len()
                        } else {
                            (i + (s >> 60) as usize) % st.len()
                        }
                    })
                    .collect();
                let fixed: Vec<bool> = (0..ss.len()).map(|i| trial >= 4 && i % 5 == 0).collect();
                for (sweeps, sums) in [(1, Sums::Simd), (100, Sums::Simd), (100, Sums::Scalar)] {
                    let (mut fast, mut plain) = (start.clone(), start.clone());
                    let nf = refine_fixed(
                        &gs,
                        &gt,
                        &ss.neighbourhoods,
                        &st.neighbourhoods,
                        &mut fast,
                        &fixed,
                        sweeps,
                        sums,
                    );
                    let np = refine_fixed_plain(
                        &gs,
                        &gt,
                        &ss.neighbourhoods,
                        &st.neighbourhoods,
                        &mut plain,
                        &fixed,
                        sweeps,
                    );
                    assert_eq!(
                        (nf, &fast),
                        (np, &plain),
                        "r {radius}, trial {trial}, {sums:?} sums"
                    );
                    if sweeps == 100 {
                        assert_ne!(fast, start, "trial {trial}: nothing moved");
                    }
                }
            }
        }
    }

    #[test]
    fn a_settled_source_is_revisited_when_its_candidates_or_sums_may_have_changed() {
        let g = segment();
        let w = nbhd(&[]);
        let mut st = Settled::new(&g, &g, 6);
        assert!(!st.still_stays(2, &w[2]), "never evaluated");
        st.stays(2, 0.1);
        assert!(st.still_stays(2, &w[2]), "nothing moved since");
        // a far source moves by one step: every d_iso moves by at most
        // 0.2 / 5 = 0.04, within half the margin
        st.moved(&g, 5, 5, 4);
        assert!(st.still_stays(2, &w[2]));
        // a second such move: 0.08 > 0.1 / 2, the decision may change
        st.moved(&g, 5, 4, 5);
        assert!(!st.still_stays(2, &w[2]));
        // a neighbour's move changes the candidates, however small its drift
        st.stays(2, f64::INFINITY);
        st.moved(&g, 3, 3, 3);
        assert!(!st.still_stays(2, &w[2]), "W(s2) ∋ s3 moved");
        // its own move forgets it
        st.stays(2, f64::INFINITY);
        st.moved(&g, 2, 2, 1);
        assert!(!st.still_stays(2, &w[2]));
    }

    #[test]
    fn skipping_settled_sources_gives_the_plain_greedy_at_many_bases() {
        // many bases: a move's drift bound is small against the margins, so
        // settled sources are skipped (and a neighbour's move, which
        // changes a source's candidates, must still bring it back)
        let (ps, pt) = (Prepared::creature(2), Prepared::creature(3));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.03)),
            pt.sample(Spacing::Radius(0.03)),
        );
        assert!(ss.len() > 300, "{} bases", ss.len());
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        for shift in [0usize, 1, 3] {
            // nearly right (a shifted identity within the common range)
            let start: Vec<usize> = (0..ss.len()).map(|i| (i + shift) % st.len()).collect();
            let (mut fast, mut plain) = (start.clone(), start.clone());
            let (ws, wt) = (&ss.neighbourhoods, &st.neighbourhoods);
            let nf = refine_fixed(&gs, &gt, ws, wt, &mut fast, &[], 100, Sums::Simd);
            let np = refine_fixed_plain(&gs, &gt, ws, wt, &mut plain, &[], 100);
            assert_eq!((nf, &fast), (np, &plain), "shift {shift}");
            assert!(nf > 2, "shift {shift}: {nf} sweeps");
        }
    }

    /// T'(s_i) of SPEC §7 under the map `target_of`, written out from the
    /// definition: ∪ { W(t_r) : (s_p, t_r) ∈ φ, s_p ∈ W(s_i) }.
    fn candidate_set(
        i: usize,
        target_of: &[usize],
        ws: &[Vec<BaseId>],
        wt: &[Vec<BaseId>],
    ) -> std::collections::BTreeSet<usize> {
        (0..target_of.len())
            .filter(|p| ws[i].contains(&BaseId(*p as u32)))
            .flat_map(|p| wt[target_of[p]].iter().map(|t| t.idx()))
            .collect()
    }

    #[test]
    fn greedy_converges_to_a_local_optimum_and_never_raises_d_iso() {
        let (ps, pt) = (Prepared::creature(1), Prepared::creature(3));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.1)),
            pt.sample(Spacing::Radius(0.1)),
        );
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        let mut seed = 11u64;
        let mut moved = 0;
        for trial in 0..12 {
            // random starting maps, from nonsense to nearly right
            let start: Vec<usize> = (0..ss.len())
                .map(|i| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    if trial % 2 == 0 {
                        (seed >> 33) as usize % st.len()
                    } else {
                        i % st.len()
                    }
                })
                .collect();
            let mut map = start.clone();
            let mut before = total(&gs, &gt, &map);
            // one sweep at a time: D_iso must not rise after any sweep
            let mut converged = false;
            for _ in 0..100 {
                let last = map.clone();
                assert_eq!(
                    refine(
                        &gs,
                        &gt,
                        &ss.neighbourhoods,
                        &st.neighbourhoods,
                        &mut map,
                        1
                    ),
                    1
                );
                let after = total(&gs, &gt, &map);
                assert!(
                    after <= before + 1e-12,
                    "trial {trial}: D_iso rose from {before} to {after}"
                );
                before = after;
                if map == last {
                    converged = true;
                    break;
                }
            }
            assert!(converged, "trial {trial}: no convergence in 100 sweeps");
            moved += (0..map.len()).filter(|&i| map[i] != start[i]).count();
            // local optimality: no candidate of T' lowers any pair's d_iso
            let pairs: Vec<(usize, usize)> = map.iter().copied().enumerate().collect();
            for (i, &tj) in map.iter().enumerate() {
                let here = d_iso(&gs, &gt, &pairs, i, tj);
                for t in candidate_set(i, &map, &ss.neighbourhoods, &st.neighbourhoods) {
                    let there = d_iso(&gs, &gt, &pairs, i, t);
                    assert!(
                        there >= here - 1e-12,
                        "trial {trial}: source {i} on {tj} (d_iso {here}) would do better on {t} ({there})"
                    );
                }
            }
        }
        assert!(moved > 0, "the greedy step moved nothing");
    }
}
