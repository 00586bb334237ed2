"""Animations of evaluated encounters: ``evaluate.py animate=true`` (docs/animation.md).

:func:`animate` draws, for each of the first ``max_encounters`` scenarios of the arrays of
``trajectories.npz`` (:func:`safeguard_nn.evaluation.evaluator.trajectory_arrays`), one subplot in
the North-up, East-right convention of :mod:`safeguard_nn.plotting.plots`:

- the reference path (dashed grey), the obstacles with their true radius (grey discs, moving
  with their velocity) and, if
  ``safety_margin_m > 0``, the guidance radius r + margin (dashed circle);
- the vessel's hull outline (length × beam, bow pointed), rotated by the heading ψ, with a
  heading line; filled red while the safeguard is active (outside the nominal set 𝒩), grey else;
- the commanded course z (orange arrow) and the actual course over ground χ (green arrow);
- the trail so far: blue where nominal, red where the safeguard was active;
- the time label.

The GIF is written with matplotlib's ``PillowWriter``; an MP4 also with ``FFMpegWriter`` where
ffmpeg is available. Both are written into a temporary folder inside the output folder and
renamed into place, so each file is complete or absent.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from matplotlib.quiver import Quiver
from matplotlib.text import Text

from safeguard_nn.common.files import TMP_SUFFIX
from safeguard_nn.config.schema import EvaluateConfig
from safeguard_nn.config.vehicle_kinds import OtterConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.scoring.metrics import Array
from safeguard_nn.vehicles.otter.parameters import OtterParameters

log = logging.getLogger(__name__)

__all__ = [
    "ACTIVE_COLOR",
    "NOMINAL_COLOR",
    "animate",
    "animate_evaluation",
    "frame_indices",
    "hull_outline",
]

#: Colour of the trail and hull while the safeguard is active (outside 𝒩).
ACTIVE_COLOR = "#d62728"
#: Colour of the trail while the vessel is in the nominal set 𝒩.
NOMINAL_COLOR = "#1f77b4"
COMMAND_COLOR = "#ff7f0e"
COURSE_COLOR = "#2ca02c"
IDLE_HULL_COLOR = "0.75"


def frame_indices(samples: int, stride: int) -> Array:
    """Sample indices shown as frames: every ``stride``-th sample from 0, and the last one."""
    if samples < 1 or stride < 1:
        raise ValueError(f"need samples >= 1 and stride >= 1, got {samples}, {stride}")
    idx = np.arange(0, samples, stride)
    if idx[-1] != samples - 1:
        idx = np.append(idx, samples - 1)
    return idx


def hull_outline(
    north: float, east: float, heading: float, length_m: float, beam_m: float
) -> Array:
    """Hull outline as (east, north) vertices [m]: a rectangle with a pointed bow.

    Body frame x forward, y starboard; the bow's last quarter tapers to a point. Rotated by the
    heading ψ (from North towards East) and moved to (north, east).
    """
    half_l, half_b = 0.5 * length_m, 0.5 * beam_m
    x = np.array([half_l, 0.5 * half_l, -half_l, -half_l, 0.5 * half_l])
    y = np.array([0.0, half_b, half_b, -half_b, -half_b])
    c, s = math.cos(heading), math.sin(heading)
    n = north + c * x - s * y
    e = east + s * x + c * y
    return np.stack((e, n), axis=-1)


def _view(arrays: dict[str, Array], s: int, window_m: float) -> tuple[Array, Array]:
    """(lo, hi) (north, east) bounds: the start, the obstacles and the trajectory within
    ``window_m`` of an obstacle."""
    p = arrays["p"][s]
    obs = arrays["obstacles"][s]
    centres = _centres(arrays, s)  # (N, K, 2): the discs at every sample
    pts = [p[:1], obs[:, :2] - obs[:, 2:], obs[:, :2] + obs[:, 2:]]
    if len(obs):
        dist = np.linalg.norm(p[:, None, :] - centres, axis=-1) - obs[None, :, 2]
        near = (dist <= window_m).any(axis=1)
        pts.append(p[near])
        pts.append((centres[near] - obs[None, :, 2:]).reshape(-1, 2))
        pts.append((centres[near] + obs[None, :, 2:]).reshape(-1, 2))
    else:
        pts.append(p)
    allp = np.concatenate(pts, axis=0)
    return allp.min(axis=0) - 3.0, allp.max(axis=0) + 3.0


def _centres(arrays: dict[str, Array], s: int) -> Array:
    """Obstacle centres (N, K, 2) of scenario s at every sample: ``obstacles`` + t·velocity
    (moving obstacles, docs/moving_obstacles.md), else the static centres."""
    obs = arrays["obstacles"][s][:, :2]
    w = arrays.get("obstacle_velocity")
    if w is None:
        return np.broadcast_to(obs, (len(arrays["p"][s]), *obs.shape))
    return obs[None] + np.asarray(arrays["t"])[:, None, None] * w[s][None]


class _Panel:
    """The artists of one encounter's subplot, updated frame by frame."""

    def __init__(
        self,
        ax: Axes,
        arrays: dict[str, Array],
        s: int,
        length_m: float,
        beam_m: float,
        safety_margin_m: float,
        window_m: float,
    ) -> None:
        self.p = arrays["p"][s]
        self.active = ~arrays["nominal"][s].astype(bool)
        self.heading = arrays["heading"][s]
        self.course = arrays["course"][s]
        self.cmd = arrays["course_cmd"][s]
        self.length_m, self.beam_m = length_m, beam_m
        ref = arrays["p_ref"][s]
        ax.plot(ref[:, 1], ref[:, 0], "--", color="0.45", lw=0.8)
        self.centres = _centres(arrays, s)
        self.discs: list[tuple[Circle, Circle | None]] = []
        for n, e, r in arrays["obstacles"][s]:
            disc = Circle((e, n), r, color="0.6", alpha=0.6)
            ax.add_patch(disc)
            ring = None
            if safety_margin_m > 0:
                ring = Circle((e, n), r + safety_margin_m, fill=False, ls="--", color="0.35")
                ax.add_patch(ring)
            self.discs.append((disc, ring))
        lo, hi = _view(arrays, s, window_m)
        mid, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))  # a square view
        ax.set_xlim(mid[1] - half, mid[1] + half)
        ax.set_ylim(mid[0] - half, mid[0] + half)
        ax.set_aspect("equal")
        ax.set_xlabel("East [m]")
        ax.set_ylabel("North [m]")
        label = str(arrays["labels"][s]) if "labels" in arrays else f"scenario {s}"
        ax.set_title(label, fontsize="small")
        self.arrow_m = max(3.0 * length_m, 0.08 * float(np.max(hi - lo)))
        (self.trail_nominal,) = ax.plot([], [], color=NOMINAL_COLOR, lw=1.5)
        (self.trail_active,) = ax.plot([], [], color=ACTIVE_COLOR, lw=2.0)
        self.hull = Polygon(np.zeros((5, 2)), closed=True, ec="k", lw=0.8, zorder=4)
        ax.add_patch(self.hull)
        (self.heading_line,) = ax.plot([], [], color="k", lw=1.0, zorder=5)
        self.arrows: Quiver = ax.quiver(
            [0.0, 0.0],
            [0.0, 0.0],
            [0.0, 0.0],
            [0.0, 0.0],
            color=[COMMAND_COLOR, COURSE_COLOR],
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.012,
            zorder=6,
        )

    def update(self, k: int) -> None:
        """Show sample ``k``."""
        p, act = self.p[: k + 1], self.active[: k + 1]
        self.trail_nominal.set_data(np.where(act, np.nan, p[:, 1]), np.where(act, np.nan, p[:, 0]))
        # an active sample also colours the segment from the sample before it
        shown = act | np.append(act[1:], False)
        self.trail_active.set_data(
            np.where(shown, p[:, 1], np.nan), np.where(shown, p[:, 0], np.nan)
        )
        for (disc, ring), (cn, ce) in zip(self.discs, self.centres[k], strict=True):
            disc.set_center((float(ce), float(cn)))  # moving obstacles follow their track
            if ring is not None:
                ring.set_center((float(ce), float(cn)))
        n, e = (float(v) for v in self.p[k])
        psi = float(self.heading[k])
        self.hull.set_xy(hull_outline(n, e, psi, self.length_m, self.beam_m))
        self.hull.set_facecolor(ACTIVE_COLOR if self.active[k] else IDLE_HULL_COLOR)
        tip = 0.8 * self.length_m
        self.heading_line.set_data([e, e + tip * math.sin(psi)], [n, n + tip * math.cos(psi)])
        chi = float(self.course[k])
        cmd_n, cmd_e = (float(v) for v in self.cmd[k])
        self.arrows.set_offsets([[e, n], [e, n]])
        a = self.arrow_m
        self.arrows.set_UVC([a * cmd_e, a * math.sin(chi)], [a * cmd_n, a * math.cos(chi)])


def _legend(fig: plt.Figure) -> None:
    handles = [
        Line2D([], [], color=NOMINAL_COLOR, lw=1.5, label="nominal"),
        Line2D([], [], color=ACTIVE_COLOR, lw=2.0, label="safeguard active"),
        Line2D([], [], color=COMMAND_COLOR, lw=2.0, label="commanded course"),
        Line2D([], [], color=COURSE_COLOR, lw=2.0, label="actual course"),
        Line2D([], [], color="0.45", ls="--", lw=0.8, label="path"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize="x-small", frameon=False)


def animate(
    arrays: dict[str, Array],
    out_path: str | os.PathLike[str],
    *,
    fps: int = 10,
    stride: int = 5,
    max_encounters: int = 4,
    dpi: int = 80,
    length_m: float = 2.0,
    beam_m: float = 1.08,
    safety_margin_m: float = 0.0,
    window_m: float = 40.0,
    title: str = "",
    mp4: bool = True,
) -> dict[str, Path]:
    """Animate the first ``max_encounters`` scenarios of ``arrays`` into a GIF (and an MP4).

    Args:
        arrays: scenario-first arrays as in ``trajectories.npz`` (``t``, ``p``, ``p_ref``,
            ``heading``, ``course``, ``course_cmd``, ``nominal``, ``obstacles``, ``labels``).
        out_path: the GIF, e.g. ``run_dir / "animation.gif"``; the MP4 gets suffix ``.mp4``.
        fps: frames per second.
        stride: one frame every ``stride`` samples (:func:`frame_indices`).
        max_encounters: at most this many subplots (the first scenarios).
        dpi: dots per inch of the 4 in × 4 in subplots.
        length_m, beam_m: hull length and beam [m] (Otter: 2.0 × 1.08).
        safety_margin_m: guidance-only margin on the radii, drawn dashed if > 0 [m].
        window_m: each view covers the start, the obstacles and the trajectory within this
            distance of an obstacle [m].
        title: figure title before the time label.
        mp4: also write an MP4 if ffmpeg is available (logged and skipped otherwise).

    Returns:
        ``{"animation.gif": path, ["animation.mp4": path]}`` (keys are the file names).
    """
    if fps < 1 or max_encounters < 1 or dpi < 1:
        raise ValueError(f"need fps, max_encounters, dpi >= 1, got {fps}, {max_encounters}, {dpi}")
    gif = Path(out_path)
    t = arrays["t"]
    frames = frame_indices(int(t.shape[0]), stride)
    count = min(int(arrays["p"].shape[0]), max_encounters)
    cols = math.ceil(math.sqrt(count))
    rows = math.ceil(count / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * rows + 0.6), squeeze=False)
    panels = [
        _Panel(ax, arrays, s, length_m, beam_m, safety_margin_m, window_m)
        for s, ax in zip(range(count), axes.flat, strict=False)
    ]
    for ax in list(axes.flat)[count:]:
        ax.set_visible(False)
    _legend(fig)
    label: Text = fig.suptitle("", fontsize="small")
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 0.95))
    writers: list[tuple[animation.AbstractMovieWriter, Path]] = []
    staging = Path(tempfile.mkdtemp(prefix=f".{gif.stem}.", suffix=TMP_SUFFIX, dir=gif.parent))
    try:
        writers.append((animation.PillowWriter(fps=fps), gif))
        if mp4 and animation.writers.is_available("ffmpeg"):
            writers.append((animation.FFMpegWriter(fps=fps), gif.with_suffix(".mp4")))
        elif mp4:
            log.info("ffmpeg not found: no %s written", gif.with_suffix(".mp4").name)
        for writer, target in writers:
            with writer.saving(fig, str(staging / target.name), dpi):
                for k in frames:
                    for panel in panels:
                        panel.update(int(k))
                    label.set_text(f"{title}  t = {float(t[k]):.1f} s".strip())
                    writer.grab_frame()
        out = {}
        for _, target in writers:
            os.replace(staging / target.name, target)
            out[target.name] = target
    finally:
        plt.close(fig)
        shutil.rmtree(staging, ignore_errors=True)
    log.info("animation of %d encounters, %d frames: %s", count, len(frames), ", ".join(out))
    return out


def animate_evaluation(
    cfg: EvaluateConfig, arrays: dict[str, Array], run_dir: str | os.PathLike[str], title: str = ""
) -> dict[str, Path]:
    """``evaluate.py animate=true``: :func:`animate` into ``run_dir/animation.gif`` (and
    ``.mp4``) with the ``animate_*`` keys of ``cfg`` and the hull of ``vehicle.parameters``."""

    default = OtterParameters()
    params = dict(cfg.vehicle.parameters) if isinstance(cfg.vehicle, OtterConfig) else {}
    try:
        return animate(
            arrays,
            Path(run_dir) / "animation.gif",
            fps=int(cfg.animate_fps),
            stride=int(cfg.animate_stride),
            max_encounters=int(cfg.animate_max),
            dpi=int(cfg.animate_dpi),
            length_m=float(params.get("length", default.length)),
            beam_m=float(params.get("beam", default.beam)),
            safety_margin_m=float(cfg.guidance.safety_margin_m),
            title=title,
        )
    except ValueError as err:
        raise ConfigError(f"animate_*: {err}") from err
