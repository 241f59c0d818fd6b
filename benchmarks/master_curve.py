"""Monodisperse master curve G/G_affine vs L/λ (Head et al.; dissertation Figs. 3.4–3.6).

For each target L/λ (λ = ℓc (ℓc/ℓb)^(1/3), eq. 4.1) and seed, a monodisperse isotropic
network (L = 2 μm, ℓb = 0.012 μm, pinned crosslinks with a minimum spacing) is built in a
square periodic box and its exact linear shear response is computed. Each (target, seed)
gives one CSV row. Networks below rigidity percolation (no spanning cluster) are recorded
with G = 0, rigid = False; their L/λ and ℓc are still measured from the placed filaments.

G/G_affine is given with two normalisations:
  G_affine : formula (4.2) with ℓc of ALL crossings (before the min-spacing rule),
  G_born   : the exact affine (Born) modulus E_γγ/A of the same network.

    python benchmarks/master_curve.py [--box 12] [--seeds 3] [--targets 2 5 10 ...]
        [--min-spacing 0.003] [--out-csv docs/data/master_curve.csv]
        [--out-png docs/figures/master_curve.png]
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex import Box, Monodisperse, Species  # noqa: E402
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network, find_crossings  # noqa: E402
from semiflex.generate.filaments import place_random  # noqa: E402
from semiflex.generate.prune import apply_rule, enforce_min_spacing, mean_crosslink_spacing  # noqa: E402
from semiflex.errors import NotRigidError  # noqa: E402
from semiflex.protocols.measure import measure_shear  # noqa: E402
from semiflex.atomic import atomic_write_text  # noqa: E402
from semiflex import theory  # noqa: E402

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
DEFAULT_TARGETS = (1.8, 2.0, 2.3, 2.7, 3.2, 4, 5, 6.5, 8, 10, 13, 17, 22, 30, 40)
L_FIL = 2.0   # μm
L_B = 0.012   # μm
KAPPA = 1.0

COLUMNS = ("target", "seed", "rigid", "status", "n_dof", "L_over_lambda", "L_over_lc", "G", "G_affine",
           "G_born", "G_solver", "G_over_G_affine", "G_over_G_born", "stretch_fraction", "bend_fraction",
           "l_c", "l_c_network", "frac_min_spacing_dropped", "n_crossings", "build_s", "wall_s")


def _nonrigid_geometry(spec: NetworkSpec):
    """ℓc (all crossings) and min-spacing drop fraction of a network whose build failed:
    the same placement and crossing search as build_network (same seed → same filaments)."""
    rng = np.random.default_rng(spec.seed)
    counts = spec.counts()
    fs = place_random(spec.box, spec.species, counts, rng)
    crossings = find_crossings(fs)
    c, _ = apply_rule(crossings, fs.species, spec.crosslinks.allowed_matrix(spec.species))
    lc, _ = mean_crosslink_spacing(c, fs.n_filaments)
    _, n_drop = enforce_min_spacing(c, spec.crosslinks.min_spacing)
    return float(lc), int(crossings.n), int(n_drop)


def run_one(sp: Species, box: Box, target: float, seed: int, min_spacing: float,
            backend: str = "auto", interior_nodes: int = 1) -> dict:
    spec = NetworkSpec(box, (sp,), (Density(L_over_lambda=target),),
                       crosslinks=CrosslinkSpec(min_spacing=min_spacing), interior_nodes=interior_nodes,
                       seed=seed)
    nan = float("nan")
    row = {k: nan for k in COLUMNS}
    row.update(target=target, seed=seed)
    t0 = time.perf_counter()
    try:
        net, rep = build_network(spec)
    except NotRigidError:
        build_s = time.perf_counter() - t0
        lc, ncross, ndrop = _nonrigid_geometry(spec)
        row.update(rigid=False, status="no_spanning_cluster", n_dof=0, G=0.0, G_over_G_affine=0.0, G_over_G_born=0.0, l_c=lc,
                   L_over_lc=L_FIL / lc if lc > 0 else nan,
                   L_over_lambda=float(theory.L_over_lambda(L_FIL, lc, L_B)) if lc > 0 else nan,
                   n_crossings=ncross, frac_min_spacing_dropped=ndrop / max(1, ncross),
                   build_s=build_s, wall_s=0.0)
        return row
    build_s = time.perf_counter() - t0
    rd = rep.to_dict()
    geom = dict(l_c=float(rep.l_c), l_c_network=float(rep.l_c_network),
                L_over_lc=float(rep.mean_length / rep.l_c),
                L_over_lambda=float(theory.L_over_lambda(rep.mean_length, rep.l_c, L_B)),
                n_crossings=int(rep.n_crossings), build_s=build_s,
                frac_min_spacing_dropped=rep.removed["crosslinks_min_spacing"] / max(1, rep.n_crossings))
    try:
        m = measure_shear(net, rd, backend=backend).to_dict()
    except NotRigidError:
        # spans the box but the stiffness matrix is singular (floppy modes): G = 0.
        # (CHOLMOD also reports this for min_spacing ~ 0, where segments of ~1e-7 μm make
        # E_uu too ill-conditioned to factor; use --backend superlu there.)
        row.update(geom, rigid=False, status="floppy", n_dof=0, G=0.0, G_over_G_affine=0.0,
                   G_over_G_born=0.0, wall_s=0.0)
        return row
    G_solver = float(m.get("G_raw", m["G"]))
    if m.get("floppy", False):
        # the factorisation succeeded but G (and the relaxed harmonic energy) are at the
        # round-off level of the Born term: measure_shear reports a floppy network, G = 0
        row.update(geom, rigid=False, status="roundoff_zero", n_dof=int(m["n_dof"]), G=0.0,
                   G_solver=G_solver, G_affine=float(m["G_affine"]), G_born=float(m["G_born"]),
                   G_over_G_affine=0.0, G_over_G_born=0.0, wall_s=float(m["wall_s"]))
        return row
    row.update(
        G_solver=G_solver, rigid=True, status="rigid", n_dof=int(m["n_dof"]), L_over_lambda=float(m["L_over_lambda"]),
        L_over_lc=float(rep.mean_length / m["l_c"]), G=float(m["G"]), G_affine=float(m["G_affine"]),
        G_born=float(m["G_born"]), G_over_G_affine=float(m["G"] / m["G_affine"]),
        G_over_G_born=float(m["G"] / m["G_born"]), stretch_fraction=float(m["stretch_fraction"]),
        bend_fraction=float(m["bend_fraction"]), l_c=float(m["l_c"]),
        l_c_network=float(m["l_c_network"]), n_crossings=int(rep.n_crossings),
        frac_min_spacing_dropped=rep.removed["crosslinks_min_spacing"] / max(1, rep.n_crossings),
        build_s=build_s, wall_s=float(m["wall_s"]))
    return row


def _fmt(v) -> str:
    if isinstance(v, (bool, str)):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return f"{v:.8g}"


def write_csv(path: str, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_fmt(r[k]) for k in COLUMNS])
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    atomic_write_text(path, buf.getvalue())


def _ms(vals):
    a = np.asarray(vals, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def summarize(rows: list[dict], targets) -> list[dict]:
    """Per target: mean ± std over seeds. G ratios include non-rigid seeds as 0 (G = 0 is
    their modulus); energy fractions, n_dof, wall time are over rigid seeds only."""
    out = []
    for t in targets:
        rs = [r for r in rows if r["target"] == t]
        rig = [r for r in rs if r["rigid"]]
        s = {"target": t, "n": len(rs), "n_rigid": len(rig)}
        s["L_over_lambda"] = _ms([r["L_over_lambda"] for r in rs])
        s["L_over_lc"] = _ms([r["L_over_lc"] for r in rs])
        s["GGa"] = _ms([r["G_over_G_affine"] for r in rs])
        s["GGb"] = _ms([r["G_over_G_born"] for r in rs])
        s["fs"] = _ms([r["stretch_fraction"] for r in rig])
        s["n_dof"] = _ms([r["n_dof"] for r in rig])
        s["wall"] = _ms([r["wall_s"] for r in rig])
        s["drop"] = _ms([r["frac_min_spacing_dropped"] for r in rs])
        s["Ga_over_Gb"] = _ms([r["G_affine"] / r["G_born"] for r in rig])
        out.append(s)
    return out


def _log_xticks(ax):
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter
    ax.xaxis.set_major_locator(FixedLocator([1, 2, 3, 5, 10, 20, 30, 50]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def plot(rows: list[dict], summ: list[dict], path: str, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from semiflex.viz.figures import save_figure

    fig, axs = plt.subplots(1, 3, figsize=(16, 4.8))
    ax = axs[0]
    x = np.array([s["L_over_lambda"][0] for s in summ])
    rig_all = np.array([s["n_rigid"] == s["n"] for s in summ])
    positive = [r["G_over_G_affine"] for r in rows if r["rigid"] and r["G_over_G_affine"] > 0]
    ymin = 10 ** math.floor(math.log10(min(positive + [1e-3]) / 2))
    for key, lab, col, mk in (("GGa", "G / G_affine (4.2), ℓc of all crossings", "C0", "o"),
                              ("GGb", "G / G_Born (exact affine modulus)", "C3", "s")):
        m = np.array([s[key][0] for s in summ])
        e = np.array([s[key][1] for s in summ])
        ok = m > 0
        ax.errorbar(x[ok], m[ok], yerr=np.where(m[ok] - e[ok] > 0, e[ok], m[ok] * 0.9),
                    fmt=mk + "-", color=col, ms=5, capsize=3, label=lab, alpha=0.9,
                    mfc=col, mec=col)
        if key == "GGa":
            ax.plot([], [], "o", mfc="white", mec="k", label="mean with some seeds G = 0 (open)")
            ax.plot([], [], "o", color="gray", ms=3, alpha=0.4, label="single rigid seeds (faint)")
        rr = [r for r in rows if r["rigid"]]
        ax.plot([r["L_over_lambda"] for r in rr], [r["G_over_G_" + ("affine" if key == "GGa" else "born")]
                                                    for r in rr], mk, color=col, ms=3, alpha=0.3)
        mixed = ok & ~rig_all
        if mixed.any():
            ax.plot(x[mixed], m[mixed], mk, mfc="white", mec=col, ms=8, zorder=5)
    nr = [r for r in rows if not r["rigid"]]
    if nr:
        ax.plot([r["L_over_lambda"] for r in nr], [ymin * 1.15] * len(nr), "v", color="k", ms=7,
                label="non-rigid seed (G = 0: no spanning cluster\nor floppy), drawn at bottom edge")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(ymin, 2.0)
    _log_xticks(ax)
    ax.axhline(1.0, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("L / λ (measured)")
    ax.set_ylabel("G / G_affine")
    ax.set_title("(a) master curve (mean ± std over seeds)")
    ax.legend(fontsize=7.5, loc="lower right")
    ax.grid(True, which="both", alpha=0.25)

    ax = axs[1]
    fs = np.array([s["fs"][0] for s in summ])
    fse = np.array([s["fs"][1] for s in summ])
    ok = np.isfinite(fs)
    ax.errorbar(x[ok], fs[ok], yerr=fse[ok], fmt="o-", color="C2", capsize=3,
                label="stretching fraction (rigid seeds)")
    ax.plot(x[ok], 1 - fs[ok], "s--", color="C1", ms=4, label="bending fraction = 1 − stretching")
    ax.axhline(0.9, color="gray", lw=0.8, ls=":")
    ax.axhline(0.1, color="gray", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_ylim(-0.02, 1.02)
    _log_xticks(ax)
    ax.set_xlabel("L / λ (measured)")
    ax.set_ylabel("energy fraction")
    ax.set_title("(b) energy partition (cf. Fig. 3.6)")
    ax.legend(fontsize=8, loc="center right")
    ax.grid(True, which="both", alpha=0.25)

    ax = axs[2]
    rg = [r for r in rows if r["rigid"]]
    nd = np.array([r["n_dof"] for r in rg], float)
    ax.loglog(nd, [r["wall_s"] for r in rg], "o", color="C4", label="linear response (measure_shear)")
    ax.loglog(nd, [r["build_s"] for r in rg], "^", color="C5", label="build_network")
    if nd.size > 2:
        sel = nd > np.median(nd)
        if sel.sum() >= 2:
            p = np.polyfit(np.log(nd[sel]), np.log(np.array([r["wall_s"] for r in rg])[sel]), 1)
            xx = np.geomspace(nd.min(), nd.max(), 20)
            ax.loglog(xx, np.exp(np.polyval(p, np.log(xx))), "k:", lw=1,
                      label=f"fit (upper half): wall ∝ n_dof^{p[0]:.2f}")
    ax.set_xlabel("free degrees of freedom n_dof")
    ax.set_ylabel("wall time (s)")
    ax.set_title("(c) cost")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.25)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    save_figure(fig, path)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--box", type=float, default=12.0, help="square box side, μm (default 12 = 6L)")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per target (0..seeds-1)")
    ap.add_argument("--targets", type=float, nargs="+", default=list(DEFAULT_TARGETS),
                    help="target L/λ values")
    ap.add_argument("--min-spacing", type=float, default=0.003, dest="min_spacing",
                    help="minimum crosslink spacing along a filament, μm (0 = keep all crossings)")
    ap.add_argument("--interior-nodes", type=int, default=1, dest="interior_nodes",
                    help="nodes between consecutive crosslinks on a filament (default 1; bending converges "
                         "as this grows, see docs/results_master_curve.md)")
    ap.add_argument("--backend", default="auto", choices=("auto", "cholmod", "superlu"),
                    help="linear solver (auto = CHOLMOD if installed); superlu factors the "
                         "ill-conditioned E_uu of --min-spacing 0 networks that CHOLMOD rejects")
    ap.add_argument("--out-csv", default=os.path.join(ROOT, "docs", "data", "master_curve.csv"))
    ap.add_argument("--out-png", default=os.path.join(ROOT, "docs", "figures", "master_curve.png"))
    args = ap.parse_args(argv)

    sp = Species.from_bending_length("actin", KAPPA, L_B, Monodisperse(L_FIL))
    box = Box.square(args.box)
    print(f"# master curve: monodisperse L = {L_FIL} μm, ℓb = {L_B} μm, box {args.box:g} μm, "
          f"{args.seeds} seeds, min_spacing = {args.min_spacing:g} μm, {args.interior_nodes} interior node(s) "
          f"per span, backend {args.backend}",
          flush=True)
    T0 = time.perf_counter()
    rows = []
    for t in args.targets:
        for s in range(args.seeds):
            r = run_one(sp, box, t, s, args.min_spacing, args.backend, args.interior_nodes)
            rows.append(r)
            print(f"  target {t:6g} seed {s}: {r['status']:19} L/λ={r['L_over_lambda']:7.3f} "
                  f"n_dof={int(r['n_dof']):7d} G/Ga={r['G_over_G_affine']:.4g} "
                  f"G/Gb={r['G_over_G_born']:.4g} fs={r['stretch_fraction']:.3f} "
                  f"build {r['build_s']:.2f}s solve {r['wall_s']:.2f}s", flush=True)
        write_csv(args.out_csv, rows)   # partial results survive an interrupted run
    total = time.perf_counter() - T0
    summ = summarize(rows, args.targets)
    plot(rows, summ, args.out_png,
         f"monodisperse L = {L_FIL} μm, ℓb = {L_B} μm, box {args.box:g} μm, "
         f"{args.seeds} seeds/target, min spacing {args.min_spacing:g} μm")

    head = (f"{'target':>7} {'rigid':>5} {'L/λ':>14} {'L/ℓc':>7} {'G/G_aff(4.2)':>19} "
            f"{'G/G_Born':>19} {'stretch frac':>15} {'Ga/GBorn':>8} {'drop':>6} {'n_dof':>8} {'solve s':>7}")
    print(head)
    print("-" * len(head))
    for s in summ:
        print(f"{s['target']:7g} {s['n_rigid']:>2d}/{s['n']:<2d} "
              f"{s['L_over_lambda'][0]:7.3f}±{s['L_over_lambda'][1]:<6.3f} {s['L_over_lc'][0]:7.2f} "
              f"{s['GGa'][0]:9.3g}±{s['GGa'][1]:<9.2g} {s['GGb'][0]:9.3g}±{s['GGb'][1]:<9.2g} "
              f"{s['fs'][0]:7.3f}±{s['fs'][1]:<7.3f} {s['Ga_over_Gb'][0]:8.3f} "
              f"{s['drop'][0]:6.3f} {s['n_dof'][0]:8.0f} {s['wall'][0]:7.2f}")
    print(f"# total {total:.1f} s; CSV {args.out_csv}; figure {args.out_png}")


if __name__ == "__main__":
    main()
