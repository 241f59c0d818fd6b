"""Labile crosslinks (Chapter 6): fast energy, re-equilibration with factor updates, the two
kinetic schemes, creep/recovery protocols, checkpoints (incl. kill -9 + resume), statistics."""

import json
from dataclasses import replace
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.errors import ConfigError, InputError
from semiflex.kinetics.bell import Kinetics
from semiflex.kinetics.engine import load_checkpoint
from semiflex.kinetics.engine import EngineOptions, LabileSimulation, Phase, Schedule
from semiflex.kinetics.equilibrium import Equilibrator
from semiflex.kinetics.bonds import Bonds
from semiflex.kinetics.results import load_result, save_result
from semiflex.kinetics import stats
from semiflex.protocols.creep import (CreepConfig, analyse, creep_config_from_dict, creep_summary,
                                      load_creep_config, run_creep, run_unloaded)
from semiflex.solve.stress import stress_equilibrium

ROOT = Path(__file__).resolve().parent.parent
KBT = 4.1e-3


def _mt(L):
    kappa = 2000 * KBT  # microtubule: L_p = 2000 μm, ℓ_b = 0.025 μm
    return Species("mt", kappa / 0.025**2, kappa, Monodisperse(L))


def _spec(W=6.0, n=96, L=3.0, seg=0.3, seed=2):
    return NetworkSpec(Box(W, W), (_mt(L),), (Density(count=n),),
                       crosslinks=CrosslinkSpec(mode="spring", k=1e5), max_segment=seg, seed=seed)


@pytest.fixture(scope="module")
def net():
    """Small dense spring network: 96 filaments of 3 μm in 6 × 6 μm, ≈720 sites."""
    return build_network(_spec())[0]


@pytest.fixture(scope="module")
def tiny():
    return build_network(_spec(W=5.0, n=50, L=3.0, seg=0.3, seed=2))[0]


# ============================================================================ mechanics
def _element_table_gradient(model, x, F):
    """E, ∂E/∂x, ∂E/∂F assembled element by element (tests/networks.py), not by the operator."""
    from networks import element_assembly

    return element_assembly(model, x, F)[:3]


def test_bond_states_in_the_model_match_a_model_built_with_them(net):
    """Bond states and rest vectors set through Bonds (EnergyModel.set_parameters) give the
    energy, parts, gradient and ∂E/∂F of a model built from scratch with those parameters,
    assembled element by element (not through the operator)."""
    import dataclasses

    m = EnergyModel(net)
    rng = np.random.default_rng(0)
    active = rng.random(net.n_crosslinks) < 0.7
    r0 = rng.normal(size=(net.n_crosslinks, 2)) * 1e-4
    bonds = Bonds(m, active=active, r0=r0)
    assert m.version == 0 and bonds.model.version > 0  # the given model is not changed
    x = rng.normal(size=m.n_free) * 1e-3
    F = np.array([[1.0, 3e-3], [0.0, 1.0]])
    ev = bonds.model.evaluate(x, F)
    xl = dataclasses.replace(m.term("crosslink"), active=active, d0=r0[:, None, :])
    ref = EnergyModel(net, [t if t.name != "crosslink" else xl for t in m.terms])
    E, g, gF = _element_table_gradient(ref, x, F)
    assert ev.energy == pytest.approx(E, rel=1e-12)
    np.testing.assert_allclose(ev.grad, g, atol=1e-10 * np.abs(g).max())
    np.testing.assert_allclose(ev.gradient_F, gF, rtol=1e-11, atol=1e-11 * np.abs(gF).max())
    part = ref.partition(x, F)
    assert ev.parts["crosslink"] == pytest.approx(part["crosslink"], rel=1e-12)
    assert ev.parts["stretch"] == pytest.approx(sum(part["stretch"].values()), rel=1e-12)
    # a site changed afterwards: the same as a fresh model with the new state
    i = int(np.flatnonzero(active)[0])
    v = bonds.model.version
    bonds.set(i, active=False)
    bonds.set(i + 1, r0=(2e-4, -1e-4))
    assert bonds.model.version == v + 2 and not bonds.active[i]
    np.testing.assert_array_equal(bonds.r0[i + 1], [2e-4, -1e-4])
    a2, r2 = active.copy(), r0.copy()
    a2[i], r2[i + 1] = False, (2e-4, -1e-4)
    ref2 = ref.with_terms([t if t.name != "crosslink" else dataclasses.replace(xl, active=a2, d0=r2[:, None, :])
                           for t in ref.terms])
    E2, g2, _ = _element_table_gradient(ref2, x, F)
    ev2 = bonds.model.evaluate(x, F)
    assert ev2.energy == pytest.approx(E2, rel=1e-12) and ev2.energy != ev.energy
    np.testing.assert_allclose(ev2.grad, g2, atol=1e-10 * np.abs(g2).max())


def _wheel_backends():
    from semiflex.solve.linalg import available_backends

    return [b for b in available_backends() if b != "cholmod"]


@pytest.mark.parametrize("method,border,backend", [("update", "factor", "auto"), ("update", "schur", "auto"),
                                                   ("pcg", "factor", "auto"), ("refactor", "factor", "auto")]
                         + [("lowrank", bd, b) for b in _wheel_backends() for bd in ("factor", "schur")]
                         + [("lowrank-2", "factor", _wheel_backends()[0])])
def test_reequilibration_matches_direct_minimisation(tiny, method, border, backend):
    """Every re-equilibration method reaches the equilibrium of the current bond states
    (``lowrank-2``: Woodbury with max_rank = 4, so the factor is dropped and rebuilt every
    second event)."""
    from semiflex.solve.linalg import available_backends

    if method == "update" and "cholmod" not in available_backends():
        pytest.skip("factor updates need CHOLMOD (scikit-sparse)")
    m = EnergyModel(tiny)
    rng = np.random.default_rng(1)
    act = rng.random(tiny.n_crosslinks) < 0.85
    se = Bonds(m, active=act)
    kw = {"method": "lowrank", "max_rank": 4} if method == "lowrank-2" else {"method": method}
    eq = Equilibrator(se, control="stress", force=0.3, border=border, tol=1e-7, backend=backend, **kw)
    assert eq.relax().converged
    for i in rng.choice(tiny.n_crosslinks, 8, replace=False):
        eq.set_bond(i, not se.active[i])
        info = eq.relax()
        assert info.converged
    ref = stress_equilibrium(se.model, 0.3, tol=1e-9)
    assert ref.converged
    assert eq.gamma == pytest.approx(ref.gamma, rel=1e-6)
    np.testing.assert_allclose(eq.x, ref.x[:-1], atol=1e-8 * np.abs(ref.x).max())
    if method == "lowrank-2":
        assert eq.n_refactor >= 3  # 8 events, at most 2 per factor


def test_lowrank_solve_is_the_solve_with_the_current_stiffness(tiny):
    """Sherman–Morrison–Woodbury on the factor of the last refactorisation solves exactly with the
    stiffness after the toggled springs (checked against a direct solve of the assembled matrix)."""
    import scipy.sparse as sp

    from semiflex.solve.stress import bordered

    m = EnergyModel(tiny)
    rng = np.random.default_rng(4)
    se = Bonds(m, active=rng.random(tiny.n_crosslinks) < 0.85)
    eq = Equilibrator(se, control="stress", force=0.3, method="lowrank", backend=_wheel_backends()[0], tol=1e-7)
    eq.relax()
    eq.refactor()
    for i in rng.choice(tiny.n_crosslinks, 6, replace=False):
        eq.set_bond(i, not se.active[i])
    H, b, c = eq.stiffness()  # same state: differs from the factored stiffness by the toggles only
    A = sp.csc_matrix(bordered(H, b, c))
    A = A + eq._eps * sp.identity(A.shape[0])
    rhs = rng.standard_normal(A.shape[0])
    direct = sp.linalg.spsolve(A.tocsc(), rhs)
    np.testing.assert_allclose(eq._solve_factored(rhs), direct, rtol=0, atol=1e-8 * np.abs(direct).max())
    assert eq._lr["r"] == 12


def test_without_scikit_sparse_kinetics_picks_the_wheel_and_lowrank(monkeypatch, tiny):
    """scikit-sparse hidden: the equilibrator runs the best installed backend with Woodbury
    (``lowrank``), not CG preconditioned by a stale factor (``pcg``, 5–50× slower, measured)."""
    import semiflex.solve.linalg as la

    monkeypatch.setattr(la, "_cholmod", None)
    se = Bonds(EnergyModel(tiny), active=np.ones(tiny.n_crosslinks, bool))
    eq = Equilibrator(se, control="stress", force=0.3)
    assert eq.backend == la.available_backends()[0] != "cholmod"
    assert eq.method == "lowrank"
    with pytest.raises(InputError, match="scikit-sparse"):
        Equilibrator(se, method="update")


def test_rebinding_is_force_free_and_strain_control(tiny):
    se = Bonds(EnergyModel(tiny), active=np.ones(tiny.n_crosslinks, bool))
    eq = Equilibrator(se, control="strain", gamma=2e-4, tol=1e-7)
    assert eq.relax().converged
    i = int(np.argmax(np.hypot(*eq.spring_forces().T)))
    eq.set_bond(i, False)
    eq.relax()
    g_before = eq.gradient().copy()
    eq.set_bond(i, True)  # rebinds at the current (separated) positions with zero force
    assert np.hypot(*eq.spring_forces()[i]) == 0.0
    eq._eval = None  # a fresh evaluation agrees
    assert np.hypot(*eq.spring_forces()[i]) < 1e-10
    np.testing.assert_allclose(eq.gradient(), g_before, atol=1e-9)
    assert eq.gamma == 2e-4
    assert eq.relax().iterations == 0


# ============================================================================ kinetics
def test_kinetics_validation():
    with pytest.raises(InputError):
        Kinetics(p_off=-1)
    with pytest.raises(InputError):
        Kinetics(scheme="euler")
    with pytest.raises(InputError):
        Kinetics(window=(1.5, 0.5))
    k = Kinetics(p_off=0.2, p_on=0.8)
    assert k.bonded_fraction_unloaded == pytest.approx(0.8)
    assert k.f_beta == pytest.approx(0.41)
    assert k.off_rates(np.array([0.0, 0.41]))[1] == pytest.approx(0.2 * np.e)
    assert np.isfinite(k.off_rates(np.array([1e6]))).all()
    with pytest.raises(InputError):
        Schedule((Phase(1.0, "stress", 1.0),), 2.0)


@pytest.fixture(scope="module")
def unloaded_runs(net):
    """``unloaded_runs(scheme, t_end)``: the unloaded run from 30 % bonded, made on first use (the
    default run needs only the short dissertation one: 3 s, against 20 s for both to t = 80)."""
    import functools

    @functools.cache
    def run(scheme: str, t_end: float):
        kin = Kinetics(p_off=0.2, p_on=0.8, scheme=scheme)
        return run_unloaded(net, CreepConfig(kinetics=kin, seed=3), bonded_fraction=0.3, t_end=t_end)

    return run


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["gillespie", "dissertation"])
def test_unloaded_bonded_fraction_approaches_steady_state(unloaded_runs, scheme):
    """Fig. 6.4: from 30 % bonded, the time-averaged bonded fraction over the second half
    is p_on/(p_on + p_off) within 0.01 (no forces, no solves)."""
    res = unloaded_runs(scheme, 80.0)
    rec = res.record
    assert rec.bonded_fraction[0] == pytest.approx(0.3, abs=0.05)
    assert abs(res.bonded_fraction_mean - 0.8) < 0.01
    assert rec.n_solves == 0 and res.strain_final == 0.0


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_dissertation_scheme_keeps_expected_breaks_per_step(unloaded_runs):
    rec = unloaded_runs("dissertation", 30.0).record
    ser = rec.series
    ok = (ser["dt"] > 0) & (ser["t"] > 10.0) & (ser["t"] < rec.t_final)
    # unloaded: Σ p_off,i = s · p_off · N_b must lie in the window (0.5, 1.5) on every step
    S = ser["dt"][ok] * 0.2 * ser["n_bonded"][np.flatnonzero(ok) - 1]
    assert S.min() > 0.5 - 0.05 and S.max() < 1.5 + 0.05
    breaks_per_step = rec.n_breaks / rec.steps
    assert 0.7 < breaks_per_step < 1.3
    # time per step is the rescaled prefactor: Σ dt = t_end
    assert ser["dt"][1:].sum() == pytest.approx(rec.t_final, rel=1e-9)


@pytest.fixture(scope="module")
def creep_runs(net):
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)  # strong Bell coupling for a small network
    cfg = CreepConfig(t_release=None, t_end=4.0, kinetics=kin, seed=5)
    return [run_creep(net, cfg, force=f) for f in (0.15, 0.3, 0.6)]


@pytest.mark.slow  # 18 s; the default run creeps in test_creep_release_recovery and one_creep_run
def test_creep_elastic_strains_creep_rates_and_bonded_fraction(creep_runs):
    """Fig. 6.5: instantaneous strains 1:2:4, faster creep and fewer bonds at higher force."""
    el = np.array([r.elastic_strain for r in creep_runs])
    np.testing.assert_allclose(el / el[0], [1, 2, 4], rtol=0.05)
    rates = [r.creep_rate for r in creep_runs]
    assert rates[0] > 0 and rates[0] < rates[1] < rates[2]
    bf = [r.bonded_fraction_mean_loaded for r in creep_runs]
    assert bf[0] > bf[1] > bf[2] and bf[0] < 0.8
    for r in creep_runs:
        assert not r.record.yielded and r.record.n_unconverged == 0


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_creep_release_recovery(net):
    """Fig. 6.7: elastic jump back ≈ forward jump for a short load; a residual strain stays."""
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    r = run_creep(net, CreepConfig(force=0.5, t_release=2.0, t_end=5.0, kinetics=kin, seed=7))
    assert r.release_jump == pytest.approx(r.elastic_strain, rel=0.35)
    assert r.residual_strain > 0 and r.residual_strain < r.creep_strain_measured + r.elastic_strain
    assert 0 < r.original_at_release < 1
    s = creep_summary(r)
    for key in ("events", "sim_time", "strain_final", "bonded_fraction_final", "bonded_fraction_mean",
                "p_on", "p_off", "creep_rate", "wall_s", "events_per_s", "recovery_ratio"):
        assert key in s
    json.dumps(s)
    # work of the load is stored or dissipated: W ≥ elastic energy at all times under load
    ser = r.record.series
    E = ser["E_stretch"] + ser["E_bend"] + ser["E_crosslink"]
    assert np.all(ser["work"][ser["t"] <= 2.0] >= E[ser["t"] <= 2.0] - 1e-12)
    # the jump-back figure plots (originals left at release, jump back / loading jump)
    from semiflex.viz import kinetics as plots
    fig = plots.plot_release_jumps([[r, r]])
    np.testing.assert_allclose(fig.axes[0].lines[0].get_xydata()[0],
                               [r.original_at_release, r.release_jump / r.elastic_strain])
    plots.plt.close(fig)


# ============================================================================ checkpoints
def _sim(net, scheme, ck=48):
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05, scheme=scheme)
    sched = Schedule.creep(0.5, 0.4, 50.0)  # a load change inside the checkpointed stretch
    opts = EngineOptions(refactor_every=16, checkpoint_every=ck, snapshot_breaks=(5,))
    return LabileSimulation.create(net, kin, sched, bonded_fraction=0.8, seed=11, options=opts)


@pytest.mark.parametrize("scheme", ["gillespie", "dissertation"])
def test_checkpoint_resume_is_bit_identical(net, scheme, tmp_path):
    n = 192
    full = _sim(net, scheme).run(max_steps=n)
    part = _sim(net, scheme)
    part.checkpoint_path = tmp_path / "ck.h5"
    part.run(max_steps=n // 2 + 5)  # periodic checkpoint at 96, then one at the stop (101)
    assert load_checkpoint(tmp_path / "ck.h5").step == n // 2 + 5
    part = _sim(net, scheme)
    part.checkpoint_path = tmp_path / "ck.h5"
    part.run(max_steps=n // 2)  # stops on the boundary at step 96
    del part
    resumed = load_checkpoint(tmp_path / "ck.h5")
    assert resumed.step == 96
    resumed.run(max_steps=n - 96)
    a, b = full.series_arrays(), resumed.series_arrays()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    ea, eb = full.event_arrays(), resumed.event_arrays()
    for k in ea:
        np.testing.assert_array_equal(ea[k], eb[k], err_msg=k)
    np.testing.assert_array_equal(full.eq.x, resumed.eq.x)
    assert full.rng.bit_generator.state == resumed.rng.bit_generator.state
    assert len(full.snapshots) == len(resumed.snapshots) == 1


def test_checkpoint_rejects_bad_files(net, tmp_path):
    p = tmp_path / "x.h5"
    p.write_bytes(b"not hdf5")
    with pytest.raises(InputError):
        load_checkpoint(p)
    with pytest.raises(InputError):
        load_checkpoint(tmp_path / "missing.h5")
    # a good checkpoint, then its scalar state damaged one key at a time
    import json
    import shutil

    import h5py

    sim = _sim(net, "gillespie")
    sim.checkpoint_path = tmp_path / "good.h5"
    sim.run(max_steps=8)
    assert load_checkpoint(tmp_path / "good.h5").step == 8
    for key, value, match in (("d", None, "d: field required"), ("t", float("nan"), "t: input should be a finite"),
                              ("step", 10**30, "step: input should be less than or equal to 4611686018427387904"),
                              ("step", 3.0, "step: input should be a valid integer"), ("t", -1.0, "t: input should be greater"),
                              ("t", "soon", "t: input should be a valid number"), ("extra", 1, "unknown key"),
                              ("control", "push", "control: input should be 'stress' or 'strain'")):
        bad = tmp_path / f"bad_{key}.h5"
        shutil.copy(tmp_path / "good.h5", bad)
        with h5py.File(bad, "r+") as f:
            sc = json.loads(f.attrs["scalars"])
            if value is None:
                del sc[key]
            else:
                sc[key] = value
            f.attrs["scalars"] = json.dumps(sc)
        with pytest.raises(InputError, match=match):
            load_checkpoint(bad)
    # the shared header check: version 2 needs a checksum on every dataset; a version-1 file (the
    # same layout, series and events without checksums) still resumes to the same state
    def strip_checksums(f):
        for g in ("series", "events"):
            for k in list(f[g]):
                v = f[g][k][()]
                del f[g][k]
                f[g].create_dataset(k, data=v)
    bare = tmp_path / "bare.h5"
    shutil.copy(tmp_path / "good.h5", bare)
    with h5py.File(bare, "r+") as f:
        assert f.attrs["format_version"] == 2 and f["events/t"].fletcher32
        strip_checksums(f)
    with pytest.raises(InputError, match="has no Fletcher-32 checksum"):
        load_checkpoint(bare)
    with h5py.File(bare, "r+") as f:
        f.attrs["format_version"] = 1
    old, good = load_checkpoint(bare), load_checkpoint(tmp_path / "good.h5")
    assert old.step == good.step == 8 and np.array_equal(old.eq.x, good.eq.x)
    with h5py.File(bare, "r+") as f:
        f.attrs["format_version"] = 3
    with pytest.raises(InputError, match="format_version 3: this semiflex reads checkpoints of versions 1, 2"):
        load_checkpoint(bare)
    # the schema's controls are the engine's
    from semiflex.kinetics.checkpoint import CheckpointScalars
    from semiflex.kinetics.equilibrium import CONTROLS

    import msgspec

    control = {f.name: f.type for f in msgspec.structs.fields(CheckpointScalars)}["control"]
    assert control.__args__ == CONTROLS


_CHILD = r"""
import sys
from semiflex.generate import build_network
sys.path.insert(0, {tests!r})
from test_kinetics import _spec, _sim
net = build_network(_spec())[0]
import time
sim = _sim(net, "gillespie", ck=16)
sim.checkpoint_path = {ck!r}
print("started", flush=True)
# slow down after step 64 so the parent can kill it mid-run (does not touch the trajectory)
sim.run(max_steps={n}, progress=lambda p: time.sleep(0.01) if p.info["step"] > 64 else None)
print("finished", flush=True)
"""


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_kill_9_and_resume_reproduces_the_trajectory(net, tmp_path):
    """A run killed with SIGKILL mid-run and resumed from its last checkpoint gives the
    uninterrupted trajectory exactly."""
    n = 400
    ck = tmp_path / "run.h5"
    code = _CHILD.format(tests=str(Path(__file__).parent), ck=str(ck), n=n)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    err_path = tmp_path / "child.err"
    with open(err_path, "wb") as err:
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=err, env=env)
    try:
        t0 = time.time()
        while time.time() - t0 < 60:
            if ck.exists():
                try:
                    if load_checkpoint(ck).step >= 64:
                        break
                except InputError:
                    pass
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "child finished before it could be killed: " + err_path.read_text()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    sim = load_checkpoint(ck)
    k = sim.step
    assert 64 <= k < n and k % 16 == 0
    sim.run(max_steps=n - k)
    ref = _sim(net, "gillespie", ck=16)  # same options, no checkpoint file
    ref.run(max_steps=n)
    a, b = ref.series_arrays(), sim.series_arrays()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(ref.event_arrays()["site"], sim.event_arrays()["site"])


# ============================================================================ statistics, files, configs
def _fake_record(events, n_fil=10, box=(10.0, 10.0), scheme="dissertation", xl_fil=None):
    from semiflex.kinetics.results import KineticResult

    t, step, kind, site, x, y = events
    n = len(t)
    ev = {"t": np.asarray(t, float), "step": np.asarray(step), "kind": np.asarray(kind), "site": np.asarray(site),
          "f": np.zeros(n), "fx": np.zeros(n), "fy": np.zeros(n), "x": np.asarray(x, float), "y": np.asarray(y, float)}
    ser = {"t": np.array([0.0, float(max(t))]), "gamma": np.zeros(2), "n_bonded": np.array([1, 1]),
           "n_original": np.array([1, 1])}
    return KineticResult(series=ser, events=ev, snapshots=(), kinetics={"scheme": scheme}, schedule={}, options={},
                         n_sites=int(max(site)) + 1, n_filaments=n_fil, box=box, seed=0, steps=int(max(step)) + 1,
                         n_breaks=n, n_binds=0, t_final=float(max(t)), wall_s=0.0, n_unconverged=0,
                         max_residual=0.0, n_refactor=0, n_solves=0, xl_filaments=xl_fil,
                         original_final=np.zeros(1, bool), active_final=np.zeros(1, bool))


def test_break_autocorrelation_of_independent_breaks_is_flat():
    rng = np.random.default_rng(0)
    n_sites, n_fil, n = 400, 40, 20000
    xl_fil = np.stack([rng.integers(0, n_fil, n_sites), rng.integers(0, n_fil, n_sites)], axis=1)
    steps = np.arange(n)
    rec = _fake_record((steps * 0.01, steps, -np.ones(n, int), rng.integers(0, n_sites, n),
                        np.zeros(n), np.zeros(n)), n_fil=n_fil, xl_fil=xl_fil)
    ac = stats.break_autocorrelation(rec, max_lag=20)
    assert ac.raw[0] == pytest.approx(ac.baseline ** 0.5, rel=1e-12)
    np.testing.assert_allclose(ac.normalized[1:], 1.0, atol=0.08)
    # a filament that always breaks twice in a row is correlated at lag 1
    steps2 = np.repeat(np.arange(n // 2) * 5, 2) + np.tile([0, 1], n // 2)
    sites2 = np.repeat(rng.integers(0, n_sites, n // 2), 2)
    rec2 = _fake_record((steps2 * 0.01, steps2, -np.ones(n, int), sites2, np.zeros(n), np.zeros(n)),
                        n_fil=n_fil, xl_fil=xl_fil)
    ac2 = stats.break_autocorrelation(rec2, max_lag=5)
    assert ac2.normalized[1] > 3 and ac2.normalized[1] > ac2.normalized[2]


def test_pair_distribution_uniform_and_clustered():
    rng = np.random.default_rng(1)
    n = 3000
    xy = rng.random((n, 2)) * 10.0
    rec = _fake_record((np.arange(n) * 1.0, np.arange(n), -np.ones(n, int), np.zeros(n, int), xy[:, 0], xy[:, 1]),
                       xl_fil=np.zeros((1, 2), int))
    pd = stats.pair_distribution(rec, window=300, r_max=5.0, n_bins=10)
    assert pd.n_windows == 10
    np.testing.assert_allclose(pd.g[2:], 1.0, atol=0.12)  # uniform: g(r) = 1 (periodic images)
    xy2 = (5.0 + rng.normal(size=(n, 2)) * 0.5) % 10.0
    rec2 = _fake_record((np.arange(n) * 1.0, np.arange(n), -np.ones(n, int), np.zeros(n, int), xy2[:, 0], xy2[:, 1]),
                        xl_fil=np.zeros((1, 2), int))
    pd2 = stats.pair_distribution(rec2, window=300, r_max=5.0, n_bins=10)
    assert pd2.g[0] > 10 * pd2.g[-1]


@pytest.fixture(scope="module")
def one_creep_run(net):
    """One short creep run under load (the middle force of creep_runs, half its duration)."""
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    return run_creep(net, CreepConfig(t_release=None, t_end=2.0, kinetics=kin, seed=5), force=0.3)


def test_result_file_round_trip_plots_and_force_field(one_creep_run, tmp_path, net):
    from semiflex.viz import kinetics as plots
    from semiflex.kinetics.engine import _site_geometry
    from semiflex.viz.figures import save_figure

    r = one_creep_run
    assert r.record.steps > 10 and r.record.n_breaks > 0
    p = save_result(tmp_path / "r.h5", r.record)
    back = load_result(p)
    np.testing.assert_array_equal(back.series["gamma"], r.record.series["gamma"])
    assert analyse(back).creep_rate == pytest.approx(r.creep_rate, rel=1e-12)
    save_figure(plots.plot_creep([r]), tmp_path / "c.png")
    save_figure(plots.plot_energies([r]), tmp_path / "e.png")
    save_figure(plots.plot_bonded_fraction([("a", r.record)]), tmp_path / "b.png")
    ac = stats.break_autocorrelation(r.record, max_lag=10)
    save_figure(plots.plot_autocorrelation(ac), tmp_path / "a.png")
    assert (tmp_path / "a.png").stat().st_size > 0
    # Fig. 6.12: the force-change field of one break
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    sim = LabileSimulation.create(net, kin, Schedule.creep(0.5, None, 1.0), seed=3,
                                  options=EngineOptions(snapshot_breaks=(3,)))
    sim.run(max_steps=40)
    snap = sim.snapshots[0]
    ref, _, _ = _site_geometry(net)
    fld = stats.force_change_field(snap, net.box.wrap(ref), net.box)
    assert np.hypot(*fld.f_broken) > 0
    near = fld.distance < 1.0
    far = fld.distance > 2.5
    mag = np.hypot(fld.df[:, 0], fld.df[:, 1])
    assert mag[near].max() > mag[far].max()  # the redistribution is local
    save_figure(plots.plot_force_change(fld, (net.box.Lx, net.box.Ly)), tmp_path / "f.png")


def test_example_configs_and_validation(tmp_path):
    for name in ("creep", "unloaded"):
        spec, cfg, doc = load_creep_config(ROOT / "examples" / f"{name}.toml")
        assert spec.crosslinks.mode == "spring" and spec.counts() == [250]
        assert spec.species[0].kappa == pytest.approx(2000 * KBT)
        assert spec.species[0].l_b == pytest.approx(0.025)
        assert cfg.kinetics.delta == 0.01 and cfg.kinetics.kBT == KBT
    assert load_creep_config(ROOT / "examples" / "unloaded.toml")[1].bonded_fraction == 0.3
    with pytest.raises(ConfigError, match="bogus"):
        creep_config_from_dict({"bogus": 1})
    with pytest.raises(ConfigError, match="p_off"):
        creep_config_from_dict({"kinetics": {"p_off": -1.0}})
    with pytest.raises(ConfigError, match="solver"):
        creep_config_from_dict({"solver": {"tolerance": 1}})
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "examples" / "creep.toml").read_text().replace('mode = "spring"', 'mode = "pin"'))
    with pytest.raises(ConfigError, match="spring"):
        load_creep_config(bad)


def test_strain_then_stress_control_schedule(tiny):
    """Stress relaxation at fixed γ (strain control), then release by switching to stress
    control with F = 0: the strain jumps back elastically and the stress vanishes."""
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    sched = Schedule((Phase(0.0, "strain", 3e-5), Phase(0.5, "stress", 0.0)), 1.0)
    sim = LabileSimulation.create(tiny, kin, sched, bonded_fraction=0.9, seed=2)
    sim.run()
    ser = sim.series_arrays()
    strain_part = ser["control"] == 1
    np.testing.assert_allclose(ser["gamma"][strain_part][1:], 3e-5, rtol=1e-12)
    assert np.all(ser["control"][ser["t"] > 0.5] == 0)
    assert 0 <= sim.gamma < 3e-5  # partly recovered, some plastic strain may remain
    assert abs(sim.eq.evaluation().dE_dgamma) / tiny.box.Ly < 1e-6  # free boundary: no stress


def test_force_definition_strain_conjugate_is_force_over_Ly(tiny):
    """[creep] force_definition = "strain_conjugate": F is conjugate to γ (work F·γ), so the
    physical boundary force is F/L_y. The run equals a "boundary" run at F/L_y (same seed),
    and at the elastic jump the stress balance is ∂E/∂γ = F (σ·A = F), against ∂E/∂γ = F·L_y
    for the boundary reading (work F·d, d = γ L_y)."""
    from semiflex.protocols.creep import creep_config_hash

    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    Ly = tiny.box.Ly
    F = 0.3 * Ly
    conj = CreepConfig(force=F, t_end=0.3, kinetics=kin, seed=3, force_definition="strain_conjugate")
    a = run_creep(tiny, conj)
    b = run_creep(tiny, CreepConfig(force=F / Ly, t_end=0.3, kinetics=kin, seed=3))
    assert a.force == pytest.approx(F) and a.boundary_force == pytest.approx(F / Ly)
    assert a.force_definition == "strain_conjugate" and b.force_definition == "boundary"
    assert b.force == pytest.approx(F / Ly) and b.boundary_force == pytest.approx(F / Ly)
    np.testing.assert_array_equal(a.record.gamma, b.record.gamma)
    s = creep_summary(a)
    assert s["force"] == pytest.approx(F) and s["boundary_force_pN"] == pytest.approx(F / Ly)
    for fdef, dEdg in (("strain_conjugate", F), ("boundary", F * Ly)):
        sim = LabileSimulation.create(tiny, kin, CreepConfig(force=F, force_definition=fdef).schedule(Ly=Ly),
                                      bonded_fraction=0.8, seed=3)
        sim.start()
        assert sim.eq.evaluation().dE_dgamma == pytest.approx(dEdg, rel=1e-6)
    assert creep_config_hash({}, conj) != creep_config_hash({}, replace(conj, force_definition="boundary"))
    with pytest.raises(ConfigError, match="force_definition"):
        creep_config_from_dict({"force_definition": "per_length"})


def test_creep_rate_plot_marks_runaway_at_the_top_not_as_a_rate():
    """Fig. 6.6: a run stopped by runaway unbinding has no creep rate; its (huge, meaningless)
    fitted slope must not set the axis — it is marked at 3× the largest steady rate."""
    from semiflex.viz import kinetics as plots

    fig = plots.plot_creep_rate([5.0, 10.0, 20.0], [1e-6, 3e-6, 4e5], yielded=[False, False, True])
    steady, runaway = fig.axes[0].lines[:2]
    np.testing.assert_allclose(steady.get_xydata(), [[5.0, 1e-6], [10.0, 3e-6]])
    np.testing.assert_allclose(runaway.get_xydata(), [[20.0, 9e-6]])
    plots.plt.close(fig)


def test_set_bonds_batched_update_equals_one_site_at_a_time(tiny):
    """The dissertation scheme toggles several sites per step with one multiple-rank factor
    update per kind (set_bonds). Same bond states, r0 and cached evaluation as set_bond site by
    site; the updated factor solves with the new stiffness (against a fresh factorisation),
    and the relaxed state is the equilibrium of direct minimisation."""
    from semiflex.solve.linalg import available_backends

    if "cholmod" not in available_backends():
        pytest.skip("factor updates need CHOLMOD (scikit-sparse)")
    m = EnergyModel(tiny)
    rng = np.random.default_rng(4)
    act = rng.random(tiny.n_crosslinks) < 0.8
    a = Equilibrator(Bonds(m, active=act), control="stress", force=0.3, tol=1e-7)
    b = Equilibrator(Bonds(m, active=act), control="stress", force=0.3, tol=1e-7)
    for eq in (a, b):
        assert eq.relax().converged
        eq.refactor()
    on_sites = np.flatnonzero(~act)
    off = rng.choice(np.flatnonzero(act), 3, replace=False)
    on = rng.choice(on_sites, 2, replace=False)
    a.set_bonds(off, on)
    for i in off:
        b.set_bond(i, False)
    for i in on:
        b.set_bond(i, True)
    assert a.n_updates == 2 and b.n_updates == 5
    np.testing.assert_array_equal(a.bonds.active, b.bonds.active)
    np.testing.assert_array_equal(a.bonds.r0, b.bonds.r0)
    np.testing.assert_allclose(a.evaluation().grad, b.evaluation().grad, rtol=0, atol=1e-12)
    assert np.all(a.spring_forces()[on] == 0)  # rebound with zero force
    # the batch-updated factor solves with the stiffness of the new bond states
    g = a.gradient()
    fresh = Equilibrator(Bonds(m, active=a.bonds.active.copy(), r0=a.bonds.r0.copy()),
                         control="stress", force=0.3, x=a.x, gamma=a.gamma)
    fresh.refactor()
    p = -a._step(g)  # (K_new + ε I) p = g with the ε of a's factorisation
    np.testing.assert_allclose(fresh._K @ p + a._eps * p, g, rtol=0, atol=1e-9 * np.abs(g).max())
    np.testing.assert_allclose(p, -b._step(g), rtol=0, atol=1e-9 * np.abs(p).max())
    assert a.relax().converged
    ref = stress_equilibrium(a.bonds.model, 0.3, tol=1e-9)
    assert a.gamma == pytest.approx(ref.gamma, rel=1e-6)


@pytest.mark.parametrize("backend", ["cholmod", "cholespy", "superlu"])
def test_kinetics_factor_refuses_an_indefinite_matrix_on_every_backend(backend):
    """The re-equilibration grows its shift when the stiffness does not factorise (a buckled,
    indefinite K). CHOLMOD's simplicial factor — the one it can update, used by the kinetics —
    is LDLᵀ and accepted an indefinite matrix without complaint (measured: 6 of 271
    factorisations in a creep run at 2.4 pN on the 96-filament test network had a negative
    pivot), so only that backend went on with an indefinite Newton matrix. Every backend
    must refuse, and accept the same matrix once shifted past its negative eigenvalue."""
    import scipy.sparse as sp

    from semiflex.solve.linalg import NotPositiveDefinite, UpdatableFactor, available_backends

    if backend not in available_backends():
        pytest.skip(f"{backend} not installed")
    rng = np.random.default_rng(0)
    n = 40
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = np.linspace(1.0, 5.0, n)
    w[7] = -0.3  # one negative eigenvalue
    M = (Q * w) @ Q.T
    A = sp.csc_matrix((M + M.T) * 0.5)
    f = UpdatableFactor(backend)
    assert f.can_update == (backend == "cholmod")
    with pytest.raises(NotPositiveDefinite):
        f.factor(A, 0.0)
    f.factor(A, 0.5)  # A + 0.5 I is positive definite
    b = rng.normal(size=n)
    x = f.solve(b)
    np.testing.assert_allclose((A + 0.5 * sp.identity(n)) @ x, b, atol=1e-10)


@pytest.mark.slow
def test_entropic_stretching_with_labile_crosslinks(tmp_path):
    """Any filament law works with labile crosslinks (issue 17): the one energy engine
    evaluates an EntropicStretch with the bond states of Bonds, equal to the element-table
    assembly of the same terms; the re-equilibration reaches the entropic equilibrium
    of the current bond states (against stress control on the EnergyModel), which differs from
    the Hookean one; a labile run with these terms runs, and refuses a checkpoint (which would
    resume with the Hookean law). Actin-like filaments (L_p = 17 μm): with microtubules
    (2000 μm) a 0.3 μm segment's entropic stiffness is 3.6e8 pN/μm, and forces cannot be
    resolved below ~1e-7 pN (round-off × stiffness × length)."""
    from semiflex.energy.entropic import EntropicStretch, entropic_stretch
    from semiflex.energy.terms import network_terms
    from semiflex.units import KBT

    kappa = 17 * KBT
    net = build_network(NetworkSpec(Box(5.0, 5.0), (Species("actin", kappa / 0.01**2, kappa, Monodisperse(3.0)),),
                                    (Density(count=50),), crosslinks=CrosslinkSpec(mode="spring", k=1e3),
                                    max_segment=0.3, seed=2))[0]
    # spring network: crosslinks sit inside segments, so each segment is its own span
    terms = list(network_terms(net))
    terms[0] = entropic_stretch(terms[0], np.full(terms[0].n_elements, kappa))
    m = EnergyModel(net, terms)
    assert isinstance(m.terms[0], EntropicStretch)
    rng = np.random.default_rng(2)
    act = rng.random(net.n_crosslinks) < 0.85
    se = Bonds(m, active=act)
    x = rng.normal(size=m.n_free) * 1e-6
    F = np.array([[1.0, 2e-4], [0.0, 1.0]])
    ev = se.model.evaluate(x, F)
    E, g, gF = _element_table_gradient(se.model, x, F)
    assert ev.energy == pytest.approx(E, rel=1e-12)
    np.testing.assert_allclose(ev.grad, g, atol=1e-10 * np.abs(g).max())
    assert ev.dE_dgamma == pytest.approx(gF[0, 1], rel=1e-10)
    eq = Equilibrator(se, control="stress", force=0.3, tol=1e-7)
    assert eq.relax().converged
    ref = stress_equilibrium(se.model, 0.3, tol=1e-9)
    assert ref.converged and eq.gamma == pytest.approx(ref.gamma, rel=1e-6)
    hook = Equilibrator(Bonds(EnergyModel(net), active=act), control="stress", force=0.3, tol=1e-7)
    assert hook.relax().converged and hook.gamma > 2 * eq.gamma  # measured 0.00069 vs 0.00027
    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    sim = LabileSimulation.create(net, kin, Schedule.creep(0.3, None, 2.0), seed=3, terms=terms)
    sim.run()
    assert sim.finished and sim.n_unconverged == 0 and sim.n_breaks > 0
    sim2 = LabileSimulation.create(net, kin, Schedule.creep(0.3, None, 2.0), seed=3, terms=terms)
    sim2.checkpoint_path = str(tmp_path / "ck.h5")
    with pytest.raises(InputError, match="cannot be checkpointed"):
        sim2.run()


def test_a_downdate_that_leaves_the_factor_indefinite_is_refused():
    """A broken bond can leave the old state unstable: the CHOLMOD downdate of A = B + ccᵀ by
    c, with B indefinite, must refuse (the re-equilibration then drops the factor and
    refactorises with its shift policy) instead of going on with an indefinite factor."""
    import scipy.sparse as sp

    from semiflex.solve.linalg import NotPositiveDefinite, UpdatableFactor, available_backends

    if "cholmod" not in available_backends():
        pytest.skip("factor updates need CHOLMOD (scikit-sparse)")
    B = np.diag([2.0, -0.5, 1.0, 3.0])
    c = np.array([[0.0], [1.0], [0.0], [0.0]])
    f = UpdatableFactor("cholmod")
    f.factor(sp.csc_matrix(B + c @ c.T), 0.0)  # diag(2, 0.5, 1, 3): positive definite
    f.update(sp.csc_matrix(c * 0.5), subtract=True)  # −0.25: still positive definite
    with pytest.raises(NotPositiveDefinite, match="downdate"):
        f.update(sp.csc_matrix(c), subtract=True)  # −1 more: the (2, 2) pivot is −0.75


# ============================================================================ 3D
@pytest.fixture(scope="module")
def rods3d():
    """3D rods joined across their gaps by central springs of rest length (rods3d)."""
    from networks import rods3d_spring_network

    return rods3d_spring_network()


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_central_spring_bond_changes_are_the_assembled_stiffness_change(rods3d):
    """The signed low-rank columns of a central spring (k n̂n̂ᵀ along the spring, k(1 − ℓ0/ℓ)
    across it, with the border of the boundary DOF) are exactly the change of the assembled
    bordered stiffness when it breaks at a strained state, and when it rebinds there (at its
    current length: only k n̂n̂ᵀ)."""
    from semiflex.kinetics.bonds import Bonds
    from semiflex.kinetics.equilibrium import Equilibrator
    from semiflex.solve.stress import bordered

    b = Bonds(EnergyModel(rods3d))
    assert b.central and b.r0.shape == (rods3d.n_crosslinks,)
    eq = Equilibrator(b, control="stress", force=0.02, method="refactor")
    eq.relax()
    assert abs(eq.gamma) > 1e-4

    def K():
        H, bb, c = eq.stiffness()
        return bordered(H, bb, c).toarray()

    f = np.linalg.norm(eq.spring_forces(), axis=1)
    i = int(np.argmax(f))  # the most strained spring: both signs of k(1 − ℓ0/ℓ) matter
    before = K()
    blocks = eq._central_columns(i)
    change = sum(s * (C @ C.T).toarray() for C, s in blocks)
    eq.bonds.set(i, active=False)
    eq._eval = None
    np.testing.assert_allclose(before - K(), change, rtol=0, atol=1e-12 * np.abs(before).max())
    eq.set_bond(i, True)  # rebinds at its current length: zero force, stiffness k n̂n̂ᵀ
    assert np.linalg.norm(eq.spring_forces()[i]) < 1e-12
    blocks = eq._central_columns(i)
    assert [C.shape[1] for C, _ in blocks] == [1]
    eq._eval = None
    after = K()
    eq.bonds.set(i, active=False)
    eq._eval = None
    np.testing.assert_allclose(after - K(), (blocks[0][0] @ blocks[0][0].T).toarray(), rtol=0,
                               atol=1e-12 * np.abs(after).max())


@pytest.mark.slow
def test_kinetic_monte_carlo_of_3d_rods_with_central_springs(rods3d, tmp_path):
    """Creep of a 3D rod network with labile central-spring crosslinks: the low-rank
    re-equilibration (the default) gives the events and strains of refactorising after every
    event; the record has fz and z columns; result and checkpoint files round-trip (a resumed
    run gives the same events); the planar-only statistics refuse it."""
    from semiflex.kinetics.results import EVENT_FIELDS_3D, load_result, save_result
    from semiflex.kinetics.stats import pair_distribution

    kin = Kinetics(p_off=0.2, p_on=0.8, delta=0.05)
    sched = Schedule.creep(0.3, 1.0, 2.0)

    def sim(method, ck=0):
        opts = EngineOptions(method=method, tol=1e-9, refactor_every=4, checkpoint_every=ck)
        return LabileSimulation.create(rods3d, kin, sched, bonded_fraction=0.8, seed=7, options=opts)

    ref = sim("refactor").run(max_steps=8)
    run = sim("auto").run(max_steps=8)
    e1, e2 = ref.event_arrays(), run.event_arrays()
    assert set(e2) == set(EVENT_FIELDS_3D) and e2["site"].size >= 5
    np.testing.assert_array_equal(e2["site"], e1["site"])
    np.testing.assert_array_equal(e2["kind"], e1["kind"])
    np.testing.assert_allclose(run.series_arrays()["gamma"], ref.series_arrays()["gamma"], rtol=1e-6, atol=1e-12)
    assert run.n_unconverged == 0 and run.max_residual < 1e-8 * kin.f_beta
    assert abs(run.gamma) > 1e-3 and np.any(e2["fz"] != 0)
    save_result(tmp_path / "r3.h5", run.result())
    back = load_result(tmp_path / "r3.h5")
    assert back.box == tuple(float(v) for v in rods3d.box.lengths)
    np.testing.assert_array_equal(back.events["fz"], e2["fz"])
    with pytest.raises(InputError, match="planar"):
        pair_distribution(back)
    part = sim("auto", ck=4)
    part.checkpoint_path = tmp_path / "ck3.h5"
    part.run(max_steps=4)
    resumed = load_checkpoint(tmp_path / "ck3.h5")
    assert resumed.bonds.central and resumed.step == 4
    resumed.run(max_steps=4)
    np.testing.assert_array_equal(resumed.event_arrays()["site"], e2["site"])


# ----------------------------------------------------------------------------- audit of stop 35
def test_bell_rates_that_overflow_are_an_error_not_an_event():
    """p_off · e^700 is infinite for p_off > 1.8e4 /s: Gillespie then drew τ = 0 and picked the
    last site for ever (rc 0 with --max-steps, no end without). Now a NumericalError names the
    cap; finite rates are unchanged."""
    from semiflex.errors import NumericalError

    k = Kinetics(p_off=2e4)
    with pytest.raises(NumericalError, match="Bell's law overflows"):
        k.off_rates(np.array([1.0, 300.0]))
    assert k.off_rates(np.array([1.0]))[0] == pytest.approx(2e4 * np.exp(1.0 * k.delta / k.kBT), rel=1e-14)


CREEP_NET = """
name = "t"
seed = 2
[box]
W = 4.0
[[species]]
name = "mt"
mu = 13120.0
Lp = 2000.0
lengths = { kind = "mono", L = 3.0 }
density = { count = 70 }
[crosslinks]
mode = "spring"
k = 1.0e5
[discretization]
max_segment = 0.3
"""


def _creep_cli(tmp_path, capsys, bonded_fraction: float, *args) -> dict:
    """`semiflex creep --json` of CREEP_NET under 10 pN (strain-conjugate), released at t = 2,
    ended at 4, Gillespie: the summary."""
    from semiflex.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text(CREEP_NET + f"""
[creep]
force = 10.0
force_definition = "strain_conjugate"
t_release = 2.0
t_end = 4.0
bonded_fraction = {bonded_fraction}
[creep.kinetics]
scheme = "gillespie"
""", encoding="utf-8")
    assert main(["creep", str(cfg), "--json", "--results", str(tmp_path / "r"), *args]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_network_that_yields_at_loading_reports_no_strain(tmp_path, capsys):
    """Every crosslink broken: no equilibrium exists under the load, and the run yields at once.
    Its elastic_strain and strain_final were the 1.5e5 of a Newton step from an unconverged
    state, with exit 0; they are now NaN (null), and the run is flagged yielded."""
    d = _creep_cli(tmp_path, capsys, 0.0)
    assert d["yielded"] is True
    for k in ("elastic_strain", "strain_final", "creep_strain_measured"):
        assert d[k] is None, k


def test_the_resume_hash_covers_the_3d_and_lattice_tables():
    """Editing [rods] (capture distance, order) or dim built another network under the same
    hash, so --resume would have continued the old one; a planar document's hash does not
    depend on the added names (it has none of them)."""
    from semiflex.protocols.creep import creep_config_hash

    cfg = CreepConfig()
    base = {"seed": 1, "box": {"W": 2.0}, "species": [{"name": "a"}]}
    h = creep_config_hash(base, cfg)
    for extra in ({"rods": {"capture": 0.05}}, {"rods": {"capture": 0.08}}, {"dim": 3},
                  {"lattice": {"kind": "fcc"}}):
        assert creep_config_hash({**base, **extra}, cfg) != h, extra
    assert creep_config_hash({**base, "rods": {"capture": 0.05}}, cfg) != creep_config_hash(
        {**base, "rods": {"capture": 0.05, "S": 0.5}}, cfg)


def test_the_dissertation_scheme_rebinds_at_its_rate_from_a_few_bonded_sites(net):
    """Unloaded sites are independent two-state chains: b(t) = b∞ + (b0 − b∞) e^{−(p_on + p_off) t}.
    From b0 ≈ 0.5 % the dissertation scheme's step (one expected unbinding) allowed p_on·Δt = 1:
    every open site rebound in one step and b jumped to 0.999, above b∞ = 0.8. The rebinding
    probability per step is now capped (MAX_BIND_PROBABILITY), and b follows the chain."""
    from semiflex.kinetics.engine import MAX_BIND_PROBABILITY
    from semiflex.protocols.creep import run_unloaded

    kin = Kinetics(scheme="dissertation")
    r = run_unloaded(net, CreepConfig(kinetics=kin, seed=1), bonded_fraction=0.005, t_end=2.0).record
    t, b = np.asarray(r.t), np.asarray(r.bonded_fraction)
    b0, binf, rate = b[0], kin.bonded_fraction_unloaded, kin.p_on + kin.p_off
    assert np.all(np.asarray(r.series["dt"]) * kin.p_on <= MAX_BIND_PROBABILITY * (1 + 1e-12))
    assert b.max() < binf + 0.05
    for tq in (0.5, 1.0, 2.0):
        i = int(np.searchsorted(t, tq, side="right") - 1)
        assert abs(b[i] - (binf + (b0 - binf) * np.exp(-rate * t[i]))) < 0.04, tq  # ≈700 sites: σ ≈ 0.016


def test_a_run_stopped_before_its_release_says_so(tmp_path, capsys):
    """--max-steps stopped a run at t = 0.39 of t_end = 4 and the summary gave a fraction of
    original crosslinks "at release" (0.90, the full run's 0.61) with nothing saying the run was
    cut short. Now original_at_release is null and complete is false."""
    d = _creep_cli(tmp_path, capsys, 0.8, "--max-steps", "40")
    assert d["complete"] is False and d["sim_time"] < 2.0
    assert d["original_at_release"] is None and d["release_jump"] is None


def test_the_force_change_profile_leaves_the_broken_crosslink_out():
    """Fig. 6.12: the broken site's Δf is set to 0 and it sat at distance 0 in the first
    annulus, so that annulus's mean |Δf| was (n − 1)/n of the bonded sites' (3.75 for three
    sites of |Δf| = 5)."""
    pos = np.array([[5.0, 5.0], [5.3, 5.0], [5.0, 5.3], [4.7, 5.0], [9.0, 9.0]])
    before = np.ones((5, 2))
    after = before + np.array([[0, 0], [3, 4], [3, 4], [3, 4], [0, 0]], float)
    f = stats.force_change_field({"before": before, "after": after, "sites": [0], "t": 0.0}, pos,
                                 np.array([10.0, 10.0]), n_bins=5)
    assert f.profile[1][0] == pytest.approx(5.0, rel=1e-12)
