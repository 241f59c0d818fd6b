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
from semiflex.build import CrosslinkSpec, Density, NetworkSpec, build_network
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
    from semiflex.analysis.affine import L_over_lambda

    with pytest.raises(InputError):
        L_over_lambda(net, 1e-300)


def test_ranges_are_documented_in_formats_md():
    """docs/formats.md prints the table of semiflex.limits: every key with its range."""
    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    assert "Physical ranges" in text
    for key, lim in limits.LIMITS.items():
        row = next((ln for ln in text.splitlines() if ln.startswith(f"| `{key}` |")), None)
        assert row is not None, key
        assert lim.interval() in row and lim.unit in row


# ============================================================================ item 7: creep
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
