"""Sparse Cholesky candidates on a real semiflex Hessian (issue 16, item 1), in one run.

Builds the reference network (monodisperse Mikado, L = 2 μm, ℓ_b = 0.012 μm, L/λ = 10, seed 1)
in a square box of side ``--box`` (default 7.8 μm → ≈1.0e5 DOF), takes E_uu at the reference
state — the matrix :func:`semiflex.solve.response.linear_response` factorises — and E_uF, its
4 right-hand sides, and times, interleaved (A, B, C, …, A, B, C, …) so that the machine's
drifts hit every candidate alike:

  fresh     factorisation from nothing (ordering + symbolic + numeric) + the 4 solves: one
            linear response
  refactor  numeric factorisation of the same pattern again + the 4 solves: one Newton
            iteration; a candidate that cannot reuse its analysis repeats everything
  solve     the 4 solves alone

for every installed candidate: semiflex's backends through ``SymmetricSolver`` (cholmod =
scikit-sparse, the ``fast`` extra; pardiso = PARDISO from pypardiso + MKL, the ``pardiso``
extra; cholespy; superlu) and, for comparison only, qdldl called directly. It prints medians and the min–max of the ratios of
interleaved pairs to CHOLMOD (when scikit-sparse is installed) and to SuperLU, the fill
nnz(L) where the library reports it, the resident memory the factor holds (Linux, RSS
growth), ``uptime`` before and after. Then whether each candidate refuses a matrix with one
negative eigenvalue, one with an exact zero mode (a periodic grid Laplacian) and the
Hessian of a network with a hinged rigid cluster (tests/test_zero_modes.py).

    python benchmarks/bench_cholesky.py [--box 7.8] [--repeat 5] [--threads 1] [--skip superlu,...]

``--threads`` (default 1, as semiflex's study runs use) sets OMP/OPENBLAS/MKL_NUM_THREADS
before numpy is imported.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import warnings


def _args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--box", type=float, default=7.8, help="box side, μm (7.8 → ≈1.0e5 DOF)")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds")
    ap.add_argument("--threads", type=int, default=1, help="BLAS/OpenMP threads (0: leave as set)")
    ap.add_argument("--skip", default="", help="comma-separated candidates to leave out")
    ap.add_argument("--kinetics", type=int, default=0, metavar="STEPS",
                    help="also time STEPS Gillespie steps of examples/creep.toml per re-equilibration variant")
    ap.add_argument("--kinetics-rounds", type=int, default=2)
    ap.add_argument("--no-factor", action="store_true", help="skip the factorisation table (kinetics only)")
    return ap.parse_args()


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:  # pragma: no cover
        return f"load average {os.getloadavg()}"


def _rss() -> float | None:
    """Resident set size, MiB (Linux), or None."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        return None


class Candidate:
    """fresh() → (solve, fill); refactor(); name; note."""

    fill = None

    def prepare(self, H, B):
        self.H, self.B = H, B


class Semiflex(Candidate):
    def __init__(self, backend):
        self.name = backend
        self.note = "semiflex SymmetricSolver"

    def fresh(self):
        from semiflex.solve.linalg import SymmetricSolver

        self.s = SymmetricSolver(self.name)
        self.solve = self.s.factor(self.H)
        return self.solve

    def refactor(self):
        self.solve = self.s.factor(self.H)
        return self.solve

    def measure_fill(self):
        if self.name == "cholmod":
            return int(self.s._symbolic.L().nnz)
        if self.name == "pardiso":  # PARDISO's iparm(18): nnz(L), reported by default
            return int(self.s._symbolic._ps.get_iparm(18))
        if self.name == "superlu":
            import scipy.sparse.linalg as spla

            lu = spla.splu(self.H.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
            return int(lu.L.nnz)  # L of LU = DU: the Cholesky pattern
        if self.name == "cholespy":
            try:  # cholespy does not report it: CHOLMOD's own simplicial nested-dissection analysis
                from sksparse import cholmod

                f = cholmod.analyze(self.H.tocsc(), mode="simplicial", ordering_method="nesdis")
                f.cholesky_inplace(self.H.tocsc())
                return int(f.L().nnz)
            except ImportError:
                return None
        return None


class QDLDL(Candidate):
    name, note = "qdldl", "qdldl LDLᵀ (AMD), called directly"

    def prepare(self, H, B):
        import scipy.sparse as sp

        super().prepare(H, B)
        self.U = sp.triu(H, format="csc")

    def fresh(self):
        import qdldl

        self.q = qdldl.Solver(self.U, upper=True)
        return _solve_many(self.q)

    def refactor(self):
        self.q.update(self.U, upper=True)
        return _solve_many(self.q)

    def measure_fill(self):
        return int(self.q.factors()[0].nnz) + self.H.shape[0]


def _solve_many(q):
    import numpy as np

    def solve(B):
        B = np.asarray(B, float)
        return np.column_stack([q.solve(B[:, j]) for j in range(B.shape[1])]) if B.ndim == 2 else q.solve(B)
    return solve


def candidates(skip):
    from semiflex.solve.linalg import available_backends

    out = [Semiflex(b) for b in available_backends()]
    try:
        import qdldl  # noqa: F401

        out.append(QDLDL())
    except ImportError:
        pass
    return [c for c in out if c.name not in skip]


def reference_matrix(box):
    import numpy as np

    from semiflex import Box, Monodisperse, Species
    from semiflex.generate import Density, NetworkSpec, build_network
    from semiflex.energy.model import EnergyModel

    spc = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(box), (spc,), (Density(L_over_lambda=10.0),), seed=1))
    m = EnergyModel(net)
    H, HuF, _ = m.second_derivatives(m.zeros(), np.eye(2))
    return H.tocsc(), np.ascontiguousarray(HuF)


def timings(cands, H, B, repeat):
    import numpy as np

    res = {c.name: {"fresh": [], "refactor": [], "solve": [], "err": 0.0, "rss": None, "fill": None} for c in cands}
    ref = None
    for c in cands:
        c.prepare(H, B)
    for rnd in range(repeat):
        for c in cands:
            r = res[c.name]
            r0 = _rss()
            t0 = time.perf_counter()
            X = c.fresh()(B)
            r["fresh"].append(time.perf_counter() - t0)
            if rnd == 0 and r0 is not None:
                r["rss"] = _rss() - r0  # what the factor (and its solve's output) holds
            t0 = time.perf_counter()
            solve = c.refactor()
            X = solve(B)
            r["refactor"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            X = solve(B)
            r["solve"].append(time.perf_counter() - t0)
            ref = X if ref is None else ref
            r["err"] = max(r["err"], float(np.abs(X - ref).max() / np.abs(ref).max()))
            if rnd == 0:
                r["fill"] = c.measure_fill()
    return res


def definiteness(cands):
    """{candidate: {case: "refuses" | "ACCEPTS"}} on small matrices."""
    import numpy as np
    import scipy.sparse as sp

    n = 12
    L1 = sp.diags([2 * np.ones(n), -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1])
    A = sp.kronsum(L1, L1).tocsc()
    lam = np.linalg.eigvalsh(A.toarray())
    P = sp.diags([2 * np.ones(n), -np.ones(n - 1), -np.ones(n - 1), [-1.0], [-1.0]], [0, -1, 1, n - 1, -(n - 1)])
    cases = {"positive definite": A,
             "one negative eigenvalue": (A - 0.5 * (lam[0] + lam[1]) * sp.identity(n * n)).tocsc(),
             "exact zero mode (grid Laplacian)": sp.kronsum(P, P).tocsc(),
             "hinged rigid cluster (network)": _hinged_hessian()}
    out = {}
    for c in cands:
        row = {}
        for case, M in cases.items():
            c.prepare(M.tocsc(), np.ones((M.shape[0], 1)))
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    solve = c.fresh()
                    x = solve(np.ones((M.shape[0], 1)))
                ok = bool(np.all(np.isfinite(x)))
                row[case] = "accepts" + ("" if ok else " (NaN)")
                if c.name == "qdldl":
                    d = c.q.factors()[1]
                    row[case] += f" (D: {(d <= 0).sum()} ≤ 0)"
            except Exception as exc:  # noqa: BLE001 - any refusal counts
                row[case] = f"refuses ({type(exc).__name__})"
        out[c.name] = row
    return out


def _hinged_hessian():
    import numpy as np

    from semiflex.generate import build_network
    from semiflex.config import spec_from_dict
    from semiflex.energy.model import EnergyModel

    doc = {"seed": 37, "box": {"W": 4.0}, "species": [{"name": "a", "mu": 1.0, "l_b": 0.012,
           "lengths": {"kind": "bidisperse", "L_short": 1.0, "ratio": 10.0, "long_length_fraction": 0.35},
           "density": {"L_over_lambda": 3.0}}], "discretization": {"max_segment_lb": 0.0, "interior_nodes": 1}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        net = build_network(spec_from_dict(doc))[0]
    m = EnergyModel(net)
    return m.second_derivatives(m.zeros(), np.eye(2))[0].tocsc()


def kinetics(steps, rounds):
    """events/s of the re-equilibration variants on examples/creep.toml's network (its force and
    solver options), interleaved; the backend is chosen by hiding the other handles in-process
    (the engine runs ``auto``). Variants slower per event get steps/10."""
    from pathlib import Path

    import numpy as np

    import semiflex.solve.linalg as la
    from semiflex.generate import build_network
    from semiflex.kinetics.engine import LabileSimulation, Schedule
    from dataclasses import replace

    from semiflex.protocols.creep import boundary_force, load_creep_config

    spec, cfg, _ = load_creep_config(Path(__file__).resolve().parent.parent / "examples" / "creep.toml")
    net, _ = build_network(spec)
    force = boundary_force(cfg.force, cfg.force_definition, net.box.Ly)
    handles = {"cholmod": la._cholmod, "pardiso": la._HAS_PARDISO, "cholespy": la._cholespy}
    variants = [(b, m) for b, m in (("cholmod", "update"), ("pardiso", "lowrank"), ("cholespy", "lowrank"),
                                    ("cholespy", "refactor"), ("superlu", "lowrank"), ("superlu", "pcg"))
                if b == "superlu" or handles[b]]
    slow = {("cholespy", "refactor"), ("superlu", "pcg")}
    out = {v: {"eps": [], "gamma": None, "dof": 0, "start": []} for v in variants}
    try:
        for _ in range(rounds):
            for v in variants:
                b, m = v
                # hide the backends that auto prefers to b (the engine runs auto)
                la._cholmod = handles["cholmod"] if b == "cholmod" else None
                la._HAS_PARDISO = bool(handles["pardiso"]) and b == "pardiso"
                la._cholespy = handles["cholespy"] if b != "superlu" else None
                opts = replace(cfg.options, method=m, checkpoint_every=0)
                sim = LabileSimulation.create(net, cfg.kinetics, Schedule.creep(force, None, 1e12),
                                              bonded_fraction=cfg.bonded_fraction, seed=1, options=opts)
                assert sim.eq.backend == b, (sim.eq.backend, b)
                t0 = time.perf_counter()
                sim.start()
                out[v]["start"].append(time.perf_counter() - t0)
                n = max(5, steps // 10) if v in slow else steps
                ev0 = sim.n_breaks + sim.n_binds
                t0 = time.perf_counter()
                sim.run(max_steps=n)
                dt = time.perf_counter() - t0
                out[v]["eps"].append((sim.n_breaks + sim.n_binds - ev0) / dt)
                out[v]["gamma"], out[v]["dof"], out[v]["n"] = sim.gamma, sim.eq.n_u + 1, n
    finally:
        la._cholmod, la._HAS_PARDISO, la._cholespy = handles["cholmod"], handles["pardiso"], handles["cholespy"]
    ref = ("cholmod", "update") if ("cholmod", "update") in out else ("cholespy", "lowrank")
    print(f"\n# kinetics: examples/creep.toml network, {out[variants[0]]['dof']} DOF (bordered), "
          f"boundary force {force:g} pN, Gillespie; {rounds} interleaved rounds")
    print(f"{'backend':9s} {'method':9s} {'steps':>6s} {'events/s':>9s} {'(max)':>7s} {'vs ' + ref[1]:>10s} "
          f"{'start s':>8s}  strain after the steps")
    for v in variants:
        e = out[v]["eps"]
        rel = float(np.median(e)) / float(np.median(out[ref]["eps"]))
        print(f"{v[0]:9s} {v[1]:9s} {out[v]['n']:6d} {np.median(e):9.1f} {max(e):7.1f} {rel:10.2f} "
              f"{np.median(out[v]['start']):8.2f}  {out[v]['gamma']:.9e}")


def _versions():
    from importlib import metadata

    out = []
    for p in ("numpy", "scipy", "scikit-sparse", "cholespy", "qdldl", "pypardiso", "mkl"):
        try:
            out.append(f"{p} {metadata.version(p)}")
        except metadata.PackageNotFoundError:
            pass
    return ", ".join(out)


def main():
    a = _args()
    if a.threads:
        for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[v] = str(a.threads)
    import numpy as np

    skip = {s for s in a.skip.split(",") if s}
    print(f"# {_uptime()}")
    print(f"# {sys.executable}: {_versions()}; threads {a.threads or 'as set'}")
    if a.no_factor:
        kinetics(a.kinetics, a.kinetics_rounds)
        print(f"# {_uptime()}")
        return
    t0 = time.perf_counter()
    H, B = reference_matrix(a.box)
    print(f"# E_uu of the reference network, box {a.box} μm: {H.shape[0]} DOF, {H.nnz} entries "
          f"(built in {time.perf_counter() - t0:.1f} s); right-hand sides E_uF: {B.shape[1]}")
    cands = candidates(skip)
    res = timings(cands, H, B, a.repeat)
    names = [c.name for c in cands]
    base = [b for b in ("cholmod", "superlu") if b in names]
    print(f"\n{'candidate':10s} {'fresh s':>14s} {'refactor s':>14s} {'solve s':>8s} {'nnz(L)':>8s} "
          f"{'MiB':>5s} {'rel.diff':>8s}  " + "  ".join(f"{'fresh/' + b:>22s} {'refactor/' + b:>22s}" for b in base))
    for c in cands:
        r = res[c.name]
        med = {k: float(np.median(r[k])) for k in ("fresh", "refactor", "solve")}
        lo = {k: float(np.min(r[k])) for k in ("fresh", "refactor")}
        cols = []
        for b in base:
            rb = res[b]
            for k in ("fresh", "refactor"):
                q = np.divide(r[k], rb[k])
                cols.append(f"{np.median(q):6.2f} ({q.min():.2f}–{q.max():.2f}) {lo[k] / min(rb[k]):5.2f}")
        fill = f"{r['fill'] / 1e6:.2f}M" if r["fill"] else "n/a"
        rss = f"{r['rss']:.0f}" if r["rss"] is not None else "n/a"
        print(f"{c.name:10s} {med['fresh']:7.3f} ({lo['fresh']:.3f}) {med['refactor']:7.3f} ({lo['refactor']:.3f}) "
              f"{med['solve']:8.4f} {fill:>8s} {rss:>5s} {r['err']:8.1e}  " + "  ".join(cols))
    print(f"# times: median (min) of {a.repeat} interleaved rounds; ratios: median (min–max) of the per-round "
          f"pairs, then the ratio of the minima; nnz(L): the Cholesky factor (cholespy: CHOLMOD's own "
          f"simplicial nested-dissection analysis, when scikit-sparse is there to ask); MiB: RSS growth while "
          f"the first factor is held (rough); rel.diff: max |X − X_first| / max |X_first| of the 4 solutions")
    print(f"# {_uptime()}")
    print("\n# definiteness: does the candidate refuse what it must?")
    d = definiteness(cands)
    cases = list(next(iter(d.values())))
    for case in cases:
        print(f"{case:34s} " + "  ".join(f"{n}: {d[n][case]}" for n in names))
    if a.kinetics:
        kinetics(a.kinetics, a.kinetics_rounds)
        print(f"# {_uptime()}")


if __name__ == "__main__":
    main()
