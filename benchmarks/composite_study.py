"""Composite networks (dissertation Chapter 4, Figs. 4.2–4.3): G/G_affine(matrix) and the
matrix's stretching fraction vs impurity density n_I at matrix L/λ ≈ 1, 10, 25.

Matrix ("actin"): L = 2 μm, μ = 1 pN, ℓ_b = 0.001 μm (κ = μℓ_b²), isotropic, pinned at all
crossings; impurities ("mt"): L_I = 5L = 10 μm, κ_I = 250κ, same μ, pinned to the matrix but
never to each other. Box W = 10 μm (= L_I). The matrix density is set by the analytic target
L/λ; with ℓ_b = 0.001 μm, L/λ = 1 sits at L/ℓ_c ≈ 6.7, just above the ~5.9 rigidity
threshold of the pinned matrix (L/λ = (L/ℓ_c)^{4/3}(ℓ_b/L)^{1/3}). The matrix filaments of a
seed are identical at every n_I (they are placed first), so each seed is a paired sequence.

n_I is impurities per μm² (the dissertation gives no unit); the tables also give n_I L_I²
and the impurity share of the filament length. G_affine is (4.2) with the matrix ℓ_c (all
matrix–matrix crossings, before the minimum-spacing rule). Energy fractions are the exact
harmonic partition of the linear response.

    python benchmarks/composite_study.py [--targets 1 10 25] [--counts 0 2 4 8 16 32 64]
        [--seeds 5 3 2] [--box 10] [--lb 0.001] [--json out.json] [--figdir docs/figures]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex.protocols import composite as cp  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
L = 2.0


def log(*a):
    print(*a, flush=True)


def gmean_ci(v):
    """Geometric mean and the geometric s.e.m. factor of positive values."""
    v = np.asarray(v, float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        return float("nan"), float("nan")
    lv = np.log(v)
    se = lv.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0
    return float(np.exp(lv.mean())), float(np.exp(se))


def ms(v):
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0


def run(args) -> dict:
    rows = []
    seeds_for = dict(zip(args.targets, args.seeds + [args.seeds[-1]] * (len(args.targets) - len(args.seeds))))
    counts_for = {t: (args.counts_dense if t >= 20 else args.counts) for t in args.targets}
    A = args.box ** 2
    for tgt in args.targets:
        log(f"\n== matrix L/λ target {tgt}: seeds {seeds_for[tgt]}, impurity counts {counts_for[tgt]} in a "
            f"{args.box:g} μm box ==")
        log(f"{'N_I':>4} {'n_I/μm²':>8} {'n_I L_I²':>8} {'len frac':>8} {'seed':>4} {'L/λ':>6} {'dof':>7} "
            f"{'G/G_aff':>10} {'G/G(0)':>10} {'f_str^M':>7} {'f_str^I':>7} {'status':>8} {'t/s':>6}")
        for seed in range(seeds_for[tgt]):
            G0 = None
            for N in counts_for[tgt]:
                m = cp.composite_point(args.box, tgt, N / A, seed, L=L, l_b=args.lb)
                r = m.to_row()
                r.update(fractions_of_total=m.fractions_of_total())
                if N == 0:
                    G0 = m.G if m.rigid else None
                r["G_over_G0"] = m.G / G0 if G0 else float("nan")
                rows.append(r)
                log(f"{m.N_I:4d} {m.n_I:8.4f} {m.n_I_LI2:8.2f} {m.impurity_length_fraction:8.3f} {seed:4d} "
                    f"{m.L_over_lambda:6.2f} {m.n_dof:7d} {m.G_over_G_affine:10.4g} {r['G_over_G0']:10.4g} "
                    f"{m.matrix_stretch_fraction:7.3f} {m.impurity_stretch_fraction:7.3f} "
                    f"{m.status + ('*' if m.regularized else ''):>8} {m.wall_s:6.1f}")
    log("\n(* = regularised linear response: exact zero modes of dangling pieces, decoupled from shear)")
    summ = []
    log("\nsummary: geometric mean of G/G_aff and of G/G(0) (paired by seed, × s.e.m. factor); "
        "mean ± s.e.m. of the matrix stretching fraction; per-filament energies per γ² (pN·μm)")
    log(f"{'L/λ':>5} {'N_I':>4} {'n_I L_I²':>8} {'G/G_aff':>16} {'G/G(0)':>18} {'f_str^M':>14} "
        f"{'E_str^M/fil':>11} {'E_bend^M/fil':>12} {'E_str^I/fil':>11} {'E_bend^I/fil':>12} {'rigid':>5}")
    for tgt in args.targets:
        for N in counts_for[tgt]:
            rs = [r for r in rows if r["L_over_lambda_target"] == tgt and r["N_I"] == N]
            rig = [r for r in rs if r["rigid"]]
            g, gf = gmean_ci([r["G_over_G_affine"] for r in rig])
            g0, g0f = gmean_ci([r["G_over_G0"] for r in rig])
            f, fe = ms([r["matrix_stretch_fraction"] for r in rig])
            e = {k: ms([r[k] for r in rig])[0] for k in ("stretch_actin_per_filament", "bend_actin_per_filament",
                                                          "stretch_mt_per_filament", "bend_mt_per_filament")}
            lol, _ = ms([r["L_over_lambda"] for r in rs])
            nil2 = rs[0]["n_I_LI2"] if rs else float("nan")
            summ.append(dict(target=tgt, N_I=N, n_I=N / A, n_I_LI2=nil2, L_over_lambda=lol, G_over_G_affine=g,
                             G_over_G_affine_factor=gf, G_over_G0=g0, G_over_G0_factor=g0f, f_stretch=f,
                             f_stretch_sem=fe, n_rigid=len(rig), n=len(rs), **e))
            log(f"{lol:5.2f} {N:4d} {nil2:8.2f} {g:10.4g} ×{gf:4.2f} {g0:12.4g} ×{g0f:4.2f} {f:7.3f}±{fe:5.3f} "
                f"{e['stretch_actin_per_filament']:11.4g} {e['bend_actin_per_filament']:12.4g} "
                f"{e['stretch_mt_per_filament']:11.4g} {e['bend_mt_per_filament']:12.4g} {len(rig)}/{len(rs)}")
    return {"rows": rows, "summary": summ, "box": args.box, "l_b": args.lb, "L": L}


def figures(res: dict, figdir: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(figdir, exist_ok=True)
    summ = res["summary"]
    targets = sorted({s["target"] for s in summ})
    paths = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for t in targets:
        ss = [s for s in summ if s["target"] == t]
        x = [s["n_I_LI2"] for s in ss]
        lab = f"L/λ ≈ {np.nanmean([s['L_over_lambda'] for s in ss]):.1f}"
        ax[0].errorbar(x, [s["G_over_G_affine"] for s in ss],
                       yerr=[[s["G_over_G_affine"] * (1 - 1 / s["G_over_G_affine_factor"]) for s in ss],
                             [s["G_over_G_affine"] * (s["G_over_G_affine_factor"] - 1) for s in ss]],
                       fmt="o-", label=lab)
        ax[1].errorbar(x, [s["f_stretch"] for s in ss], yerr=[s["f_stretch_sem"] for s in ss], fmt="o-", label=lab)
    ax[0].set_yscale("log")
    ax[0].set_xlabel("impurity density n_I L_I²")
    ax[0].set_ylabel("G / G_affine(matrix)")
    ax[0].set_title("Fig. 4.2 (geometric mean over seeds)")
    ax[1].set_xlabel("impurity density n_I L_I²")
    ax[1].set_ylabel("E_stretch^M / E_total^M")
    ax[1].set_ylim(0, 1.02)
    ax[1].set_title("Fig. 4.3 (matrix stretching fraction)")
    for a in ax:
        a.legend()
    fig.tight_layout()
    p = os.path.join(figdir, "composite_G_and_stretch.png")
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    t = min(targets)
    ss = [s for s in summ if s["target"] == t]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    x = [s["n_I_LI2"] for s in ss]
    for k, lab, st in (("stretch_actin_per_filament", "matrix stretch", "o-"),
                       ("bend_actin_per_filament", "matrix bend", "s-"),
                       ("stretch_mt_per_filament", "impurity stretch", "o--"),
                       ("bend_mt_per_filament", "impurity bend", "s--")):
        y = np.array([s[k] for s in ss], float)
        ok = y > 0
        ax.plot(np.array(x)[ok], y[ok], st, label=lab)
    ax.set_yscale("log")
    ax.set_xlabel("impurity density n_I L_I²")
    ax.set_ylabel("energy per filament / γ²  (pN·μm)")
    ax.set_title(f"Fig. 4.3 inset, L/λ ≈ {np.nanmean([s['L_over_lambda'] for s in ss]):.1f}")
    ax.legend()
    fig.tight_layout()
    p = os.path.join(figdir, "composite_energy_per_filament.png")
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--targets", type=float, nargs="+", default=[1.0, 10.0, 25.0])
    ap.add_argument("--counts", type=int, nargs="+", default=[0, 2, 4, 8, 16, 32, 64],
                    help="impurity counts in the box for L/λ < 20")
    ap.add_argument("--counts-dense", type=int, nargs="+", default=[0, 8, 32, 64],
                    help="impurity counts for L/λ ≥ 20 (expensive networks)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[6, 3, 2], help="seeds per target (in order)")
    ap.add_argument("--box", type=float, default=10.0)
    ap.add_argument("--lb", type=float, default=0.001)
    ap.add_argument("--json", default=None)
    ap.add_argument("--figdir", default=os.path.join(ROOT, "docs", "figures"))
    ap.add_argument("--load", nargs="+", default=None, help="merge these --json outputs and redraw figures")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.load:
        res = {"rows": [], "summary": []}
        for path in args.load:
            with open(path) as fh:
                r = json.load(fh)
            res["rows"] += r["rows"]
            res["summary"] += r["summary"]
    else:
        res = run(args)
    for p in figures(res, args.figdir):
        log("wrote", os.path.relpath(p, ROOT))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1, default=float)
        log("wrote", args.json)
    log(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
