//! Block Gram–Schmidt kernels of the eigen-solve ([`super::eigen`]):
//! `c = Vᵀ Y` and `Y ← Y − V c` for a tall basis V (n × m, m up to a few
//! hundred) and a narrow block Y (n × b, b ≤ 8).
//!
//! Why hand-written rather than faer's `matmul`: with b = 4 both products
//! are matrix–vector-like (one operand four columns wide), and faer's gemm
//! packs the n × m basis into its panel layout on every call — in the
//! profile of `match --dense` the packing alone was ≈ 9 % of all CPU time
//! and the microkernel another 17 %, i.e. every product read V once to pack
//! it and once more from the packed copy. These kernels read each column of
//! V exactly once per product, in row chunks of [`CHUNK`] rows so that the
//! chunk of Y stays in L1 while V streams past it; SIMD through `pulp`
//! (runtime dispatch; faer's own SIMD layer).
//!
//! Deterministic: single-threaded, and the summation order depends only on
//! n, m, b and the SIMD width of the machine (the same for any thread
//! count).

use pulp::{Arch, Simd, WithSimd};

/// Rows per chunk: Y's chunk (CHUNK × b doubles, 16 KiB at b = 4) stays in
/// L1 while each basis column's chunk (4 KiB) streams through once.
const CHUNK: usize = 512;

/// Largest block width the SIMD kernels take; wider blocks use the scalar
/// reference path (correct, slower).
pub const MAX_SIMD_BLOCK: usize = 8;

/// `c[i + a·m] = Σ_r basis[i][r] · y[a][r]` (c is m × b, column-major;
/// overwritten). All slices have the same length n.
pub fn dots(basis: &[&[f64]], y: &[&[f64]], c: &mut [f64]) {
    let m = basis.len();
    let b = y.len();
    assert_eq!(c.len(), m * b, "c must be m × b");
    c.fill(0.0);
    if m == 0 || b == 0 {
        return;
    }
    let n = y[0].len();
    assert!(
        basis.iter().all(|v| v.len() == n) && y.iter().all(|v| v.len() == n),
        "every column must have n rows"
    );
    macro_rules! go {
        ($b:literal) => {
            Arch::new().dispatch(Dots::<$b> {
                basis,
                y: std::array::from_fn(|a| y[a]),
                c,
            })
        };
    }
    match b {
        1 => go!(1),
        2 => go!(2),
        3 => go!(3),
        4 => go!(4),
        5 => go!(5),
        6 => go!(6),
        7 => go!(7),
        8 => go!(8),
        _ => dots_scalar(basis, y, c),
    }
}

/// `y[a][r] -= Σ_i basis[i][r] · c[i + a·m]` (c is m × b, column-major).
pub fn subtract(basis: &[&[f64]], c: &[f64], y: &mut [&mut [f64]]) {
    let m = basis.len();
    let b = y.len();
    assert_eq!(c.len(), m * b, "c must be m × b");
    if m == 0 || b == 0 {
        return;
    }
    let n = y[0].len();
    assert!(
        basis.iter().all(|v| v.len() == n) && y.iter().all(|v| v.len() == n),
        "every column must have n rows"
    );
    macro_rules! go {
        ($b:literal) => {{
            let mut it = y.iter_mut();
            Arch::new().dispatch(Subtract::<$b> {
                basis,
                c,
                y: std::array::from_fn(|_| &mut **it.next().expect("b columns")),
            })
        }};
    }
    match b {
        1 => go!(1),
        2 => go!(2),
        3 => go!(3),
        4 => go!(4),
        5 => go!(5),
        6 => go!(6),
        7 => go!(7),
        8 => go!(8),
        _ => subtract_scalar(basis, c, y),
    }
}

/// Euclidean norm of `x` (plain sum of squares: faer's `norm_l2` scales
/// against overflow and measured ≈ 20 % of the eigen-solve for two dozen
/// n-vectors per block; Krylov vectors here are O(1) to O(area), far from
/// overflow).
pub fn norm(x: &[f64]) -> f64 {
    Arch::new().dispatch(SumSq(x)).sqrt()
}

struct SumSq<'a>(&'a [f64]);

impl WithSimd for SumSq<'_> {
    type Output = f64;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> f64 {
        let (h, t) = S::as_simd_f64s(self.0);
        let mut acc = [simd.splat_f64s(0.0); 4];
        let mut it = h.chunks_exact(4);
        for q in &mut it {
            for l in 0..4 {
                acc[l] = simd.mul_add_f64s(q[l], q[l], acc[l]);
            }
        }
        for (l, &x) in it.remainder().iter().enumerate() {
            acc[l] = simd.mul_add_f64s(x, x, acc[l]);
        }
        let s = simd.add_f64s(simd.add_f64s(acc[0], acc[1]), simd.add_f64s(acc[2], acc[3]));
        simd.reduce_sum_f64s(s) + t.iter().map(|x| x * x).sum::<f64>()
    }
}

/// Reference for [`dots`] (blocks wider than [`MAX_SIMD_BLOCK`], tests).
pub fn dots_scalar(basis: &[&[f64]], y: &[&[f64]], c: &mut [f64]) {
    let m = basis.len();
    for (a, ya) in y.iter().enumerate() {
        for (i, vi) in basis.iter().enumerate() {
            c[i + a * m] = vi.iter().zip(ya.iter()).map(|(p, q)| p * q).sum();
        }
    }
}

/// Reference for [`subtract`] (blocks wider than [`MAX_SIMD_BLOCK`], tests).
pub fn subtract_scalar(basis: &[&[f64]], c: &[f64], y: &mut [&mut [f64]]) {
    let m = basis.len();
    for (a, ya) in y.iter_mut().enumerate() {
        for (i, vi) in basis.iter().enumerate() {
            let s = c[i + a * m];
            for (p, q) in ya.iter_mut().zip(vi.iter()) {
                *p -= s * q;
            }
        }
    }
}

struct Dots<'a, const B: usize> {
    basis: &'a [&'a [f64]],
    y: [&'a [f64]; B],
    c: &'a mut [f64],
}

impl<const B: usize> WithSimd for Dots<'_, B> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Dots { basis, y, c } = self;
        let m = basis.len();
        let n = y[0].len();
        let zero = simd.splat_f64s(0.0);
        let mut r0 = 0;
        while r0 < n {
            let r1 = (r0 + CHUNK).min(n);
            let yc: [(&[S::f64s], &[f64]); B] =
                std::array::from_fn(|a| S::as_simd_f64s(&y[a][r0..r1]));
            // two basis columns at a time: 2·B independent accumulators
            let mut i = 0;
            while i < m {
                let two = i + 1 < m;
                let (v0h, v0t) = S::as_simd_f64s(&basis[i][r0..r1]);
                let (v1h, v1t) = S::as_simd_f64s(&basis[if two { i + 1 } else { i }][r0..r1]);
                let mut acc0 = [zero; B];
                let mut acc1 = [zero; B];
                for (p, (&x0, &x1)) in v0h.iter().zip(v1h.iter()).enumerate() {
                    for a in 0..B {
                        let ya = yc[a].0[p];
                        acc0[a] = simd.mul_add_f64s(x0, ya, acc0[a]);
                        acc1[a] = simd.mul_add_f64s(x1, ya, acc1[a]);
                    }
                }
                for a in 0..B {
                    let yt = yc[a].1;
                    let t0: f64 = v0t.iter().zip(yt).map(|(p, q)| p * q).sum();
                    let t1: f64 = v1t.iter().zip(yt).map(|(p, q)| p * q).sum();
                    c[i + a * m] += simd.reduce_sum_f64s(acc0[a]) + t0;
                    if two {
                        c[i + 1 + a * m] += simd.reduce_sum_f64s(acc1[a]) + t1;
                    }
                }
                i += 2;
            }
            r0 = r1;
        }
    }
}

struct Subtract<'a, const B: usize> {
    basis: &'a [&'a [f64]],
    c: &'a [f64],
    y: [&'a mut [f64]; B],
}

impl<const B: usize> WithSimd for Subtract<'_, B> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Subtract { basis, c, mut y } = self;
        let m = basis.len();
        let n = y[0].len();
        let mut r0 = 0;
        while r0 < n {
            let r1 = (r0 + CHUNK).min(n);
            let mut yc: [(&mut [S::f64s], &mut [f64]); B] = {
                let mut it = y.iter_mut();
                std::array::from_fn(|_| {
                    S::as_mut_simd_f64s(&mut it.next().expect("B columns")[r0..r1])
                })
            };
            // two basis columns per sweep over Y's chunk: each Y vector is
            // loaded and stored once for two updates
            let mut i = 0;
            while i < m {
                let two = i + 1 < m;
                let j = if two { i + 1 } else { i };
                let (v0h, v0t) = S::as_simd_f64s(&basis[i][r0..r1]);
                let (v1h, v1t) = S::as_simd_f64s(&basis[j][r0..r1]);
                let c0: [f64; B] = std::array::from_fn(|a| -c[i + a * m]);
                let c1: [f64; B] = std::array::from_fn(|a| if two { -c[j + a * m] } else { 0.0 });
                let s0 = c0.map(|x| simd.splat_f64s(x));
                let s1 = c1.map(|x| simd.splat_f64s(x));
                for (p, (&x0, &x1)) in v0h.iter().zip(v1h.iter()).enumerate() {
                    for a in 0..B {
                        let q = &mut yc[a].0[p];
                        *q = simd.mul_add_f64s(s1[a], x1, simd.mul_add_f64s(s0[a], x0, *q));
                    }
                }
                for (a, (_, yt)) in yc.iter_mut().enumerate() {
                    for ((q, &x0), &x1) in yt.iter_mut().zip(v0t).zip(v1t) {
                        *q = f64::mul_add(c1[a], x1, f64::mul_add(c0[a], x0, *q));
                    }
                }
                i += 2;
            }
            r0 = r1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn columns(n: usize, m: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut s = seed;
        (0..m)
            .map(|_| {
                (0..n)
                    .map(|_| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn kernels_agree_with_the_scalar_reference() {
        // sizes not multiples of the SIMD width, the chunk or 2 columns
        for &(n, m, b) in &[
            (1037, 9, 4),
            (3, 5, 1),
            (513, 1, 3),
            (2000, 12, 8),
            (700, 6, 11),
        ] {
            let v = columns(n, m, 1);
            let y = columns(n, b, 2);
            let vr: Vec<&[f64]> = v.iter().map(|x| x.as_slice()).collect();
            let yr: Vec<&[f64]> = y.iter().map(|x| x.as_slice()).collect();
            let mut c = vec![7.0; m * b];
            let mut want = vec![0.0; m * b];
            dots(&vr, &yr, &mut c);
            dots_scalar(&vr, &yr, &mut want);
            for (g, w) in c.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-12 * n as f64,
                    "dots {g} vs {w} (n {n}, m {m}, b {b})"
                );
            }
            let mut y1 = y.clone();
            let mut y2 = y.clone();
            let mut r1: Vec<&mut [f64]> = y1.iter_mut().map(|x| x.as_mut_slice()).collect();
            let mut r2: Vec<&mut [f64]> = y2.iter_mut().map(|x| x.as_mut_slice()).collect();
            subtract(&vr, &want, &mut r1);
            subtract_scalar(&vr, &want, &mut r2);
            for (p, q) in y1.iter().flatten().zip(y2.iter().flatten()) {
                assert!(
                    (p - q).abs() <= 1e-12 * m as f64,
                    "subtract {p} vs {q} (n {n}, m {m}, b {b})"
                );
            }
            for col in &y {
                let want = col.iter().map(|x| x * x).sum::<f64>().sqrt();
                assert!((norm(col) - want).abs() <= 1e-13 * want);
            }
            // and it did subtract: y changed wherever c was non-zero
            assert!(y1
                .iter()
                .flatten()
                .zip(y.iter().flatten())
                .any(|(p, q)| p != q));
        }
    }
}
