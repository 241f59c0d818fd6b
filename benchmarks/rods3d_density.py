"""3D rod networks: G against the crosslink density L/ℓ_c for two bending lengths (a first
look at the affine/non-affine crossover of issue 18 item 6; Huisman et al., PRL 99, 208103
(2007) for the 3D Mikado model).

For each target L/ℓ_c the rod count is set from (3D.5) (``theory.L_over_lc_rods_3d``), one
isotropic network per seed is built (``generate.rods3d.build_rod_network``: L = 2 μm, μ = 1 pN,
pins at the contact midpoints, capture distance ``--rc``), and its exact linear response
gives G, the Born modulus and the stretching share of the energy of the relaxed field. The
affine reference is μρ_lb/15 (3D.3) with ρ_lb the load-bearing length density, which ignores
the kinks the midpoint pins put into the rods (≈ r_c/ℓ_c; docs/results_3d.md), so G/G_born
is printed beside it.

    python benchmarks/rods3d_density.py [--box 4] [--rc 0.04] [--targets 5 8 12 18]
        [--lb 0.02 0.005] [--seeds 1]

A script, not yet a study of the study system (its configurations are planar).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from semiflex import Box, Monodisperse, Species, theory
from semiflex.box import simple_shear
from semiflex.energy.model import EnergyModel
from semiflex.errors import NotRigidError
from semiflex.generate.rods3d import build_rod_network
from semiflex.solve.response import linear_response


def _rods_for(target: float, L: float, rc: float, volume: float) -> int:
    from scipy.optimize import brentq

    f = lambda rho: theory.L_over_lc_rods_3d(rho, L, rc) - target  # noqa: E731
    rho = brentq(f, 1e-6, 1e5)
    return int(round(rho * volume / L))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--box", type=float, default=4.0)
    ap.add_argument("--rc", type=float, default=0.04)
    ap.add_argument("--targets", type=float, nargs="+", default=[5.0, 8.0, 12.0, 18.0])
    ap.add_argument("--lb", type=float, nargs="+", default=[0.02, 0.005])
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args(argv)
    L, W = 2.0, args.box
    box = Box(W, W, W)
    print(f"3D rods: L = {L} μm, box {W} μm, r_c = {args.rc} μm, pins; load average "
          f"{'%.2f %.2f %.2f' % os.getloadavg()}")
    print(f"{'l_b':>6} {'L/lc':>6} {'meas':>6} {'rods':>6} {'DOF':>8} {'G':>10} {'G/G_aff':>8} "
          f"{'G/G_born':>8} {'stretch':>7} {'s':>6}")
    for lb in args.lb:
        sp = Species.from_bending_length("rod", 1.0, lb, Monodisperse(L))
        for target in args.targets:
            N = _rods_for(target, L, args.rc, box.measure)
            for seed in range(1, args.seeds + 1):
                t0 = time.perf_counter()
                try:
                    net, rep = build_rod_network(box, (sp,), (N,), args.rc, seed=seed)
                except NotRigidError:
                    print(f"{lb:6.3g} {target:6.3g} {'':>6} {N:6d} {'':>8} {'0 (no spanning cluster)':>10}")
                    continue
                m = EnergyModel(net)
                lr = linear_response(m)
                if abs(lr.G) <= 1e-9 * lr.G_born:  # floppy: G at round-off (measure_shear's rule)
                    print(f"{lb:6.3g} {target:6.3g} {2.0 / rep.l_c:6.3g} {N:6d} {net.n_dof:8d} "
                          f"{'0 (floppy)':>10} {'':>8} {'':>8} {'':>7} {time.perf_counter() - t0:6.1f}")
                    continue
                rho_lb = float(net.filament_lengths.sum() / box.measure)
                g_aff = theory.g_affine_rods_3d(1.0, rho_lb)
                dF = simple_shear(1.0, 3) - np.eye(3)
                q = m.quadratic_energies(m.zeros(), np.eye(3), m.flatten(lr.nonaffine_per_strain), dF)
                tot = sum(float(v.sum()) for v in q.values())
                fs = float(q["stretch"].sum()) / tot if tot > 0 else float("nan")
                print(f"{lb:6.3g} {target:6.3g} {2.0 / rep.l_c:6.3g} {N:6d} {net.n_dof:8d} {lr.G:10.4g} "
                      f"{lr.G / g_aff:8.3g} {lr.G / lr.G_born:8.3g} {fs:7.2f} {time.perf_counter() - t0:6.1f}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
