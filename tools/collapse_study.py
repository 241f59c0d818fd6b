"""The collapse exponent z of a study's moduli: λ = ℓ_c (ℓ_c/ℓ_b)^z (semiflex.analysis.collapse).

Reads the runs table of a study (``semiflex study plot NAME --preset P --csv runs.csv``; columns
``L_over_l_c``, ``l_b``, ``mean_length`` and the modulus column ``--y``), leaves out runs that are
not done or whose modulus is 0 (floppy), and prints the best z, its range, and the misfit at the
planar z = 1/3 of (4.1) beside the minimum. With ``--threshold x*`` (the rigidity threshold in
L/ℓ_c, measured by another study) it prints instead the q of X = (ℓ_b/L)(L/ℓ_c − x*)^q
(:func:`~semiflex.analysis.collapse.threshold_collapse_exponent`).

    python tools/collapse_study.py runs.csv [--y G_over_G_born_stretch] [--min-L-over-lc 0] [--threshold X] [--json]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys

import numpy as np

from semiflex.analysis.collapse import collapse_exponent, threshold_collapse_exponent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv")
    ap.add_argument("--y", default="G_over_G_born_stretch")
    ap.add_argument("--min-L-over-lc", type=float, default=0.0, help="leave out networks below this L/ℓ_c")
    ap.add_argument("--threshold", type=float, default=None,
                    help="rigidity threshold x* in L/ℓ_c: scan q of (ℓ_b/L)(L/ℓ_c − x*)^q instead of z")
    ap.add_argument("--plot", default=None, help="draw y against both best collapse variables (PNG)")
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
    if args.threshold is not None:
        fit = threshold_collapse_exponent(np.array(a), np.array(b), np.array(y), args.threshold)
        out = {"n": fit.n_points, "q": fit.z, "q_range": fit.z_range, "misfit_min": fit.misfit_at(fit.z),
               "threshold": args.threshold, "variable": fit.variable, "y": args.y}
        text = (f"{fit.n_points} networks, X = {fit.variable}: q = {fit.z:.2f} (misfit within {fit.tolerance}× of "
                f"its minimum for q in [{fit.z_range[0]:.2f}, {fit.z_range[1]:.2f}]); misfit {out['misfit_min']:.3g}")
    else:
        fit = collapse_exponent(np.array(a), np.array(b), np.array(y))
        out = {"n": fit.n_points, "z": fit.z, "z_range": fit.z_range, "misfit_min": fit.misfit_at(fit.z),
               "misfit_z_1_3": fit.misfit_at(1.0 / 3.0), "y": args.y}
        text = (f"{fit.n_points} networks: z = {fit.z:.2f} (misfit within {fit.tolerance}× of its minimum for "
                f"z in [{fit.z_range[0]:.2f}, {fit.z_range[1]:.2f}]); misfit {out['misfit_min']:.3g} there, "
                f"{out['misfit_z_1_3']:.3g} at the planar z = 1/3")
    print(json.dumps(out) if args.json else text)
    if args.plot:
        _plot(np.array(a), np.array(b), np.array(y), args)
    return 0


def _plot(a, b, y, args) -> None:
    """y against the best λ-form variable L/λ and (with --threshold) the best threshold variable,
    one colour per ℓ_b/L, one marker per nominal density."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semiflex.analysis.collapse import lambda_scaled

    lam = collapse_exponent(a, b, y)
    panels = [(lambda_scaled(a, b, lam.z), f"L/λ, λ = ℓ_c(ℓ_c/ℓ_b)^{lam.z:.2f}", lam)]
    if args.threshold is not None:
        th = threshold_collapse_exponent(a, b, y, args.threshold)
        panels.append((b * (a - args.threshold) ** th.z, f"(ℓ_b/L)(L/ℓ_c − {args.threshold:g})^{th.z:.2f}", th))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), layout="constrained", squeeze=False)
    lbs = np.unique(b)
    dens = np.unique(np.round(a))
    marks = "osD^v<>p"
    for ax, (x, label, fit) in zip(axes[0], panels):
        for i, v in enumerate(lbs):
            for j, d in enumerate(dens):
                sel = (b == v) & (np.round(a) == d)
                ax.loglog(x[sel], y[sel], marks[j % len(marks)], color=plt.cm.viridis(i / max(len(lbs) - 1, 1)),
                          ms=4, label=(f"ℓ_b/L = {v:.3g}" if j == 0 else None))
        ax.set_xlabel(label)
        ax.set_ylabel(args.y)
        ax.set_title(f"misfit {fit.misfit_at(fit.z):.3g} ({fit.n_points} networks)", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=7, title="markers: L/ℓ_c " + ", ".join(f"{d:g}" for d in dens), title_fontsize=7)
    fig.savefig(args.plot, dpi=150)


if __name__ == "__main__":
    sys.exit(main())
