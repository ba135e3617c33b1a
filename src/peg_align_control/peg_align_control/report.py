"""What an alignment run shows a person: the positions table and the figures. No ROS here.

- `positions_table`: the paper's Table I (position, X and Y in mm, size, enclosed area), with
  each position's sweep and step.
- `plot_image_ellipses`: all image-ellipses overlaid, with their samples and centres (Fig. 8).
- `plot_positions`: the robot's XY positions, position by position (Fig. 9).
- `plot_first_frame`: the first camera frame with the detected candidates and the tracked path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from matplotlib.figure import Figure


def positions_table(rows: Iterable[Any]) -> str:
    """rows: anything with position, x, y (m), size_px2, area_px2, swept_angle (rad), step_x,
    step_y (m): PositionRecord messages."""
    lines = [' position    X (mm)    Y (mm)   size (px^2)   area (px^2)   swept (deg)   step (mm)',
             ' --------  --------  --------  ------------  ------------  ------------  ----------']
    for r in rows:
        step = math.hypot(r.step_x, r.step_y) * 1e3
        lines.append(f' {r.position:8d}  {r.x * 1e3:8.2f}  {r.y * 1e3:8.2f}  {r.size_px2:12.3f}  '
                     f'{r.area_px2:12.3f}  {math.degrees(r.swept_angle):12.1f}  {step:10.3f}')
    return '\n'.join(lines)


def _ellipse_curve(e, n=200):
    t = np.linspace(0, 2 * np.pi, n)
    return e.a * np.cos(t) + e.b * np.sin(t) + e.c, e.d * np.cos(t) + e.e * np.sin(t) + e.f


def plot_image_ellipses(ellipses: Sequence[Any], path: str | Path,
                        image_size: Sequence[int] | None = None) -> Path:
    """ellipses: ImageEllipse messages (or objects with a..f, sample_u, sample_v, sweep_id, size_px2)."""
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(11, 5))
    colours = plt.cm.viridis(np.linspace(0, 0.9, max(len(ellipses), 1)))
    for k, (e, colour) in enumerate(zip(ellipses, colours)):
        u, v = _ellipse_curve(e)
        label = f'position {k + 1}: S = {e.size_px2:.3g} px$^2$'
        for axis in (ax, zoom):
            axis.plot(u, v, '-', color=colour, lw=1.0, label=label if axis is ax else None)
            axis.plot(e.sample_u, e.sample_v, '.', color=colour, ms=2.5)
            axis.plot(e.c, e.f, '+', color=colour, ms=10, mew=1.5)
    if ellipses:
        last = ellipses[-1]
        zoom.set_xlim(last.c - 4, last.c + 4)
        zoom.set_ylim(last.f + 4, last.f - 4)
    if image_size:
        ax.set_xlim(-0.5, image_size[0] - 0.5)
        ax.set_ylim(image_size[1] - 0.5, -0.5)
    else:
        ax.invert_yaxis()
    ax.set_title('Image-ellipses: samples (dots), fits (lines), centres (+)')
    zoom.set_title('Around the last centre (8 x 8 px)')
    for axis in (ax, zoom):
        axis.set_xlabel('u (px)')
        axis.set_ylabel('v (px)')
        axis.set_aspect('equal', adjustable='box')
        axis.grid(alpha=0.3)
    ax.legend(fontsize=8, loc='best')
    return save_figure(fig, path)


def plot_positions(rows: Sequence[Any], path: str | Path, hole_xy: Sequence[float] | None = None) -> Path:
    """The robot's XY positions (mm), joined in order; hole_xy (m) if known for evaluation."""
    fig, ax = plt.subplots(figsize=(6, 6))
    x = np.array([r.x for r in rows]) * 1e3
    y = np.array([r.y for r in rows]) * 1e3
    if len(rows):
        last = rows[-1]
        xf, yf = (last.x + last.step_x) * 1e3, (last.y + last.step_y) * 1e3
        ax.plot(np.append(x, xf), np.append(y, yf), '-', color='0.6', lw=1)
        ax.plot(x, y, 'o', color='C0')
        for r, xi, yi in zip(rows, x, y):
            ax.annotate(str(r.position), (xi, yi), textcoords='offset points', xytext=(5, 5))
        ax.plot([xf], [yf], 's', color='C2', label='final')
    if hole_xy is not None:
        ax.plot(hole_xy[0] * 1e3, hole_xy[1] * 1e3, 'x', color='C3', ms=10, mew=2,
                label='hole (simulator truth)')
    ax.set_xlabel('X (mm, base_link)')
    ax.set_ylabel('Y (mm, base_link)')
    ax.set_title('Robot positions (peg-tip XY)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_first_frame(image: np.ndarray, candidates_uv: Iterable[tuple[float, float]],
                     path_uv: Sequence[tuple[float, float]], path: str | Path,
                     selected: Sequence[float] | None = None) -> Path:
    """image: 2-D uint8 array; candidates_uv: [(u, v)]; path_uv: the tracked positions [(u, v)]."""
    fig, ax = plt.subplots(figsize=(7, 6.6))
    ax.imshow(image, cmap='gray', vmin=0, vmax=255, interpolation='nearest')
    for k, (u, v) in enumerate(candidates_uv):
        ax.plot(u, v, 'o', mfc='none', mec='C1', ms=12)
        ax.annotate(f'hole {k}', (u, v), color='C1', textcoords='offset points', xytext=(7, -9), fontsize=8)
    if len(path_uv):
        track = np.asarray(path_uv)
        ax.plot(track[:, 0], track[:, 1], '-', color='C0', lw=0.8, label='tracked path')
    if selected is not None:
        ax.plot(*selected, '+', color='C3', ms=14, mew=2, label='selected')
    ax.set_title('First camera frame: candidates and the tracked path')
    ax.set_xlabel('u (px)')
    ax.set_ylabel('v (px)')
    if len(path_uv) or selected is not None:
        ax.legend(fontsize=8, loc='lower right')
    return save_figure(fig, path)


def save_figure(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
