"""Speed of the mechanics engine against the L-BFGS-B baseline, in one run.

Reference network: monodisperse Mikado, L = 2 μm, ℓ_b = 0.012 μm, L/λ ≈ 10, box W (default
8 μm → 480 filaments, 107 208 DOF on the default mesh; before the mesh became finer on
2026-12-17, 16 μm gave 1e5 DOF, as in the older tables of docs/results.md). Prints DOFs, linear-response time (fresh model:
pattern + assembly + ordering + symbolic + numeric factorisation + solves; median of
interleaved repetitions after a first, cold call that is reported separately), the floor
(one bare factorisation of the same Hessian from scratch: ordering + numeric, timed in the
same repetitions), Newton time at γ = 1e-3, L-BFGS-B time to the same residual (capped; a
capped run gives a lower bound on the ratio), and ratios. Then
linear-response time and peak memory (RSS of a fresh subprocess) vs DOFs.

    python benchmarks/bench_shear.py [--box 8] [--lbfgs-cap 600] [--scaling 4 8 12 18 26]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
import scipy.sparse as sp


def build(box, target=10.0, seed=1):
    from semiflex import Box, Monodisperse, Species
    from semiflex.generate import Density, NetworkSpec, build_network

    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    return build_network(NetworkSpec(Box.square(box), (sp,), (Density(L_over_lambda=target),), seed=seed))


def one_linear(box):
    """Child process: build, time one linear response, report peak RSS."""
    from semiflex.energy.model import EnergyModel
    from semiflex.solve.response import linear_response

    net, rep = build(box)
    t0 = time.perf_counter()
    m = EnergyModel(net)
    lr = linear_response(m)
    dt = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # MiB on Linux
    print(json.dumps({"box": box, "n_dof": m.n_free, "t_linear": dt, "peak_rss_mib": rss, "G": lr.G,
                      "backend": lr.backend}))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--box", type=float, default=8.0)
    ap.add_argument("--lbfgs-cap", type=float, default=600.0, help="wall-time cap for L-BFGS-B, s")
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=9, help="repetitions of the linear-response/floor pair")
    ap.add_argument("--scaling", type=float, nargs="*", default=[4, 8, 12, 18, 26])
    ap.add_argument("--child", type=float, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        one_linear(a.child)
        return
    main_run(a)


def main_run(a):
    from semiflex.box import simple_shear
    from semiflex.energy.model import EnergyModel
    from semiflex.solve.linalg import SymmetricSolver
    from semiflex.solve.minimize import minimize_lbfgsb, minimize_newton
    from semiflex.solve.response import linear_response

    net, rep = build(a.box)
    t0 = time.perf_counter()
    lr = linear_response(EnergyModel(net))
    t_cold = time.perf_counter() - t0  # first call in the process: includes one-off library warm-up
    m = EnergyModel(net)
    H = m.hessian(m.zeros(), np.eye(2))
    s = SymmetricSolver()
    s.factor(H)  # symbolic analysis once
    try:
        from sksparse.cholmod import cholesky as cholmod_cholesky  # CHOLMOD's own bare call
    except ImportError:
        cholmod_cholesky = None
    Hc = H.tocsc()
    try:  # PARDISO (MKL) for comparison only: `pip install pypardiso` (not a dependency)
        from pypardiso import PyPardisoSolver
    except ImportError:
        PyPardisoSolver = None
    HuF = m.mixed(m.zeros(), np.eye(2))[0]
    ts, tb, tl, tc, tpc, tpp = [], [], [], [], [], []
    for _ in range(a.repeat):
        # linear response from nothing but the network: new model (pattern), new solver (ordering)
        t0 = time.perf_counter()
        lr = linear_response(EnergyModel(net))
        tl.append(time.perf_counter() - t0)
        # a bare factorisation from scratch: fill-reducing ordering + numeric factorisation
        t0 = time.perf_counter()
        SymmetricSolver().factor(H)
        tb.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        s.factor(H)
        ts.append(time.perf_counter() - t0)
        if cholmod_cholesky is not None:
            t0 = time.perf_counter()
            cholmod_cholesky(Hc)
            tc.append(time.perf_counter() - t0)
        if PyPardisoSolver is not None:  # factorisation from scratch + the 4 solves of C_ijkl
            t0 = time.perf_counter()
            SymmetricSolver().factor(H)(HuF)
            tpc.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            Hu = sp.triu(H, format="csr")
            ps = PyPardisoSolver(mtype=2)  # real symmetric positive definite
            ps.factorize(Hu)
            ps.solve(Hu, HuF)
            tpp.append(time.perf_counter() - t0)
            ps.free_memory(everything=True)
    t_lin, t_bare, t_floor = (float(np.median(v)) for v in (tl, tb, ts))
    ratios = np.array(tl) / np.array(tb)  # interleaved pairs: robust to the VM's speed drifts
    gam = 1e-3
    F = simple_shear(gam)
    rn = minimize_newton(EnergyModel(net), F, tol=a.tol)
    deadline = time.perf_counter() + a.lbfgs_cap

    def cb(p):  # semiflex.progress: stop L-BFGS-B at the deadline (an unconverged result)
        if time.perf_counter() > deadline:
            raise StopIteration

    t0 = time.perf_counter()
    rl = minimize_lbfgsb(m, F, tol=a.tol, progress=cb)
    t_lb = time.perf_counter() - t0
    print(f"# reference network: {net.n_filaments} filaments, L/λ = 10, box {a.box} μm, backend {lr.backend}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"DOFs                              {m.n_free}")
    print(f"linear response, first call       {t_cold:8.3f} s   (cold process: one-off library warm-up included)")
    print(f"linear response (fresh model)     {t_lin:8.3f} s   median of {a.repeat}; G = {lr.G:.6g} pN/μm")
    print(f"bare factorisation from scratch   {t_bare:8.3f} s   (ordering + numeric: the floor); "
          f"linear/floor = {np.median(ratios):.2f} (pairs {ratios.min():.2f}–{ratios.max():.2f})")
    if tc:
        print(f"cholmod.cholesky(H), its defaults {float(np.median(tc)):8.3f} s   (CHOLMOD's own ordering choice); "
              f"linear/that = {t_lin / float(np.median(tc)):.2f}")
    if tpp:
        print(f"PARDISO factor + 4 solves         {float(np.median(tpp)):8.3f} s   (pypardiso/MKL, from scratch); "
              f"same with semiflex's CHOLMOD path {float(np.median(tpc)):.3f} s")
    print(f"bare numeric refactorisation      {t_floor:8.3f} s   (same pattern, ordering reused); "
          f"linear/refactorisation = {t_lin / t_floor:.2f}")
    print(f"Newton, γ = 1e-3                  {rn.wall_s:8.3f} s   converged={rn.converged} residual={rn.residual:.2e} "
          f"iterations={rn.iterations}  G = {2 * rn.energy / (m.area * gam ** 2):.6g}")
    capped = t_lb >= a.lbfgs_cap
    why = f"stopped at the {a.lbfgs_cap:.0f} s cap" if capped else f"L-BFGS-B stopped by itself: {rl.message}"
    tag = "" if rl.converged else f"  (NOT converged, {why}: ratios are lower bounds)"
    print(f"L-BFGS-B to residual {a.tol:g}        {t_lb:8.3f} s   converged={rl.converged} residual={rl.residual:.2e} "
          f"iterations={rl.iterations}{tag}")
    rel = abs(rl.energy - rn.energy) / abs(rn.energy)
    print(f"energy difference L-BFGS-B vs Newton: {rel:.2e} relative")
    ge = "≥" if not rl.converged else "="
    print(f"ratio L-BFGS-B / linear response  {ge} {t_lb / t_lin:.1f}×")
    print(f"ratio L-BFGS-B / Newton           {ge} {t_lb / rn.wall_s:.1f}×")
    print()
    print("# linear response vs DOFs (fresh subprocess each; peak RSS includes Python + numpy)")
    print(f"{'box μm':>8} {'DOFs':>9} {'time s':>9} {'peak MiB':>9}")
    for box in a.scaling:
        out = subprocess.run([sys.executable, __file__, "--child", str(box)], capture_output=True, text=True)
        if out.returncode != 0:
            print(f"{box:8.1f}  failed: {out.stderr.strip().splitlines()[-1] if out.stderr else out.returncode}")
            continue
        d = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{box:8.1f} {d['n_dof']:9d} {d['t_linear']:9.2f} {d['peak_rss_mib']:9.0f}")


if __name__ == "__main__":
    main()
