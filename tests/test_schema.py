"""The declarative schema layer (semiflex.schema): strict types, unknown keys refused at every
level, bounds, readable errors that name the key, and the JSON Schema in docs/formats.md kept
equal to the code's."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from semiflex.errors import ConfigError, InputError
from semiflex.protocols.rheology import RheologyTable, rheology_config_from_dict
from semiflex.schema import fields, json_schema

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
    assert s["additionalProperties"] is False and set(s["properties"]) == set(fields(RheologyTable))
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
    ({"drag": {"zeta_par": 0.5}}, "[rheology] drag", "zeta_par needs zeta_perp"),  # was ignored (water's drag)
    ({"rtol": 1.0}, "[rheology] rtol", "less than or equal to 0.001"),  # nodes never moved: the affine G
    ({"transient_tol": 1.0}, "[rheology] transient_tol", "less than or equal to 0.1"),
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


# ----------------------------------------------------------------------------- network files
_NET = {"seed": 1, "box": {"W": 8.0},
        "species": [{"name": "a", "mu": 1.0, "l_b": 0.012, "lengths": {"kind": "mono", "L": 2.0},
                     "density": {"count": 300}}]}
_GRID = {"format": "semiflex-filaments", "version": 1, "box": {"Lx": 3.0, "Ly": 3.0},
         "species": [{"name": "a", "mu": 1.0, "l_b": 0.01}],
         "filaments": [{"species": "a", "points": p} for p in (
             [[0.2, 0.5], [3.8, 0.8]], [[0.1, 1.5], [2.9, 1.5]], [[0.1, 2.5], [2.9, 2.5]],
             [[0.5, 0.1], [0.5, 2.9]], [[1.5, 1.2], [1.8, 4.8]], [[2.5, 0.1], [2.5, 2.9]])]}


def _net(**top):
    import copy

    d = copy.deepcopy(_NET)
    d.update(top)
    return d


@pytest.mark.parametrize("doc, where, what", [
    (_net(seed=1.0), "seed", "valid integer"),  # strict: 1.0 is not the integer 1
    (_net(seed=True), "seed", "valid integer"),
    (_net(dim=True), "dim", "2 or 3"),
    (_net(box={"W": float("inf")}), "[box] W", "finite"),
    (_net(box={"W": "8"}), "[box] W", "valid number"),
    (_net(species=[{**_NET["species"][0], "density": {"count": 300.0}}]), "[species[0].density] count", "valid integer"),
    (_net(species=[{**_NET["species"][0], "mu": True}]), "[species[0]] mu", "valid number"),
    (_net(species=[_NET["species"][0], {**_NET["species"][0], "name": "b", "lengths": {"kind": "mono", "L": "2"}}]),
     "[species[1].lengths] L", "valid number"),
    (_net(species=[{**_NET["species"][0], "lengths": {"kind": "gamma"}}]), "[species[0]] lengths", "'gamma'"),
    (_net(species=[{**_NET["species"][0], "orientation": {"kind": "nematic"}}]), "[species[0].orientation] S", "required"),
    (_net(crosslinks={"forbidden": [["a"]]}), "[crosslinks] forbidden[0]", "at least 2 items"),
    (_net(discretization={"interior_nodes": -1}), "[discretization] interior_nodes", "greater than or equal to 0"),
    (_net(discretization={"max_segment_lb": True}), "[discretization] max_segment_lb", "valid number"),
    (_net(shear={"strain": 0}), "[shear] strain", "other than 0"),
    (_net(rheology=3), "rheology", "input should be a table"),
    (_net(colour="red"), "top level", "unknown key(s) ['colour']; allowed: ['box', 'creep', 'crosslinks'"),
    (_net(species=[{**_NET["species"][0], "kBT": 4.1e-3}]), "[species[0]]", "unknown key(s) ['kBT']"),
])
def test_network_toml_schema_names_the_key(doc, where, what):
    """The network TOML is strict like every other table: what the file says is what it gets,
    and the message names the key where the user wrote it (tables, list items, sub-tables)."""
    from semiflex.config import spec_from_dict

    with pytest.raises(ConfigError) as ei:
        spec_from_dict(doc)
    msg = str(ei.value)
    assert f"{where}: " in msg and what in msg, msg


def test_toml_and_json_share_the_tables_and_their_ranges():
    """A filament JSON's species, crosslinks and discretization are the TOML's tables, and both
    readers apply the same ranges (the JSON used to allow 10 000 interior nodes, the TOML 100)."""
    import copy

    from semiflex import config, io, tables

    assert io.ImportedSpecies.__mro__[1] is tables.Stiffness and config.SpeciesTable.__mro__[1] is tables.Stiffness
    import typing

    import msgspec

    def annotation(model, key):
        return {f.name: f.type for f in msgspec.structs.fields(model)}[key]

    assert annotation(io.FilamentsFile, "discretization") == typing.Optional[tables.DiscretizationTable]
    assert annotation(config.NetworkFile, "discretization") is tables.DiscretizationTable
    assert issubclass(io.ImportedCrosslinks, tables.CrosslinksTable)
    for disc, what in [({"interior_nodes": 101}, "stated range [0, 100]"),
                       ({"max_segment": 5e-4}, "stated range [0.001, 10000]"),
                       ({"max_elements_lb": 0}, "greater than or equal to 1"),
                       ({"max_segment_lb": 1e4}, "[0, 1000]")]:
        msgs = []
        for read, doc in ((config.spec_from_dict, _net(discretization=disc)),
                          (io.read_filaments_json, {**copy.deepcopy(_GRID), "discretization": disc})):
            with pytest.raises(ConfigError if read is config.spec_from_dict else InputError) as ei:
                read(doc)
            msgs.append(str(ei.value))
        assert all(what in m for m in msgs), (disc, msgs)
    io.read_filaments_json({**copy.deepcopy(_GRID), "discretization": {"interior_nodes": 100}})  # the bound itself


def test_a_file_of_many_bad_values_gets_a_short_message():
    import copy

    from semiflex import io

    doc = copy.deepcopy(_GRID)
    doc["filaments"] = [{"species": "a", "points": [["x", 0.5], [1.0, 1.0]]} for _ in range(5000)]
    with pytest.raises(InputError) as ei:
        io.read_filaments_json(doc)
    msg = str(ei.value)
    assert "filaments[0].points[0][0]: input should be a valid number" in msg
    assert "… and 4990 more" in msg and len(msg) < 1000


# ----------------------------------------------------------------------------- the error walk
def _key_paths(d, prefix=()):
    """Every key path of a nested document (dict keys and list indices)."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out.extend(_key_paths(v, prefix + (k,)))
    return out


def _walk_cases():
    from semiflex.config import NetworkFile
    from semiflex.io import FilamentsFile
    from semiflex.protocols.creep import CreepTable

    creep = {"force": 2.0, "t_end": 50.0, "forces": [1.0, 2.0], "kinetics": {"window": [0.4, 2.0], "scheme": "gillespie"},
             "solver": {"snapshot_breaks": [0, 3], "refactor_every": 64}}
    rheo = {"omega": {"lo": 1.0, "hi": 10.0, "n": 2}, "drag": {"eta": 1e-3}, "kinetics": {"k_off": 1.0, "seed": 2}}
    grid = {**_GRID, "crosslinks": {"explicit": [{"a": 0, "s_a": 0.1, "b": 3, "s_b": 0.2, "shift": [0, 0]}]},
            "discretization": {"interior_nodes": 2}}
    return [(NetworkFile, _NET, "", "toml"), (RheologyTable, rheo, "rheology", "toml"),
            (CreepTable, creep, "creep", "toml"), (FilamentsFile, grid, "", "json")]


def test_every_refused_input_is_named_in_this_layers_words():
    """msgspec stops at its first error; parse() walks the input for every other one. For random
    damage to valid tables (a value replaced by junk, a key removed, an unknown key added, at
    any depth), parse() accepts exactly what msgspec accepts, and a refusal is a ConfigError
    whose every part is this layer's (no msgspec message left untranslated, no crash in the
    walk)."""
    import copy

    import msgspec
    from hypothesis import HealthCheck, given, settings, strategies as st

    from semiflex.schema import parse

    junk = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(), st.text(max_size=4),
                     st.lists(st.one_of(st.integers(-2, 2), st.text(max_size=2)), max_size=3),
                     st.dictionaries(st.sampled_from(["kind", "L", "x", "lo"]), st.integers(-2, 2), max_size=2))
    cases = _walk_cases()

    @settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(data=st.data())
    def run(data):
        model, base, table, paths = data.draw(st.sampled_from(cases))
        doc = copy.deepcopy(base)
        for _ in range(data.draw(st.integers(1, 3))):
            where = data.draw(st.sampled_from(_key_paths(doc) or [("x",)]))
            parent = doc
            for k in where[:-1]:
                parent = parent[k]
            op = data.draw(st.sampled_from(["set", "delete", "unknown"]))
            if op == "delete" and isinstance(parent, dict):
                del parent[where[-1]]
            elif op == "unknown" and isinstance(parent, dict):
                parent["zz_" + str(where[-1])] = 1
            else:
                parent[where[-1]] = data.draw(junk)
        try:
            msgspec.convert(doc, model)
            accepted = True
        except msgspec.ValidationError:
            accepted = False
        if accepted:
            parse(model, doc, table, paths=paths)
            return
        with pytest.raises(ConfigError) as ei:
            parse(model, doc, table, paths=paths)
        msg = str(ei.value)
        low = msg.lower()
        assert msg and not any(s in low for s in ("expected `", "object contains", "object missing", " - at `$")), msg

    run()


def test_numpy_reals_from_a_program_are_reals():
    """A numpy.float64 (a subclass of float: what a program's sweep hands over) is a real number,
    in a table and in a task's metrics; integers stay strict (numpy.int64 is not an int)."""
    import numpy as np

    from semiflex.study_tasks import TASKS

    c = rheology_config_from_dict({"amplitude": np.float64(0.25), "omega": [np.float64(2.0), 3.0]})
    assert c.amplitude == 0.25 and type(c.amplitude) is float and c.omegas == (2.0, 3.0)
    with pytest.raises(ConfigError, match=r"steps_per_cycle: input should be a valid integer"):
        rheology_config_from_dict({"steps_per_cycle": np.int64(32)})
    theory = TASKS["theory"]
    metrics = {k: np.float64(1.5) for k in theory.metrics}
    assert theory.check_result(metrics) is metrics
