"""Diluted FCC filament networks: shear modulus G vs bond occupation p, with and without
bending (issue 18 item 6; Broedersz et al., Nat. Phys. 7, 983 (2011)).

For each p and seed one network of ``--cells`` FCC cells per direction (lattice constant
a = 1 μm, bonds a/√2, μ = 1 pN) is built (``semiflex.generate.lattice3d.diluted_fcc``) and its
exact linear-response G computed three ways: central forces only (the bending terms left out),
and with bending of reduced stiffness κ̃ = κ/(μ a²) for each ``--kappas``. A network with no
spanning cluster, or a central-force network whose G is at round-off (< 1e-12 pN/μm²), counts
as G = 0. Prints a table (mean and standard error over seeds, the fraction of rigid samples)
and, with ``--out-png``, draws G vs p on log axes; ``--out-csv`` keeps every sample.

    python benchmarks/fcc_dilution.py [--cells 6] [--seeds 3] [--kappas 1e-3 1e-5]
        [--phantom] [--out-csv docs/data/fcc_dilution.csv] [--out-png docs/figures/fcc_dilution.png]

This is a script, not yet a study of the study system, whose network configurations are
planar (docs/redesign_inventory.md).
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import time

import numpy as np

from semiflex import Monodisperse, Species
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import network_terms
from semiflex.errors import NotRigidError
from semiflex.generate.lattice3d import diluted_fcc
from semiflex.solve.response import linear_response

ROUND_OFF_G = 1e-12  # pN/μm²: a central-force G below this is a floppy network's round-off


def _g(model) -> float:
    try:
        g = linear_response(model).G
    except NotRigidError:
        return 0.0
    return g if g > ROUND_OFF_G else 0.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=6)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--kappas", type=float, nargs="+", default=[1e-3, 1e-5])
    ap.add_argument("--ps", type=float, nargs="+",
                    default=[0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.8, 0.9, 1.0])
    ap.add_argument("--phantom", action="store_true", help="binary (phantom) crosslinks")
    ap.add_argument("--out-csv")
    ap.add_argument("--out-png")
    args = ap.parse_args(argv)
    print(f"diluted FCC, {args.cells}³ cells, a = 1 μm, μ = 1 pN, phantom = {args.phantom}; "
          f"load average {'%.2f %.2f %.2f' % os.getloadavg()}")
    rows = []
    t0 = time.perf_counter()
    cols = ["central"] + [f"kappa={k:g}" for k in args.kappas]
    for p in args.ps:
        for seed in range(1, args.seeds + 1):
            row = {"p": p, "seed": seed}
            for k, name in zip([None] + list(args.kappas), cols):
                sp = Species("fcc", 1.0, 1e-3 if k is None else k, Monodisperse(1.0))
                try:
                    net, _ = diluted_fcc(args.cells, 1.0, p, (sp,), seed=seed, phantom=args.phantom)
                except NotRigidError:
                    row[name] = 0.0
                    continue
                terms = [t for t in network_terms(net) if k is not None or t.name != "bend"]
                row[name] = _g(EnergyModel(net, terms=terms))
                row["n_dof"] = net.n_dof
            rows.append(row)
    print(f"{len(rows)} samples in {time.perf_counter() - t0:.1f} s")
    head = f"{'p':>5} " + " ".join(f"{c:>24}" for c in cols)
    print(head)
    for p in args.ps:
        sel = [r for r in rows if r["p"] == p]
        cells = []
        for c in cols:
            v = np.array([r[c] for r in sel])
            se = v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0
            cells.append(f"{v.mean():10.4g} ± {se:8.2g} ({np.mean(v > 0):.0%})")
        print(f"{p:5.2f} " + " ".join(f"{c:>24}" for c in cells))
    if args.out_csv:
        from semiflex.atomic import atomic_write_text

        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=["p", "seed", "n_dof"] + cols)
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(args.out_csv, buf.getvalue())
        print("wrote", args.out_csv)
    if args.out_png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.2, 3.8))
        for c, mk in zip(cols, "osd^v"):
            m = [np.mean([r[c] for r in rows if r["p"] == p]) for p in args.ps]
            ps = [p for p, v in zip(args.ps, m) if v > 0]
            ax.semilogy(ps, [v for v in m if v > 0], mk + "-", label=c.replace("kappa", "κ/(μa²)"))
        ax.set_xlabel("bond occupation p")
        ax.set_ylabel("G (pN/μm²)")
        ax.set_title(f"diluted FCC, {args.cells}³ cells" + (" (phantom)" if args.phantom else ""))
        ax.legend(frameon=False)
        fig.tight_layout()
        from semiflex.atomic import atomic_write

        atomic_write(args.out_png, lambda tmp: fig.savefig(tmp, format="png", dpi=130))
        print("wrote", args.out_png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
