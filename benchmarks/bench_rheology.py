"""Cost and accuracy of oscillatory rheology, and the labile-crosslink spectra.

    python benchmarks/bench_rheology.py sweep  [--config examples/rheology.toml] [--n 6]
    python benchmarks/bench_rheology.py labile [--koff 0.3 3] [--out docs/figures]
    python benchmarks/bench_rheology.py creep  [--koff 0.3 3] [--t-end 10]

``sweep`` — on the default network (examples/rheology.toml, pinned crosslinks, in water):
DOFs; static linear response; the exact frequency-domain G*(ω) per frequency; the
time-domain cost of one frequency point and of the full sweep (transients, steps); their
largest relative difference; and, as the dissertation's baseline, one L-BFGS-B
equilibration of the same network at γ = 1e-4 (capped), with the ratios.

``labile`` — spring-crosslinked network with Bell's-law unbinding k_off and rebinding
k_on = 4 k_off (80 % bonded, as Sec. 6.2.3) in physical time: G′, G″ vs ω for each k_off
and for permanent crosslinks; prints the frequency of the G″ maximum and of the G′ = G″
crossover over k_off, and writes docs/figures/rheology_labile.png and
docs/data/rheology_labile.json.

``creep`` — a step stress on the same network, permanent and labile: the creep compliance
J(t) = γ/σ0 jumps to 1/G_affine at t = 0⁺ (the nodes cannot move instantly), rises smoothly
through the drag relaxations towards 1/G, and with labile crosslinks keeps creeping;
docs/figures/rheology_creep.png.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def sweep(a):
    from semiflex.generate import build_network
    from semiflex.dynamics import PermanentField, drag_matrix, frequency_response, oscillate, relaxation_modes
    from semiflex.energy.model import EnergyModel
    from semiflex.protocols.rheology import _drag, load_rheology_config
    from semiflex.box import simple_shear
    from semiflex.solve.minimize import minimize_lbfgsb
    from semiflex.solve.response import linear_response

    spec, cfg = load_rheology_config(a.config)
    net, _ = build_network(spec)
    m = EnergyModel(net)
    t0 = time.perf_counter()
    lr = linear_response(m)
    t_lin = time.perf_counter() - t0
    D = drag_matrix(m, _drag(net, cfg.drag))
    lam, _ = relaxation_modes(m, D, k=1)
    omegas = np.geomspace(cfg.omegas[0], cfg.omegas[-1], a.n)
    t0 = time.perf_counter()
    exact = frequency_response(m, D, omegas)
    t_fd = (time.perf_counter() - t0) / omegas.size
    field = PermanentField(m)
    pts = []
    t0 = time.perf_counter()
    for w in omegas:
        pts.append(oscillate(field, D, w, cfg.amplitude, steps_per_cycle=cfg.steps_per_cycle,
                             measure_cycles=cfg.measure_cycles))
    t_sweep = time.perf_counter() - t0
    cap = a.lbfgs_cap
    deadline = time.perf_counter() + cap

    def cb(p):  # semiflex.progress: stop L-BFGS-B at the deadline (an unconverged result)
        if time.perf_counter() > deadline:
            raise StopIteration

    t0 = time.perf_counter()
    rl = minimize_lbfgsb(m, simple_shear(1e-4), tol=1e-6, progress=cb)
    t_lb = time.perf_counter() - t0
    print(f"# rheology benchmark: {a.config}, {net.n_filaments} filaments, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"DOFs                                   {m.n_free}")
    print(f"static linear response                 {t_lin:8.3f} s   G = {lr.G:.6g} pN/μm, G_born = {lr.G_born:.6g}")
    print(f"slowest relaxation time ζ-weighted     {1 / lam[0]:.4g} s")
    print(f"frequency domain (R1), per ω           {t_fd:8.3f} s")
    print(f"{'ω rad/s':>10} {'G′ time':>10} {'G′ exact':>10} {'G″ time':>10} {'G″ exact':>10} {'rel diff':>9} "
          f"{'transient':>9} {'steps':>6} {'wall s':>7}")
    for p, ex in zip(pts, exact):
        steps = (p.transient_cycles + p.measure_cycles) * p.steps_per_cycle
        print(f"{p.omega:10.4g} {p.G_storage:10.5g} {ex.real:10.5g} {p.G_loss:10.5g} {ex.imag:10.5g} "
              f"{abs(p.G_star - ex) / abs(ex):9.1e} {p.transient_cycles:9d} {steps:6d} {p.wall_s:7.2f}")
    per = np.array([p.wall_s for p in pts])
    rel = max(abs(p.G_star - ex) / abs(ex) for p, ex in zip(pts, exact))
    print(f"time domain: one frequency point       median {np.median(per):.2f} s (min {per.min():.2f}, max {per.max():.2f})")
    print(f"time domain: full sweep of {a.n} points    {t_sweep:8.2f} s   (largest |ΔG*|/|G*| vs exact: {rel:.1e})")
    print(f"G′(ω_min)/G_static − 1                 {pts[0].G_storage / lr.G - 1:+.1e}")
    tag = "" if rl.converged else f" (NOT converged within {cap:.0f} s: ratios are lower bounds)"
    print(f"L-BFGS-B, one static state γ = 1e-4    {t_lb:8.2f} s   converged={rl.converged} residual={rl.residual:.1e}{tag}")
    ge = "=" if rl.converged else "≥"
    print(f"ratio L-BFGS-B static / one time-domain point  {ge} {t_lb / np.median(per):.2f}×")
    print(f"ratio L-BFGS-B static / frequency-domain point {ge} {t_lb / t_fd:.0f}×")


def spring_network(box: float):
    """The labile benchmarks' network: F-actin at L/λ ≈ 8, springs k = 100 pN/μm, in water.
    Returns (network, EnergyModel, drag matrix)."""
    from semiflex import Box, Monodisperse, Species
    from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
    from semiflex.dynamics import Drag, drag_matrix
    from semiflex.energy.model import EnergyModel

    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(box), (sp,), (Density(L_over_lambda=8.0),),
                                       crosslinks=CrosslinkSpec(mode="spring", k=100.0), max_segment=0.1, seed=3))
    m = EnergyModel(net)
    return net, m, drag_matrix(m, Drag.slender_body())


def labile(a):
    from semiflex.dynamics import LabileField, frequency_response, oscillate
    from semiflex.viz.dynamics import plot_labile_spectra
    from semiflex.kinetics.bell import Kinetics
    from semiflex.viz.figures import save_figure
    from semiflex.atomic import atomic_write_text

    net, m, D = spring_network(a.box)
    print(f"# labile rheology: {net.n_filaments} filaments, {net.n_crosslinks} spring crosslinks (k = 100 pN/μm), "
          f"{m.n_free} DOFs, k_on = 4 k_off, amplitude γ0 = {a.amplitude:g}")
    curves, data = [], {"n_dof": m.n_free, "n_crosslinks": net.n_crosslinks, "amplitude": a.amplitude, "curves": []}
    ratios = np.array(a.ratios)
    for k in a.koff:
        kin = Kinetics(p_off=k, p_on=4 * k)
        w = ratios * k
        g1, g2, err, walls = [], [], [], []
        for wi in w:
            T = 2 * np.pi / wi
            n = int(max(32, np.ceil(T * (kin.p_on + kin.p_off) / a.p_max)))
            o = oscillate(LabileField.unloaded(m, kin, np.random.default_rng(a.seed)), D, wi, a.amplitude,
                          steps_per_cycle=n,
                          min_transient=a.transient, measure_cycles=a.cycles)
            g1.append(o.G_storage), g2.append(o.G_loss), err.append(o.G_stderr), walls.append(o.wall_s)
            print(f"k_off = {k:6.3g}/s  ω = {wi:9.4g} rad/s  G′ = {o.G_storage:9.4g}  G″ = {o.G_loss:9.4g} "
                  f"± {o.G_stderr:.2g}  bonded {o.bonded_fraction:.3f}  steps/cycle {n:5d}  {o.wall_s:6.1f} s",
                  flush=True)
        curves.append((k, w, np.array(g1), np.array(g2)))
        data["curves"].append({"k_off": k, "k_on": 4 * k, "omega": w.tolist(), "G_storage": g1, "G_loss": g2,
                               "G_stderr": err, "wall_s": walls})
    wp = np.geomspace(ratios[0] * min(a.koff), ratios[-1] * max(a.koff), 25)
    Gp = frequency_response(m, D, wp)
    curves.insert(0, (None, wp, Gp.real, Gp.imag))
    data["permanent"] = {"omega": wp.tolist(), "G_storage": Gp.real.tolist(), "G_loss": Gp.imag.tolist()}
    print()
    print(f"{'k_off /s':>9} {'ω(G″ max)/k_off':>16} {'ω(G′=G″)/k_off':>16}")
    for c in data["curves"]:
        w, g1, g2 = np.array(c["omega"]), np.array(c["G_storage"]), np.array(c["G_loss"])
        i = int(np.argmax(g2))
        # log-parabola through the maximum and its neighbours
        if 0 < i < len(w) - 1:
            lx, ly = np.log(w[i - 1:i + 2]), np.log(g2[i - 1:i + 2])
            cf = np.polyfit(lx, ly, 2)
            wpk = float(np.exp(-cf[1] / (2 * cf[0])))
        else:
            wpk = float(w[i])
        d = np.log(g1) - np.log(g2)
        j = np.nonzero(np.diff(np.sign(d)) != 0)[0]
        wx = float(np.exp(np.interp(0.0, [d[j[0]], d[j[0] + 1]], np.log(w[j[0]:j[0] + 2])))) if j.size else None
        c["omega_peak"], c["omega_crossover"] = wpk, wx
        wxs = f"{wx / c['k_off']:16.3g}" if wx else f"{'none':>16}"
        print(f"{c['k_off']:9.3g} {wpk / c['k_off']:16.3g} {wxs}")
    out = Path(a.out)
    fig = plot_labile_spectra(curves, title=f"labile crosslinks (k_on = 4 k_off), {m.n_free} DOFs, γ0 = {a.amplitude:g}")
    save_figure(fig, out / "rheology_labile.png")
    Path(a.data).mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(a.data) / "rheology_labile.json", json.dumps(data, indent=1))
    print(f"wrote {out / 'rheology_labile.png'} and {Path(a.data) / 'rheology_labile.json'}")


def creep(a):
    """Step stress on permanent and labile networks: J(t) with the viscous transition."""
    from semiflex.dynamics import LabileField, PermanentField, step_stress
    from semiflex.viz.dynamics import plot_step_creep
    from semiflex.kinetics.bell import Kinetics
    from semiflex.viz.figures import save_figure
    from semiflex.solve.response import linear_response

    net, m, D = spring_network(a.box)
    lr = linear_response(m)
    sigma0 = 1e-3 * lr.G
    curves = [("permanent", *_creep_curve(step_stress(PermanentField(m), D, sigma0, 1e-6, a.t_end)))]
    print(f"# step stress σ0 = {sigma0:.3g} pN/μm on {m.n_free} DOFs; G_affine = {lr.G_born:.4g}, G = {lr.G:.4g} pN/μm")
    print(f"permanent: J(0⁺)·G_affine = {curves[0][2][0] * lr.G_born:.4f}, J(t_end)·G = {curves[0][2][-1] * lr.G:.4f}")
    for k in a.koff:
        kin = Kinetics(p_off=k, p_on=4 * k)
        t0 = time.perf_counter()
        r = step_stress(LabileField.unloaded(m, kin, np.random.default_rng(a.seed)), D, sigma0, 1e-6, a.t_end,
                        h_max=a.p_max / (5 * k))
        t, J = _creep_curve(r)
        late = t > 0.5 * a.t_end
        rate = np.polyfit(t[late], J[late], 1)[0]
        print(f"k_off = {k:g}/s: J(0⁺)·G_affine = {J[0] * lr.G_born:.4f}, J(t_end)·G = {J[-1] * lr.G:.3f}, "
              f"late creep rate dJ/dt·G = {rate * lr.G:.3g}/s, {len(t) - 1} steps, {time.perf_counter() - t0:.1f} s")
        curves.append((f"labile, k_off = {k:g}/s", t, J))
    fig = plot_step_creep(curves, G_born=lr.G_born, G_static=lr.G,
                          title=f"step stress σ0 = {sigma0:.2g} pN/μm, {m.n_free} DOFs, in water")
    save_figure(fig, Path(a.out) / "rheology_creep.png")
    print(f"wrote {Path(a.out) / 'rheology_creep.png'}")


def _creep_curve(r):
    return r.t, r.compliance


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    s = sub.add_parser("sweep")
    s.add_argument("--config", default=str(ROOT / "examples" / "rheology.toml"))
    s.add_argument("--n", type=int, default=6)
    s.add_argument("--lbfgs-cap", type=float, default=120.0)
    lb = sub.add_parser("labile")
    lb.add_argument("--koff", type=float, nargs="+", default=[0.3, 3.0])
    lb.add_argument("--ratios", type=float, nargs="+", default=[0.3, 1.0, 3.0, 10.0, 30.0, 100.0],
                    help="ω/k_off of the time-domain points")
    lb.add_argument("--box", type=float, default=4.0)
    lb.add_argument("--amplitude", type=float, default=1e-3)
    lb.add_argument("--p-max", type=float, default=0.1, help="largest per-step transition probability")
    lb.add_argument("--cycles", type=int, default=3)
    lb.add_argument("--transient", type=int, default=1)
    lb.add_argument("--seed", type=int, default=1)
    lb.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    lb.add_argument("--data", default=str(ROOT / "docs" / "data"))
    c = sub.add_parser("creep")
    c.add_argument("--koff", type=float, nargs="+", default=[0.3, 3.0])
    c.add_argument("--box", type=float, default=4.0)
    c.add_argument("--t-end", dest="t_end", type=float, default=10.0)
    c.add_argument("--p-max", type=float, default=0.1)
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    a = ap.parse_args()
    {"sweep": sweep, "labile": labile, "creep": creep}[a.what](a)


if __name__ == "__main__":
    sys.exit(main())
