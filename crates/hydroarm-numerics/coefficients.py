"""The polynomial coefficients of ``src/fast.rs``: computes those of ``exp`` and
checks the approximation error of every set at 50 digits.

Run with ``python crates/hydroarm-numerics/coefficients.py`` (needs ``mpmath``,
which the test extras bring through torch and SymPy). It prints the ``exp`` coefficients
as ``fast.rs`` writes them, then the largest error of each polynomial, with
its coefficients rounded to ``f64``, on the interval where the kernel
evaluates it.
"""

from __future__ import annotations

from collections.abc import Callable

import mpmath as mp

DIGITS = 50

# fdlibm's minimax coefficients (k_sin.c, k_cos.c, e_log.c).
SIN = [
    1.0,
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
]
COS = [
    1.0,
    -0.5,
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
]
LG = [
    6.666666666666735130e-01,
    3.999999999940941908e-01,
    2.857142874366239149e-01,
    2.222219843214978396e-01,
    1.818357216161805012e-01,
    1.531383769920937332e-01,
    1.479819860511658591e-01,
]
ATANH = [1.0] + [c / 2 for c in LG]


def half_ln2() -> mp.mpf:
    return mp.log(2) / 2


def s_max() -> mp.mpf:
    """|s| of ln's reduction: s = (m - 1)/(m + 1) for m in [sqrt(1/2), sqrt(2)]."""
    return (mp.sqrt(2) - 1) / (mp.sqrt(2) + 1)


def exp_coefficients() -> list[float]:
    """1, 1 and the Chebyshev approximation of (e^r - 1 - r)/r² to degree 9."""

    def tail(r: mp.mpf) -> mp.mpf:
        return mp.mpf(1) / 2 if r == 0 else (mp.exp(r) - 1 - r) / r**2

    with mp.workdps(DIGITS):
        poly = mp.chebyfit(tail, [-half_ln2(), half_ln2()], 10)
        return [1.0, 1.0] + [float(c) for c in reversed(poly)]


def value(c: list[float], z: mp.mpf) -> mp.mpf:
    return sum(mp.mpf(ck) * z**k for k, ck in enumerate(c))


def worst(error: Callable[[mp.mpf], mp.mpf], lo: mp.mpf, hi: mp.mpf, n: int = 4000) -> mp.mpf:
    return max(abs(error(lo + (hi - lo) * i / n)) for i in range(n + 1))


def main() -> None:
    with mp.workdps(DIGITS):
        check()


def check() -> None:
    exp = exp_coefficients()
    print("exp:", ", ".join(repr(c) for c in exp))
    quarter_pi = mp.pi / 4
    sin_err = worst(
        lambda r: (r * value(SIN, r * r) - mp.sin(r)) / mp.sin(r), quarter_pi / 4000, quarter_pi
    )
    cos_err = worst(lambda r: value(COS, r * r) - mp.cos(r), 0, quarter_pi)
    exp_err = worst(lambda r: (value(exp, r) - mp.exp(r)) / mp.exp(r), -half_ln2(), half_ln2())
    atanh_err = worst(lambda s: value(ATANH, s * s) - mp.atanh(s) / s, s_max() / 4000, s_max())
    for name, err, bound in [
        ("sin r / r, |r| <= pi/4 (relative)", sin_err, 4e-18),
        ("cos r, |r| <= pi/4", cos_err, 1e-18),
        ("e^r, |r| <= ln2/2 (relative)", exp_err, 1.6e-17),
        ("atanh(s) / s, |s| <= 0.1716", atanh_err, 1.3e-18),
    ]:
        print(f"{name}: {mp.nstr(err, 3)}")
        assert err < bound, f"{name}: {err} above {bound}"


if __name__ == "__main__":
    main()
