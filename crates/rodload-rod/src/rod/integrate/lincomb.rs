//! The linear combinations of the Runge–Kutta stages ([`super::OdeState`]).

/// `out = base + Σ cᵢ kᵢ` (base 0 when `None`), summed term by term in order. The first term is
/// added in the pass that writes `out` (no copy of `base` first): the same sums, so the same bits.
#[inline(always)]
pub(super) fn lincomb_slice(out: &mut [f64], base: Option<&[f64]>, terms: &[(f64, &[f64])]) {
    debug_assert!(base.is_none_or(|b| b.len() == out.len()) && terms.iter().all(|(_, k)| k.len() == out.len()));
    let Some(((c0, k0), rest)) = terms.split_first() else {
        match base {
            Some(b) => out.copy_from_slice(b),
            None => out.fill(0.0),
        }
        return;
    };
    match (base, rest) {
        // RK4's last stage, b + c₀k₀ + c₁k₁ + c₂k₂ + c₃k₃ (left to right, as term by term) in one pass.
        (Some(b), [(c1, k1), (c2, k2), (c3, k3)]) => {
            let ks = k0.iter().zip(k1.iter()).zip(k2.iter()).zip(k3.iter());
            for ((o, b), (((x0, x1), x2), x3)) in out.iter_mut().zip(b).zip(ks) {
                *o = b + c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3;
            }
            return;
        }
        (Some(b), _) => {
            for ((o, b), x) in out.iter_mut().zip(b).zip(k0.iter()) {
                *o = b + c0 * x;
            }
        }
        (None, _) => {
            for (o, x) in out.iter_mut().zip(k0.iter()) {
                *o = 0.0 + c0 * x;
            }
        }
    }
    for (c, k) in rest {
        for (o, x) in out.iter_mut().zip(k.iter()) {
            *o += c * x;
        }
    }
}
