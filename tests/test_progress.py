"""The progress protocol (semiflex.progress) and how the command line shows it: monotone
reports from the minimisers, the kinetic engine and `semiflex reproduce`; bars only on a
terminal, never in --json or piped output; -v diagnostics through logging."""

import contextlib
import dataclasses
import json
import os
import pty
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.kinetics.bell import Kinetics
from semiflex.progress import Progress, report
from semiflex.protocols.creep import CreepConfig, run_creep
from semiflex.solve.minimize import minimize_lbfgsb, minimize_newton

ROOT = Path(__file__).resolve().parent.parent
ESC = re.compile(r"\x1b\[")  # any terminal escape sequence
BAR = "━"  # rich's bar glyph


class Recorder:
    def __init__(self):
        self.seen: list[Progress] = []

    def __call__(self, p):
        assert isinstance(p, Progress)
        self.seen.append(p)

    def stage(self, name):
        return [p for p in self.seen if p.stage == name]


def _assert_monotone(reports):
    done = np.array([p.done for p in reports], float)
    assert done.size >= 2
    assert np.all(np.diff(done) >= 0), done


def test_progress_is_frozen_and_report_without_callback_is_silent():
    p = Progress("x", 1, 4, {"a": 1.0})
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.done = 2
    assert p.fraction == 0.25 and Progress("x", 3).fraction is None
    report(None, "x", 1)  # nothing to call: no error
    rec = Recorder()
    report(rec, "x", 2, 5, residual=0.5)
    (q,) = rec.seen
    assert (q.stage, q.done, q.total, dict(q.info)) == ("x", 2, 5, {"residual": 0.5})
    with pytest.raises(TypeError):
        q.info["residual"] = 1.0  # read-only


def _mikado(W=4.0, L_over_lambda=4.0, seed=1):
    sp = Species.from_bending_length("F-actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    return NetworkSpec(Box.square(W), (sp,), (Density(L_over_lambda=L_over_lambda),), seed=seed)


@pytest.fixture(scope="module")
def model():
    rec = Recorder()
    net, _ = build_network(_mikado(W=3.0), progress=rec)
    build = rec.stage("build")
    _assert_monotone(build)
    assert build[-1].done == build[-1].total and build[-1].info["n_dof"] == net.n_dof
    return EnergyModel(net)


@pytest.mark.parametrize("minimise, options", [(minimize_newton, {}), (minimize_lbfgsb, {"maxiter": 40})])
def test_minimiser_reports_monotone_iterations_and_ends(model, minimise, options):
    """Every iteration is reported, then one last report with total = done = iterations
    (L-BFGS-B is stopped at 40 iterations: it takes thousands on this network)."""
    rec = Recorder()
    r = minimise(model, simple_shear(0.02), progress=rec, **options)
    seen = rec.stage("minimise")
    assert seen == rec.seen
    _assert_monotone(seen)
    assert all(p.total is None for p in seen[:-1]) and len(seen) == r.iterations + 1
    last = seen[-1]
    assert last.total == last.done == r.iterations and last.info["converged"] == r.converged
    assert r.converged == (minimise is minimize_newton)
    resid = np.array([p.info["residual"] for p in seen[:-1]])
    assert np.isfinite(resid).any() and last.info["residual"] == pytest.approx(r.residual, rel=1e-12)


def test_minimiser_stops_when_the_callback_raises(model):
    """L-BFGS-B stops cleanly on StopIteration from the callback: an unconverged result."""
    def stop(p):
        if p.done >= 3 and p.total is None:
            raise StopIteration

    r = minimize_lbfgsb(model, simple_shear(0.02), progress=stop)
    assert not r.converged and r.iterations <= 4

    # a deadline callback raises on every report after the deadline, the last one included (the
    # L-BFGS-B baselines of benchmarks/bench_shear.py and bench_rheology.py crashed on it)
    def deadline(p):
        if p.done >= 3:
            raise StopIteration

    r2 = minimize_lbfgsb(model, simple_shear(0.02), progress=deadline)
    assert not r2.converged and r2.iterations <= 4


def test_creep_reports_monotone_simulated_time_with_events_strain_bonds():
    kt = 2000 * 4.1e-3
    mt = Species("mt", kt / 0.025**2, kt, Monodisperse(3.0))
    spec = NetworkSpec(Box(5.0, 5.0), (mt,), (Density(count=50),),
                       crosslinks=CrosslinkSpec(mode="spring", k=1e5), max_segment=0.3, seed=2)
    net, _ = build_network(spec)
    rec = Recorder()
    cfg = CreepConfig(t_release=0.5, t_end=1.0, kinetics=Kinetics(p_off=0.2, p_on=0.8, delta=0.05), seed=5)
    res = run_creep(net, cfg, force=0.3, progress=rec)
    seen = rec.stage("kinetics")
    _assert_monotone(seen)
    assert all(p.total == 1.0 for p in seen) and seen[-1].done >= 1.0
    events = np.array([p.info["events"] for p in seen])
    assert np.all(np.diff(events) >= 0) and events[-1] == res.record.n_breaks + res.record.n_binds
    assert all(0 <= p.info["bonded_fraction"] <= 1 and np.isfinite(p.info["strain"]) for p in seen)
    assert max(abs(p.info["strain"]) for p in seen) > 0  # the load strains the network


STUDY = """
name = "tiny_progress"
figure = "test"
title = "tiny study"
task = "linear"
[base]
seed = 1
[base.box]
W = 4.0
[[base.species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 2.0 }
density = { L_over_lambda = 6.0 }
[grid]
"species.0.density.L_over_lambda" = [5.0, 8.0]
seed = [1, 2]
[plot]
x = "L_over_lambda"
y = "G_over_G_affine"
"""


def test_reproduce_reports_monotone_runs(tmp_path, monkeypatch, capsys):
    """`semiflex reproduce` hands the display every study's runs and its own count over all
    studies; both only grow and end at the total."""
    from semiflex import cli

    p = tmp_path / "tiny_progress.toml"
    p.write_text(STUDY)
    rec = Recorder()
    monkeypatch.setattr(cli, "_progress_bars", lambda args: contextlib.nullcontext(rec))
    rc = cli.main(["reproduce", str(p), "--results", str(tmp_path / "res"), "--workers", "1", "--json"])
    assert rc == 0
    for stage in ("study", "reproduce"):
        seen = rec.stage(stage)
        _assert_monotone(seen)
        assert seen[-1].done == seen[-1].total == 4
    json.loads(capsys.readouterr().out)


# ------------------------------------------------------------------ the command line

from networks import TINY_TOML  # noqa: E402  (tests/networks.py)


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
                COLUMNS="200")


def _on_terminal(cmd, cwd):
    """Run ``cmd`` with stdout and stderr on a pseudo-terminal; returns (all output, rc)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, cwd=cwd, env=_env())
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return b"".join(chunks).decode("utf-8", "replace"), proc.wait(timeout=300)


SHEAR = [sys.executable, "-m", "semiflex.cli", "shear", "tiny.toml", "--method", "newton", "--strain", "0.02"]


@pytest.fixture(scope="module")
def tiny_toml(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "tiny.toml").write_text(TINY_TOML)
    return d


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_bars_on_a_terminal_none_when_piped_or_json_and_verbose_logging(tiny_toml):
    """On a terminal the stages are drawn as bars; piped output and --json (on a terminal
    too) carry no bar and no escape code, and the JSON is the same object either way; -v
    adds logging diagnostics on stderr, never on stdout."""
    out, rc = _on_terminal(SHEAR, tiny_toml)
    assert rc == 0, out
    assert BAR in out and "minimising" in out and "linear response" in out  # the bars were drawn
    assert re.search(r"^G: |│ G ", out, re.M)

    piped = subprocess.run(SHEAR, cwd=tiny_toml, env=_env(), capture_output=True, text=True, timeout=600)
    assert piped.returncode == 0, piped.stderr
    text = piped.stdout + piped.stderr
    assert BAR not in text and "minimising" not in text and not ESC.search(text)
    assert re.search(r"^G: ", piped.stdout, re.M) and "INFO" not in piped.stderr

    out, rc = _on_terminal(SHEAR + ["--json"], tiny_toml)
    assert rc == 0, out
    assert BAR not in out and not ESC.search(out)
    # (a ModelWarning goes to stderr, here merged: the network is nonlinear at the test's strain)
    lines = [ln for ln in out.splitlines() if ln.strip() and not ln.startswith("semiflex: warning:")]
    assert len(lines) == 1
    obj = json.loads(lines[0])
    assert obj["method"] == "newton" and obj["converged"] is True and obj["G"] > 0

    verbose = subprocess.run(SHEAR[:3] + ["-v"] + SHEAR[3:] + ["--json"], cwd=tiny_toml, env=_env(),
                             capture_output=True, text=True, timeout=600)
    assert verbose.returncode == 0, verbose.stderr
    assert set(json.loads(verbose.stdout)) == set(obj)  # stdout is exactly the JSON, same keys
    assert "semiflex: INFO: semiflex.solve.response: linear response:" in verbose.stderr
    assert "semiflex: INFO: semiflex.solve.minimize: newton:" in verbose.stderr
    assert BAR not in verbose.stderr


def test_library_modules_do_not_print():
    """Only cli.py prints (diagnostics go through logging)."""
    import ast

    src = ROOT / "src" / "semiflex"
    offenders = []
    for f in src.rglob("*.py"):
        if f.name == "cli.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                offenders.append(f"{f.relative_to(src)}:{node.lineno}")
    assert offenders == []
