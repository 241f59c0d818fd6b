"""Strain stiffening of an F-actin network with the exact entropic stretching law (2.16),
against the Hookean law with the same linear response.

Network: monodisperse isotropic Mikado, L = 2 μm, L_p = 17 μm (κ = L_p k_BT), pinned
crosslinks, one entropic segment per crosslink span (``interior_nodes = 0``; the span is
the thermally fluctuating unit of (2.16)), spans shorter than ``--min-spacing`` dropped.
μ is not a parameter: each span's stretching response comes from (2.16) with
L_arc = L0 + L0²/(6L_p) (stress-free as built). The Hookean comparison gives every
segment μ = k0·L0, k0 = dτ/dL at L0 = 90κ²/(k_BT L0⁴)(1 + L0/(3L_p)), so both models have
the same linear modulus G_0.

Both are sheared quasi-statically to γ = 0.3 with damped Newton. G_γ = dσ/dγ is reported
two ways: ``StrainSweep.tangent_modulus`` (central differences of the stress between the
recorded strains) and the exact tangent modulus of linear response about each converged
state (``linear_response(model, F, x)``).

Solver notes. The entropic energy is +inf beyond full extension, and ``minimize_newton``
raises on a non-finite trial energy (``EnergyModel.value_and_gradient``), so this script
wraps the model to return E = +inf there (the Armijo test then rejects the step). For the
same reason ``strain_sweep`` cannot be used for the entropic law: its start for each step,
the previous x at the new F, overstretches spans whose thermal slack L0²/(6L_p) is only
~0.1–1 % of their length. The entropic sweep instead advances with adaptive sub-steps
from the first-order predictor x + Δγ·dx/dγ (from linear response), halving Δγ while the
predicted start is out of range. Convergence: residual ≤ tol relative to the larger of
μ̄·γ (the solver's default force scale) and 1e-2 × the largest segment tension.

    python benchmarks/entropic_stiffening.py [--box 5] [--L-over-lc 10] [--min-spacing 0.05]
        [--seed 1] [--gamma-max 0.3] [--steps 15] [--out-png docs/figures/entropic_stiffening.png]
        [--out-md docs/results_entropic.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex import Box, Monodisperse, Species  # noqa: E402
from semiflex.box import simple_shear  # noqa: E402
from semiflex.build import CrosslinkSpec, Density, NetworkSpec, build_network  # noqa: E402
from semiflex.energy.entropic import EntropicStretch, entropic_terms, matched_hookean_terms  # noqa: E402
from semiflex.energy.model import EnergyModel  # noqa: E402
from semiflex.errors import NumericalError  # noqa: E402
from semiflex.protocols.shear import StrainSweep, strain_sweep  # noqa: E402
from semiflex.solve.minimize import minimize_newton  # noqa: E402
from semiflex.solve.response import linear_response  # noqa: E402
from semiflex.store import atomic_write_text  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
KBT = 4.1e-3
LP = 17.0      # μm, F-actin
L_FIL = 2.0    # μm


class InfTolerantModel(EnergyModel):
    """EnergyModel whose value_and_gradient returns E = +inf (gradient NaN) instead of raising
    when a trial state is outside the entropic law's range, so Newton's backtracking line
    search rejects the step. (Stopgap until minimize_newton treats non-finite trial energies
    as failed Armijo tests itself.)"""

    def value_and_gradient(self, x, F):
        try:
            return super().value_and_gradient(x, F)
        except NumericalError:
            return np.inf, np.full(self.n_free, np.nan)


def build(box, L_over_lc, min_spacing, seed):
    sp = Species.from_persistence_length("actin", 1.0, LP, Monodisperse(L_FIL), kBT=KBT)
    spec = NetworkSpec(Box.square(box), (sp,), (Density(L_over_lc=L_over_lc),),
                       crosslinks=CrosslinkSpec(min_spacing=min_spacing), interior_nodes=0, seed=seed)
    net, rep = build_network(spec)
    st = entropic_terms(net, KBT)[0]
    mu_bar = float(np.median(st.linear_modulus))
    # the species μ is not used by either energy here; it only sets the solvers' force scale
    net = dataclasses.replace(net, species=(dataclasses.replace(sp, mu=mu_bar),))
    return net, rep, mu_bar


def _tol(model, x, F, tol, fs):
    """tol relative to max(μ̄γ, 1e-2·max tension) expressed in the solver's force scale fs."""
    st = model.terms[0]
    d = model.bond_vectors(st, model.displacements(x), F)
    v = d[:, 0, :]
    ell = np.hypot(v[:, 0], v[:, 1])
    if isinstance(st, EntropicStretch):
        tau = np.abs(st.tension(ell)[0])
    else:
        tau = np.abs(st.mu / st.rest_length * (ell - st.rest_length))
    return tol * max(1.0, 1e-2 * float(np.nanmax(tau)) / fs)


def continuation_sweep(model, gammas, tol=1e-6, log=print, verbose=False, max_wall=None):
    """Quasi-static shear through ``gammas`` with adaptive sub-steps; start of each sub-step
    from the quadratic predictor x + h v + h² a (v = dx/dγ from linear response, a from the
    previous sub-step), else the linear one, halving h while the start is out of range.
    Returns a StrainSweep over the strains reached, the exact tangent moduli there, and
    counters."""
    x = model.zeros()
    g = 0.0
    lr = linear_response(model)
    v = model.flatten(lr.nonaffine_per_strain)
    prev = None   # (x, γ) of the previous sub-step
    dg = float(gammas[0])
    steps, E, S, states, Gx, done = [], [], [], [], [], []
    n_sub = n_rej = n_it = 0
    t0 = time.perf_counter()
    for gt in gammas:
        r = None
        while g < gt - 1e-14:
            if max_wall is not None and time.perf_counter() - t0 > max_wall:
                log(f"    stopped at γ = {g:.4f}: wall-time cap {max_wall:g} s")
                break
            if dg < 1e-7:
                log(f"    stopped at γ = {g:.4f}: step size below 1e-7")
                break
            step = min(dg, gt - g)
            F = simple_shear(g + step)
            cands = [x + step * v]
            if prev is not None:
                h1 = g - prev[1]
                acc = (prev[0] - x + h1 * v) / h1 ** 2
                cands.insert(0, cands[0] + step * step * acc)
            xp = next((c for c in cands if np.isfinite(model.energy(c, F))), None)
            if xp is None:
                if verbose:
                    log(f"      γ = {g + step:.6f} (Δγ = {step:.2e}): predictor out of range")
                dg = 0.5 * step
                n_rej += 1
                continue
            r = minimize_newton(model, F, xp, tol=tol)
            n_it += r.iterations
            if verbose:
                log(f"      γ = {g + step:.6f} (Δγ = {step:.2e}): {r.message}, {r.iterations} it, "
                    f"residual {r.residual:.2e}")
            if not r.converged:
                dg = 0.5 * step
                n_rej += 1
                continue
            prev = (x, g)
            x, g = r.x, g + step
            n_sub += 1
            lr = linear_response(model, F, x)
            v = model.flatten(lr.nonaffine_per_strain)
            dg = 1.5 * step
        if g < gt - 1e-14:
            break
        F = simple_shear(g)
        done.append(gt)
        steps.append(r)
        states.append(x)
        E.append(model.energy(x, F))
        S.append(float(model.gradient_F(x, F)[0, 1]) / model.area)
        Gx.append(lr.G)
        log(f"    γ = {g:.3f}  G_γ = {lr.G:.5g} pN/μm  residual {r.residual:.2e} ({n_sub} sub-steps, "
            f"{n_rej} rejected, {n_it} Newton iterations, {time.perf_counter() - t0:.1f} s)")
    sw = StrainSweep(np.asarray(done, float), np.array(E), np.array(S), model.area, 0.0,
                     tuple(steps), tuple(states))
    return sw, np.array(Gx), dict(substeps=n_sub, rejected=n_rej, newton_iterations=n_it,
                                  wall_s=time.perf_counter() - t0, gamma_reached=g)


def plot(gam, Ge, Gh, tme, tmh, G0, path):
    from semiflex.plot import plt, save_figure
    fig, ax = plt.subplots(figsize=(6, 4.5))
    g = np.concatenate([[0.0], gam])
    ax.semilogy(g, np.concatenate([[1.0], Ge / G0]), "o-", color="tab:red", label="entropic (2.16), exact tangent")
    ax.semilogy(gam, tme / G0, "x", color="tab:red", ms=7, label="entropic, dσ/dγ (finite diff.)")
    ax.semilogy(g, np.concatenate([[1.0], Gh / G0]), "s-", color="tab:blue", label="Hookean μ = k0·L0, exact tangent")
    ax.semilogy(gam, tmh / G0, "+", color="tab:blue", ms=8, label="Hookean, dσ/dγ (finite diff.)")
    ax.set_xlabel("shear strain γ")
    ax.set_ylabel("G_γ / G_0")
    ax.set_title(f"F-actin network, L = {L_FIL:g} μm, L_p = {LP:g} μm")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    save_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--box", type=float, default=5.0)
    ap.add_argument("--L-over-lc", type=float, default=10.0)
    ap.add_argument("--min-spacing", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gamma-max", type=float, default=0.3)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--out-png", default=os.path.join(ROOT, "docs", "figures", "entropic_stiffening.png"))
    ap.add_argument("--out-md", default=os.path.join(ROOT, "docs", "results_entropic.md"))
    a = ap.parse_args()
    t_all = time.perf_counter()
    net, rep, mu_bar = build(a.box, a.L_over_lc, a.min_spacing, a.seed)
    me = InfTolerantModel(net, terms=entropic_terms(net, KBT))
    mh = InfTolerantModel(net, terms=matched_hookean_terms(net, KBT))
    st = me.terms[0]
    L0 = st.rest_length
    G0e, G0h = linear_response(me).G, linear_response(mh).G
    print(f"network: {net.n_filaments} filaments, {net.n_nodes} nodes, {st.n_elements} spans; "
          f"L0 median {np.median(L0):.4f} μm (range {L0.min():.4f}–{L0.max():.4f}); "
          f"μ = k0·L0 median {mu_bar:.4g} pN; G_0 = {G0e:.6g} (entropic) / {G0h:.6g} (Hookean) pN/μm")
    gam = np.linspace(0.0, a.gamma_max, a.steps + 1)[1:]
    print("entropic:")
    swe, Ge, infe = continuation_sweep(me, gam, a.tol)
    print("hookean (strain_sweep, Newton):")
    t0 = time.perf_counter()
    swh = strain_sweep(mh, gam, method="newton", tol=a.tol)
    Gh = np.array([linear_response(mh, simple_shear(g), x).G for g, x in zip(gam, swh.states)])
    t_h = time.perf_counter() - t0
    for g, G in zip(gam, Gh):
        print(f"    γ = {g:.3f}  G_γ = {G:.5g} pN/μm")
    tme, tmh = swe.tangent_modulus(), swh.tangent_modulus()
    os.makedirs(os.path.dirname(os.path.abspath(a.out_png)), exist_ok=True)
    plot(gam, Ge, Gh, tme, tmh, G0e, a.out_png)

    # span tension statistics at the largest strain
    F = simple_shear(gam[-1])
    d = me.bond_vectors(st, me.displacements(swe.states[-1]), F)
    ell = np.hypot(d[:, 0, 0], d[:, 0, 1])
    ext = (ell - L0) / (st.L_arc - L0)
    E_part = me.partition(swe.states[-1], F)
    Eh_part = mh.partition(swh.states[-1], F)
    stretch_frac_e = E_part["stretch"]["actin"] / (E_part["stretch"]["actin"] + E_part["bend"]["actin"])
    stretch_frac_h = Eh_part["stretch"]["actin"] / (Eh_part["stretch"]["actin"] + Eh_part["bend"]["actin"])
    rel = os.path.relpath(a.out_png, os.path.dirname(os.path.abspath(a.out_md)))
    cmd = (f"python benchmarks/entropic_stiffening.py --box {a.box:g} --L-over-lc {a.L_over_lc:g} "
           f"--min-spacing {a.min_spacing:g} --seed {a.seed} --gamma-max {a.gamma_max:g} --steps {a.steps}")
    rows = "\n".join(
        f"| {g:.2f} | {ge / G0e:.4g} | {te / G0e:.4g} | {gh / G0e:.4g} | {th / G0e:.4g} | {s1:.4g} | {s2:.4g} |"
        for g, ge, te, gh, th, s1, s2 in zip(gam, Ge, tme, Gh, tmh, swe.stress, swh.stress))
    md = f"""# Entropic (MacKintosh) stretching: strain stiffening

Generated by `benchmarks/entropic_stiffening.py` ({time.strftime('%Y-%m-%d')}, Python
{platform.python_version()}, {platform.machine()}, CPU only; wall time {time.perf_counter() - t_all:.0f} s):

    {cmd}

## Setup

* Monodisperse isotropic network, L = {L_FIL:g} μm, L_p = {LP:g} μm (κ = L_p k_BT =
  {st.kappa[0]:.4g} pN·μm², k_BT = {KBT:g} pN·μm), box {a.box:g} μm, L/ℓ_c target {a.L_over_lc:g}
  (measured ℓ_c = {rep.l_c:.4f} μm), seed {a.seed}, pinned crosslinks, spans < {a.min_spacing:g} μm
  dropped; one entropic segment per crosslink span (`interior_nodes = 0`).
* {net.n_filaments} filaments, {net.n_nodes} nodes ({me.n_free} DOF), {st.n_elements} spans;
  span rest length L0: median {np.median(L0):.4f} μm, range {L0.min():.4f}–{L0.max():.4f} μm; thermal
  slack (L_arc − L0)/L0 = L0/(6L_p): median {np.median((st.L_arc - L0) / L0):.2e}.
* Entropic: `EnergyModel(net, terms=entropic_terms(net))`, exact law (2.16), L_arc = L0 + L0²/(6L_p).
* Hookean: `matched_hookean_terms(net)`, per-segment μ = k0·L0 with k0 = 90κ²/(k_BT L0⁴)(1 + L0/(3L_p))
  (median μ = {mu_bar:.4g} pN, i.e. ℓ_b = √(κ/μ) = {np.sqrt(st.kappa[0] / mu_bar) * 1e3:.2f} nm).
* Linear moduli: G_0 = {G0e:.6g} pN/μm (entropic), {G0h:.6g} pN/μm (Hookean); relative difference
  {abs(G0e / G0h - 1):.1e}.
* Shear to γ = {a.gamma_max:g} in {a.steps} recorded steps, damped Newton, tol {a.tol:g}. Entropic:
  adaptive continuation ({infe['substeps']} accepted sub-steps, {infe['rejected']} rejected,
  {infe['newton_iterations']} Newton iterations, {infe['wall_s']:.0f} s). Hookean: `strain_sweep`
  ({t_h:.0f} s incl. linear responses).

## Results

G_γ/G_0 (G_0 = {G0e:.6g} pN/μm); "exact" = linear response about each converged state,
"dσ/dγ" = `StrainSweep.tangent_modulus` (central differences between recorded strains, one-sided
at the ends, so coarse where G_γ changes fast); σ in pN/μm.

| γ | entropic exact | entropic dσ/dγ | Hookean exact | Hookean dσ/dγ | σ entropic | σ Hookean |
|---|---|---|---|---|---|---|
{rows}

* At γ = {gam[-1]:g}: entropic G_γ/G_0 = {Ge[-1] / G0e:.4g}, Hookean G_γ/G_0 = {Gh[-1] / G0e:.4g}.
* Stretching share of the elastic energy at γ = {gam[-1]:g}: {stretch_frac_e:.3f} (entropic),
  {stretch_frac_h:.3f} (Hookean).
* Span extension at γ = {gam[-1]:g}, (ℓ − L0)/(L_arc − L0): max {np.nanmax(ext):.6f},
  fraction of spans beyond 0.9 of their slack {np.mean(ext > 0.9):.3f}.

![G_γ/G_0 vs γ]({rel})

## The law (src/semiflex/energy/entropic.py)

Exact solution of (2.16) (no Padé fits): with s = τL²/κ, (2.16) is G ≡ 2L_p(L_arc − L)/L² = g(s),
g(s) = (√s coth √s − 1)/s = Σ_k 2/(s + k²π²); g is inverted per element by safeguarded Newton
(to rounding), τ = κs/L², dτ/dL from the parametric derivative, E = −k_BT/2 ∫_0^s s′g′(s′)/√(1 +
2x_arc g(s′)) ds′ by Gauss–Legendre on smooth branch variables. Checked against brentq on (2.17)
(≤ 1e-9 relative, x_arc = 0.01–10), quad of τ, and the limits L_arc − L0 = L0²/(6L_p) (exact),
k0 = 90κ²/(k_BT L0⁴)(1 + L0/(3L_p)), τ ≈ k_BT L_arc²/(4L_p (L_arc − L)²), and in compression
τ → −κπ²/L² + k_BT/(L_arc − L) only as L → 0 (no divergence at finite L): see `tests/test_entropic.py`.
"""
    atomic_write_text(a.out_md, md)
    print(f"wrote {a.out_png} and {a.out_md} ({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
