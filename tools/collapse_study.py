"""The collapse exponent z of a study's moduli: λ = ℓ_c (ℓ_c/ℓ_b)^z (semiflex.analysis.collapse).

Reads the runs table of a study (``semiflex study plot NAME --preset P --csv runs.csv``; columns
``L_over_l_c``, ``l_b``, ``mean_length`` and the modulus column ``--y``), leaves out runs that are
not done or whose modulus is 0 (floppy), and prints the best z, its range, and the misfit at the
planar z = 1/3 of (4.1) beside the minimum.

    python tools/collapse_study.py runs.csv [--y G_over_G_born] [--min-L-over-lc 0] [--json]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys

import numpy as np

from semiflex.analysis.collapse import collapse_exponent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv")
    ap.add_argument("--y", default="G_over_G_born")
    ap.add_argument("--min-L-over-lc", type=float, default=0.0, help="leave out networks below this L/ℓ_c")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with open(args.csv, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("status") == "done"]
    a, b, y = [], [], []
    for r in rows:
        try:
            v = float(r[args.y])
            Llc = float(r["L_over_l_c"])
            lb_L = float(r["l_b"]) / float(r["mean_length"])
        except (KeyError, ValueError):
            continue
        if v > 0 and Llc >= args.min_L_over_lc:
            a.append(Llc)
            b.append(lb_L)
            y.append(v)
    fit = collapse_exponent(np.array(a), np.array(b), np.array(y))
    out = {"n": fit.n_points, "z": fit.z, "z_range": fit.z_range, "misfit_min": fit.misfit_at(fit.z),
           "misfit_z_1_3": fit.misfit_at(1.0 / 3.0), "y": args.y}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{fit.n_points} networks: z = {fit.z:.2f} (misfit within {fit.tolerance}× of its minimum for "
              f"z in [{fit.z_range[0]:.2f}, {fit.z_range[1]:.2f}]); misfit {out['misfit_min']:.3g} there, "
              f"{out['misfit_z_1_3']:.3g} at the planar z = 1/3")
    return 0


if __name__ == "__main__":
    sys.exit(main())
