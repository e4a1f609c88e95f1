"""Rendering: the numpy rasteriser, the environments' render modes, the window."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import matplotlib
import numpy as np
import pytest

from hydroarm import ConfigError, TrackingEnv, TrackingVectorEnv
from hydroarm.envs import ENV_IDS
from hydroarm.envs.render import Geometry, HumanViewer, render_frame, tile

matplotlib.use("Agg")  # "human" mode draws off screen, without a display

SIZE = 256
GEOMETRY = Geometry(l1=0.14, l2=0.26, phi=50.0, duration=10.0)
# Where render_frame puts the base and how many pixels a metre is.
BASE = (SIZE / 2.0, SIZE * 0.47)
SCALE = 0.40 * SIZE / (GEOMETRY.l1 + GEOMETRY.l2)


def state(
    theta: tuple[float, float] = (0.0, 0.0),
    theta_d: tuple[float, float] = (0.0, 0.0),
    tau: tuple[float, float] = (0.0, 0.0),
    t: float = 0.0,
) -> list[float]:
    return [theta[0], theta[1], 0.0, 0.0, theta_d[0], theta_d[1], tau[0], tau[1], t]


def pixel(frame: np.ndarray, x_m: float, y_m: float) -> np.ndarray:
    """The pixel at world point (x, y) metres from the base."""
    col = int(BASE[0] + x_m * SCALE)
    row = int(BASE[1] - y_m * SCALE)
    return frame[row, col].astype(int)


def is_orange(rgb: np.ndarray) -> bool:
    return bool(rgb[0] > 200 and rgb[1] > 120 and rgb[2] < 120)


def test_frame_shape_and_dtype() -> None:
    frame = render_frame(state(), GEOMETRY, SIZE)
    assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8
    assert render_frame(state(), GEOMETRY, 64).shape == (64, 64, 3)


def test_background_is_water_blue() -> None:
    frame = render_frame(state(), GEOMETRY, SIZE)
    corner = frame[SIZE // 2, 2].astype(int)
    assert corner[2] > corner[0] and corner[2] > 80  # blue dominates
    assert frame[20, 2, 2] > frame[SIZE - 40, 2, 2]  # darker with depth


@pytest.mark.parametrize(
    ("theta1", "theta2"), [(0.0, 0.0), (math.pi / 2, 0.0), (0.4, -1.2), (-2.0, 2.5)]
)
def test_links_follow_the_forward_kinematics(theta1: float, theta2: float) -> None:
    frame = render_frame(state(theta=(theta1, theta2)), GEOMETRY, SIZE)
    mid1 = (0.5 * GEOMETRY.l1 * math.cos(theta1), 0.5 * GEOMETRY.l1 * math.sin(theta1))
    elbow = (GEOMETRY.l1 * math.cos(theta1), GEOMETRY.l1 * math.sin(theta1))
    mid2 = (
        elbow[0] + 0.5 * GEOMETRY.l2 * math.cos(theta1 + theta2),
        elbow[1] + 0.5 * GEOMETRY.l2 * math.sin(theta1 + theta2),
    )
    assert is_orange(pixel(frame, *mid1))
    assert is_orange(pixel(frame, *mid2))
    # Opposite the arm there is only water.
    assert not is_orange(pixel(frame, -mid2[0], -mid2[1]))


def test_target_is_a_translucent_ghost() -> None:
    plain = render_frame(state(theta=(0.0, 0.0)), GEOMETRY, SIZE)
    ghost = render_frame(state(theta=(0.0, 0.0), theta_d=(math.pi / 2, 0.0)), GEOMETRY, SIZE)
    at = (0.0, 0.3)  # on the target's link 2, away from the arm
    water, lit = pixel(plain, *at), pixel(ghost, *at)
    assert (lit > water + 20).all() and (lit < 250).any()  # lighter, not opaque white


def test_torque_bars_scale_with_phi() -> None:
    zero = render_frame(state(), GEOMETRY, SIZE).astype(int)
    full = render_frame(state(tau=(50.0, -25.0)), GEOMETRY, SIZE).astype(int)
    changed = np.abs(full - zero).sum(axis=2) > 60
    rows = np.flatnonzero(changed[SIZE // 2 :].any(axis=1)) + SIZE // 2
    assert rows.size > 0
    cols_by_bar = []
    for band in np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1):
        cols = np.flatnonzero(changed[band].any(axis=0))
        cols_by_bar.append((cols.min(), cols.max()))
    (left1, right1), (left2, right2) = cols_by_bar
    half = SIZE * 0.36
    assert left1 >= SIZE / 2 - 2 and right1 == pytest.approx(SIZE / 2 + half, abs=2)  # +φ
    assert right2 <= SIZE / 2 + 2 and left2 == pytest.approx(SIZE / 2 - half / 2, abs=2)  # −φ/2
    green, red = full[rows[0] + 2, int(SIZE * 0.75)], full[rows[-1] - 2, int(SIZE * 0.4)]
    assert green[1] > green[0] and red[0] > red[1]


def test_time_progress_bar_and_digits() -> None:
    start = render_frame(state(t=0.0), GEOMETRY, SIZE).astype(int)
    half = render_frame(state(t=5.0), GEOMETRY, SIZE).astype(int)
    end = render_frame(state(t=10.0), GEOMETRY, SIZE).astype(int)
    bright = lambda f: f[0, :, :].sum(axis=1) > 600  # noqa: E731
    assert bright(start).sum() == 0
    assert bright(half).sum() == pytest.approx(SIZE / 2, abs=2)
    assert bright(end).all()
    digits = slice(6, 20)
    assert not np.array_equal(start[digits, :64], half[digits, :64])


def test_non_finite_state_still_renders() -> None:
    # Non-finite entries are drawn as zeros: the arm and the target level, no torque, t = 0.
    frame = render_frame([np.nan, np.inf, 0, 0, 0, 0, np.inf, -np.inf, np.nan], GEOMETRY, 64)
    assert np.array_equal(frame, render_frame(state(), GEOMETRY, 64))


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="9 entries"):
        render_frame([0.0] * 8)
    with pytest.raises(ValueError, match="at least 32"):
        render_frame(state(), size=16)
    with pytest.raises(ValueError, match="at least one"):
        tile([])


def test_tile_grid() -> None:
    frames = [np.full((4, 5, 3), k + 1, dtype=np.uint8) for k in range(3)]
    grid = tile(frames)
    assert grid.shape == (8, 10, 3)
    assert grid[0, 0, 0] == 1 and grid[0, 5, 0] == 2 and grid[4, 0, 0] == 3
    assert (grid[4:, 5:] == 0).all()
    assert tile(frames[:1]).shape == (4, 5, 3)
    assert tile(frames, columns=3).shape == (4, 15, 3)


def test_geometry_from_config() -> None:
    env = TrackingEnv(plant={"l2": 0.3}, limiter={"phi_max": 40.0}, duration=2.0)
    assert Geometry.from_config(env.config) == Geometry(l1=0.14, l2=0.3, phi=40.0, duration=2.0)


# -- environments ---------------------------------------------------------------


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_mode(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", duration=0.5)
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray) and first.shape == (256, 256, 3)
    assert first.dtype == np.uint8
    for _ in range(20):
        action = np.full(env.action_space.shape or (2,), 0.1, dtype=np.float32)
        _, _, terminated, _, _ = env.step(action)
        if terminated:  # direct control with a constant action can let the arm fall
            break
    later = env.render()
    assert isinstance(later, np.ndarray) and not np.array_equal(first, later)
    env.close()


def test_render_size() -> None:
    env = TrackingEnv(render_mode="rgb_array", render_size=96)
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (96, 96, 3)
    with pytest.raises(ConfigError, match="render_size"):
        TrackingEnv(render_size=12)


def test_render_without_mode_warns() -> None:
    env = TrackingEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.parametrize(
    ("n", "shape"), [(1, (256, 256)), (2, (256, 512)), (3, (512, 512)), (9, (512, 512))]
)
def test_vector_env_tiles_the_first_four(n: int, shape: tuple[int, int]) -> None:
    envs = TrackingVectorEnv(num_envs=n, render_mode="rgb_array")
    envs.reset(seed=0)
    grid = envs.render()
    assert grid is not None and grid.shape == (*shape, 3)
    frames = envs.render_frames()
    assert len(frames) == n
    assert np.array_equal(grid[:256, :256], frames[0])
    if n >= 4:
        assert np.array_equal(grid[256:, 256:], frames[3])


def test_single_frame_equals_the_vector_frame() -> None:
    envs = TrackingVectorEnv(num_envs=2, render_mode="rgb_array")
    envs.reset(seed=3)
    env = TrackingEnv(render_mode="rgb_array")
    env.reset(seed=4)
    assert np.array_equal(envs.render_frames([1])[0], env.render())


def _human(**kwargs: Any) -> TrackingEnv:
    return TrackingEnv(render_mode="human", duration=0.05, **kwargs)


def test_human_mode_draws_a_figure_off_screen() -> None:
    import matplotlib.pyplot as plt

    before = set(plt.get_fignums())
    env = _human()
    env.reset(seed=0)  # renders
    for _ in range(3):
        env.step(np.zeros(2, dtype=np.float32))
    assert env.render() is None
    assert len(set(plt.get_fignums()) - before) == 1
    env.close()
    env.close()
    assert set(plt.get_fignums()) == before
    envs = TrackingVectorEnv(num_envs=2, render_mode="human")
    envs.reset(seed=0)
    envs.step(np.zeros((2, 2)))
    envs.close()
    assert set(plt.get_fignums()) == before


def test_human_viewer_reopens_after_close() -> None:
    import matplotlib.pyplot as plt

    before = set(plt.get_fignums())

    def shown() -> list[np.ndarray]:
        """The image of every figure the viewer has open."""
        figures = [plt.figure(n) for n in sorted(set(plt.get_fignums()) - before)]
        return [np.asarray(image.get_array()) for f in figures for image in f.axes[0].images]

    viewer = HumanViewer("test")
    first = render_frame(state(), GEOMETRY, 64)
    second = render_frame(state(theta=(1.0, -0.5), t=3.0), GEOMETRY, 64)
    viewer.show(first, fps=100)
    [image] = shown()
    assert np.array_equal(image, first)
    viewer.show(second, fps=100)  # the same window, the new frame
    [image] = shown()
    assert np.array_equal(image, second)
    viewer.close()
    assert shown() == []
    viewer.show(first, fps=100)  # a new window after close
    [image] = shown()
    assert np.array_equal(image, first)
    viewer.close()
    assert set(plt.get_fignums()) == before
