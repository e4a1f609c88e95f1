"""The ocean current from Python: ``evaluate(current=...)``, the environments'
``current`` keyword, its trace and its refusals (docs/model.md §4.3)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hydroarm
from hydroarm import ConfigError
from hydroarm.envs import native_batch

STEADY = {"kind": "constant", "speed": [0.8, 0.8], "direction": [0.0, 0.0]}
GUSTY = {
    "kind": "sum",
    "terms": [STEADY, {"kind": "ornstein_uhlenbeck", "sigma": [0.1, 0.1], "tau_c": 1.0}],
}


def test_evaluate_records_the_current_it_ran_in() -> None:
    run = hydroarm.evaluate("fteso-gftsmc", duration=0.5, current=STEADY)
    np.testing.assert_array_equal(run.traces["current"], np.tile([0.8, 0.0], (5001, 1)))
    still = hydroarm.evaluate("fteso-gftsmc", duration=0.5)
    np.testing.assert_array_equal(still.traces["current"], 0.0)
    # The plant feels it, the controller copes with it: both runs track,
    # differently.
    assert not np.array_equal(run.traces["theta"], still.traces["theta"])
    assert not np.array_equal(run.traces["x3"], still.traces["x3"])
    for r in (run, still):
        assert max(r.metrics(t0=0.2)["tracking_max"]) < 1e-3


def test_the_observers_estimate_includes_the_current() -> None:
    # x3 = Mw⁻¹ (d − bias(θ, θ̇, u_c, u̇_c)): recomputed from the plant's own
    # lumped disturbance in the same current, at a few recorded ticks.
    run = hydroarm.evaluate("fteso-gftsmc", duration=0.2, current=STEADY)
    plant = hydroarm.Plant()
    tr = run.traces
    for k in (0, 700, 2000):
        x = np.concatenate([tr["theta"][k], tr["theta_dot"][k]])
        want = plant.lumped_disturbance(x, tr["d"][k], current={"velocity": tr["current"][k]})
        np.testing.assert_allclose(tr["x3"][k], want, rtol=1e-12, atol=1e-12)


def test_the_environment_draws_a_current_per_episode_reproducibly() -> None:
    env = gym.make("hydroarm/Tracking-v0", current=GUSTY)
    obs_a, _ = env.reset(seed=3)
    a = [env.step(np.zeros(2))[0] for _ in range(5)]
    obs_b, _ = env.reset(seed=3)
    b = [env.step(np.zeros(2))[0] for _ in range(5)]
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(np.array(a), np.array(b))
    still = gym.make("hydroarm/Tracking-v0")
    still.reset(seed=3)
    c = [still.step(np.zeros(2))[0] for _ in range(5)]
    assert not np.array_equal(np.array(a), np.array(c))


def test_a_zero_residual_in_a_current_is_the_baseline_of_evaluate() -> None:
    batch = native_batch(
        1, "paper", control="residual", duration=0.3, frame_skip=100, current=GUSTY
    )
    batch.reset(seeds=[11])
    for _ in range(30):
        batch.step(np.zeros((1, 2)))
    run = hydroarm.evaluate("fteso-gftsmc", duration=0.3, seed=11, current=GUSTY)
    np.testing.assert_array_equal(
        batch.state(0), np.concatenate([run.traces["theta"][-1], run.traces["theta_dot"][-1]])
    )


@pytest.mark.parametrize(
    ("current", "field", "value"),
    [
        ({"kind": "constant", "speed": [0.0, 2.5]}, "current.speed[1]", "2.5"),
        ({"kind": "ornstein_uhlenbeck", "sigma": [0.9, 0.1]}, "current.sigma[0]", "0.9"),
        ({"kind": "sines", "count": 1, "amplitude": [0.0, -1.0]}, "current.amplitude", "0"),
        ({"kind": "constant", "speed": [0.1, float("inf")]}, "current.speed[1]", "inf"),
        (
            {"kind": "sum", "terms": [{"kind": "constant", "speed": [1.5, 1.5]}, STEADY]},
            "current",
            "2.3",
        ),
    ],
)
def test_a_current_outside_its_range_is_refused_naming_the_field(
    current: dict[str, object], field: str, value: str
) -> None:
    # evaluate() nests the scenario under `scenario`; its JSON check says so.
    pattern = rf"`(scenario\.)?{re.escape(field)}` = {re.escape(value)}"
    with pytest.raises(ConfigError, match=pattern):
        gym.make("hydroarm/Tracking-v0", current=current)
    with pytest.raises(ConfigError, match=pattern):
        hydroarm.evaluate("fteso-gftsmc", duration=0.1, current=current)


def test_an_unknown_current_kind_or_field_is_refused() -> None:
    with pytest.raises(ConfigError, match="current"):
        gym.make("hydroarm/Tracking-v0", current={"kind": "tidal"})
    with pytest.raises(ConfigError, match="current"):
        gym.make("hydroarm/Tracking-v0", current={"kind": "constant", "knots": 2})


def test_the_readme_table_of_the_currents_effect_is_what_its_command_prints() -> None:
    root = Path(__file__).resolve().parent.parent
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from agents.current_effect import table

    readme = (root / "agents" / "README.md").read_text()
    for row in table().splitlines():
        assert row in readme, row
