//! The moments a node returns for a Gaussian input.

use crate::error::{Error, Result};
use crate::scalar::Scalar;
use nalgebra::{DMatrix, DVector};

/// Moments of y = f(x) for x ~ N(m, Σ): E\[y\], Cov\[y\] and the input-output term
/// `C = Σ⁻¹ Cov[x, y]` (PILCO's `V`/`C`).
///
/// `C` is returned instead of Cov[x, y] because it never needs Σ⁻¹: for Gaussian x,
/// Stein's lemma gives C = E[∂f/∂x]ᵀ, which every exact node computes directly, and the
/// append rule only ever needs Cov[z, x]·C. Multiply by Σ to get Cov[x, y].
#[derive(Debug, Clone, PartialEq)]
pub struct Moments<T: Scalar> {
    /// E\[y\], length E.
    pub mean: DVector<T>,
    /// Cov\[y\], E×E.
    pub cov: DMatrix<T>,
    /// Σ⁻¹ Cov[x, y], D×E.
    pub io: DMatrix<T>,
}

impl<T: Scalar> Moments<T> {
    /// The flat vector `[mean; vec(cov); vec(io)]` (column-major), the row order of
    /// every moment Jacobian in propel.
    pub fn flatten(&self) -> Vec<T> {
        self.mean
            .iter()
            .chain(self.cov.iter())
            .chain(self.io.iter())
            .copied()
            .collect()
    }

    /// Inverse of [`flatten`](Self::flatten) for input dimension `d`, output `e`; an
    /// error unless `flat` has exactly e + e² + d·e entries.
    pub fn unflatten(flat: &[T], d: usize, e: usize) -> Result<Self> {
        let want = e + e * e + d * e;
        if flat.len() != want {
            return Err(Error::dims(
                "flattened moments (E + E² + D·E)",
                want,
                flat.len(),
            ));
        }
        Ok(Moments {
            mean: DVector::from_column_slice(&flat[..e]),
            cov: DMatrix::from_column_slice(e, e, &flat[e..e + e * e]),
            io: DMatrix::from_column_slice(d, e, &flat[e + e * e..]),
        })
    }

    /// Cov[x, y] = Σ C for the input covariance `s`.
    pub fn cross_cov(&self, s: &DMatrix<T>) -> DMatrix<T> {
        s * &self.io
    }

    /// Real parts.
    pub fn re(&self) -> Moments<f64> {
        Moments {
            mean: self.mean.map(|x| x.re()),
            cov: self.cov.map(|x| x.re()),
            io: self.io.map(|x| x.re()),
        }
    }
}

/// The append rule over any scalar: the joint of z ~ N(`mean`, `cov`) and the outputs y
/// of a node that read x = z\[`indices`\] and returned `y` for N(x): mean `[μ; M]`,
/// covariance `[[Σ, Σ[:, idx] C], [·ᵀ, S]]`. Indices must be in range (checked by
/// callers).
pub fn append_moments<T: Scalar>(
    mean: &DVector<T>,
    cov: &DMatrix<T>,
    indices: &[usize],
    y: &Moments<T>,
) -> (DVector<T>, DMatrix<T>) {
    let d = mean.len();
    let e = y.mean.len();
    let cols = DMatrix::from_fn(d, indices.len(), |i, k| cov[(i, indices[k])]);
    let cross = cols * &y.io;
    let mut m = DVector::zeros(d + e);
    m.rows_mut(0, d).copy_from(mean);
    m.rows_mut(d, e).copy_from(&y.mean);
    let mut s = DMatrix::zeros(d + e, d + e);
    s.view_mut((0, 0), (d, d)).copy_from(cov);
    s.view_mut((0, d), (d, e)).copy_from(&cross);
    s.view_mut((d, 0), (e, d)).copy_from(&cross.transpose());
    s.view_mut((d, d), (e, e)).copy_from(&y.cov);
    (m, s)
}

/// The reverse of [`append_moments`] for the adjoints `mean_bar`, `cov_bar` of the
/// joint `[μ; M]`, `[[Σ, Σ[:, idx] C], [·ᵀ, S]]` (d + e entries): returns the
/// adjoints of z's mean and covariance through the append rule alone, and the output
/// adjoint (M̄, S̄, C̄) to hand to the node's own adjoint, whose input adjoint the
/// caller then adds at `indices`. `cols` is Σ[:, idx] (d × indices) and `io` the
/// node's C. The covariance adjoint is not symmetrised. An error when the shapes do
/// not fit together or an index is outside z.
pub fn append_adjoint(
    cols: &DMatrix<f64>,
    io: &DMatrix<f64>,
    indices: &[usize],
    mean_bar: &DVector<f64>,
    cov_bar: &DMatrix<f64>,
) -> Result<(DVector<f64>, DMatrix<f64>, Moments<f64>)> {
    let d = cols.nrows();
    let e = io.ncols();
    for (what, want, got) in [
        (
            "append adjoint: Σ[:, idx] columns (= indices)",
            indices.len(),
            cols.ncols(),
        ),
        (
            "append adjoint: C rows (= indices)",
            indices.len(),
            io.nrows(),
        ),
        ("append adjoint: joint mean adjoint", d + e, mean_bar.len()),
        (
            "append adjoint: joint covariance adjoint rows",
            d + e,
            cov_bar.nrows(),
        ),
        (
            "append adjoint: joint covariance adjoint columns",
            d + e,
            cov_bar.ncols(),
        ),
    ] {
        if want != got {
            return Err(Error::dims(what, want, got));
        }
    }
    if let Some(&i) = indices.iter().find(|&&i| i >= d) {
        return Err(Error::invalid(
            "append adjoint index",
            format!("{i} outside 0..{d}"),
        ));
    }
    let x_bar = cov_bar.view((0, d), (d, e)) + cov_bar.view((d, 0), (e, d)).transpose();
    let out = Moments {
        mean: mean_bar.rows(d, e).into_owned(),
        cov: cov_bar.view((d, d), (e, e)).into_owned(),
        io: cols.transpose() * &x_bar,
    };
    let cross_bar = &x_bar * io.transpose();
    let mut z_cov = cov_bar.view((0, 0), (d, d)).into_owned();
    for (kk, &i) in indices.iter().enumerate() {
        for row in 0..d {
            z_cov[(row, i)] += cross_bar[(row, kk)];
        }
    }
    Ok((mean_bar.rows(0, d).into_owned(), z_cov, out))
}
