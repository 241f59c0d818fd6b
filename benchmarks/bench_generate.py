"""Network generation time vs filament count at fixed density.

Monodisperse isotropic filaments (L = 2 μm) at fixed L/ℓc (default 20); the square box
grows with N so the number density stays constant. Each row is the median of
``--repeat`` builds (different seeds) of three stages of the build pipeline
(semiflex.generate._pipeline, run stage by stage with the same functions):

  place+cross : random placement and the cell-list crossing search
  prune       : crosslink rule, ℓc, min-spacing rule, degree pruning, spanning cluster
  discretize  : node chains, interior nodes, Network construction

The last line is the log-log slope of time vs N (1 = linear).

    python benchmarks/bench_generate.py [--max N] [--L-over-lc X] [--repeat R]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex import Box, Monodisperse, Species  # noqa: E402
from semiflex import theory  # noqa: E402
from semiflex.generate import CrosslinkSpec, find_crossings  # noqa: E402
from semiflex.generate.discretize import discretize  # noqa: E402
from semiflex.generate.filaments import place_random  # noqa: E402
from semiflex.generate.prune import (apply_rule, enforce_min_spacing, mean_crosslink_spacing,  # noqa: E402
                                  prune_degree, spanning_cluster)

SIZES = (1_000, 3_000, 10_000, 30_000, 100_000)


def build_once(box: Box, sp: Species, n: int, seed: int):
    xl = CrosslinkSpec()
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    fs = place_random(box, (sp,), [n], rng)
    crossings = find_crossings(fs)
    t1 = time.perf_counter()
    c, _ = apply_rule(crossings, fs.species, xl.allowed_matrix((sp,)))
    lc, _ = mean_crosslink_spacing(c, n)
    c, _ = enforce_min_spacing(c, xl.min_spacing)
    c, alive, _ = prune_degree(c, n)
    span, _ = spanning_cluster(c, alive)
    if not span.any():
        raise RuntimeError("benchmark network is not rigid; raise --L-over-lc")
    c = c.subset(span[c.fa] & span[c.fb])
    t2 = time.perf_counter()
    net = discretize(fs, (sp,), c, span, mode="pin", interior_nodes=1)
    t3 = time.perf_counter()
    return (t1 - t0, t2 - t1, t3 - t2), crossings.n, lc, net.n_nodes


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max", type=float, default=1e5, help="largest filament count (default 1e5)")
    ap.add_argument("--L-over-lc", type=float, default=20.0, dest="target")
    ap.add_argument("--L", type=float, default=2.0, help="filament length, μm")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    sp = Species.from_bending_length("f", 1.0, 0.012, Monodisperse(args.L))
    rho = theory.rho_for_L_over_lc(args.target, L=args.L)
    sizes = [n for n in SIZES if n <= args.max] or [int(args.max)]
    build_once(Box.square(np.sqrt(1000 / rho)), sp, 1000, 0)  # warm-up (imports, caches)

    print(f"# generation time, monodisperse L = {args.L} μm, target L/ℓc = {args.target:g} "
          f"(ρ = {rho:.4g} /μm²), pins, min_spacing = {CrosslinkSpec().min_spacing:g} μm, "
          f"median of {args.repeat}")
    head = (f"{'N':>8} {'box μm':>8} {'crossings':>10} {'L/ℓc':>7} {'nodes':>9} "
            f"{'place+cross s':>13} {'prune s':>9} {'discretize s':>12} {'total s':>9} {'μs/filament':>11}")
    print(head)
    print("-" * len(head))
    Ns, totals, stages = [], [], []
    for n in sizes:
        box = Box.square(np.sqrt(n / rho))
        runs = [build_once(box, sp, n, seed) for seed in range(args.repeat)]
        t = np.median(np.array([r[0] for r in runs]), axis=0)
        tot = float(np.median([sum(r[0]) for r in runs]))
        ncross = int(np.median([r[1] for r in runs]))
        lc = float(np.mean([r[2] for r in runs]))
        nodes = int(np.median([r[3] for r in runs]))
        Ns.append(n)
        totals.append(tot)
        stages.append(t)
        print(f"{n:>8d} {box.Lx:>8.1f} {ncross:>10d} {args.L / lc:>7.2f} {nodes:>9d} "
              f"{t[0]:>13.4f} {t[1]:>9.4f} {t[2]:>12.4f} {tot:>9.4f} {1e6 * tot / n:>11.2f}")
    if len(Ns) >= 2:
        x = np.log(Ns)
        slope = np.polyfit(x, np.log(totals), 1)[0]
        st = np.array(stages)
        per = [np.polyfit(x, np.log(st[:, k]), 1)[0] for k in range(3)]
        print(f"log-log slope of time vs N: total {slope:.3f}  "
              f"(place+cross {per[0]:.3f}, prune {per[1]:.3f}, discretize {per[2]:.3f}); 1 = linear")


if __name__ == "__main__":
    main()
