//! `L` independent `f64` values stepped together: the arithmetic of the
//! batched kernel.
//!
//! Every operation acts lane by lane and is written as a short loop over a
//! fixed-size array, which the compiler turns into vector instructions
//! (SSE2, AVX2 or AVX-512, whichever the function is compiled for). A lane's
//! result depends on that lane's inputs only, through the same IEEE
//! operations whatever `L` is, so a single environment (`L = 1`) and a lane
//! of a batch give the same bits. Data-dependent branches are written as
//! selects ([`Mask::select`]).

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// `L` lanes of `f64`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(transparent)]
pub struct Lanes<const L: usize>(#[serde(with = "BigArray")] pub [f64; L]);

/// A per-joint pair of lanes.
pub type Pair<const L: usize> = [Lanes<L>; 2];

/// `L` lanes of booleans, the result of a lane-wise comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask<const L: usize>(#[serde(with = "BigArray")] pub [bool; L]);

/// `L` lanes of `u64`, for bit manipulation of floats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bits<const L: usize>(pub [u64; L]);

impl<const L: usize> Default for Lanes<L> {
    fn default() -> Self {
        Self([0.0; L])
    }
}

impl<const L: usize> Lanes<L> {
    /// Every lane `x`.
    #[inline(always)]
    pub const fn splat(x: f64) -> Self {
        Self([x; L])
    }

    /// Lane `l` is `f(l)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        Self(std::array::from_fn(f))
    }

    /// `f` of each lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut out = self.0;
        for v in &mut out {
            *v = f(*v);
        }
        Self(out)
    }

    /// `f` of each pair of lanes.
    #[inline(always)]
    pub fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut out = self.0;
        for l in 0..L {
            out[l] = f(self.0[l], other.0[l]);
        }
        Self(out)
    }

    /// Lane-wise comparison.
    #[inline(always)]
    fn compare(self, other: Self, f: impl Fn(f64, f64) -> bool) -> Mask<L> {
        let mut out = [false; L];
        for l in 0..L {
            out[l] = f(self.0[l], other.0[l]);
        }
        Mask(out)
    }

    /// `|x|`.
    #[inline(always)]
    pub fn abs(self) -> Self {
        self.map(f64::abs)
    }

    /// `√x` (correctly rounded, as IEEE requires).
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    /// `x > other`.
    #[inline(always)]
    pub fn gt(self, other: Self) -> Mask<L> {
        self.compare(other, |a, b| a > b)
    }

    /// `x < other`.
    #[inline(always)]
    pub fn lt(self, other: Self) -> Mask<L> {
        self.compare(other, |a, b| a < b)
    }

    /// `x ≤ other`.
    #[inline(always)]
    pub fn le(self, other: Self) -> Mask<L> {
        self.compare(other, |a, b| a <= b)
    }

    /// Whether each lane is finite.
    #[inline(always)]
    pub fn is_finite(self) -> Mask<L> {
        let mut out = [false; L];
        for l in 0..L {
            out[l] = self.0[l].is_finite();
        }
        Mask(out)
    }

    /// `Σ x·0` over `values`, lane by lane: zero where every value is finite
    /// and NaN where one is not (`±∞·0` and `NaN·0` are NaN). One
    /// [`Lanes::is_finite`] of this sum tests a whole state: in the tick it
    /// costs much less than testing each value and combining their masks.
    #[inline(always)]
    pub fn nan_probe(values: &[Lanes<L>]) -> Self {
        let mut sum = Self::splat(0.0);
        for v in values {
            sum = sum + *v * 0.0;
        }
        sum
    }

    /// `x` clamped to `[lo, hi]`; NaN stays NaN.
    #[inline(always)]
    pub fn clamp(self, lo: f64, hi: f64) -> Self {
        self.map(|x| {
            let x = if x < lo { lo } else { x };
            if x > hi {
                hi
            } else {
                x
            }
        })
    }

    /// Each lane clamped to its own `[lo, hi]`, as [`Lanes::clamp`] does
    /// (the same operations, so the same bits for splatted bounds).
    #[inline(always)]
    pub fn clamp_lanes(self, lo: Self, hi: Self) -> Self {
        let mut out = self.0;
        for l in 0..L {
            let x = out[l];
            let x = if x < lo.0[l] { lo.0[l] } else { x };
            out[l] = if x > hi.0[l] { hi.0[l] } else { x };
        }
        Lanes(out)
    }

    /// The raw bits of each lane.
    #[inline(always)]
    pub fn to_bits(self) -> Bits<L> {
        let mut out = [0u64; L];
        for l in 0..L {
            out[l] = self.0[l].to_bits();
        }
        Bits(out)
    }
}

impl<const L: usize> Bits<L> {
    /// Every lane `x`.
    #[inline(always)]
    pub const fn splat(x: u64) -> Self {
        Self([x; L])
    }

    /// `f` of each lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(u64) -> u64) -> Self {
        let mut out = self.0;
        for v in &mut out {
            *v = f(*v);
        }
        Self(out)
    }

    /// The floats with these bits.
    #[inline(always)]
    pub fn to_float(self) -> Lanes<L> {
        let mut out = [0.0; L];
        for l in 0..L {
            out[l] = f64::from_bits(self.0[l]);
        }
        Lanes(out)
    }

    /// Whether each lane is non-zero.
    #[inline(always)]
    pub fn nonzero(self) -> Mask<L> {
        let mut out = [false; L];
        for l in 0..L {
            out[l] = self.0[l] != 0;
        }
        Mask(out)
    }
}

impl<const L: usize> Mask<L> {
    /// Every lane `b`.
    #[inline(always)]
    pub const fn splat(b: bool) -> Self {
        Self([b; L])
    }

    /// `if mask { a } else { b }`, lane by lane.
    #[inline(always)]
    pub fn select(self, a: Lanes<L>, b: Lanes<L>) -> Lanes<L> {
        let mut out = b.0;
        for l in 0..L {
            out[l] = if self.0[l] { a.0[l] } else { b.0[l] };
        }
        Lanes(out)
    }

    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().any(|&b| b)
    }

    /// Whether every lane is set.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.0.iter().all(|&b| b)
    }
}

impl<const L: usize> BitAnd for Mask<L> {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, rhs: Self) -> Self {
        let mut out = self.0;
        for l in 0..L {
            out[l] = self.0[l] & rhs.0[l];
        }
        Mask(out)
    }
}

impl<const L: usize> BitOr for Mask<L> {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, rhs: Self) -> Self {
        let mut out = self.0;
        for l in 0..L {
            out[l] = self.0[l] | rhs.0[l];
        }
        Mask(out)
    }
}

impl<const L: usize> Not for Mask<L> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        let mut out = self.0;
        for v in &mut out {
            *v = !*v;
        }
        Mask(out)
    }
}

// `x = x op y` is kept over `x op= y` so that one pattern covers `f64 op lanes`.
macro_rules! binary {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const L: usize> $trait for Lanes<L> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, rhs: Self) -> Self {
                let mut out = self.0;
                for l in 0..L {
                    out[l] = self.0[l] $op rhs.0[l];
                }
                Lanes(out)
            }
        }

        impl<const L: usize> $trait<f64> for Lanes<L> {
            type Output = Self;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $method(self, rhs: f64) -> Self {
                let mut out = self.0;
                for v in &mut out {
                    *v = *v $op rhs;
                }
                Lanes(out)
            }
        }

        impl<const L: usize> $trait<Lanes<L>> for f64 {
            type Output = Lanes<L>;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $method(self, rhs: Lanes<L>) -> Lanes<L> {
                let mut out = rhs.0;
                for v in &mut out {
                    *v = self $op *v;
                }
                Lanes(out)
            }
        }
    };
}

binary!(Add, add, +);
binary!(Sub, sub, -);
binary!(Mul, mul, *);
binary!(Div, div, /);

impl<const L: usize> Neg for Lanes<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

macro_rules! bits_binary {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const L: usize> $trait for Bits<L> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, rhs: Self) -> Self {
                let mut out = self.0;
                for l in 0..L {
                    out[l] = self.0[l] $op rhs.0[l];
                }
                Bits(out)
            }
        }
    };
}

bits_binary!(BitAnd, bitand, &);
bits_binary!(BitOr, bitor, |);

impl<const L: usize> std::ops::BitXor for Bits<L> {
    type Output = Self;
    #[inline(always)]
    fn bitxor(self, rhs: Self) -> Self {
        let mut out = self.0;
        for l in 0..L {
            out[l] = self.0[l] ^ rhs.0[l];
        }
        Bits(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operations_act_lane_by_lane() {
        let a = Lanes([1.0, -2.0, 3.0, f64::NAN]);
        let b = Lanes([0.5, 4.0, -1.0, 1.0]);
        assert_eq!((a + b).0[..3], [1.5, 2.0, 2.0]);
        assert_eq!((a - b).0[..3], [0.5, -6.0, 4.0]);
        assert_eq!((a * b).0[..3], [0.5, -8.0, -3.0]);
        assert_eq!((a / b).0[..3], [2.0, -0.5, -3.0]);
        assert_eq!((2.0 - a).0[..3], [1.0, 4.0, -1.0]);
        assert_eq!(a.gt(b).0, [true, false, true, false]);
        assert_eq!(a.is_finite().0, [true, true, true, false]);
        let s = a.gt(b).select(a, b);
        assert_eq!(s.0, [1.0, 4.0, 3.0, 1.0]);
        assert!(a.clamp(-1.0, 1.0).0[3].is_nan());
        assert_eq!(a.clamp(-1.0, 1.0).0[..3], [1.0, -1.0, 1.0]);
        assert!((!a.gt(b) & b.gt(Lanes::splat(0.0))).0 == [false, true, false, true]);
    }

    #[test]
    fn the_nan_probe_is_finite_exactly_where_every_value_is() {
        let big = f64::MAX;
        let a = Lanes([big, -0.0, f64::INFINITY, 1.0, 2.0, -big]);
        let b = Lanes([big, 5e-324, 1.0, f64::NEG_INFINITY, f64::NAN, -big]);
        let probe = Lanes::nan_probe(&[a, b]);
        let each = a.is_finite() & b.is_finite();
        assert_eq!(probe.is_finite().0, each.0);
        assert_eq!(each.0, [true, true, false, false, false, true]);
        assert!(Lanes::<6>::nan_probe(&[]).is_finite().all());
    }
}
