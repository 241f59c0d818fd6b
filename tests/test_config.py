"""TOML configuration: every example builds; malformed input fails with one clear message."""

from pathlib import Path

import pytest

from semiflex.generate import build_network
from semiflex.config import load_config, spec_from_dict
from semiflex.errors import ConfigError

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.toml"))
# network-kind examples (issue: ≥ 500 filaments each); creep.toml/unloaded.toml are Chapter 6 runs
NETWORK_EXAMPLES = [p for p in EXAMPLES if p.stem not in ("creep", "unloaded", "rheology")]

BASE = {
    "seed": 1,
    "box": {"W": 8.0},
    "species": [{"name": "a", "mu": 1.0, "l_b": 0.012, "lengths": {"kind": "mono", "L": 2.0},
                 "density": {"count": 300}}],
}


def _doc(**changes):
    import copy

    d = copy.deepcopy(BASE)
    for k, v in changes.items():
        d[k] = v
    return d


@pytest.mark.parametrize("path", NETWORK_EXAMPLES, ids=[p.stem for p in NETWORK_EXAMPLES])
def test_examples_build_with_500_filaments(path):
    """Every network example builds a valid network; the random ones place ≥ 500 filaments."""
    from semiflex.generate import NetworkSpec, build_from_spec

    spec, _ = load_config(path)
    net, rep = build_from_spec(spec)
    if isinstance(spec, NetworkSpec):
        assert rep["n_placed"] >= 500
    assert net.box.dim == (3 if path.stem in ("mono3d", "fcc_diluted") else 2)
    net.validate()


@pytest.mark.parametrize("path", [p for p in EXAMPLES if p.stem in ("creep", "unloaded")])
def test_creep_examples_are_valid_networks(path):
    """The creep examples build valid spring-crosslinked networks, and their [creep] tables
    pass the creep validator."""
    from semiflex.protocols.creep import load_creep_config

    spec, cfg, doc = load_creep_config(path)
    assert spec.crosslinks.mode == "spring" and "creep" in doc
    net, rep = build_network(spec)
    net.validate()
    assert net.crosslink_mode == "spring" and net.n_crosslinks > 100 and net.n_filaments > 50
    assert cfg.t_end > 0 and cfg.kinetics.p_on > 0 and cfg.kinetics.p_off > 0


def test_rheology_example_is_valid():
    from semiflex.protocols.rheology import load_rheology_config

    spec, cfg = load_rheology_config(EXAMPLES[0].parent / "rheology.toml")
    assert cfg.control == "strain" and len(cfg.omegas) >= 3 and cfg.drag["eta"] == 1e-3


def test_example_set_is_complete():
    assert {p.stem for p in EXAMPLES} >= {"mono", "bidisperse", "exponential", "composite", "nematic"}


def test_valid_minimal_config():
    spec = spec_from_dict(_doc())
    assert spec.box.Lx == 8.0 and spec.counts() == [300]


@pytest.mark.parametrize("doc, field", [
    (_doc(box={"W": -1.0}), "Lx"),
    (_doc(box={}), "box"),
    (_doc(bogus=1), "bogus"),
    (_doc(seed=-3), "seed"),
    (_doc(species=[]), "species"),
    (_doc(species=[{**BASE["species"][0], "mu": 0}]), "mu"),
    (_doc(species=[{**BASE["species"][0], "colour": "red"}]), "colour"),
    (_doc(species=[{k: v for k, v in BASE["species"][0].items() if k != "density"}]), "density"),
    (_doc(species=[{**BASE["species"][0], "orientation": {"kind": "nematic", "S": 1.2}}]), "S"),
    (_doc(species=[{**BASE["species"][0], "lengths": {"kind": "mono", "L": -2}}]), "L"),
    (_doc(crosslinks={"forbidden": [["a", "zz"]]}), "zz"),
    (_doc(crosslinks={"mode": "glue"}), "mode"),
    (_doc(crosslinks={"mode": "spring", "k": 10.0}), "max_segment"),
    (_doc(discretization={"max_segment": 0}), "max_segment"),
    (_doc(discretization={"max_segment_lb": -1.0}), "max_segment_lb"),
    (_doc(discretization={"max_segment_lb": "fine"}), "max_segment_lb"),
    (_doc(discretization={"max_elements_lb": 0}), "max_elements_lb"),
    (_doc(discretization={"max_elements_lb": 2.5}), "max_elements_lb"),
    (_doc(discretization={"elements_per_lb": 2}), "elements_per_lb"),
])
def test_bad_config_names_the_field(doc, field):
    with pytest.raises(ConfigError, match=field):
        spec_from_dict(doc)


def test_discretization_table():
    spec = spec_from_dict(BASE)  # absent: NetworkSpec's defaults (docs/results_mesh.md)
    assert (spec.interior_nodes, spec.max_segment, spec.max_segment_lb, spec.max_elements_lb) == (0, None, 1.0, 12)
    spec = spec_from_dict(_doc(discretization={"max_segment_lb": 2, "max_elements_lb": 5,
                                               "interior_nodes": 1, "max_segment": 0.1}))
    assert (spec.interior_nodes, spec.max_segment, spec.max_segment_lb, spec.max_elements_lb) == (1, 0.1, 2, 5)


def test_malformed_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[box\nW = 3")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_config(p)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize("table, key, value, match", [
    (None, "forces", ["a"], r"forces\[0\]: input should be a valid number"),
    (None, "seed", -1, "seed: input should be greater than or equal to 0"),
    (None, "t_end", "long", "t_end: input should be a valid number"),
    ("kinetics", "window", [0.1, 0.5, 0.9], "window: list should have at most 2 items"),
    ("kinetics", "max_force", float("nan"), "max_force: input should be a finite number"),
    ("kinetics", "p_off", "fast", r"creep.kinetics\] p_off: input should be a valid number"),
    ("solver", "ordering", "x", r"creep.solver\] ordering: input should be 'default'"),
    ("solver", "tol", "a", "tol: input should be a valid number"),
])
def test_creep_table_values_are_validated(table, key, value, match):
    """Wrong types and values in [creep] and its sub-tables are ConfigErrors naming the key
    (they used to surface as TypeError/ValueError/CholmodError tracebacks)."""
    import tomllib

    from semiflex.protocols.creep import creep_config_from_dict

    doc = tomllib.loads(next(p for p in EXAMPLES if p.stem == "creep").read_text())["creep"]
    creep_config_from_dict(doc)  # the example itself is valid
    (doc if table is None else doc.setdefault(table, {}))[key] = value
    with pytest.raises(ConfigError, match=match):
        creep_config_from_dict(doc)


@pytest.mark.parametrize("old, new, match", [
    ('L = 2.0', 'L = "2.0"', r"\[species\[0\].lengths\] L: input should be a valid number, got '2.0'"),
    ('mu = 1.0', 'mu = "1"', r"\[species\[0\]\] mu: input should be a valid number, got '1'"),
    ('l_b = 0.012', 'l_b = true', r"\[species\[0\]\] l_b: input should be a valid number, got True"),
])
def test_species_numbers_are_not_coerced(tmp_path, old, new, match):
    """Strings and booleans where a species number belongs are errors naming the field
    (L = "2.0" used to pass as a number, mu = "1" failed with a Python-internal message)."""
    src = next(p for p in EXAMPLES if p.stem == "composite").read_text()
    assert old in src
    p = tmp_path / "bad.toml"
    p.write_text(src.replace(old, new, 1))
    with pytest.raises(ConfigError, match=match):
        load_config(p)
