//! Dense Cholesky factorisation, solves and inverse on column-major
//! buffers (reused between likelihood evaluations). The O(n³) parts are
//! blocked so that nalgebra's `gemm` (matrixmultiply) does most flops.

use nalgebra::{Dyn, MatrixView, MatrixViewMut};

const NB: usize = 48;

type V<'a> = MatrixView<'a, f64, Dyn, Dyn, Dyn, Dyn>;
type VM<'a> = MatrixViewMut<'a, f64, Dyn, Dyn, Dyn, Dyn>;

fn view(data: &[f64], r: usize, c: usize, rs: usize, cs: usize) -> V<'_> {
    V::from_slice_with_strides_generic(data, Dyn(r), Dyn(c), Dyn(rs), Dyn(cs))
}
fn view_mut(data: &mut [f64], r: usize, c: usize, rs: usize, cs: usize) -> VM<'_> {
    VM::from_slice_with_strides_generic(data, Dyn(r), Dyn(c), Dyn(rs), Dyn(cs))
}

/// C = alpha A B + beta C for strided column-major blocks (A m × k, B k × c).
/// Large blocks go to nalgebra's gemm (matrixmultiply); small ones use a
/// plain loop (nalgebra's small-size fallback mishandles strided views).
#[allow(clippy::too_many_arguments)]
fn gemm(
    alpha: f64,
    a: &[f64],
    (ars, acs): (usize, usize),
    b: &[f64],
    (brs, bcs): (usize, usize),
    beta: f64,
    c: &mut [f64],
    ccs: usize,
    (m, k, nc): (usize, usize, usize),
) {
    if m > 8 && k > 8 && nc > 8 {
        let av = view(a, m, k, ars, acs);
        let bv = view(b, k, nc, brs, bcs);
        let mut cv = view_mut(c, m, nc, 1, ccs);
        cv.gemm(alpha, &av, &bv, beta);
        return;
    }
    for j in 0..nc {
        for i in 0..m {
            let mut s = 0.0;
            for p in 0..k {
                s += a[i * ars + p * acs] * b[p * brs + j * bcs];
            }
            let cij = &mut c[i + j * ccs];
            *cij = alpha * s + if beta == 0.0 { 0.0 } else { beta * *cij };
        }
    }
}

/// Factorises the symmetric matrix in `a` (column-major n × n, lower
/// triangle read) into L (lower triangle written; the upper triangle is
/// scratch). Returns false when a pivot is not positive and finite.
pub(crate) fn factor(a: &mut [f64], n: usize) -> bool {
    let mut k = 0;
    while k < n {
        let kb = NB.min(n - k);
        // Panel k..k+kb, left-looking within the panel (rows j..n).
        for j in k..k + kb {
            for p in k..j {
                let f = a[p * n + j];
                if f != 0.0 {
                    let (left, right) = a.split_at_mut(j * n);
                    let colp = &left[p * n + j..p * n + n];
                    let colj = &mut right[j..n];
                    for (cj, cp) in colj.iter_mut().zip(colp) {
                        *cj -= f * cp;
                    }
                }
            }
            let d = a[j * n + j];
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            let s = d.sqrt();
            a[j * n + j] = s;
            let inv = 1.0 / s;
            for v in &mut a[j * n + j + 1..j * n + n] {
                *v *= inv;
            }
        }
        // Trailing update A22 -= A21 A21ᵀ.
        let r0 = k + kb;
        if r0 < n {
            let r = n - r0;
            let (left, right) = a.split_at_mut(r0 * n);
            let a21 = &left[k * n + r0..];
            gemm(
                -1.0,
                a21,
                (1, n),
                a21,
                (n, 1),
                1.0,
                &mut right[r0..],
                n,
                (r, kb, r),
            );
        }
        k += kb;
    }
    true
}

/// Solves L x = b in place (L from [`factor`]).
pub(crate) fn solve_l(l: &[f64], n: usize, b: &mut [f64]) {
    for j in 0..n {
        let xj = b[j] / l[j * n + j];
        b[j] = xj;
        if xj != 0.0 {
            let col = &l[j * n + j + 1..j * n + n];
            for (bi, li) in b[j + 1..n].iter_mut().zip(col) {
                *bi -= xj * li;
            }
        }
    }
}

/// Solves Lᵀ x = b in place.
pub(crate) fn solve_lt(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        let col = &l[i * n + i + 1..i * n + n];
        let s: f64 = col.iter().zip(&b[i + 1..n]).map(|(a, c)| a * c).sum();
        b[i] = (b[i] - s) / l[i * n + i];
    }
}

/// Solves L X = B in place for many right-hand sides: `b` is n × m
/// column-major (leading dimension n). Blocked by rows so that the bulk of
/// the work (the updates below each diagonal block) runs through gemm; one
/// call on m columns is much faster than m calls of [`solve_l`].
pub(crate) fn solve_l_multi(l: &[f64], n: usize, b: &mut [f64], m: usize) {
    if m == 0 || n == 0 {
        return;
    }
    let mut tmp: Vec<f64> = Vec::with_capacity(NB * m);
    let mut i0 = 0;
    while i0 < n {
        let ib = NB.min(n - i0);
        // Diagonal block: forward substitution, column by column.
        for c in 0..m {
            let col = c * n;
            for i in i0..i0 + ib {
                let v = b[col + i] / l[i * n + i];
                b[col + i] = v;
                if v != 0.0 {
                    for q in i + 1..i0 + ib {
                        b[col + q] -= v * l[i * n + q];
                    }
                }
            }
        }
        // B[r0.., :] −= L[r0.., I] B[I, :] (B[I, :] copied: same columns).
        let r0 = i0 + ib;
        if r0 < n {
            tmp.clear();
            for c in 0..m {
                tmp.extend_from_slice(&b[c * n + i0..c * n + i0 + ib]);
            }
            gemm(
                -1.0,
                &l[i0 * n + r0..],
                (1, n),
                &tmp,
                (1, ib),
                1.0,
                &mut b[r0..],
                n,
                (n - r0, ib, m),
            );
        }
        i0 += ib;
    }
}

/// Writes the lower triangle (and diagonal) of (L Lᵀ)⁻¹ into `out`
/// (column-major n × n); `x` is scratch for L⁻¹. Upper triangle undefined.
pub(crate) fn inverse_lower(l: &[f64], n: usize, x: &mut Vec<f64>, out: &mut Vec<f64>) {
    x.clear();
    x.resize(n * n, 0.0);
    out.clear();
    out.resize(n * n, 0.0);
    // X = L⁻¹ by block columns: X[:, J] solves L X[:, J] = E[:, J].
    let mut j0 = 0;
    while j0 < n {
        let jb = NB.min(n - j0);
        for c in 0..jb {
            x[(j0 + c) * n + j0 + c] = 1.0;
        }
        let mut i0 = j0;
        while i0 < n {
            let ib = NB.min(n - i0);
            // X[I, J] = L_II⁻¹ B[I, J] (forward substitution, column by column).
            for c in 0..jb {
                let col = (j0 + c) * n;
                for i in i0..i0 + ib {
                    let v = x[col + i] / l[i * n + i];
                    x[col + i] = v;
                    if v != 0.0 {
                        for q in i + 1..i0 + ib {
                            x[col + q] -= v * l[i * n + q];
                        }
                    }
                }
            }
            // B[I+1.., J] -= L[I+1.., I] X[I, J].
            let r0 = i0 + ib;
            if r0 < n {
                let r = n - r0;
                let xb = &mut x[j0 * n..];
                // X[I, J] and X[r0.., J] live in the same columns: copy the small block.
                let mut xij = Vec::with_capacity(ib * jb);
                for c in 0..jb {
                    xij.extend_from_slice(&xb[c * n + i0..c * n + i0 + ib]);
                }
                gemm(
                    -1.0,
                    &l[i0 * n + r0..],
                    (1, n),
                    &xij,
                    (1, ib),
                    1.0,
                    &mut xb[r0..],
                    n,
                    (r, ib, jb),
                );
            }
            i0 += ib;
        }
        j0 += jb;
    }
    // Lower triangle of XᵀX by block columns: out[j0.., J] = X[j0.., j0..]ᵀ X[j0.., J].
    let mut j0 = 0;
    while j0 < n {
        let jb = NB.min(n - j0);
        let r = n - j0;
        let xs = &x[j0 * n + j0..];
        gemm(
            1.0,
            xs,
            (n, 1),
            xs,
            (1, n),
            0.0,
            &mut out[j0 * n + j0..],
            n,
            (r, r, jb),
        );
        j0 += jb;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn blocked_factor_and_inverse_match_nalgebra() {
        for &n in &[1usize, 5, 47, 48, 49, 130] {
            // SPD: B Bᵀ + n I with a deterministic B.
            let b =
                DMatrix::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 13) % 17) as f64 / 17.0 - 0.4);
            let a = &b * b.transpose() + DMatrix::<f64>::identity(n, n) * n as f64;
            let mut buf: Vec<f64> = a.as_slice().to_vec();
            assert!(factor(&mut buf, n));
            let reference = a.clone().cholesky().unwrap();
            let lr = reference.l();
            for j in 0..n {
                for i in j..n {
                    assert!(
                        (buf[j * n + i] - lr[(i, j)]).abs() < 1e-12 * n as f64,
                        "L[{i},{j}] n={n}"
                    );
                }
            }
            let (mut x, mut inv) = (Vec::new(), Vec::new());
            inverse_lower(&buf, n, &mut x, &mut inv);
            let ir = reference.inverse();
            for j in 0..n {
                for i in j..n {
                    assert!(
                        (inv[j * n + i] - ir[(i, j)]).abs() < 1e-12,
                        "inv[{i},{j}] n={n}"
                    );
                }
            }
            // Many right-hand sides at once equal one-by-one solves.
            let m = 7;
            let rhs: Vec<f64> = (0..n * m).map(|i| ((i * 3) as f64).cos()).collect();
            let mut multi = rhs.clone();
            solve_l_multi(&buf, n, &mut multi, m);
            for c in 0..m {
                let mut one = rhs[c * n..(c + 1) * n].to_vec();
                solve_l(&buf, n, &mut one);
                for i in 0..n {
                    assert!(
                        (multi[c * n + i] - one[i]).abs() < 1e-12,
                        "multi[{i},{c}] n={n}"
                    );
                }
            }
            let mut v: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
            let want = reference.solve(&nalgebra::DVector::from_vec(v.clone()));
            solve_l(&buf, n, &mut v);
            solve_lt(&buf, n, &mut v);
            for i in 0..n {
                assert!((v[i] - want[i]).abs() < 1e-12);
            }
        }
    }
}
