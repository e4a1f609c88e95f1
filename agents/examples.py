"""Hand-written policies for ``agents/evaluate.py --policy`` and :func:`evaluate_policy`.

A policy maps one observation (float32, shape ``(22,)``, features in the order
of ``hydroarm._native.observation_features(False)``) to an action in
``[-1, 1]²``. The first two features are the tracking error ``θd − y`` divided
by ``observation.error_scale`` (0.01 rad by default).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray


def proportional_residual(obs: NDArray[np.float32]) -> NDArray[np.float64]:
    """A proportional residual on the measured error: ``a = 0.5 e / 0.01 rad``.

    In residual mode (5 N·m per unit action) that is 250 N·m/rad added to
    FTESO-GFTSMC's torque, held over each 10 ms agent step.
    """
    return np.clip(0.5 * np.asarray(obs[:2], dtype=np.float64), -1.0, 1.0)


def zero(obs: NDArray[Any]) -> NDArray[np.float64]:
    """The zero action: the baseline alone in residual mode, no torque in direct mode."""
    return np.zeros(2)
