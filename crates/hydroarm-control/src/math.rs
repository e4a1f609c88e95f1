//! Element-wise helpers of docs/model.md §9: `sgn` with `sgn(0) = 0` and `sig^a(x) = |x|^a sgn(x)`.

/// Sign with `sgn(0) = 0` (and `sgn(NaN) = NaN`).
#[inline]
pub fn sgn(x: f64) -> f64 {
    hydroarm_numerics::fast::scalar::sgn(x)
}

/// `sig^a(x) = |x|^a sgn(x)`; for `a = p/q` with odd `p`, `q` this is the real
/// odd root convention of `x^(p/q)`.
#[inline]
pub fn sig(x: f64, a: f64) -> f64 {
    hydroarm_numerics::fast::scalar::pow(x.abs(), a) * sgn(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sgn_of_zero_is_zero() {
        assert_eq!(sgn(0.0), 0.0);
        assert_eq!(sgn(-0.0), 0.0);
        assert_eq!(sgn(3.0), 1.0);
        assert_eq!(sgn(-1e-300), -1.0);
    }

    #[test]
    fn sig_is_odd_and_matches_power() {
        assert_eq!(sig(0.0, 0.5), 0.0);
        assert!((sig(4.0, 0.5) - 2.0).abs() < 1e-15);
        assert!((sig(-4.0, 0.5) + 2.0).abs() < 1e-15);
        // Odd-root convention: (-8)^(7/5) = -(8^(1/5))^7.
        let want = -(8f64.powf(0.2)).powi(7);
        assert!((sig(-8.0, 7.0 / 5.0) - want).abs() < 1e-12);
    }
}
