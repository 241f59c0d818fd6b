"""The declarative schema layer (semiflex.schema): strict types, unknown keys refused at every
level, bounds, readable errors that name the key, and the JSON Schema in docs/formats.md kept
equal to the code's."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from semiflex.errors import ConfigError
from semiflex.protocols.rheology import RheologyTable, rheology_config_from_dict
from semiflex.schema import json_schema

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("render_schemas", ROOT / "tools" / "render_schemas.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_docs_show_the_current_schema():
    tool = _tool()
    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    assert tool.rendered(text) == text, "docs/formats.md is stale: run python tools/render_schemas.py"
    s = json.loads(json_schema(RheologyTable, "rheology"))
    assert s["additionalProperties"] is False and set(s["properties"]) == set(RheologyTable.model_fields)
    assert s["properties"]["steps_per_cycle"]["minimum"] == 1


def test_defaults_and_both_omega_forms():
    c = rheology_config_from_dict({})
    assert c.omegas == pytest.approx((1.0, 10.0, 100.0, 1000.0), rel=1e-15)
    assert (c.amplitude, c.control, c.steps_per_cycle, c.measure_cycles, c.max_cycles) == (1e-3, "strain", 64, 2, 40)
    assert c.drag == {} and c.kinetics is None
    assert rheology_config_from_dict({"omega": [3, 5.5]}).omegas == (3.0, 5.5)
    c = rheology_config_from_dict({"amplitude": 1, "drag": {"eta": 1e-3}, "kinetics": {"k_off": 1, "seed": 4}})
    assert c.amplitude == 1.0 and c.drag == {"eta": 1e-3} and c.kinetics == {"k_off": 1.0, "seed": 4}


@pytest.mark.parametrize("table, where, what", [
    ({"steps_per_cycle": 64.0}, "[rheology] steps_per_cycle", "valid integer"),  # strict: no float → int
    ({"relaxation": 1}, "[rheology] relaxation", "valid boolean"),  # strict: no int → bool
    ({"rtol": True}, "[rheology] rtol", "valid number"),  # strict: no bool → number
    ({"rtol": "1e-7"}, "[rheology] rtol", "valid number"),  # strict: no str → number
    ({"transient_tol": float("nan")}, "[rheology] transient_tol", "finite"),
    ({"amplitude": 0.0}, "[rheology] amplitude", "nonzero"),
    ({"control": "torque"}, "[rheology] control", "'strain' or 'stress'"),
    ({"omega": [1.0, -1.0]}, "[rheology] omega[1]", "greater than 0"),
    ({"omega": "fast"}, "[rheology] omega", "a table or a list"),
    ({"omega": {"lo": 10.0, "hi": 1.0, "n": 3}}, "[rheology] omega", "lo ≤ hi"),
    ({"omega": {"lo": 1.0, "hi": 2.0, "n": 10**9}}, "[rheology.omega] n", "less than or equal to 200"),
    ({"omega": {"lo": 1.0}}, "[rheology.omega] hi", "required"),
    ({"omega": {"lo": 1.0, "hi": 2.0, "n": 2, "log": True}}, "[rheology.omega]", "unknown key(s) ['log']"),
    ({"typo": 1}, "[rheology]", "unknown key(s) ['typo']; allowed: ['amplitude'"),
    ({"drag": {"etaa": 1.0}}, "[rheology.drag]", "unknown key(s) ['etaa']; allowed: ['diameter', 'eta'"),
    ({"drag": {"eta": 1e-3, "zeta_perp": 1.0}}, "[rheology] drag", "either eta"),
    ({"kinetics": {"seed": -1}}, "[rheology.kinetics] seed", "greater than or equal to 0"),
    ({"kinetics": {"k_on": 1e13}}, "[rheology.kinetics] k_on", "less than or equal to 1000000000000"),
])
def test_bad_tables_name_the_key(table, where, what):
    with pytest.raises(ConfigError) as ei:
        rheology_config_from_dict(table)
    msg = str(ei.value)
    assert where in msg and what in msg, msg


def test_every_error_is_reported_at_once_and_long_inputs_are_cut():
    with pytest.raises(ConfigError) as ei:
        rheology_config_from_dict({"rtol": -1.0, "max_cycles": 0, "control": "x" * 500})
    msg = str(ei.value)
    assert "rtol" in msg and "max_cycles" in msg and "control" in msg and len(msg) < 600
    with pytest.raises(ConfigError, match="must be a table"):
        rheology_config_from_dict([1, 2])


def test_creep_table():
    from semiflex.kinetics.bell import Kinetics
    from semiflex.kinetics.engine import EngineOptions
    from semiflex.protocols.creep import CreepConfig, creep_config_from_dict

    c = creep_config_from_dict({}, default_seed=7)
    assert c == CreepConfig(seed=7)  # the defaults are the dataclasses' (Sec. 6.2.3)
    c = creep_config_from_dict({"force": 5, "forces": [1, 2], "kinetics": {"window": [0.4, 2], "scheme": "dissertation"},
                                "solver": {"snapshot_breaks": [0, 3], "refactor_every": 64}})
    assert c.force == 5.0 and c.forces == (1.0, 2.0)
    assert c.kinetics == Kinetics(window=(0.4, 2.0), scheme="dissertation")
    assert c.options == EngineOptions(snapshot_breaks=(0, 3), refactor_every=64)
    for table, where, what in [
        ({"solver": {"refactor_every": 64.0}}, "[creep.solver] refactor_every", "valid integer"),
        ({"kinetics": {"scheme": "euler"}}, "[creep.kinetics] scheme", "'dissertation' or 'gillespie'"),
        ({"kinetics": {"window": [1.0]}}, "[creep.kinetics] window", "at least 2 items"),
        ({"seed": True}, "[creep] seed", "valid integer"),
        ({"bonded_fraction": 1.5}, "[creep] bonded_fraction", "less than or equal to 1"),
        ({"t_release": 30.0}, "[creep]", "t_release must lie in (0, t_end)"),  # the dataclass's range check
    ]:
        with pytest.raises(ConfigError) as ei:
            creep_config_from_dict(table)
        assert where in str(ei.value) and what in str(ei.value), str(ei.value)
