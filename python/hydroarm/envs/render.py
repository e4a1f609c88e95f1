"""Rendering of the arm: a pure-numpy rasteriser and a matplotlib window.

:func:`render_frame` draws one environment's render state (the native
``render_state`` row ``θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t``) into an
``H × W × 3`` ``uint8`` image without any drawing library:

* a water-blue background, darker with depth;
* the target pose ``θd`` as a translucent white ghost behind the arm;
* the arm itself, the two links as thick anti-aliased lines from the base,
  with the forward kinematics of the model (``θ1`` from the horizontal,
  ``θ2`` relative to link 1, the y axis up);
* two torque bars, ``τ1`` and ``τ2`` as fractions of ``φ`` (``limiter.phi_max``),
  growing left (negative) or right (positive) from a centre line;
* the time as a progress bar over the episode and as digits (a built-in 3×5 font).

:func:`tile` puts several frames in a grid and :class:`HumanViewer` shows
frames in a matplotlib window (``render_mode="human"``; matplotlib is imported
only then).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

__all__ = ["Geometry", "HumanViewer", "render_frame", "tile"]

_Color = tuple[float, float, float]

_WATER_TOP: _Color = (0.33, 0.62, 0.80)
_WATER_BOTTOM: _Color = (0.04, 0.18, 0.36)
_LINK_1: _Color = (0.98, 0.63, 0.18)
_LINK_2: _Color = (0.99, 0.80, 0.25)
_GHOST: _Color = (1.0, 1.0, 1.0)
_JOINT: _Color = (0.15, 0.15, 0.18)
_BASE: _Color = (0.22, 0.24, 0.28)
_TEXT: _Color = (0.95, 0.97, 1.0)
_BAR_FRAME: _Color = (0.85, 0.90, 0.95)
_TORQUE_POSITIVE: _Color = (0.35, 0.85, 0.45)
_TORQUE_NEGATIVE: _Color = (0.95, 0.35, 0.30)

# A 3×5 pixel font: five rows of three columns per glyph, "#" on.
_FONT: dict[str, tuple[str, str, str, str, str]] = {
    "0": ("###", "#.#", "#.#", "#.#", "###"),
    "1": (".#.", "##.", ".#.", ".#.", "###"),
    "2": ("###", "..#", "###", "#..", "###"),
    "3": ("###", "..#", ".##", "..#", "###"),
    "4": ("#.#", "#.#", "###", "..#", "..#"),
    "5": ("###", "#..", "###", "..#", "###"),
    "6": ("###", "#..", "###", "#.#", "###"),
    "7": ("###", "..#", ".#.", ".#.", ".#."),
    "8": ("###", "#.#", "###", "#.#", "###"),
    "9": ("###", "#.#", "###", "..#", "###"),
    ".": ("...", "...", "...", "...", ".#."),
    "-": ("...", "...", "###", "...", "..."),
    "=": ("...", "###", "...", "###", "..."),
    "s": ("...", ".##", "#..", "..#", "##."),
    "t": (".#.", "###", ".#.", ".#.", ".##"),
    " ": ("...", "...", "...", "...", "..."),
}


@dataclass(frozen=True)
class Geometry:
    """What a frame needs besides the render state.

    Attributes:
        l1: length of link 1 (m).
        l2: length of link 2 (m).
        phi: the torque bound ``φ`` (N·m) that scales the torque bars.
        duration: the episode length (s) that scales the progress bar.
    """

    l1: float = 0.14
    l2: float = 0.26
    phi: float = 50.0
    duration: float = 10.0

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Geometry:
        """The geometry of a resolved environment configuration (``env.config``)."""
        plant = config["plant"]
        return cls(
            l1=float(plant["l1"]),
            l2=float(plant["l2"]),
            phi=float(config["limiter"]["phi_max"]),
            duration=float(config["duration"]),
        )


@lru_cache(maxsize=8)
def _background(size: int) -> NDArray[np.float32]:
    depth = np.linspace(0.0, 1.0, size, dtype=np.float32)[:, None, None]
    top = np.asarray(_WATER_TOP, dtype=np.float32)
    bottom = np.asarray(_WATER_BOTTOM, dtype=np.float32)
    column = top + (bottom - top) * depth**0.8
    image: NDArray[np.float32] = np.broadcast_to(column, (size, size, 3)).astype(np.float32)
    image.setflags(write=False)
    return image


@lru_cache(maxsize=64)
def _glyph(char: str, scale: int) -> NDArray[np.bool_]:
    rows = _FONT.get(char, _FONT[" "])
    bits = np.array([[b == "#" for b in row] for row in rows], dtype=bool)
    return np.kron(bits, np.ones((scale, scale), dtype=bool)).astype(bool)


class _Canvas:
    """An ``H × W × 3`` float image in ``[0, 1]`` with anti-aliased primitives."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.image = _background(size).copy()

    def _region(
        self, x0: float, x1: float, y0: float, y1: float
    ) -> tuple[slice, slice, NDArray[np.float32], NDArray[np.float32]] | None:
        """Pixel rows, columns and pixel-centre coordinates of a bounding box."""
        c0, c1 = max(int(math.floor(x0)), 0), min(int(math.ceil(x1)) + 1, self.size)
        r0, r1 = max(int(math.floor(y0)), 0), min(int(math.ceil(y1)) + 1, self.size)
        if c0 >= c1 or r0 >= r1:
            return None
        xs = np.arange(c0, c1, dtype=np.float32)[None, :] + 0.5
        ys = np.arange(r0, r1, dtype=np.float32)[:, None] + 0.5
        return slice(r0, r1), slice(c0, c1), xs, ys

    def _blend(
        self,
        rows: slice,
        cols: slice,
        coverage: NDArray[np.floating[Any]],
        color: _Color,
        alpha: float,
    ) -> None:
        patch = self.image[rows, cols]
        weight = (np.clip(coverage, 0.0, 1.0) * alpha)[..., None]
        patch += (np.asarray(color, dtype=np.float32) - patch) * weight

    def line(
        self,
        p0: tuple[float, float],
        p1: tuple[float, float],
        width: float,
        color: _Color,
        alpha: float = 1.0,
    ) -> None:
        """A segment of thickness ``width`` pixels with round caps."""
        h = width / 2.0
        region = self._region(
            min(p0[0], p1[0]) - h - 1,
            max(p0[0], p1[0]) + h + 1,
            min(p0[1], p1[1]) - h - 1,
            max(p0[1], p1[1]) + h + 1,
        )
        if region is None:
            return
        rows, cols, xs, ys = region
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        length_sq = dx * dx + dy * dy
        px, py = xs - p0[0], ys - p0[1]
        if length_sq > 0.0:
            s = np.clip((px * dx + py * dy) / length_sq, 0.0, 1.0)
        else:
            s = np.zeros_like(px * py, dtype=np.float32)
        distance = np.hypot(px - s * dx, py - s * dy)
        self._blend(rows, cols, h + 0.5 - distance, color, alpha)

    def disc(
        self, center: tuple[float, float], radius: float, color: _Color, alpha: float = 1.0
    ) -> None:
        """A filled disc."""
        region = self._region(
            center[0] - radius - 1,
            center[0] + radius + 1,
            center[1] - radius - 1,
            center[1] + radius + 1,
        )
        if region is None:
            return
        rows, cols, xs, ys = region
        distance = np.hypot(xs - center[0], ys - center[1])
        self._blend(rows, cols, radius + 0.5 - distance, color, alpha)

    def rect(
        self, x0: float, y0: float, x1: float, y1: float, color: _Color, alpha: float = 1.0
    ) -> None:
        """A filled axis-aligned rectangle ``[x0, x1] × [y0, y1]`` (pixels)."""
        x0, x1 = min(x0, x1), max(x0, x1)
        y0, y1 = min(y0, y1), max(y0, y1)
        region = self._region(x0, x1, y0, y1)
        if region is None:
            return
        rows, cols, xs, ys = region
        cover_x = np.clip(np.minimum(xs + 0.5, x1) - np.maximum(xs - 0.5, x0), 0.0, 1.0)
        cover_y = np.clip(np.minimum(ys + 0.5, y1) - np.maximum(ys - 0.5, y0), 0.0, 1.0)
        self._blend(rows, cols, cover_x * cover_y, color, alpha)

    def outline(
        self, x0: float, y0: float, x1: float, y1: float, color: _Color, alpha: float = 1.0
    ) -> None:
        """A one-pixel rectangle outline."""
        self.rect(x0, y0, x1, y0 + 1, color, alpha)
        self.rect(x0, y1 - 1, x1, y1, color, alpha)
        self.rect(x0, y0, x0 + 1, y1, color, alpha)
        self.rect(x1 - 1, y0, x1, y1, color, alpha)

    def text(self, x: int, y: int, text: str, scale: int, color: _Color) -> None:
        """``text`` in the 3×5 font, top-left corner at pixel ``(x, y)``."""
        rgb = np.asarray(color, dtype=np.float32)
        for k, char in enumerate(text):
            mask = _glyph(char, scale)
            gx = x + k * 4 * scale
            r0, c0 = max(y, 0), max(gx, 0)
            r1, c1 = min(y + mask.shape[0], self.size), min(gx + mask.shape[1], self.size)
            if r0 < r1 and c0 < c1:
                self.image[r0:r1, c0:c1][mask[r0 - y : r1 - y, c0 - gx : c1 - gx]] = rgb

    def to_uint8(self) -> NDArray[np.uint8]:
        return np.asarray(np.rint(np.clip(self.image, 0.0, 1.0) * 255.0), dtype=np.uint8)


def _kinematics(
    theta1: float, theta2: float, geometry: Geometry
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Elbow and tip positions (m) relative to the base, y up."""
    elbow = (geometry.l1 * math.cos(theta1), geometry.l1 * math.sin(theta1))
    tip = (
        elbow[0] + geometry.l2 * math.cos(theta1 + theta2),
        elbow[1] + geometry.l2 * math.sin(theta1 + theta2),
    )
    return elbow, tip


def _finite(x: float, default: float = 0.0) -> float:
    return x if math.isfinite(x) else default


def render_frame(
    state: ArrayLike, geometry: Geometry = Geometry(), size: int = 256
) -> NDArray[np.uint8]:
    """One environment's frame, ``size × size × 3`` ``uint8``.

    Args:
        state: the render state ``[θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t]``
            (a row of the native ``render_state``).
        geometry: link lengths, torque bound and episode length.
        size: side of the square image in pixels (at least 32).
    """
    s = np.asarray(state, dtype=np.float64).reshape(-1)
    if s.shape != (9,):
        raise ValueError(f"state must have 9 entries, got {s.shape[0]}")
    if size < 32:
        raise ValueError(f"size must be at least 32 pixels, got {size}")
    theta1, theta2, _, _, theta_d1, theta_d2, tau1, tau2, t = (_finite(float(v)) for v in s)
    canvas = _Canvas(size)
    reach = max(geometry.l1 + geometry.l2, 1e-9)
    scale = 0.40 * size / reach
    base = (size / 2.0, size * 0.47)

    def to_px(p: tuple[float, float]) -> tuple[float, float]:
        return base[0] + p[0] * scale, base[1] - p[1] * scale

    width = max(size / 28.0, 2.0)
    # The base: a mount plate under the shoulder.
    canvas.rect(
        base[0] - width * 1.6,
        base[1] + width * 0.5,
        base[0] + width * 1.6,
        base[1] + width * 1.3,
        _BASE,
    )
    # The target pose, as a ghost behind the arm.
    elbow_d, tip_d = _kinematics(theta_d1, theta_d2, geometry)
    canvas.line(to_px((0.0, 0.0)), to_px(elbow_d), width, _GHOST, alpha=0.35)
    canvas.line(to_px(elbow_d), to_px(tip_d), width, _GHOST, alpha=0.35)
    canvas.disc(to_px(tip_d), width * 0.55, _GHOST, alpha=0.5)
    # The arm.
    elbow, tip = _kinematics(theta1, theta2, geometry)
    canvas.line(to_px((0.0, 0.0)), to_px(elbow), width, _LINK_1)
    canvas.line(to_px(elbow), to_px(tip), width * 0.85, _LINK_2)
    for joint in ((0.0, 0.0), elbow):
        canvas.disc(to_px(joint), width * 0.55, _JOINT)
    canvas.disc(to_px(tip), width * 0.35, _JOINT)
    # Torque bars, τ / φ in [-1, 1] from the centre line.
    font = max(size // 128, 1)
    half = size * 0.36
    bar_h = max(size * 0.035, 3.0)
    centre = size / 2.0
    for k, tau in enumerate((tau1, tau2)):
        y0 = size - (2 - k) * (bar_h + font * 3) - font * 2
        u = float(np.clip(tau / geometry.phi, -1.0, 1.0)) if geometry.phi > 0 else 0.0
        color = _TORQUE_POSITIVE if u >= 0 else _TORQUE_NEGATIVE
        canvas.rect(centre, y0, centre + u * half, y0 + bar_h, color)
        canvas.outline(centre - half, y0, centre + half, y0 + bar_h, _BAR_FRAME, alpha=0.6)
        canvas.rect(centre - 0.5, y0 - 1, centre + 0.5, y0 + bar_h + 1, _BAR_FRAME)
        label_y = int(y0 + (bar_h - 5 * font) / 2)
        canvas.text(int(centre - half - 6 * font), label_y, str(k + 1), font, _TEXT)
    # Time: progress over the episode and digits.
    progress = float(np.clip(t / geometry.duration, 0.0, 1.0)) if geometry.duration > 0 else 0.0
    bar_top = font * 2
    canvas.rect(0, 0, size, bar_top, (0.0, 0.0, 0.0), alpha=0.25)
    canvas.rect(0, 0, size * progress, bar_top, _TEXT, alpha=0.85)
    canvas.text(font * 3, bar_top + font * 3, f"t={t:.2f}s", font * 2, _TEXT)
    return canvas.to_uint8()


def tile(frames: Sequence[NDArray[np.uint8]], columns: int | None = None) -> NDArray[np.uint8]:
    """Frames of one shape in a grid, row by row; empty cells are black.

    ``columns`` defaults to ``ceil(sqrt(len(frames)))`` (2 × 2 for 3 or 4 frames).
    """
    if not frames:
        raise ValueError("tile needs at least one frame")
    h, w, c = frames[0].shape
    n = len(frames)
    cols = columns or math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    grid = np.zeros((rows * h, cols * w, c), dtype=np.uint8)
    for k, frame in enumerate(frames):
        r, q = divmod(k, cols)
        grid[r * h : (r + 1) * h, q * w : (q + 1) * w] = frame
    return grid


def _interactive_backend() -> bool:
    """Whether matplotlib's backend opens windows (not Agg, PDF, inline, …)."""
    import matplotlib

    backend = matplotlib.get_backend().lower()
    if backend.startswith("module://"):
        return False
    non_interactive = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}
    backends: Any = importlib.import_module("matplotlib.backends")
    registry = getattr(backends, "backend_registry", None)  # matplotlib >= 3.9
    if registry is not None:
        names = registry.list_builtin(backends.BackendFilter.NON_INTERACTIVE)
        non_interactive |= {str(name).lower() for name in names}
    return backend not in non_interactive


class HumanViewer:
    """A matplotlib window showing frames (``render_mode="human"``).

    matplotlib is imported on the first :meth:`show`. With a non-interactive
    backend (Agg, as on a headless machine) the figure is drawn off screen and
    nothing is shown, so ``"human"`` mode also runs where there is no display.
    """

    def __init__(self, title: str = "hydroarm") -> None:
        self.title = title
        self._figure: Figure | None = None
        self._image: AxesImage | None = None

    def show(self, frame: NDArray[np.uint8], fps: float) -> None:
        """Displays ``frame`` and waits about ``1 / fps`` seconds."""
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                'render_mode="human" needs matplotlib: pip install "hydroarm[human]"'
            ) from exc
        interactive = _interactive_backend()
        if self._figure is None or not plt.fignum_exists(self._figure.number):
            height, width = frame.shape[:2]
            self._figure = plt.figure(self.title, figsize=(width / 100, height / 100), dpi=100)
            axes = self._figure.add_axes((0.0, 0.0, 1.0, 1.0))
            axes.set_axis_off()
            self._image = axes.imshow(frame, interpolation="nearest")
            if interactive:
                plt.show(block=False)
        else:
            assert self._image is not None
            self._image.set_data(frame)
        if interactive:
            self._figure.canvas.draw_idle()
            plt.pause(1.0 / max(fps, 1.0))
        else:
            self._figure.canvas.draw()

    def close(self) -> None:
        """Closes the window (if any); the viewer can be shown again later."""
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
            self._image = None
