"""The native one-call steps behind the Gymnasium surfaces: ``step_single``
(``TrackingEnv.step``) and ``step_vector`` (``TrackingVectorEnv.step``) return
new objects equal to what the output buffers hold after a plain ``step``."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hydroarm import _native
from hydroarm.envs import DIVERGED, METRIC_NAMES, REWARD_TERMS, native_batch

SHORT: dict[str, Any] = {"duration": 0.3, "control": "residual"}  # 30 steps of 100 ticks


def _pair(num_envs: int, **patch: Any) -> tuple[_native.VecEnv, _native.VecEnv]:
    a = native_batch(num_envs, "tracking", **SHORT, **patch)
    b = native_batch(num_envs, "tracking", **SHORT, **patch)
    a.reset(seed=3)
    b.reset(seed=3)
    return a, b


def _actions(rng: np.random.Generator, num_envs: int) -> Any:
    return rng.uniform(-1.0, 1.0, size=(num_envs, 2)).astype(np.float32)


def test_step_single_returns_what_step_writes_in_new_objects() -> None:
    env, twin = _pair(1)
    buffers = twin.buffers()
    rng = np.random.default_rng(0)
    infos: list[dict[str, Any]] = []
    for _ in range(40):  # past the end of an episode (30 steps)
        action = _actions(rng, 1)
        obs, reward, terminated, truncated, info = env.step_single(action[0])
        twin.step(action)
        assert np.array_equal(obs, buffers["obs"][0]) and obs.dtype == np.float32
        assert not np.shares_memory(obs, env.buffers()["obs"])
        assert reward == buffers["rewards"][0]
        assert (terminated, truncated) == (buffers["terminated"][0], buffers["truncated"][0])
        assert list(info) == [*REWARD_TERMS, "diverged"]
        assert [info[name] for name in REWARD_TERMS] == list(buffers["reward_terms"][0])
        assert info["diverged"] == DIVERGED[buffers["diverged"][0]]
        assert isinstance(reward, float) and isinstance(terminated, bool)
        assert all(type(info[name]) is float for name in REWARD_TERMS)
        infos.append(info)
        if terminated or truncated:
            env.reset()
            twin.reset()
    # Every step's info is a dict of its own.
    assert len({id(info) for info in infos}) == len(infos)


def test_a_diverged_environment_is_named_in_the_info_of_a_single_step() -> None:
    huge = {"disturbance": {"kind": "sines", "count": 1, "amplitude": [1e4, 1e4]}}
    env, _ = _pair(1, **huge)
    for _ in range(50):
        _, _, terminated, _, info = env.step_single(np.zeros(2))
        if terminated:
            break
    assert terminated and info["diverged"] == "max_error"


def test_step_vector_infos_mask_the_environments_only_reset() -> None:
    env, twin = _pair(3, autoreset="next_step")
    buffers = twin.buffers()
    rng = np.random.default_rng(1)
    masks = []
    waiting = np.zeros(3, dtype=bool)
    for k in range(70):
        if k == 45:
            # Environment 0 restarts by hand; 1 and 2 wait for their autoreset.
            env.reset(mask=[True, False, False])
            twin.reset(mask=[True, False, False])
            waiting[0] = False
        actions = _actions(rng, 3)
        obs, rewards, terminated, truncated, infos = env.step_vector(actions)
        twin.step(actions)
        ended = terminated | truncated
        assert np.array_equal(obs, buffers["obs"]) and obs.shape == (3, env.obs_dim)
        assert np.array_equal(rewards, buffers["rewards"])
        assert np.array_equal(terminated, buffers["terminated"])
        assert np.array_equal(truncated, buffers["truncated"])
        assert [env.awaiting_reset(i) for i in range(3)] == list(ended)
        for k_term, name in enumerate(REWARD_TERMS):
            assert np.array_equal(infos[name], buffers["reward_terms"][:, k_term])
        assert list(infos["diverged"]) == [DIVERGED[c] for c in buffers["diverged"]]
        assert infos["diverged"].dtype == np.array(DIVERGED).dtype
        mask = infos["_diverged"]
        assert np.array_equal(mask, ~waiting) and mask.dtype == np.bool_
        # One read-only mask for every key, which nothing can change in place.
        assert all(infos[f"_{name}"] is mask for name in REWARD_TERMS)
        assert not mask.flags.writeable and not infos["diverged"].flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            mask[0] = not mask[0]
        assert not any(np.shares_memory(mask, b) for b in env.buffers().values())
        for array in (obs, rewards, terminated, truncated):
            assert not any(np.shares_memory(array, b) for b in env.buffers().values())
        masks.append(mask)
        waiting = ended
    # Some steps only reset some environments: the masks differ between them.
    assert any(m.any() and not m.all() for m in masks)
    assert any(not m.any() for m in masks)
    # The steps of every environment share one all-true mask; the others have their own.
    full = [m for m in masks if m.all()]
    assert len(full) > 1 and all(m is full[0] for m in full)
    partial = [m for m in masks if not m.all()]
    assert len({id(m) for m in partial}) == len(partial)
    assert all(np.array_equal(m, [True, True, True]) for m in masks if m is full[0])


def test_a_diverged_environment_is_named_in_the_vector_infos() -> None:
    huge = {"disturbance": {"kind": "sines", "count": 1, "amplitude": [1e4, 1e4]}}
    env, _ = _pair(2, **huge)
    for _ in range(50):
        _, _, terminated, _, infos = env.step_vector(np.zeros((2, 2)))
        if terminated.any():
            break
    assert terminated.all() and list(infos["diverged"]) == ["max_error"] * 2
    # The array of names is this step's; the shared one of "" was not changed.
    _, _, _, _, after = env.step_vector(np.zeros((2, 2)))
    assert list(after["diverged"]) == ["", ""] and not after["_diverged"].any()


def test_step_single_needs_a_batch_of_one_and_checks_the_action() -> None:
    env, _ = _pair(2)
    with pytest.raises(ValueError, match="batch of one environment; this one has 2"):
        env.step_single(np.zeros(2))
    single, _ = _pair(1)
    state = single.get_state(0)
    with pytest.raises(_native.ActionError, match=r"must have shape \(2,\), got shape \(1, 2\)"):
        single.step_single(np.zeros((1, 2)))
    with pytest.raises(_native.ActionError, match=r"actions\[1\] = nan"):
        single.step_single(np.array([0.0, np.nan], dtype=np.float32))
    with pytest.raises(_native.ActionError, match=r"must have shape \(2, 2\), got shape \(2,\)"):
        env.step_vector(np.zeros(2))
    assert single.get_state(0) == state


def test_episode_metrics_arrays_fill_the_rows_of_the_mask() -> None:
    env, _ = _pair(3, autoreset="disabled")
    for _ in range(30):  # to the end of the 30-step episodes
        env.step(np.zeros((3, 2)))
    mask = np.array([True, False, True])
    arrays = env.episode_metrics_arrays(mask)
    for i in range(3):
        metrics = env.episode_metrics(i)
        for name in METRIC_NAMES:
            expected = metrics[name] if mask[i] else [0.0, 0.0]
            np.testing.assert_equal(list(arrays[name][i]), expected)
            assert np.array_equal(arrays[f"_{name}"], mask)
            assert arrays[f"_{name}"] is not mask
    assert set(arrays) == {k for name in METRIC_NAMES for k in (name, f"_{name}")}
    with pytest.raises(ValueError, match=r"mask must have shape \(3,\), got shape \(2,\)"):
        env.episode_metrics_arrays(np.ones(2, dtype=bool))


# numpy's own descriptors, their byte-swapped twins, descriptors equal to
# numpy's own but other objects (with metadata), and a dtype numpy converts.
ACTION_DTYPES: list[Any] = [
    "<f4",
    ">f4",
    np.dtype("f4", metadata={"unit": "N m"}),
    "<f8",
    ">f8",
    np.dtype("f8", metadata={"unit": "N m"}),
    "int64",
]


@pytest.mark.parametrize("dtype", ACTION_DTYPES)
@pytest.mark.parametrize("layout", ["C", "F", "strided"])
def test_actions_of_any_layout_and_byte_order_step_as_their_values(dtype: Any, layout: str) -> None:
    env, twin = _pair(3)
    rng = np.random.default_rng(2)
    for _ in range(5):
        values = np.round(_actions(rng, 3).astype(np.float64) * 4) / 4  # exact in every dtype
        if dtype == "int64":
            values = np.sign(values)
        actions = values.astype(dtype)
        if layout == "F":
            actions = np.asfortranarray(actions)
        elif layout == "strided":
            actions = np.repeat(actions, 2, axis=0)[::2]
        assert np.array_equal(actions, values) and actions.dtype == np.dtype(dtype)
        assert actions.dtype.metadata == np.dtype(dtype).metadata
        env.step(actions)
        twin.step(np.ascontiguousarray(values, dtype=np.float64))
        assert np.array_equal(env.buffers()["obs"], twin.buffers()["obs"])
