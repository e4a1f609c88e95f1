//! Closed-form strip-theory drag integrals (docs/model.md §4.1, paper eqs. 3–9).
//!
//! Link 2's normal velocity is linear along the link, `v(s) = a + b s`. The drag
//! torques need `I_k = ∫₀ᴸ s^k |v(s)| v(s) ds` for `k = 0, 1`. Where `v` keeps its
//! sign on `[0, L]` the integrand is `±s^k (a + b s)²`, a polynomial. Where `v`
//! changes sign at `s* = −a/b ∈ (0, L)` the interval is split there; writing
//! `w = s − s*`, `v = b w` and the two pieces add up to the single expression
//! `|b| b [ s*^k-weighted antiderivatives of |w| w ]` evaluated between
//! `w = −s*` and `w = L − s*`, which is exact and free of cancellation because
//! `s*` lies inside the link.

use hydroarm_numerics::Lanes;

/// `1/3`, multiplied rather than divided by (a division is ~4× a multiplication).
const THIRD: f64 = 1.0 / 3.0;

/// `(I_0, I_1)` with `I_k = ∫₀ˡ s^k |a + b s| (a + b s) ds`, for one link.
#[inline]
pub fn signed_square_moments(a: f64, b: f64, l: f64) -> (f64, f64) {
    let (i0, i1) = signed_square_moments_lanes(Lanes([a]), Lanes([b]), Lanes([l]));
    (i0.0[0], i1.0[0])
}

/// [`signed_square_moments`] of `L` links, branch-free: both
/// forms are computed and each lane selects its own.
#[inline(always)]
pub fn signed_square_moments_lanes<const L: usize>(
    a: Lanes<L>,
    b: Lanes<L>,
    l: Lanes<L>,
) -> (Lanes<L>, Lanes<L>) {
    let zero = Lanes::splat(0.0);
    let end = a + b * l;
    // Root of v inside the link (strictly): split there.
    let crosses = (a.gt(zero) & end.lt(zero)) | (a.lt(zero) & end.gt(zero));
    let (cross0, cross1) = split_moments(a, crosses.select(b, Lanes::splat(1.0)), l);
    // Constant sign: take it from the mean velocity (a, a + bL same sign or zero).
    let mid = a + 0.5 * b * l;
    let sign = mid.gt(zero).select(
        Lanes::splat(1.0),
        mid.lt(zero).select(Lanes::splat(-1.0), zero),
    );
    let l2 = l * l;
    let l3 = l2 * l;
    let l4 = l3 * l;
    let i0 = a * a * l + a * b * l2 + b * b * l3 * THIRD;
    let i1 = a * a * l2 * 0.5 + 2.0 * a * b * l3 * THIRD + b * b * l4 * 0.25;
    (
        crosses.select(cross0, sign * i0),
        crosses.select(cross1, sign * i1),
    )
}

/// The moments where `v = b (s − s*)` changes sign at `s* = −a/b ∈ (0, l)`.
#[inline(always)]
fn split_moments<const L: usize>(a: Lanes<L>, b: Lanes<L>, l: Lanes<L>) -> (Lanes<L>, Lanes<L>) {
    let root = -a / b;
    let w0 = -root;
    let w1 = l - root;
    // ∫ |w| w dw = |w| w² / 3 ; ∫ w |w| w dw = |w| w³ / 4.
    let g2 = |w: Lanes<L>| w.abs() * w * w * THIRD;
    let g3 = |w: Lanes<L>| w.abs() * w * w * w * 0.25;
    let scale = b.abs() * b;
    let i0 = scale * (g2(w1) - g2(w0));
    // s = root + w
    let i1 = scale * (root * (g2(w1) - g2(w0)) + (g3(w1) - g3(w0)));
    (i0, i1)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Link velocities `v = a + b s` on `[0, l]` (`(a, b, l)`): a root inside,
    /// at either end, none, a uniform velocity and a root next to the joint.
    pub(crate) const CASES: [(f64, f64, f64); 8] = [
        (0.3, -2.0, 0.26),
        (-0.3, 2.0, 0.26),
        (0.3, 2.0, 0.26),
        (-0.1, -1.0, 0.26),
        (0.0, 3.0, 0.26),
        (0.5, 0.0, 0.26),
        (0.26, -1.0, 0.26),
        (1e-9, -5.0, 0.26),
    ];

    /// The ends of the pieces of `[0, l]` on which `a + b s` keeps its sign.
    pub(crate) fn pieces(a: f64, b: f64, l: f64) -> Vec<f64> {
        let mut cuts = vec![0.0, l];
        if b != 0.0 {
            let r = -a / b;
            if r > 0.0 && r < l {
                cuts.insert(1, r);
            }
        }
        cuts
    }

    fn simpson(f: impl Fn(f64) -> f64, x0: f64, x1: f64, n: usize) -> f64 {
        let h = (x1 - x0) / n as f64;
        let mut acc = f(x0) + f(x1);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            acc += w * f(x0 + i as f64 * h);
        }
        acc * h / 3.0
    }

    /// Simpson's rule on each side of the root is exact for the quadratic pieces.
    fn reference(a: f64, b: f64, l: f64) -> (f64, f64) {
        let mut out = (0.0, 0.0);
        for w in pieces(a, b, l).windows(2) {
            let v = |s: f64| a + b * s;
            out.0 += simpson(|s| v(s).abs() * v(s), w[0], w[1], 2);
            out.1 += simpson(|s| s * v(s).abs() * v(s), w[0], w[1], 2);
        }
        out
    }

    #[test]
    fn matches_piecewise_simpson() {
        for (a, b, l) in CASES {
            let (i0, i1) = signed_square_moments(a, b, l);
            let (r0, r1) = reference(a, b, l);
            let scale = (a.abs() + b.abs() * l).powi(2) * l;
            assert!((i0 - r0).abs() <= 1e-13 * scale, "{a} {b}: {i0} vs {r0}");
            assert!(
                (i1 - r1).abs() <= 1e-13 * scale * l,
                "{a} {b}: {i1} vs {r1}"
            );
        }
    }

    #[test]
    fn zero_velocity_gives_zero() {
        assert_eq!(signed_square_moments(0.0, 0.0, 0.26), (0.0, 0.0));
    }
}
