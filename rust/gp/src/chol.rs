//! In-place dense Cholesky factorisation and solves on column-major
//! buffers (reused between likelihood evaluations to avoid allocation).

/// Factorises the symmetric matrix in `a` (column-major n × n, lower
/// triangle read) into L (lower triangle written). Returns false when a
/// pivot is not positive and finite.
pub(crate) fn factor(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        // a[j.., j] -= Σ_{k<j} L[j,k] L[j.., k]  (left-looking, contiguous columns)
        for k in 0..j {
            let f = a[k * n + j];
            if f != 0.0 {
                let (left, right) = a.split_at_mut(j * n);
                let colk = &left[k * n + j..k * n + n];
                let colj = &mut right[j..n];
                for (cj, ck) in colj.iter_mut().zip(colk) {
                    *cj -= f * ck;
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

/// Writes (L Lᵀ)⁻¹ into `out` (column-major n × n, full).
pub(crate) fn inverse(l: &[f64], n: usize, out: &mut [f64]) {
    // Column j of the inverse: solve L z = e_j (z zero above j), then Lᵀ x = z.
    for j in 0..n {
        let col = &mut out[j * n..(j + 1) * n];
        col.iter_mut().for_each(|v| *v = 0.0);
        col[j] = 1.0;
        // forward from j
        for c in j..n {
            let xc = col[c] / l[c * n + c];
            col[c] = xc;
            if xc != 0.0 {
                let lc = &l[c * n + c + 1..c * n + n];
                for (bi, li) in col[c + 1..n].iter_mut().zip(lc) {
                    *bi -= xc * li;
                }
            }
        }
        // backward; only rows >= j are needed (symmetry fills the rest)
        for i in (j..n).rev() {
            let lc = &l[i * n + i + 1..i * n + n];
            let s: f64 = lc.iter().zip(&col[i + 1..n]).map(|(a, c)| a * c).sum();
            col[i] = (col[i] - s) / l[i * n + i];
        }
    }
    // Mirror the lower triangle into the upper.
    for j in 0..n {
        for i in 0..j {
            out[j * n + i] = out[i * n + j];
        }
    }
}
