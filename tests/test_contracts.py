"""Engine contracts (issue #15 "Trust", items 7 and 9): physical inputs in their stated ranges,
no result from a non-equilibrium state, results keyed on the code that produced them, and a
command line that takes what the documentation says it takes."""

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species, limits
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.cli import main
from semiflex.errors import ConfigError, ConvergenceError, InputError

ROOT = Path(__file__).resolve().parent.parent

CONFIG = """
seed = 2
[box]
W = 6.0
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 2.0 }
density = { L_over_lc = 8.0 }
"""


def _err(capsys) -> str:
    return capsys.readouterr().err.strip()


def _write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ============================================================================ item 7: ranges
@pytest.mark.parametrize("old,new,field", [
    ("W = 6.0", "W = 1e-200", "box.Lx"),            # was ZeroDivisionError (area 0)
    ("l_b = 0.012", "l_b = 1e200", "l_b"),          # was OverflowError (μ ℓ_b²)
    ("l_b = 0.012", "l_b = 1e12", "l_b"),           # was "G": 0.0, "rigid": false, exit 0
    ("mu = 1.0", "mu = 1.3e304", "mu"),             # was a Hessian overflow / unconverged creep
])
def test_absurd_inputs_are_one_error_line_naming_the_field(tmp_path, capsys, old, new, field):
    p = _write(tmp_path, CONFIG.replace(old, new))
    assert main(["shear", str(p), "--json"]) == 2
    err = _err(capsys)
    assert err.startswith("semiflex: error: ") and "\n" not in err
    assert str(p) in err and field in err and "stated range" in err
    assert capsys.readouterr().out == ""


def test_deeply_nested_toml_is_a_config_error(tmp_path, capsys):
    p = _write(tmp_path, "a = " + "[" * 50_000 + "]" * 50_000 + "\n")
    assert main(["shear", str(p)]) == 2
    err = _err(capsys)
    assert "nested too deeply" in err and str(p) in err
    from semiflex.config import read_toml

    with pytest.raises(ConfigError):
        read_toml(p)


def _spec(**kw):
    sp = kw.pop("species", None) or Species.from_bending_length("a", 1.0, 0.012, Monodisperse(2.0))
    args = dict(box=Box(6.0, 6.0), species=(sp,), densities=(Density(L_over_lc=8.0),))
    args.update(kw)
    return NetworkSpec(**args)


def _species(mu=1.0, l_b=0.012, L=2.0):
    return Species.from_bending_length("a", mu, l_b, Monodisperse(L))


# each constructor with its field set to a value: (key of LIMITS, make(value))
CONSTRUCTORS = {
    "box_side": lambda v: _spec(box=Box(v, 6.0)),
    "length": lambda v: Monodisperse(v),
    "mu": lambda v: Species("a", v, v * 0.012 ** 2, Monodisperse(2.0)),
    # (long filaments for long ℓ_b, so that ℓ_b/⟨L⟩ stays in its own range)
    "l_b": lambda v: Species.from_bending_length("a", 1.0, v, Monodisperse(1e4 if v >= 1 else 2.0)),
    "number_density": lambda v: Density(number_density=v),
    "length_density": lambda v: Density(length_density=v),
    "L_over_lc": lambda v: Density(L_over_lc=v),
    "L_over_lambda": lambda v: Density(L_over_lambda=v),
    "z": lambda v: Density(L_over_lambda=5.0, z=v),
    "k": lambda v: CrosslinkSpec(mode="spring", k=v),
    "min_spacing": lambda v: CrosslinkSpec(min_spacing=v),
    "max_segment": lambda v: _spec(max_segment=v),
    "interior_nodes": lambda v: _spec(interior_nodes=v),
}


def _outside(lim):
    """Values just outside [lo, hi] (lo itself if the range is open there)."""
    if lim.lo_open:
        lo = lim.lo
    else:
        lo = lim.lo * (1 - 1e-3) if lim.lo > 0 else (lim.lo * (1 + 1e-3) if lim.lo < 0 else -1e-3)
    return lo, lim.hi * (1 + 1e-3)


@pytest.mark.parametrize("key", sorted(CONSTRUCTORS))
def test_every_range_is_enforced_at_construction(key):
    """Both ends of the stated range are accepted; just outside, and NaN/inf, are refused
    with a message that names the field and the range."""
    lim = limits.LIMITS[key]
    make = CONSTRUCTORS[key]
    if not lim.lo_open:
        make(lim.lo)
    make(lim.hi)
    for bad in _outside(lim):
        with pytest.raises(InputError, match=re.escape(lim.interval())):
            make(bad)
    if key != "interior_nodes":  # (an integer field)
        for bad in (math.nan, math.inf):
            with pytest.raises(InputError):
                make(bad)


@pytest.mark.parametrize("key", ["length", "mu", "l_b", "box_side", "k", "max_segment"])
def test_ranges_are_physical_not_only_positive(key):
    """A value far outside (but positive and finite) is refused: the old checks let it pass."""
    lim = limits.LIMITS[key]
    with pytest.raises(InputError, match="stated range"):
        CONSTRUCTORS[key](lim.hi * 1e6)


def test_lb_over_L_of_a_species():
    lim = limits.LIMITS["lb_over_L"]
    Species.from_bending_length("a", 1.0, 0.99 * lim.hi * 2.0, Monodisperse(2.0))
    with pytest.raises(InputError, match=r"l_b/<L>"):
        Species.from_bending_length("a", 1.0, 1.01 * lim.hi * 2.0, Monodisperse(2.0))


def test_lb_over_lc_on_the_command_line_names_the_file(tmp_path, capsys):
    p = _write(tmp_path, CONFIG.replace("l_b = 0.012", "l_b = 1e-6"))  # ℓ_b/ℓ_c ≈ 4e-6
    assert main(["shear", str(p), "--json"]) == 2
    err = _err(capsys)
    assert str(p) in err and "l_b/l_c" in err


def test_lb_over_lc_refused_once_the_crossings_are_known():
    """ℓ_b/ℓ_c is checked against the measured ℓ_c of the network (BuildReport.l_c, computed
    here independently from a build at an allowed ℓ_b: the crossings do not depend on ℓ_b)."""
    _, rep = build_network(_spec())
    lc = rep.l_c
    hi = limits.LIMITS["lb_over_lc"].hi
    build_network(_spec(species=_species(l_b=0.99 * hi * lc)))
    with pytest.raises(InputError, match="l_b/l_c"):
        build_network(_spec(species=_species(l_b=1.01 * hi * lc)))


def test_report_with_absurd_l_c_is_refused(tmp_path, capsys):
    """An HDF5 network whose report says ℓ_c = 1e-300 μm (ZeroDivisionError in L/λ before)."""
    from semiflex import store

    net, rep = build_network(_spec())
    d = rep.to_dict()
    d["l_c"] = 1e-300
    h5 = tmp_path / "n.h5"
    store.save_network(h5, net, report=d)
    for cmd in (["shear", str(h5), "--json"], ["analyze", str(h5), "--what", "partition",
                                                "-o", str(tmp_path / "p.png")]):
        assert main(cmd) == 2
        err = _err(capsys)
        assert str(h5) in err and "l_b/l_c" in err
    from semiflex.affine import L_over_lambda

    with pytest.raises(InputError):
        L_over_lambda(net, 1e-300)


def test_ranges_are_documented_in_formats_md():
    """docs/formats.md prints the table of semiflex.limits: every key with its range."""
    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    assert "Physical ranges" in text
    assert limits.markdown_table() in text  # the table itself, unchanged
    for key, lim in limits.LIMITS.items():  # … and it has one row per range
        assert f"| `{key}` | {lim.what} | {lim.interval()} | {lim.unit} |" in text, key


# ============================================================================ item 7: creep
def test_creep_with_absurd_modulus_is_refused(tmp_path, capsys):
    """μ = 1.3e304 pN in a [creep] configuration (the run used to report 22 unconverged steps)."""
    text = (ROOT / "examples" / "creep.toml").read_text(encoding="utf-8")
    p = _write(tmp_path, re.sub(r"(?m)^mu = [0-9.e+]+", "mu = 1.3e304", text))
    assert "mu = 1.3e304" in p.read_text()
    assert main(["creep", str(p), "--json", "--checkpoint", str(tmp_path / "ck.h5")]) == 2
    err = _err(capsys)
    assert "mu" in err and "stated range" in err and str(p) in err
    assert not (tmp_path / "ck.h5").exists()


def test_creep_with_unconverged_equilibria_fails():
    """Re-equilibration that cannot reach its tolerance (here 1e-15·k_BT/δ, below the
    round-off of the element forces) ends the run with ConvergenceError; the old engine
    counted the misses (n_unconverged) and reported the run as a result."""
    from semiflex.kinetics.bell import Kinetics
    from semiflex.kinetics.engine import EngineOptions
    from semiflex.protocols.creep import CreepConfig, run_creep

    kappa = 2000 * 4.1e-3
    sp = Species("mt", kappa / 0.025 ** 2, kappa, Monodisperse(3.0))
    spec = NetworkSpec(Box(5.0, 5.0), (sp,), (Density(count=50),),
                       crosslinks=CrosslinkSpec(mode="spring", k=1e5), max_segment=0.3, seed=2)
    net, _ = build_network(spec)
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    cfg = CreepConfig(force=0.5, t_release=None, t_end=0.5, kinetics=kin, seed=7)
    ok = run_creep(net, cfg)  # the default tolerance converges: a control
    assert ok.record.n_unconverged == 0
    with pytest.raises(ConvergenceError, match="did not converge"):
        run_creep(net, dataclasses.replace(cfg, options=EngineOptions(tol=1e-15)))


# ============================================================================ item 9: response
@pytest.fixture(scope="module")
def relaxed():
    from semiflex.energy.model import EnergyModel

    net, rep = build_network(_spec())
    return net, EnergyModel(net)


def test_linear_response_refuses_a_state_off_equilibrium(relaxed):
    """At the relaxed reference state the response is computed; a state displaced by a
    random field (so ∂E/∂u ≠ 0, checked here by finite differences of E) is refused."""
    from semiflex.solve.response import linear_response

    net, m = relaxed
    lr = linear_response(m)
    assert lr.G > 0
    rng = np.random.default_rng(0)
    x = 1e-4 * rng.standard_normal(m.n_free)
    F = np.eye(2)
    # independent evidence that x is not an equilibrium: E changes to first order along −x
    h = 1e-3
    E0 = m.value_and_gradient(x, F)[0]
    dE = (m.value_and_gradient(x * (1 + h), F)[0] - m.value_and_gradient(x * (1 - h), F)[0]) / (2 * h)
    assert abs(dE) > 1e-3 * abs(E0)
    with pytest.raises(ConvergenceError, match="not an equilibrium"):
        linear_response(m, x=x)
    # a sheared state that was not relaxed (the affine state x = 0 at γ = 1e-3) is refused too
    from semiflex.box import simple_shear

    with pytest.raises(ConvergenceError):
        linear_response(m, F=simple_shear(1e-3), x=m.zeros())
    # … and accepted once relaxed by Newton to the same criterion
    from semiflex.solve.minimize import minimize_newton

    r = minimize_newton(m, simple_shear(1e-3)).require()
    assert linear_response(m, F=simple_shear(1e-3), x=r.x).G == pytest.approx(lr.G, rel=1e-2)


# ============================================================================ item 9: provenance
def test_code_identity_ignores_docstrings_and_comments_but_not_code():
    from semiflex.provenance import source_identity

    base = {"a.py": 'def f(x):\n    """Doc."""\n    return x + 1\n', "b.py": "Y = 2\n"}
    same = {"a.py": '# a comment\n\ndef f(x):\n    """Other words."""\n\n    return x + 1  # why\n',
            "b.py": '"""Module doc."""\nY = 2\n'}
    changed = {"a.py": 'def f(x):\n    """Doc."""\n    return x + 2\n', "b.py": "Y = 2\n"}
    renamed = {"c.py": base["a.py"], "b.py": base["b.py"]}
    h = source_identity(base)
    assert len(h) == 64 and source_identity(same) == h
    assert source_identity(changed) != h and source_identity(renamed) != h


def _strip_at_every_node(tree):
    """Docstring removal by its definition: at every module, class and function node (ast.walk)."""
    import ast

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            b = node.body
            if b and isinstance(b[0], ast.Expr) and isinstance(b[0].value, ast.Constant) \
                    and isinstance(b[0].value.value, str):
                node.body = b[1:] or [ast.Pass()]
    return tree


def test_code_identity_is_the_package_source():
    """The package identity is the SHA-256 of the files under src/semiflex, read here, each path
    and the dump of its tree with the docstrings removed at every node; the study identity, made
    in the same pass, that of the files a study run can import (STUDY_EXCLUDED left out)."""
    import ast
    import hashlib

    import semiflex
    from semiflex.provenance import STUDY_EXCLUDED, code_identity, study_code_identity

    pkg = Path(semiflex.__file__).resolve().parent
    files = {f.relative_to(pkg).as_posix(): f.read_text(encoding="utf-8") for f in pkg.rglob("*.py")
             if "__pycache__" not in f.parts}
    assert "study.py" in files and "solve/linalg.py" in files
    whole, study = hashlib.sha256(), hashlib.sha256()
    for rel in sorted(files):
        tree = _strip_at_every_node(ast.parse(files[rel]))
        record = rel.encode() + b"\0" + ast.dump(tree, include_attributes=False).encode() + b"\0"
        whole.update(record)
        if not any(rel == e or rel.startswith(e.rstrip("/") + "/") for e in STUDY_EXCLUDED):
            study.update(record)
        else:
            assert rel == "cli.py" or rel.startswith(("viz/", "kinetics/", "dynamics/", "protocols/", "io", "repro"))
    assert code_identity() == whole.hexdigest()
    assert study_code_identity() == study.hexdigest() != code_identity()


def test_docstring_removal_reaches_definitions_in_every_kind_of_block():
    """The removal walks statements only (a definition is never inside an expression): a
    definition nested in if/else, try/except/finally, for, while, with and match loses its
    docstring as the removal at every node would have it."""
    import ast

    from semiflex.provenance import _without_docstrings

    nested = ('"""m"""\nif X:\n    def a():\n        "d"\n        return 1\nelse:\n    class B:\n        "d"\n'
              'try:\n    pass\nexcept E:\n    def c():\n        "d"\nfinally:\n    async def e():\n        "d"\n'
              'for i in r:\n    def f():\n        "d"\n        def g():\n            "d"\n'
              'with m:\n    while t:\n        def h():\n            "d"\n            x = 1\n'
              'match v:\n    case 1:\n        def k():\n            "d"\n')
    got = ast.dump(_without_docstrings(ast.parse(nested)))
    assert got == ast.dump(_strip_at_every_node(ast.parse(nested)))
    assert "value='d'" not in got and "value='m'" not in got and got.count("FunctionDef(") == 7


def test_run_id_keys_on_code_and_backend(monkeypatch):
    """Same parameters, other code or another linear solver → another cache key (the old key
    hashed __version__, unchanged across 83 commits)."""
    import semiflex.provenance as pv
    import semiflex.solve.linalg as la
    from semiflex import study

    cfg = {"box": {"W": 6.0}}
    a = study.run_id(cfg, "linear", {})
    assert study.run_id(cfg, "linear", {}) == a
    monkeypatch.setattr(pv, "study_code_identity", lambda: "0" * 64)
    b = study.run_id(cfg, "linear", {})
    assert b != a
    other = "superlu" if la.resolve_backend("auto") == "cholmod" else "cholmod"
    monkeypatch.setattr(la, "resolve_backend", lambda backend: other)
    assert study.run_id(cfg, "linear", {}) not in (a, b)


def test_run_records_code_identity_and_linear_solver(tmp_path):
    import h5py

    from semiflex.provenance import code_identity
    from semiflex.solve.linalg import resolve_backend
    from semiflex.study import run_task

    doc = {"seed": 1, "box": {"W": 6.0}, "species": [{"name": "a", "mu": 1.0, "l_b": 0.012,
           "lengths": {"kind": "mono", "L": 2.0}, "density": {"L_over_lc": 8.0}}]}
    for task in ("theory", "linear"):
        rec = run_task({"id": f"r{task}", "config": doc, "task": task, "task_options": {}}, str(tmp_path))
        assert rec["status"] == "done", rec
        prov = rec["metrics"]["provenance"]
        assert prov["code_sha256"] == code_identity()
        assert prov["linear_solver"]["backend"] == resolve_backend("auto")
        with h5py.File(rec["h5"], "r") as f:
            raw = f.attrs["metrics"] if "metrics" in f.attrs else json.loads(f.attrs["extra"])["metrics"]
            stored = json.loads(raw) if isinstance(raw, (str, bytes)) else raw
        assert stored["provenance"]["code_sha256"] == code_identity()


# ============================================================================ item 9: the CLI
@pytest.mark.parametrize("argv,dest,value", [
    (["shear", "n.toml", "--strain", "-1e-3"], "strain", -1e-3),
    (["shear", "n.toml", "--strain", "-2.5E-2"], "strain", -2.5e-2),
    (["shear", "n.toml", "--strain", "-.5"], "strain", -0.5),
    (["creep", "c.toml", "--force", "-1e1"], "force", -10.0),
    (["rheology", "r.toml", "--amplitude", "-1e-2"], "amplitude", -1e-2),
    (["analyze", "n.toml", "--what", "buckling", "-o", "b.png", "--strains", "-1e-3", "2e-3"],
     "strains", [-1e-3, 2e-3]),
    (["demo", "--strain", "-5e-2"], "strain", -5e-2),
])
def test_negative_numbers_in_scientific_notation(argv, dest, value):
    from semiflex.cli import build_parser

    assert getattr(build_parser().parse_args(argv), dest) == value


def test_options_are_still_options():
    from semiflex.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["shear", "n.toml", "--strain", "-x"])
    with pytest.raises(SystemExit):
        build_parser().parse_args(["shear", "n.toml", "-e5"])


def test_shear_with_negative_strain_runs(tmp_path, capsys):
    """γ = −1e-3 by Newton: the energy modulus equals the linear-response G (to O(γ))."""
    p = _write(tmp_path, CONFIG)
    assert main(["shear", str(p), "--json"]) == 0
    lin = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert main(["shear", str(p), "--method", "newton", "--strain", "-1e-3", "--json"]) == 0
    nt = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert nt["strain"] == -1e-3 and nt["converged"]
    assert nt["G"] == pytest.approx(lin["G"], rel=1e-2)


@pytest.fixture(scope="module")
def net_json(tmp_path_factory):
    """A network built from CONFIG, written as semiflex-filaments JSON."""
    from semiflex.config import load_config
    from semiflex.io import network_to_json

    d = tmp_path_factory.mktemp("json")
    p = _write(d, CONFIG)
    spec, _ = load_config(p)
    net, _ = build_network(spec)
    js = d / "net.json"
    network_to_json(net, js)
    return p, js


def test_every_network_command_takes_json(net_json, tmp_path, capsys):
    """shear, show and analyze read a semiflex-filaments JSON (they used to parse it as TOML).
    The JSON network is the built network again: the same G as from the TOML, and as the
    library's own build of the JSON."""
    from semiflex.energy.model import EnergyModel
    from semiflex.io import build_from_json
    from semiflex.solve.response import linear_response

    toml, js = net_json
    assert main(["shear", str(toml), "--json"]) == 0
    from_toml = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert main(["shear", str(js), "--json"]) == 0
    from_json = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    net, _ = build_from_json(js)
    G_lib = linear_response(EnergyModel(net)).G
    assert from_json["G"] == pytest.approx(G_lib, rel=1e-12)
    assert from_json["G"] == pytest.approx(from_toml["G"], rel=1e-9)
    png = tmp_path / "n.png"
    assert main(["show", str(js), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    out = tmp_path / "part.png"
    assert main(["analyze", str(js), "--what", "partition", "-o", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["G"] == pytest.approx(G_lib, rel=1e-12) and out.exists()


def test_network_format_by_content_and_unknown_formats(net_json, tmp_path, capsys):
    toml, js = net_json
    other = tmp_path / "network.data"  # no known extension: recognised by its content
    other.write_bytes(js.read_bytes())
    assert main(["shear", str(other), "--json"]) == 0
    capsys.readouterr()
    junk = tmp_path / "net.cfg"
    junk.write_text("W = 6\n")
    assert main(["shear", str(junk)]) == 2
    err = _err(capsys)
    assert str(junk) in err and "unknown network format" in err and ".json" in err and ".h5" in err
    # the same network scaled by 1e-4 (box, points, crosslink arcs, ℓ_b): a box outside its range
    doc = json.loads(js.read_text())
    doc["box"] = {k: v * 1e-4 for k, v in doc["box"].items()}
    for f in doc["filaments"]:
        f["points"] = [[x * 1e-4, y * 1e-4] for x, y in f["points"]]
    for e in doc["crosslinks"]["explicit"]:
        e["s_a"], e["s_b"] = e["s_a"] * 1e-4, e["s_b"] * 1e-4
    doc["crosslinks"]["min_spacing"] *= 1e-4  # (an export of pins records it: the mesh's floor)
    doc["species"][0]["kappa"] *= 1e-8
    small = tmp_path / "small.json"
    small.write_text(json.dumps(doc))
    assert main(["shear", str(small)]) == 2
    err = _err(capsys)
    assert str(small) in err and "box.Lx" in err and "stated range" in err
    # … and the ℓ_b/ℓ_c check of the build names the file too (ℓ_b not scaled: ratio 1e4 × too big)
    doc["species"][0]["kappa"] *= 1e8
    small.write_text(json.dumps(doc))
    assert main(["shear", str(small)]) == 2
    err = _err(capsys)
    assert str(small) in err and "l_b/l_c" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something-else"}')
    assert main(["show", str(bad), "-o", str(tmp_path / "x.png")]) == 2
    assert str(bad) in _err(capsys)


@pytest.mark.slow
def test_study_identity_leaves_out_only_modules_no_study_task_imports(tmp_path):
    """study_code_identity() skips STUDY_EXCLUDED (CLI, reports, kinetics, …) so that editing
    them keeps stored study results; every study task is run here in a fresh interpreter and
    none of the excluded modules may have been imported by it."""
    import subprocess
    import sys

    from semiflex.provenance import STUDY_EXCLUDED, code_identity, study_code_identity

    assert study_code_identity() != code_identity()
    code = f"""
import json, sys
from semiflex.study import run_task
doc = {{"seed": 1, "box": {{"W": 5.0}}, "species": [{{"name": "a", "mu": 1.0, "l_b": 0.012,
       "lengths": {{"kind": "mono", "L": 2.0}}, "density": {{"L_over_lc": 9.0}}}},
       {{"name": "mt", "mu": 1.0, "kappa": 0.036, "lengths": {{"kind": "mono", "L": 4.0}},
        "density": {{"count": 4}}}}], "crosslinks": {{"forbidden": [["mt", "mt"]]}}}}
tasks = [("theory", {{}}), ("linear", {{"affine": "4.2"}}), ("nonaffinity", {{"density_species": "mt", "grid": 4}}),
         ("nonaffinity", {{"phi": 0.5}}), ("field", {{}}), ("sweep", {{"gammas": [0.001, 0.002]}}),
         ("delta_G", {{"gammas": [0.001]}}), ("buckling", {{"gammas": [0.002, 0.004], "grid": 4}})]
for i, (task, opts) in enumerate(tasks):
    rec = run_task({{"id": f"r{{i}}", "config": doc, "task": task, "task_options": opts}}, {str(tmp_path)!r})
    assert rec["status"] == "done", (task, rec["reason"])
print(json.dumps(sorted(m for m in sys.modules if m.startswith("semiflex"))))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    loaded = json.loads(r.stdout.strip().splitlines()[-1])
    excluded = [e[:-3].replace("/", ".") if e.endswith(".py") else e.replace("/", ".") for e in STUDY_EXCLUDED]
    bad = [m for m in loaded for e in excluded if m == f"semiflex.{e}" or m.startswith(f"semiflex.{e}.")]
    assert not bad, f"study tasks imported modules left out of the study identity: {bad}"


def test_studies_ship_with_the_package():
    """`semiflex reproduce` and `semiflex study run fig3_4` find their study files in the
    installed package (src/semiflex/studies/, package data in pyproject.toml), not in a source
    checkout: every study file matches the declared package-data glob."""
    import fnmatch
    import importlib.resources
    import tomllib
    from pathlib import Path

    from semiflex.cli import STUDIES_DIR

    root = Path(__file__).resolve().parents[1]
    shipped = importlib.resources.files("semiflex") / "studies"
    names = sorted(p.name for p in Path(str(shipped)).glob("*.toml"))
    assert len(names) >= 20 and "fig3_4.toml" in names
    assert Path(str(shipped)).resolve() == STUDIES_DIR.resolve()
    globs = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]["package-data"]["semiflex"]
    for n in names:
        assert any(fnmatch.fnmatch(f"studies/{n}", g) for g in globs), n


def test_every_shipped_study_loads_with_both_presets_and_its_claims_parse():
    """A study file is read (structure, task options, claims) when it is loaded; a shipped one
    that does not load would only fail when a user runs it."""
    from pathlib import Path

    from semiflex.cli import STUDIES_DIR
    from semiflex.study import load_study

    files = sorted(Path(STUDIES_DIR).glob("*.toml"))
    assert files
    for p in files:
        for preset in ("quick", "full"):
            st = load_study(p, preset)
            assert st.runs, (p.name, preset)
        assert isinstance(st.claims, tuple), p.name
