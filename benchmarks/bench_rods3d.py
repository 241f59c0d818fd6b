"""Build speed of 3D rod networks (issue 18 item 1: 1e5 rods in under 30 s).

For each rod count N (L = 2 μm, isotropic, at a fixed length density in a box that grows
with N) it times the placement, the contact search (``generate.rods3d.find_contacts``) and
the whole build with pruning and discretisation (``build_rod_network``, one element per
crosslink span), and prints contacts per rod and the DOF. Timings are single runs; record
``uptime`` beside them (the machine's speed varies).

    python benchmarks/bench_rods3d.py [--counts 10000 30000 100000] [--rc 0.05] [--density 25]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from semiflex import Box, Monodisperse, Species
from semiflex.generate.rods3d import build_rod_network, find_contacts, place_rods


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000, 100_000])
    ap.add_argument("--rc", type=float, default=0.05, help="capture distance, μm")
    ap.add_argument("--density", type=float, default=25.0, help="rod length per volume, μm⁻²")
    args = ap.parse_args(argv)
    L = 2.0
    sp = Species.from_bending_length("rod", 1.0, 0.05, Monodisperse(L))
    print(f"3D rods, L = {L} μm, ρ = {args.density:g} μm⁻², r_c = {args.rc:g} μm; load average "
          f"{'%.2f %.2f %.2f' % os.getloadavg()}")
    print(f"{'rods':>8} {'box':>6} {'place s':>8} {'search s':>9} {'build s':>8} {'contacts/rod':>12} {'DOF':>9}")
    for N in args.counts:
        W = (N * L / args.density) ** (1.0 / 3.0)
        box = Box(W, W, W)
        t0 = time.perf_counter()
        fs = place_rods(box, (sp,), (N,), np.random.default_rng(0))
        t1 = time.perf_counter()
        c = find_contacts(fs, args.rc)
        t2 = time.perf_counter()
        net, _ = build_rod_network(box, (sp,), (N,), args.rc, seed=0, interior_nodes=0, max_segment_lb=1e9)
        t3 = time.perf_counter()
        print(f"{N:8d} {W:6.2f} {t1 - t0:8.2f} {t2 - t1:9.2f} {t3 - t2:8.2f} {2 * c.n / N:12.2f} {net.n_dof:9d}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
