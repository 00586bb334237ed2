"""Animation: ``evaluate(animate=true)`` writes a valid GIF whose frames show the safeguard."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from safeguard_nn.errors import ConfigError
from safeguard_nn.evaluation.animation import hull_outline
from safeguard_nn.evaluation.evaluator import evaluate
from tests.hydra_config import compose_config

# Two mirrored head-on encounters: nominal at t = 0 (8.5° off the obstacle's centre, 20 m away),
# the safeguard takes over within the 3 s horizon.
ENCOUNTERS = """
obstacles: [{center: [20.0, 3.0], radius: 8.0}]
encounters:
  - {start: [0.0, 0.0], speed: 3.5, path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}}
  - start: [0.0, 0.0]
    speed: 3.5
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles: [{center: [20.0, -3.0], radius: 8.0}]
"""

SAMPLES, STRIDE = 16, 2
RED = np.array([214, 39, 40])  # ACTIVE_COLOR #d62728


def red_pixels(img: Image.Image, frame: int) -> int:
    img.seek(frame)
    rgb = np.asarray(img.convert("RGB"), dtype=float)
    return int((np.linalg.norm(rgb - RED, axis=-1) < 40).sum())


def test_hull_outline_points_the_bow_along_the_heading() -> None:
    east = hull_outline(10.0, 5.0, math.pi / 2, 2.0, 1.0)  # heading East
    assert east[0] == pytest.approx([6.0, 10.0])  # bow: 1 m east of the centre
    assert east[:, 1].max() - east[:, 1].min() == pytest.approx(1.0)  # beam across North
    north = hull_outline(0.0, 0.0, 0.0, 2.0, 1.0)
    assert north[0] == pytest.approx([0.0, 1.0])
    assert north[:, 0].max() == pytest.approx(0.5)  # starboard = East


def test_evaluate_animate_writes_gif_with_safeguard_frames(tmp_path: Path) -> None:
    enc = tmp_path / "enc.yaml"
    enc.write_text(ENCOUNTERS)
    cfg = compose_config(
        "evaluate",
        [
            "scenario=file",
            f"scenario.path={enc}",
            "safeguard=paper",  # the geometry below is built for the paper's law
            "saturation=tanh",
            "saturation.a=3.0",
            "checkpoint=null",
            "guidance.safety_margin_m=1.0",
            "sim.horizon_s=3.0",
            f"sim.samples={SAMPLES}",
            "sim.step_s=0.1",
            "sim.compile=false",
            "logger.tensorboard=false",
            "logger.progress=false",
            "animate=true",
            f"animate_stride={STRIDE}",
            "animate_fps=5",
            "animate_dpi=60",
        ],
    )
    run = tmp_path / "run"
    result = evaluate(cfg, run)
    gif = run / "animation.gif"
    assert result.files["animation.gif"] == gif
    assert not [p.name for p in run.iterdir() if p.name.endswith(".tmp")]
    assert (run / "animation.mp4").exists() == bool(shutil.which("ffmpeg"))
    nominal = np.load(run / "trajectories.npz")["nominal"]
    shown = [*range(0, SAMPLES, STRIDE), SAMPLES - 1]
    assert nominal[:, 0].all() and not nominal[:, shown[-1]].all(), "test geometry changed"
    with Image.open(gif) as img:
        assert img.format == "GIF"
        assert img.n_frames == len(shown)
        first_active = next(j for j, k in enumerate(shown) if not nominal[:, k].all())
        base = red_pixels(img, 0)  # the legend's red line only
        assert red_pixels(img, first_active - 1) < base + 5
        assert red_pixels(img, first_active) > base + 20  # red hull and trail
        assert red_pixels(img, len(shown) - 1) > red_pixels(img, first_active)


def test_bad_animation_settings_fail_before_simulating(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="animate_stride"):
        evaluate(
            compose_config("evaluate", ["animate=true", "animate_stride=0", "checkpoint=null"]),
            tmp_path,
        )
    assert not (tmp_path / "metrics.json").exists()
