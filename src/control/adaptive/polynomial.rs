//! Polynomials in the base parameters b (p unknowns) of total degree ≤ n, with
//! coefficients of any scalar: the over-parametrisation of Section 4.2.1.
//!
//! D = Σ_k b_k D_k(q) is linear in b, so det D, adj D and adj D (K(q2 − q1) − C q̇1 − g)
//! are polynomials in b of degree ≤ n whose coefficients are functions of the state. The
//! paper estimates every monomial of b as an unknown of its own ("the price to pay is an
//! overparametrization"); here the coefficients are computed from the regressor columns
//! D_k, C_k, g_k by polynomial arithmetic, never written out by hand. Coefficients of
//! dual-number type carry their time derivatives, so that d/dt det D comes for free.

use std::collections::HashMap;

use nalgebra::{SMatrix, SVector};

use crate::scalar::Real;

/// The monomials of degree ≤ n in p unknowns, indexed by degree, then lexicographically
/// by their sorted factors: index 0 is the constant 1, indices 1..=p are b_1..b_p.
#[derive(Clone, Debug, PartialEq)]
pub struct Monomials {
    /// Sorted factor indices of each monomial.
    factors: Vec<Vec<usize>>,
    /// `times[k * len + m]`: the index of b_k · monomial m, `usize::MAX` past degree n.
    times: Vec<usize>,
    /// p.
    unknowns: usize,
}

impl Monomials {
    /// All monomials of degree ≤ `degree` in `unknowns` variables.
    pub fn new(unknowns: usize, degree: usize) -> Monomials {
        let mut factors = vec![Vec::new()];
        let mut last = vec![Vec::<usize>::new()];
        for _ in 0..degree {
            let mut next = Vec::new();
            for m in &last {
                for k in m.last().copied().unwrap_or(0)..unknowns {
                    let mut f = m.clone();
                    f.push(k);
                    next.push(f);
                }
            }
            factors.extend(next.iter().cloned());
            last = next;
        }
        let index: HashMap<&[usize], usize> = factors
            .iter()
            .enumerate()
            .map(|(i, f)| (f.as_slice(), i))
            .collect();
        let len = factors.len();
        let mut times = vec![usize::MAX; unknowns * len];
        for k in 0..unknowns {
            for (m, f) in factors.iter().enumerate() {
                let mut product = f.clone();
                product.push(k);
                product.sort_unstable();
                if let Some(&i) = index.get(product.as_slice()) {
                    times[k * len + m] = i;
                }
            }
        }
        Monomials {
            factors,
            times,
            unknowns,
        }
    }

    /// The number of monomials.
    pub fn len(&self) -> usize {
        self.factors.len()
    }

    /// Whether there are none (never: the constant is always one).
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }

    /// The degree of monomial m.
    pub fn degree(&self, m: usize) -> usize {
        self.factors[m].len()
    }

    /// Every monomial's value at b.
    pub fn evaluate(&self, b: &[f64]) -> Vec<f64> {
        self.factors
            .iter()
            .map(|f| f.iter().map(|&k| b[k]).product())
            .collect()
    }

    /// The constant polynomial c.
    pub fn constant<T: Real>(&self, c: T) -> Vec<T> {
        let mut poly = vec![T::zero(); self.len()];
        poly[0] = c;
        poly
    }

    /// (Σ_k a_k b_k) · poly; terms past degree n are dropped (the callers never make any).
    pub fn mul_linear<T: Real>(&self, a: &[T], poly: &[T]) -> Vec<T> {
        let len = self.len();
        let mut out = vec![T::zero(); len];
        for (k, &ak) in a.iter().enumerate().take(self.unknowns) {
            let times = &self.times[k * len..(k + 1) * len];
            for (m, &c) in poly.iter().enumerate() {
                if times[m] != usize::MAX {
                    out[times[m]] += ak * c;
                }
            }
        }
        out
    }

    /// The determinant and the adjugate of D = Σ_k b_k D_k, a matrix of linear forms
    /// (`d[k]` = D_k), by cofactor expansion: det D of degree n, adj D of degree n − 1,
    /// D adj D = det D · 1.
    pub fn det_adj<T: Real, const N: usize>(
        &self,
        d: &[SMatrix<T, N, N>],
    ) -> (Vec<T>, [[Vec<T>; N]; N]) {
        let all: Vec<usize> = (0..N).collect();
        let without =
            |i: usize| -> Vec<usize> { all.iter().copied().filter(|&j| j != i).collect() };
        // adj_ji = (−1)^(i+j) det(D without row i and column j).
        let adj: [[Vec<T>; N]; N] = std::array::from_fn(|j| {
            std::array::from_fn(|i| {
                let minor = self.minor(d, &without(i), &without(j));
                if (i + j) % 2 == 0 {
                    minor
                } else {
                    minor.into_iter().map(|c| -c).collect()
                }
            })
        });
        let mut det = vec![T::zero(); self.len()];
        for j in 0..N {
            let entry: Vec<T> = d.iter().map(|dk| dk[(0, j)]).collect();
            for (a, b) in det.iter_mut().zip(self.mul_linear(&entry, &adj[j][0])) {
                *a += b;
            }
        }
        (det, adj)
    }

    /// det of the submatrix of D = Σ_k b_k D_k on `rows` × `cols`, by expansion along its
    /// first row.
    fn minor<T: Real, const N: usize>(
        &self,
        d: &[SMatrix<T, N, N>],
        rows: &[usize],
        cols: &[usize],
    ) -> Vec<T> {
        let Some((&r, rest)) = rows.split_first() else {
            return self.constant(T::one());
        };
        let mut out = vec![T::zero(); self.len()];
        for (c, &col) in cols.iter().enumerate() {
            let others: Vec<usize> = cols.iter().copied().filter(|&k| k != col).collect();
            let entry: Vec<T> = d.iter().map(|dk| dk[(r, col)]).collect();
            let term = self.mul_linear(&entry, &self.minor(d, rest, &others));
            let sign = if c % 2 == 0 { 1.0 } else { -1.0 };
            for (a, b) in out.iter_mut().zip(term) {
                *a += b * sign;
            }
        }
        out
    }

    /// adj · r for a vector r = r0 + Σ_k b_k r_k of affine forms (`r0`, `r[k]` = r_k).
    pub fn adj_times<T: Real, const N: usize>(
        &self,
        adj: &[[Vec<T>; N]; N],
        r0: &SVector<T, N>,
        r: &[SVector<T, N>],
    ) -> [Vec<T>; N] {
        std::array::from_fn(|i| {
            let mut out = vec![T::zero(); self.len()];
            for j in 0..N {
                let linear: Vec<T> = r.iter().map(|rk| rk[j]).collect();
                let term = self.mul_linear(&linear, &adj[i][j]);
                for ((a, b), c) in out.iter_mut().zip(term).zip(&adj[i][j]) {
                    *a += b + *c * r0[j];
                }
            }
            out
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn det_adj_of_a_linear_matrix_matches_the_numbers() {
        let d = [
            Matrix3::new(2.0, 0.3, 0.1, 0.3, 1.0, 0.2, 0.1, 0.2, 1.5),
            Matrix3::new(0.5, -0.2, 0.0, -0.2, 0.7, 0.1, 0.0, 0.1, 0.3),
        ];
        let m = Monomials::new(2, 3);
        assert_eq!(m.len(), 10);
        let (det, adj) = m.det_adj(&d);
        let b = [0.7, -1.3];
        let values = m.evaluate(&b);
        let at = |p: &[f64]| -> f64 { p.iter().zip(&values).map(|(c, v)| c * v).sum() };
        let full = d[0] * b[0] + d[1] * b[1];
        assert!((at(&det) - full.determinant()).abs() < 1e-12);
        let inverse = full.try_inverse().unwrap() * full.determinant();
        for i in 0..3 {
            for j in 0..3 {
                assert!((at(&adj[i][j]) - inverse[(i, j)]).abs() < 1e-12);
            }
        }
    }
}
