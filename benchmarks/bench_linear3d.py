"""Linear shear modulus of 3D rod networks: time against one sparse factorisation and L-BFGS-B
(issue 18 item 7: 1e5 DOF in ≤ 5 s, 1e6 DOF in ≤ 10 min, within 1.5× of one factorisation).

For each target size an isotropic pinned rod network (L = 1 μm, μ = 1 pN, ℓ_b = 0.0025 μm,
r_c = 0.04 μm, L/ℓ_c = 14 from (3D.5); the box side sets the DOF) is built, then, interleaved in
one run on the same network:

* ``factor``: assembling E_uu at the reference and one CHOLMOD factorisation of it (what any
  direct solve costs at least);
* ``linear``: :func:`semiflex.solve.response.linear_response` (assembly, factorisation, the D²
  right-hand sides, the Born term), i.e. G and the whole elastic tensor;
* ``lbfgsb``: the dissertation's method, L-BFGS-B to the equilibrium at γ = 1e-3 from the affine
  state, stopped after ``--lbfgsb-cap`` seconds (its G is printed only if it converged).

Every timing is the best of ``--repeats`` (factor, linear); the load average is printed before and
after. ``--boxes`` sets the cube sides (μm): 1.3 ≈ 1.5e5 DOF, 2 ≈ 5.6e5, 2.5 ≈ 1.1e6 at these settings
(the 3D fill: 2.5 μm needs ~8 GB, 3 μm, 1.9e6 DOF, more than 13 GB).

    python benchmarks/bench_linear3d.py [--boxes 1.3 2.5] [--repeats 2] [--lbfgsb-cap 120]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.energy.model import EnergyModel
from semiflex.generate import Density, NetworkSpec, RodContacts, build_network
from semiflex.solve.linalg import SymmetricSolver
from semiflex.solve.minimize import minimize_lbfgsb
from semiflex.solve.response import linear_response


def _best(fn, repeats: int):
    best, out = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--boxes", type=float, nargs="+", default=[1.3, 2.5])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--lbfgsb-cap", type=float, default=120.0, help="seconds of L-BFGS-B per network")
    ap.add_argument("--lb", type=float, default=0.0025)
    args = ap.parse_args(argv)
    print("load average %.2f %.2f %.2f" % os.getloadavg())
    sp = Species.from_bending_length("rod", 1.0, args.lb, Monodisperse(1.0))
    for W in args.boxes:
        spec = NetworkSpec(Box(W, W, W), (sp,), (Density(L_over_lc=14.0),), rods=RodContacts(0.04), seed=1)
        t = time.perf_counter()
        net, _ = build_network(spec)
        t_build = time.perf_counter() - t
        model = EnergyModel(net)
        x0 = model.zeros()
        F0 = np.eye(3)

        def factor():
            solver = SymmetricSolver("auto")
            H = model.hessian(x0, F0)
            solver.factor(H, shift=0.0)
            return solver.backend

        t_fac, backend = _best(factor, args.repeats)
        t_lin, lr = _best(lambda: linear_response(model), args.repeats)
        t0 = time.perf_counter()

        def cap(p):  # the progress callback: raising StopIteration ends L-BFGS-B unconverged
            if p.stage == "minimise" and p.total is None and time.perf_counter() - t0 > args.lbfgsb_cap:
                raise StopIteration

        r = minimize_lbfgsb(model, simple_shear(1e-3, 3), progress=cap)
        lb = (f"{time.perf_counter() - t0:.1f} s, {'converged' if r.converged else 'NOT converged'}, "
              f"{r.iterations} it, residual {r.residual:.2g}"
              + (f", G = {2 * r.energy / (model.area * 1e-6):.6g}" if r.converged else ""))
        print(f"W = {W:g} μm: {net.n_filaments} rods, {model.n_free} DOF (build {t_build:.1f} s); "
              f"one factorisation ({backend}) {t_fac:.2f} s, linear response {t_lin:.2f} s "
              f"= {t_lin / t_fac:.2f}× of it; G = {lr.G:.6g} pN/μm²; L-BFGS-B: {lb}", flush=True)
    print("load average %.2f %.2f %.2f" % os.getloadavg())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
