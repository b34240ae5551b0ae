//! The tensions of the tendons with friction (T10 of docs/tendons.md), carried by the
//! integrators beside the rod state `y`: τ_k(s) for the k-th tendon with μ > 0 and, in a tangent
//! integration, δτ_k per tangent column. Empty (no entry, nothing allocated) on a rod whose
//! tendons are all frictionless, so that their integration is unchanged.

use super::tendon::MAX_TENDONS;

/// The tension state: τ_k of the tendons with friction (in [`super::loads::LoadSet::friction_slot`]
/// order) and their derivatives with respect to the tangent columns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tensions {
    n: usize,
    tau: Vec<f64>,
    /// δτ, column-major: column j at `d[j n .. (j + 1) n]`.
    d: Vec<f64>,
}

impl Tensions {
    /// The state τ = `values` (at most [`MAX_TENDONS`]) with `columns` tangent columns, δτ = 0.
    pub fn new(values: &[f64], columns: usize) -> Self {
        let n = values.len().min(MAX_TENDONS);
        Self { n, tau: values[..n].to_vec(), d: vec![0.0; n * columns] }
    }

    /// Number of tensions carried.
    #[inline]
    pub fn len(&self) -> usize {
        self.n
    }

    /// No tension carried (no tendon with friction).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// τ_k.
    #[inline]
    pub fn values(&self) -> &[f64] {
        &self.tau[..self.n]
    }

    /// τ_k, to write.
    #[inline]
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.tau[..self.n]
    }

    /// Set τ and every δτ to 0.
    #[inline]
    pub fn clear(&mut self) {
        self.tau.fill(0.0);
        self.d.fill(0.0);
    }

    /// δτ of tangent column `j` (empty without tensions).
    #[inline]
    pub fn column(&self, j: usize) -> &[f64] {
        self.d.get(j * self.n..(j + 1) * self.n).unwrap_or(&[])
    }

    /// δτ of tangent column `j`, to write.
    #[inline]
    pub fn column_mut(&mut self, j: usize) -> &mut [f64] {
        let n = self.n;
        self.d.get_mut(j * n..(j + 1) * n).unwrap_or(&mut [])
    }

    /// `self = base + Σ cᵢ kᵢ` (base 0 when `None`), values and tangent columns; nothing
    /// without tensions.
    #[inline]
    pub(crate) fn set_lincomb(&mut self, base: Option<&Self>, terms: &[(f64, &Self)]) {
        if self.n == 0 {
            return;
        }
        let n = self.n;
        combine(&mut self.tau[..n], base.map(|b| &b.tau[..n]), terms.iter().map(|(c, k)| (*c, &k.tau[..n])));
        combine(&mut self.d, base.map(|b| &b.d[..]), terms.iter().map(|(c, k)| (*c, &k.d[..])));
    }
}

fn combine<'a>(out: &mut [f64], base: Option<&[f64]>, terms: impl Iterator<Item = (f64, &'a [f64])>) {
    match base {
        Some(b) => out.copy_from_slice(b),
        None => out.fill(0.0),
    }
    for (c, k) in terms {
        for (o, x) in out.iter_mut().zip(k) {
            *o += c * x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lincomb_of_values_and_columns() {
        let mut a = Tensions::new(&[1.0, 2.0], 2);
        a.column_mut(1).copy_from_slice(&[3.0, 4.0]);
        let b = a.clone();
        let mut out = Tensions::new(&[0.0, 0.0], 2);
        out.set_lincomb(Some(&a), &[(0.5, &b), (2.0, &b)]);
        assert_eq!(out.values(), &[3.5, 7.0]);
        assert_eq!(out.column(1), &[10.5, 14.0]);
        assert_eq!(out.column(0), &[0.0, 0.0]);
        let mut e = Tensions::default();
        e.set_lincomb(None, &[(1.0, &Tensions::default())]);
        assert!(e.is_empty() && e.column(0).is_empty());
    }
}
