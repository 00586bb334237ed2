"""Every shipped checkpoint is what today's defaults plus its recorded overrides compose (issue 17).

``pretrained/models.yaml`` records, per checkpoint, the overrides of ``conf/train.yaml`` it was
trained with and the config keys that are knowingly stale (``stale_keys``: trained under older
defaults, declared in pretrained/README.md). The stored config must differ from the composed one
in exactly those keys: a change of a default fails here until the model is retrained or the
README and the manifest say honestly what differs. ``added_keys`` are keys introduced after the
model was trained whose value today is the behaviour it was trained with (e.g.
``vehicle.actuators.kind: generalized``): not stale, and checked to keep that value. Keys
that moved since a model was trained (issue 29: the safeguard's and the actuators' keys became
typed kinds) are read under today's names (:data:`RENAMED`).
"""

from __future__ import annotations

from typing import Any

import pytest
import yaml

from safeguard_nn.config.composition import to_yaml
from safeguard_nn.config.safeguard_kinds import PaperSafeguardConfig, safeguard_floor
from safeguard_nn.saturation.checkpoint import PRETRAINED_DIR, load_checkpoint
from tests.hydra_config import compose_config

MANIFEST = PRETRAINED_DIR / "models.yaml"
README = PRETRAINED_DIR / "README.md"
#: Keys that describe where or how a run was launched, not what it trained.
LAUNCH_KEYS = {"resume", "torch_threads"}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out |= _flat(v, f"{prefix}{k}.")
        return out
    return {prefix[:-1]: d}


def _manifest() -> dict[str, Any]:
    data = yaml.safe_load(MANIFEST.read_text())
    assert isinstance(data, dict) and data
    return data


def test_the_manifest_lists_every_shipped_checkpoint_and_the_readme_each() -> None:
    shipped = sorted(p.name for p in PRETRAINED_DIR.glob("*.ckpt"))
    assert sorted(_manifest()) == shipped
    readme = README.read_text()
    for name, entry in _manifest().items():
        assert f"`{name}`" in readme, name
        assert entry["command"] in readme, (name, entry["command"])
        for key in ("commit", "seed", "iteration", "wall_s", "overrides", "stale_keys"):
            assert key in entry, (name, key)


def _added(added: dict[str, Any], stored: dict[str, Any], composed: dict[str, Any]) -> set[str]:
    """Keys that did not exist when the model was trained (absent from its stored config) and
    whose value today reproduces how it was trained: ``key: value`` (the composed value must be
    that one), ``key: any`` (a setting that only acts when another key selects it) or
    ``prefix.*: any`` (every key under the prefix, likewise)."""
    out = set()
    for key, value in added.items():
        if key.endswith(".*"):
            out |= {k for k in composed if k.startswith(key[:-1]) and k not in stored}
        elif key not in stored and key in composed and value in ("any", composed[key]):
            out.add(key)
    return out


#: Keys that moved in issue 29 (old flat key → today's), prefixes ending in ``.``.
RENAMED: dict[str, str] = {
    "guidance.side": "safeguard.side",
    "guidance.tracking_error_deg": "safeguard.tracking_error_deg",
    "guidance.starboard_band_deg": "safeguard.starboard_band_deg",
    "saturation.a_min_time_s": "safeguard.a_min_time_s",
    "saturation.floor": "safeguard.floor",
    "saturation.output": "safeguard.output",
    "sim.discrete_guarantee": "safeguard.discrete_guarantee",
    "vehicle.actuators": "vehicle.actuators.kind",
    "vehicle.propellers.": "vehicle.actuators.",
}


def _renamed(key: str) -> str:
    for old, new in RENAMED.items():
        if key == old or (old.endswith(".") and key.startswith(old)):
            return new + key[len(old) :]
    return key


#: What the flat schema before issue 29 stored for every kind: keys of the other kinds at their
#: defaults (under today's names). A stored key the composed kind has not is allowed only with
#: that value: the paper's safeguard has no floor, tracking margin or band (T_a = 0, the
#: logistic map), the Otter's no discrete-time margin, generalised forces no propellers.
_PAPER_FLOOR = safeguard_floor(PaperSafeguardConfig())  # the paper kind's fixed floor
FLAT_SCHEMA_DEFAULTS: dict[str, Any] = {
    "safeguard.tracking_error_deg": 0.0,  # tracking_error(): 0 for the paper kind
    "safeguard.starboard_band_deg": 0.0,  # build_guidance(): 0 for the paper kind
    "safeguard.a_min_time_s": _PAPER_FLOOR.a_min_time_s,
    "safeguard.floor": _PAPER_FLOOR.floor,
    "safeguard.output": _PAPER_FLOOR.output,
    "safeguard.discrete_guarantee": False,
    **{
        f"vehicle.actuators.{k}": None
        for k in ("T_n", "k_pos", "k_neg", "n_max", "n_min", "l1", "l2")
    },
    "vehicle.actuators.allocation": "yaw_first",
    "vehicle.actuators.thrust_blend_newtons": 1.0,
    "scenario.speed_mps": None,
    "scenario.path": None,
    "scenario.count": 100,
    "scenario.seed": 0,
    "scenario.current_speed_max": 0.0,
    "scenario.max_obstacles": 2,
    "scenario.min_gap_m": 2.0,
    "scenario.moving_share": 0.0,
    "scenario.moving_speed_mps": [0.3, 1.5],
    "scenario.cases": None,
    "scenario.own_speed_mps": 2.0,
    "scenario.length_scale": 0.01,
    "scenario.target_radius_m": 850.0,
    "scenario.target_course": "waypoints",
    "saturation.a": 3.0,
}


def _other_kinds(stored: dict[str, Any], composed: dict[str, Any]) -> set[str]:
    """Stored keys of other kinds (the flat schema's defaults), which the kind has not."""
    return {
        k
        for k, v in FLAT_SCHEMA_DEFAULTS.items()
        if k in stored and k not in composed and stored[k] == v
    }


@pytest.mark.parametrize("name", sorted(_manifest()))
def test_stored_config_is_defaults_plus_recorded_overrides(name: str) -> None:
    entry = _manifest()[name]
    state = load_checkpoint(PRETRAINED_DIR / name)
    stored = {_renamed(k): v for k, v in _flat(yaml.safe_load(state["config"])).items()}
    composed = _flat(yaml.safe_load(to_yaml(compose_config("train", list(entry["overrides"])))))
    differ = {
        k
        for k in stored.keys() | composed.keys()
        if k not in LAUNCH_KEYS and stored.get(k, "<absent>") != composed.get(k, "<absent>")
    }
    differ -= _added(entry.get("added_keys", {}), stored, composed)
    differ -= _other_kinds(stored, composed)
    assert differ == set(entry["stale_keys"]), {
        k: (stored.get(k, "<absent>"), composed.get(k, "<absent>"))
        for k in differ ^ set(entry["stale_keys"])
    }
    assert int(state["iteration"]) == int(entry["iteration"])
    assert int(yaml.safe_load(state["config"])["seed"]) == int(entry["seed"])
