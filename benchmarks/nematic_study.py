"""Nematic networks (dissertation Chapter 5): G(φ), C_ijkl vs (5.6), G(S) vs the floppy-mode
model (5.9), and the nonlinear ΔG_γ between φ = ±π/4 (Figs. 5.2–5.5, 5.7).

Parts (``--parts``, comma separated; default all):

  angle  G(φ)/G_affine(φ) for 8 angles in [0, π/2) and ΔG_γ at γ = 0.001 (Figs. 5.2, 5.4):
         S = 0.7, ℓ_b = 0.012 μm, L = 2 μm, box 8 μm, targets L/λ = 4, 6, 8, 12, 20, 30.
  dense  C_ijkl (director frame) vs (5.6): S = 0.7, ℓ_b = 0.1 μm, box 8 μm, L/λ = 30, 60, 100
         (a larger ℓ_b reaches large L/λ at a density the machine can solve).
  gs     G(S)/G(0) at fixed density (Fig. 5.3): L/ℓ_c = 25 at S = 0 and ℓ_b chosen so that
         L/λ = 5 there (ℓ_b = L (5/25^{4/3})^3 = 6.4e-4 μm), box 8 μm, φ = 0.
  sweep  G_γ and stretching fraction vs γ at φ = ±π/4 (Fig. 5.5): S = 0.7, ℓ_b = 0.012 μm,
         box 8 μm, L/λ = 8 and 30; buckling-strain estimate γ_c = 2π²(ℓ_b/ℓ)² (Sec. 5.3).
  svar   G_γ and stretching fraction at φ = −π/4 vs S = 0, 0.4, 0.7 at L/λ = 8 (Fig. 5.7).

φ is the angle from the shear direction to the director (Fig. B.1); φ = +π/4 stretches the
director for γ > 0, φ = −π/4 compresses it. S and director are those of each sample
(``order="sample"``) unless ``--order nominal``. L/λ uses ℓ_c of all crossings.

    python benchmarks/nematic_study.py [--parts angle,dense,gs,sweep,svar] [--seeds 3]
        [--box 8] [--order sample] [--json out.json] [--figdir docs/figures]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex import theory  # noqa: E402
from semiflex.protocols import nematic as nm  # noqa: E402
from semiflex.protocols.composite import robust_linear_response  # noqa: E402
from semiflex.energy.model import EnergyModel  # noqa: E402
from semiflex.errors import ConvergenceError, NotRigidError  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
L = 2.0
PHIS = np.linspace(0.0, 0.5 * np.pi, 8, endpoint=False)
SWEEP = np.array([0.0, 0.00025, 0.0005, 0.001, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03])
SWEEP_DENSE = np.array([0.0, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.03])


def log(*a):
    print(*a, flush=True)


def ms(v):
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0


# ----------------------------------------------------------------------------- parts
def part_angle(args) -> dict:
    lb, S = 0.012, 0.7
    out = []
    log(f"\n== angle: G(φ)/G_aff(φ) and ΔG_γ(0.001), S={S}, ℓb={lb}, box {args.box} ==")
    log(f"{'target':>6} {'seed':>4} {'L/λ':>6} {'dof':>7} {'spread':>7}  G/Gaff at φ=0..7π/16"
        f"{'':>28} {'ΔG/Gaff(1e-3)':>13} {'t/s':>6}")
    for tgt in args.angle_targets:
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            net, rep = nm.build_nematic(args.box, L, lb, S, L_over_lambda=tgt, seed=seed)
            model = EnergyModel(net)
            lr, reg = robust_linear_response(model)
            sc = nm.shear_modulus_vs_angle(net, PHIS, rep, response=lr, order=args.order)
            try:
                dg = nm.delta_G_gamma(net, [0.0, 0.0005, 0.001], rep, model=model, order=args.order)
                d1 = float(dg.relative_delta[-1])
                gp, gm = float(dg.G_plus[-1] / dg.G_affine), float(dg.G_minus[-1] / dg.G_affine)
            except ConvergenceError:
                d1 = gp = gm = float("nan")
            pp = nm.nematic_parameters(net, order=args.order)
            da = float(np.diff(nm.affine_tangent_modulus(1.0, pp["rho"], L, pp["S"], [0.001], -np.pi / 4).tolist()
                               + nm.affine_tangent_modulus(1.0, pp["rho"], L, pp["S"], [0.001], np.pi / 4).tolist())[0]
                       / theory.g_affine_nematic(1.0, pp["rho"], L, pp["S"], np.pi / 4))
            row = dict(target=tgt, seed=seed, L_over_lambda=sc.L_over_lambda, n_dof=model.n_free,
                       ratio=sc.ratio.tolist(), spread=sc.spread, dG_rel_1e3=d1, Gp_1e3=gp, Gm_1e3=gm,
                       dG_rel_1e3_affine=da,
                       regularized=reg, S_sample=float(rep.S_measured), wall_s=time.perf_counter() - t0)
            out.append(row)
            log(f"{tgt:6.1f} {seed:4d} {sc.L_over_lambda:6.2f} {model.n_free:7d} {sc.spread:7.3f}  "
                + " ".join(f"{r:.3f}" for r in sc.ratio) + f" {d1:13.4f} {row['wall_s']:6.1f}")
    log("\nsummary (mean ± s.e.m. over seeds): spread of the seed-averaged G(φ)/G_aff(φ) and ΔG_γ/G_aff at γ=1e-3")
    summ = []
    for tgt in args.angle_targets:
        rows = [r for r in out if r["target"] == tgt]
        R = np.array([r["ratio"] for r in rows])
        Rm = R.mean(axis=0)
        spread_avg = float((Rm.max() - Rm.min()) / Rm.mean())
        s_m, s_e = ms([r["spread"] for r in rows])
        d_m, d_e = ms([r["dG_rel_1e3"] for r in rows])
        d_a, _ = ms([r["dG_rel_1e3_affine"] for r in rows])
        lol, _ = ms([r["L_over_lambda"] for r in rows])
        summ.append(dict(target=tgt, L_over_lambda=lol, ratio_mean=Rm.tolist(), spread_of_mean=spread_avg,
                         spread_per_seed=s_m, spread_per_seed_sem=s_e, dG=d_m, dG_sem=d_e, dG_affine=d_a))
        log(f"  L/λ={lol:6.2f}: G/Gaff(φ) mean " + " ".join(f"{r:.3f}" for r in Rm)
            + f" | spread(mean)={spread_avg:.3f} spread/seed={s_m:.3f}±{s_e:.3f} | ΔG/Gaff={d_m:.4f}±{d_e:.4f}"
            f" (affine finite-strain baseline {d_a:.4f})")
    return {"rows": out, "summary": summ}


def part_dense(args) -> dict:
    lb, S = 0.1, 0.7
    out = []
    log(f"\n== dense: C_ijkl/(5.6), S={S}, ℓb={lb}, box {args.box} ==")
    for tgt in args.dense_targets:
        for seed in range(args.dense_seeds):
            t0 = time.perf_counter()
            net, rep = nm.build_nematic(args.box, L, lb, S, L_over_lambda=tgt, seed=seed)
            model = EnergyModel(net)
            lr, _ = robust_linear_response(model)
            res = {}
            for order in ("sample", "nominal"):
                ec = nm.elastic_constants(net, rep, response=lr, order=order)
                sc = nm.shear_modulus_vs_angle(net, PHIS, rep, response=lr, order=order)
                res[order] = dict(ratios=ec.ratios(), born=ec.born_ratios(), max_dev=ec.max_deviation,
                                  spread=sc.spread, measured=ec.measured, affine=ec.affine, S=ec.S)
            row = dict(target=tgt, seed=seed, L_over_lambda=ec.L_over_lambda, n_dof=model.n_free,
                       L_over_lc=L / rep.l_c, **res, wall_s=time.perf_counter() - t0)
            out.append(row)
            r, b = res["sample"]["ratios"], res["sample"]["born"]
            rn = res["nominal"]["ratios"]
            log(f"L/λ={ec.L_over_lambda:6.1f} (L/ℓc={L / rep.l_c:5.1f}) seed {seed} dof {model.n_free}: meas/aff "
                + " ".join(f"{k}={v:.3f}" for k, v in r.items()) + f" | max|dev|={res['sample']['max_dev']:.3f}"
                + " | born/aff " + " ".join(f"{v:.3f}" for v in b.values())
                + f" | nominal-order max|dev|={res['nominal']['max_dev']:.3f} ("
                + " ".join(f"{v:.3f}" for v in rn.values()) + f") | {row['wall_s']:.0f}s")
    log("\nsummary (mean ± s.e.m.):")
    summ = []
    for tgt in args.dense_targets:
        rows = [r for r in out if r["target"] == tgt]
        lol, _ = ms([r["L_over_lambda"] for r in rows])
        comp = {}
        for k in ("C1111", "C2222", "C1212", "C1122"):
            comp[k] = ms([r["sample"]["ratios"][k] for r in rows])
            comp[k + "_nominal"] = ms([r["nominal"]["ratios"][k] for r in rows])
        mean_dev = max(abs(comp[k][0] - 1) for k in ("C1111", "C2222", "C1212", "C1122"))
        summ.append(dict(target=tgt, L_over_lambda=lol, components=comp, max_dev_of_mean=mean_dev,
                         max_dev_per_seed=[r["sample"]["max_dev"] for r in rows],
                         spread=ms([r["sample"]["spread"] for r in rows])))
        log(f"  L/λ={lol:6.1f}: " + " ".join(f"{k}={comp[k][0]:.3f}±{comp[k][1]:.3f}"
                                           for k in ("C1111", "C2222", "C1212", "C1122"))
            + f" | max|mean−1|={mean_dev:.3f} | per-seed max|dev| "
            + " ".join(f"{r['sample']['max_dev']:.3f}" for r in rows)
            + f" | G(φ) spread {summ[-1]['spread'][0]:.3f}")
    return {"rows": out, "summary": summ}


def part_gs(args) -> dict:
    lbS = nm.bending_length_for(L, 25.0, 5.0)
    rho = theory.rho_for_L_over_lc(25.0, L=L)
    Ss = args.gs_S
    log(f"\n== gs: G(S)/G(0) at fixed ρ={rho:.4f}/μm² (L/ℓc=25 at S=0), ℓb={lbS:.3g} μm, box {args.box}, φ=0 ==")
    rows = []
    for S in Ss:
        for seed in range(args.gs_seeds):
            net, rep = nm.build_nematic(args.box, L, lbS, S, number_density=rho, seed=seed)
            try:
                lr, reg = robust_linear_response(EnergyModel(net))
                sc = nm.shear_modulus_vs_angle(net, [0.0], rep, response=lr, order=args.order)
                G, lol = float(sc.G[0]), sc.L_over_lambda
            except NotRigidError:
                G, lol, reg = 0.0, float("nan"), False
            rows.append(dict(S=S, seed=seed, G=G, L_over_lambda=lol, regularized=reg,
                             L_over_lc=L / rep.l_c, S_sample=float(rep.S_measured)))
            log(f"  S={S:.2f} seed {seed}: G(φ=0)={G:.5g}  L/λ={lol:.2f} L/ℓc={L / rep.l_c:.2f} S_sample={rep.S_measured:.3f}"
                + (" (regularised)" if reg else ""))
    G0 = np.mean([r["G"] for r in rows if r["S"] == 0.0])
    fm = nm.floppy_mode_G_ratio(Ss, rho, L, "distribution")
    fm2 = nm.floppy_mode_G_ratio(Ss, rho, L, "two_class")
    ga0 = float(theory.g_affine_monodisperse_rho(1.0, rho, L))
    aff = [float(theory.g_affine_nematic(1.0, rho, L, S, 0.0)) / ga0 if S > 0 else 1.0 for S in Ss]
    summ = []
    log(f"\n  {'S':>5} {'G/G0 sim':>14} {'floppy(dist)':>12} {'floppy(2cls)':>12} {'affine':>8} {'L/λ':>6}")
    for S, f1, f2, a in zip(Ss, fm, fm2, aff):
        g = [r["G"] / G0 for r in rows if r["S"] == S]
        m, e = ms(g)
        lol, _ = ms([r["L_over_lambda"] for r in rows if r["S"] == S])
        summ.append(dict(S=S, sim=m, sim_sem=e, floppy_distribution=float(f1), floppy_two_class=float(f2),
                         affine=a, L_over_lambda=lol))
        log(f"  {S:5.2f} {m:8.4f}±{e:5.4f} {f1:12.4f} {f2:12.4f} {a:8.4f} {lol:6.2f}")
    return {"l_b": lbS, "rho": rho, "rows": rows, "summary": summ}


def _sweep_one(args, tgt, S, phis, gammas, seed=0, lb=0.012) -> dict:
    net, rep = nm.build_nematic(args.box, L, lb, S, L_over_lambda=tgt, seed=seed)
    model = EnergyModel(net)
    p = nm.nematic_parameters(net, order=args.order)
    res = {"target": tgt, "S": S, "seed": seed, "n_dof": model.n_free, "rho": p["rho"], "S_used": p["S"],
           "buckling": nm.buckling_strains(net, order=args.order)}
    for phi in phis:
        t0 = time.perf_counter()
        try:
            ts = nm.tangent_sweep(net, gammas, phi, rep, model=model, order=args.order)
        except ConvergenceError as exc:
            log(f"  L/λ={tgt} S={S} φ={phi:+.3f}: {exc}")
            continue
        res["L_over_lambda"] = ts.L_over_lambda
        res[f"{phi:+.4f}"] = dict(gammas=ts.gammas.tolist(), G=(ts.G / ts.G_affine).tolist(),
                                  G_fd=(ts.G_fd / ts.G_affine).tolist(),
                                  stretch=ts.stretch_fraction.tolist(), iterations=list(ts.iterations),
                                  wall_s=time.perf_counter() - t0)
        log(f"  L/λ={ts.L_over_lambda:.2f} S={S} φ={phi:+.3f} dof {model.n_free} ({time.perf_counter() - t0:.0f}s, "
            f"Newton its {list(ts.iterations)})")
        log("    γ        " + " ".join(f"{g:8.5f}" for g in ts.gammas))
        log("    G_γ/Gaff " + " ".join(f"{g:8.4f}" for g in ts.G / ts.G_affine))
        log("    (fd)     " + " ".join(f"{g:8.4f}" for g in ts.G_fd / ts.G_affine))
        log("    f_stretch" + " ".join(f"{g:8.4f}" for g in ts.stretch_fraction))
    return res


def part_sweep(args) -> dict:
    log(f"\n== sweep: G_γ(±π/4) vs γ, S=0.7, ℓb=0.012, box {args.box} ==")
    out = []
    for tgt, g in ((8.0, SWEEP), (30.0, SWEEP_DENSE)):
        r = _sweep_one(args, tgt, 0.7, (np.pi / 4, -np.pi / 4), g)
        p, m = r.get(f"{np.pi / 4:+.4f}"), r.get(f"{-np.pi / 4:+.4f}")
        if p and m:
            d = np.array(p["G"]) - np.array(m["G"])
            r["dG_rel"] = d.tolist()
            log("    ΔG/Gaff  " + " ".join(f"{x:8.4f}" for x in d))
            rho, S = r["rho"], r["S_used"]
            ga = float(theory.g_affine_nematic(1.0, rho, L, S, np.pi / 4))
            da = (nm.affine_tangent_modulus(1.0, rho, L, S, g, np.pi / 4)
                  - nm.affine_tangent_modulus(1.0, rho, L, S, g, -np.pi / 4)) / ga
            r["dG_rel_affine"] = da.tolist()
            log("    affine   " + " ".join(f"{x:8.4f}" for x in da) + "   (finite-strain affine baseline)")
            above = np.flatnonzero(np.abs(d) > 0.05)
            r["onset_gamma_5pct"] = float(np.array(p["gammas"])[above[0]]) if above.size else float("nan")
        b = r["buckling"]
        log(f"    buckling: γc(ℓc,∥={b['l_c_director']:.3f} μm)={b['gamma_c_l_c_director']:.3g}, "
            f"γc(ℓ95={b['l_95']:.3f})={b['gamma_c_l_95']:.3g}, γc(ℓmax={b['l_max']:.3f})={b['gamma_c_l_max']:.3g}; "
            f"|ΔG|/Gaff > 5% first at γ = {r.get('onset_gamma_5pct', float('nan'))}")
        out.append(r)
    return {"rows": out}


def part_svar(args, prev=None) -> dict:
    log(f"\n== svar: φ=−π/4, L/λ=8, S = 0, 0.4, 0.7, ℓb=0.012, box {args.box} ==")
    out = []
    for S in (0.0, 0.4, 0.7):
        if S == 0.7 and prev is not None:
            r0 = [r for r in prev["rows"] if r["target"] == 8.0]
            if r0 and f"{-np.pi / 4:+.4f}" in r0[0]:
                out.append(r0[0])
                log("  S=0.7 reused from part 'sweep'")
                continue
        out.append(_sweep_one(args, 8.0, S, (-np.pi / 4,), SWEEP))
    return {"rows": out}


# ----------------------------------------------------------------------------- figures
def figures(res: dict, figdir: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(figdir, exist_ok=True)
    paths = []
    if "angle" in res:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        summ = res["angle"]["summary"]
        lol = [s["L_over_lambda"] for s in summ]
        R = np.array([s["ratio_mean"] for s in summ])
        for j, name in ((0, "0"), (2, "π/8"), (4, "π/4")):
            ax[0].plot(lol, R[:, j], "o-", label=f"φ = {name}")
        ax[0].set_xscale("log")
        ax[0].set_yscale("log")
        ax[0].set_xlabel("L/λ")
        ax[0].set_ylabel("G(φ)/G_affine(φ)")
        ax[0].set_title("S = 0.7 (mean of seeds)")
        ax[0].legend()
        d = [s["dG"] for s in summ]
        de = [s["dG_sem"] for s in summ]
        ax[1].errorbar(lol, d, yerr=de, fmt="o-", label="simulation")
        ax[1].plot(lol, [s["dG_affine"] for s in summ], "g--", label="affine, finite strain")
        ax[1].legend()
        ax[1].axhline(0, color="k", lw=0.5)
        ax[1].set_xscale("log")
        ax[1].set_xlabel("L/λ")
        ax[1].set_ylabel("ΔG_γ / G_affine at γ = 0.001")
        ax[1].set_title("ΔG_γ (Fig. 5.4)")
        fig.tight_layout()
        p = os.path.join(figdir, "nematic_angle_dG.png")
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    if "dense" in res:
        fig, ax = plt.subplots(figsize=(5.5, 4))
        summ = res["dense"]["summary"]
        lol = [s["L_over_lambda"] for s in summ]
        for k in ("C1111", "C2222", "C1212", "C1122"):
            ax.errorbar(lol, [s["components"][k][0] for s in summ], yerr=[s["components"][k][1] for s in summ],
                        fmt="o-", label=k)
        ax.axhspan(0.9, 1.1, color="0.9")
        ax.axhline(1, color="k", lw=0.5)
        ax.set_xscale("log")
        ax.set_xlabel("L/λ")
        ax.set_ylabel("C_ijkl / C_ijkl^affine (5.6)")
        ax.set_title("S = 0.7, ℓb = 0.1 μm, director frame")
        ax.legend()
        fig.tight_layout()
        p = os.path.join(figdir, "nematic_Cijkl.png")
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    if "gs" in res:
        fig, ax = plt.subplots(figsize=(5.5, 4))
        summ = res["gs"]["summary"]
        S = np.array([s["S"] for s in summ])
        ax.errorbar(S, [s["sim"] for s in summ], yerr=[s["sim_sem"] for s in summ], fmt="o", color="r",
                    label="simulation")
        Sf = np.linspace(0, 0.85, 60)
        rho = res["gs"]["rho"]
        ax.plot(Sf, nm.floppy_mode_G_ratio(Sf, rho, L, "distribution"), "k-", label="floppy modes, n_c from (5.1)")
        ax.plot(Sf, nm.floppy_mode_G_ratio(Sf, rho, L, "two_class"), "k:", label="floppy modes, two-class n_c")
        ga0 = float(theory.g_affine_monodisperse_rho(1.0, rho, L))
        ax.plot(Sf, [theory.g_affine_nematic(1.0, rho, L, s, 0.0) / ga0 if s > 0 else 1.0 for s in Sf], "g--",
                label="affine (5.7)")
        ax.set_yscale("log")
        ax.set_xlabel("S")
        ax.set_ylabel("G(S)/G(0)")
        ax.set_title("Fig. 5.3: L/ℓc = 25, L/λ = 5 at S = 0; φ = 0")
        ax.legend(fontsize=8)
        fig.tight_layout()
        p = os.path.join(figdir, "nematic_G_of_S.png")
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    for key, fname, title in (("sweep", "nematic_sweeps.png", "S = 0.7 (Fig. 5.5)"),
                              ("svar", "nematic_sweeps_S.png", "L/λ = 8, φ = −π/4 (Fig. 5.7)")):
        if key not in res:
            continue
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for r in res[key]["rows"]:
            for ph, ls in ((f"{np.pi / 4:+.4f}", "-"), (f"{-np.pi / 4:+.4f}", ":")):
                if ph not in r:
                    continue
                d = r[ph]
                lab = (f"L/λ={r.get('L_over_lambda', r['target']):.1f}, S={r['S']}, "
                       f"φ={'+' if ph[0] == '+' else '−'}π/4")
                g = np.array(d["gammas"])
                ax[0].plot(g[1:], np.array(d["G"])[1:], ls, marker=".", label=lab)
                ax[1].plot(g[1:], np.array(d["stretch"])[1:], ls, marker=".", label=lab)
        for a in ax:
            a.set_xscale("log")
            a.set_xlabel("γ")
        ax[0].set_ylabel("G_γ / G_affine")
        ax[1].set_ylabel("fraction of energy in stretching")
        ax[0].set_title(title)
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        p = os.path.join(figdir, fname)
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default="angle,dense,gs,sweep,svar")
    ap.add_argument("--box", type=float, default=8.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--dense-seeds", type=int, default=2)
    ap.add_argument("--gs-seeds", type=int, default=4)
    ap.add_argument("--angle-targets", type=float, nargs="+", default=[4, 6, 8, 12, 20, 30])
    ap.add_argument("--dense-targets", type=float, nargs="+", default=[30, 60, 100])
    ap.add_argument("--gs-S", type=float, nargs="+", default=[0.0, 0.2, 0.4, 0.5, 0.6, 0.7, 0.8])
    ap.add_argument("--order", choices=("sample", "nominal"), default="sample")
    ap.add_argument("--json", default=None, help="write all numbers to this JSON file")
    ap.add_argument("--figdir", default=os.path.join(ROOT, "docs", "figures"))
    ap.add_argument("--load", nargs="+", default=None,
                    help="skip computing; merge these --json outputs and redraw the figures")
    args = ap.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    res = {}
    if args.load:
        for path in args.load:
            with open(path) as fh:
                res.update(json.load(fh))
        parts = []
    t0 = time.perf_counter()
    for p in parts:
        if p == "angle":
            res["angle"] = part_angle(args)
        elif p == "dense":
            res["dense"] = part_dense(args)
        elif p == "gs":
            res["gs"] = part_gs(args)
        elif p == "sweep":
            res["sweep"] = part_sweep(args)
        elif p == "svar":
            res["svar"] = part_svar(args, res.get("sweep"))
        else:
            raise SystemExit(f"unknown part {p!r}")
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
