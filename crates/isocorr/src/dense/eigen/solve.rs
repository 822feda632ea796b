//! The shift-invert operator's triangular solves with the right-hand sides
//! interleaved: `x ← D Pᵀ L⁻ᵀ L⁻¹ P D x` for faer's simplicial Cholesky
//! factor `P (W + σM) Pᵀ = L Lᵀ` (D = M^½, P the fill-reducing
//! permutation), on a block of b ≤ [`MAX_BLOCK`] columns.
//!
//! Why hand-written rather than faer's `LltRef::solve_in_place`: faer's
//! simplicial solve walks the b column-major right-hand sides with scalar
//! code (4 scattered loads per factor entry, a division per diagonal
//! entry), plus two permuted copies and our two scaling passes; in the
//! profile of `match --dense` the solves were ≈ 11 % of all CPU time. Here
//! the permutation and the scaling are fused into one gather and one
//! scatter, and the block is stored row-interleaved (`[f64; b]` per row),
//! so each factor entry updates b contiguous values (one SIMD operation at
//! b = 4). The arithmetic is the same substitution, so the result agrees
//! with faer's to rounding (tested).

use pulp::Arch;

/// Widest block the interleaved solve takes.
pub const MAX_BLOCK: usize = 8;

/// The simplicial factor's pattern, its reciprocal diagonal and the
/// permutation, kept beside faer's factor values.
#[derive(Debug, Clone)]
pub struct Interleaved {
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
    inv_diag: Vec<f64>,
    /// `fwd[i]` = the original row at position i of the factor's ordering.
    fwd: Vec<u32>,
}

impl Interleaved {
    /// From a simplicial factor's column pointers and row indices (each
    /// column's diagonal entry first, as faer stores it), its values, and
    /// the forward permutation (`None`: identity).
    pub fn new(col_ptr: &[u32], row_idx: &[u32], values: &[f64], fwd: Option<&[u32]>) -> Self {
        let n = col_ptr.len() - 1;
        let inv_diag = (0..n)
            .map(|j| {
                let p = col_ptr[j] as usize;
                debug_assert_eq!(row_idx[p] as usize, j, "diagonal first");
                1.0 / values[p]
            })
            .collect();
        Interleaved {
            col_ptr: col_ptr.to_vec(),
            row_idx: row_idx.to_vec(),
            inv_diag,
            fwd: match fwd {
                Some(f) => f.to_vec(),
                None => (0..n as u32).collect(),
            },
        }
    }

    /// `x[a] ← D Pᵀ L⁻ᵀ L⁻¹ P D x[a]` for each column `x[a]` (all of
    /// length n); `values` are the factor's values, `d` the scaling D.
    pub fn apply(&self, values: &[f64], d: &[f64], x: &mut [&mut [f64]]) {
        macro_rules! go {
            ($b:literal) => {
                Arch::new().dispatch(|| self.apply_b::<$b>(values, d, x))
            };
        }
        match x.len() {
            0 => {}
            1 => go!(1),
            2 => go!(2),
            3 => go!(3),
            4 => go!(4),
            5 => go!(5),
            6 => go!(6),
            7 => go!(7),
            8 => go!(8),
            b => panic!("interleaved solve of {b} columns (at most {MAX_BLOCK})"),
        }
    }

    #[inline(always)]
    fn apply_b<const B: usize>(&self, values: &[f64], d: &[f64], x: &mut [&mut [f64]]) {
        let (cp, ri) = (&self.col_ptr, &self.row_idx);
        let mut buf: Vec<[f64; B]> = self
            .fwd
            .iter()
            .map(|&f| {
                let f = f as usize;
                std::array::from_fn(|a| x[a][f] * d[f])
            })
            .collect();
        // L y = b, column by column
        for j in 0..buf.len() {
            let (p0, p1) = (cp[j] as usize, cp[j + 1] as usize);
            let r = self.inv_diag[j];
            let yj = buf[j].map(|v| v * r);
            buf[j] = yj;
            for (&i, &l) in ri[p0 + 1..p1].iter().zip(&values[p0 + 1..p1]) {
                let t = &mut buf[i as usize];
                for a in 0..B {
                    t[a] -= l * yj[a];
                }
            }
        }
        // Lᵀ z = y, backwards
        for j in (0..buf.len()).rev() {
            let (p0, p1) = (cp[j] as usize, cp[j + 1] as usize);
            let s = dot_rows(buf[j], &buf, &ri[p0 + 1..p1], &values[p0 + 1..p1]);
            let r = self.inv_diag[j];
            buf[j] = s.map(|v| v * r);
        }
        for (row, &f) in buf.iter().zip(&self.fwd) {
            let f = f as usize;
            for a in 0..B {
                x[a][f] = row[a] * d[f];
            }
        }
    }
}

/// `s − Σ_q vals[q] · buf[idx[q]]`, with two partial sums (halves the
/// dependency chain of the additions; a row or column of the factor has
/// ≈ 25 entries).
#[inline(always)]
fn dot_rows<const B: usize>(
    mut s: [f64; B],
    buf: &[[f64; B]],
    idx: &[u32],
    vals: &[f64],
) -> [f64; B] {
    let mut s2 = [0.0; B];
    let mut pairs = idx.chunks_exact(2).zip(vals.chunks_exact(2));
    for (i2, l2) in &mut pairs {
        let (t0, t1) = (&buf[i2[0] as usize], &buf[i2[1] as usize]);
        for a in 0..B {
            s[a] -= l2[0] * t0[a];
            s2[a] += l2[1] * t1[a];
        }
    }
    if idx.len() % 2 == 1 {
        let t = &buf[idx[idx.len() - 1] as usize];
        let l = vals[vals.len() - 1];
        for a in 0..B {
            s[a] -= l * t[a];
        }
    }
    for a in 0..B {
        s[a] -= s2[a];
    }
    s
}
