"""The current's effect on the paper's controller: FTESO-GFTSMC on the paper
scenario (20 s) in steady currents, as the Markdown table of agents/README.md.

    python agents/current_effect.py
"""

from __future__ import annotations

import math

import hydroarm

CASES: tuple[tuple[str, float, float], ...] = (
    ("still water", 0.0, 0.0),
    ("0.5 m/s horizontal", 0.5, 0.0),
    ("1 m/s horizontal", 1.0, 0.0),
    ("1 m/s upward", 1.0, math.pi / 2),
    ("2 m/s horizontal", 2.0, 0.0),
    ("2 m/s upward", 2.0, math.pi / 2),
)
"""(label, speed in m/s, direction in rad from +x towards +y)."""


def table(baseline: str = "fteso-gftsmc") -> str:
    """The table's Markdown: mean |e|, RMS e for t ≥ 2 s and energy per joint."""
    lines = [
        "| current | mean \\|e\\| j1 / j2 (mrad) | RMS e, t ≥ 2 s, j1 / j2 (mrad) "
        "| energy j1 / j2 (J) |",
        "|---|---|---|---|",
    ]
    for label, speed, direction in CASES:
        current = {"kind": "constant", "speed": [speed, speed], "direction": [direction] * 2}
        run = hydroarm.evaluate(baseline, current=current)
        whole, steady = run.metrics(), run.metrics(t0=2.0)
        e, rms, energy = whole["tracking_mean_abs"], steady["tracking_rms"], whole["energy"]
        lines.append(
            f"| {label} | {e[0] * 1e3:.3f} / {e[1] * 1e3:.3f} "
            f"| {rms[0] * 1e3:.3f} / {rms[1] * 1e3:.3f} | {energy[0]:.1f} / {energy[1]:.1f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(table())
