"""metrics.json's COLREG rows and a resume from a checkpoint written before moving obstacles.

References: a hand-built head-on geometry (Rule 14 by construction), the side the vehicle
passes on computed here from the trajectory, and the checkpoint format of
``pretrained/otter.ckpt`` (trained before ``saturation.inputs`` existed).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from safeguard_nn.evaluation.evaluator import evaluate
from safeguard_nn.saturation.checkpoint import load_checkpoint
from safeguard_nn.training.trainer import train
from tests.hydra_config import ROOT, SHRINK, compose_config

HEAD_ON = """\
encounters:
  - start: [0.0, 0.0]
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles: [{center: [40.0, 0.0], radius: 5.0, velocity: [-1.0, 0.0]}]
"""


@pytest.mark.parametrize("side", ["colreg", "nominal"])
def test_metrics_classify_a_head_on_vessel_from_the_start_heading(
    tmp_path: Path, side: str
) -> None:
    """A vessel dead ahead on the reciprocal course is HEAD_ON (Rule 14), whatever the
    safeguard does at t = 0 (the unicycle's first course sample is already the safeguarded
    one, 60° off the path, which classified it as SAFE before). Complied iff the target is
    passed on the own port side, which is checked here from the trajectory."""
    path = tmp_path / "head_on.yaml"
    path.write_text(HEAD_ON, encoding="utf-8")
    cfg = compose_config(
        "evaluate",
        [
            "vehicle=unicycle",
            "checkpoint=null",
            "saturation=tanh",
            "saturation.a=4",
            "scenario=file",
            f"scenario.path={path}",
            f"safeguard.side={side}",
            "sim.horizon_s=30",
            "sim.samples=1501",
            "sim.compile=false",
            "logger.tensorboard=false",
        ],
    )
    evaluate(cfg, tmp_path / "run")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    (row,) = metrics["scenarios"]
    (rule,) = row["colreg"]
    assert (rule["situation"], rule["rule"]) == ("HEAD_ON", "Rule 14")
    npz = np.load(tmp_path / "run" / "trajectories.npz")
    assert npz["start_heading"][0] == 0.0
    centre = npz["obstacles"][0, 0, :2] + npz["t"][:, None] * npz["obstacle_velocity"][0, 0]
    k = int(np.argmin(np.linalg.norm(npz["p"][0] - centre, axis=-1)))
    east_of_target = npz["p"][0, k, 1] > centre[k, 1]  # heading North: target on port side
    assert rule["complied"] is bool(east_of_target)
    assert rule["complied"] is (side == "colreg")  # colreg turns to starboard; sgn to port here
    assert metrics["summary"]["colreg_complied"] == int(side == "colreg")


def test_resume_accepts_a_checkpoint_from_before_the_inputs_key(tmp_path: Path) -> None:
    """pretrained/otter_speed.ckpt has no saturation.inputs (it predates moving obstacles): a
    resume reads it as the paper's inputs (and, predating issue 30, the speed floor of
    ``safeguard=otter_speed``) instead of refusing it. Resumed at its last
    iteration with a 130-iteration schedule, the run has nothing left to do."""
    ckpt = tmp_path / "old.ckpt"
    shutil.copy(ROOT / "pretrained" / "otter_speed.ckpt", ckpt)
    assert "inputs" not in load_checkpoint(ckpt)["saturation"]
    cfg = compose_config("train", [*SHRINK, "safeguard=otter_speed", f"resume={ckpt}"])
    result = train(cfg, tmp_path / "run")
    assert result.iterations == 130
