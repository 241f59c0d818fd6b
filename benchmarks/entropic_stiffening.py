"""Strain stiffening of F-actin networks with the exact entropic stretching law (the planar,
one-transverse-mode form of (2.16) by default; ``--transverse-modes 2`` for (2.16) as printed),
against the Hookean law with the same linear response.

Networks: monodisperse isotropic Mikado, L = 2 μm, L_p = 17 μm (κ = L_p k_BT), pinned
crosslinks, spans shorter than ``--min-spacing`` dropped, ``interior_nodes = 0`` (one element
per crosslink span; the slack belongs to the span whatever the mesh, so more interior nodes
would change only the bending discretisation). μ is not a parameter: each span's stretching
response comes from the entropic law with L_arc = L0 + m L0²/(12L_p) (m transverse modes;
stress-free as built). The Hookean comparison gives every segment μ = k0·L0, k0 = dτ/dL at
L0 = 180κ²/(m k_BT L0⁴)(1 + m L0/(6L_p)), so both models have the same linear modulus G_0. Two networks: A (``--box``, ``--L-over-lc``, default 10 μm, 8),
which reaches γ = 0.3, and a denser B (``--dense-box``, ``--dense-L-over-lc``, default 5 μm,
10), which strain-locks before (set ``--dense-box 0`` to skip it).

Both laws are sheared quasi-statically to γ = 0.3 (15 recorded steps) with damped Newton.
G_γ = dσ/dγ is reported two ways: ``StrainSweep.tangent_modulus`` (central differences of
the stress between the recorded strains) and the exact tangent modulus of linear response
about each converged state (``linear_response(model, F, x)``).

Both sweeps use the package's continuation, :func:`semiflex.protocols.stiffen.strain_stiffening`
(docs/nonlinear.md): a tangent predictor from the linear response, a Newton corrector, steps halved
where the predicted start lies beyond an entropic span's full extension or the corrector fails.
When the entropic network strain-locks the sweep ends (``stop_reason``) and the last equilibrium
it reached (``gamma_reached``, ``K_reached``) is the strain-locking point γ*; the entropic sweep
halves its steps down to 1e-7 (the package default stops at 1e-4) to approach it closely.

The study ``stiffening`` now has this script's comparison (series "matched Hookean", claim
stiff_d) and its strain-locking point over five seeds per density (series "… to locking", the
stiffen task's ``lock`` option, claims stiff_e and stiff_f; docs/nonlinear.md); what is left here
is the single-network table of docs/results_entropic.md, ``--transverse-modes 2`` and the
two-way tangent modulus.

    python benchmarks/entropic_stiffening.py [--box 10] [--L-over-lc 8] [--dense-box 5]
        [--dense-L-over-lc 10] [--min-spacing 0.05] [--seed 1] [--gamma-max 0.3] [--steps 15]
        [--transverse-modes 1] [--out-png docs/figures/entropic_stiffening.png]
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
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network  # noqa: E402
from semiflex.energy.entropic import entropic_terms, matched_hookean_terms  # noqa: E402
from semiflex.energy.model import EnergyModel  # noqa: E402
from semiflex.protocols.shear import StrainSweep  # noqa: E402
from semiflex.protocols.stiffen import strain_stiffening  # noqa: E402
from semiflex.solve.response import linear_response  # noqa: E402
from semiflex.atomic import atomic_write_text  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
from semiflex.units import KBT  # noqa: E402  (pN·μm)
MIN_STEP_LOCK = 1e-7  # the entropic sweep creeps up to the strain-locking point in steps down to this
LP = 17.0      # μm, F-actin
L_FIL = 2.0    # μm


def build(box, L_over_lc, min_spacing, seed, modes):
    sp = Species.from_persistence_length("actin", 1.0, LP, Monodisperse(L_FIL), kBT=KBT)
    spec = NetworkSpec(Box.square(box), (sp,), (Density(L_over_lc=L_over_lc),),
                       crosslinks=CrosslinkSpec(min_spacing=min_spacing), interior_nodes=0,
                       max_segment_lb=0, seed=seed)   # one element per span (no ℓ_b element rule)
    net, rep = build_network(spec)
    st = entropic_terms(net, KBT, modes)[0]
    mu_bar = float(np.median(st.linear_modulus))
    # the species μ is not used by either energy here; it only sets the solvers' force scale
    net = dataclasses.replace(net, species=(dataclasses.replace(sp, mu=mu_bar),))
    return net, rep, mu_bar


def continuation_sweep(model, gammas, tol=1e-6, log=print, min_step=1e-4):
    """Quasi-static shear through ``gammas`` by the package's continuation
    (:func:`semiflex.protocols.stiffen.strain_stiffening`: tangent predictor, Newton corrector,
    step halving, snap acceptance), with the exact tangent modulus K at every recorded strain.
    Returns a StrainSweep over the strains reached (for the finite-difference dσ/dγ), K there,
    and counters with the last equilibrium reached (beyond the last recorded strain where the
    entropic network strain-locks; ``min_step`` is the smallest step before the branch is given
    up, so it sets how closely γ* is approached)."""
    c = strain_stiffening(model, gammas, tol=tol, keep_states=True, min_step=min_step)
    for g, K in zip(c.gamma, c.K):
        log(f"    γ = {g:.3f}  G_γ = {K:.5g} pN/μm")
    if not c.converged:
        log(f"    stopped: {c.stop_reason}")
    log(f"    {c.substeps} sub-steps, {c.rejected} rejected, {c.snaps} snaps, {c.newton_iterations} Newton "
        f"iterations, {c.wall_s:.1f} s")
    sw = StrainSweep(c.gamma, c.energy, c.sigma, model.area, 0.0, (), c.states)
    return sw, c.K, dict(substeps=c.substeps, rejected=c.rejected, snaps=c.snaps,
                         newton_iterations=c.newton_iterations, wall_s=c.wall_s, gamma_reached=c.gamma_reached,
                         G_reached=c.K_reached, x_reached=c.state_reached, stop_reason=c.stop_reason)


def run_config(box, L_over_lc, min_spacing, seed, gammas, tol, modes, log=print):
    """Entropic and matched-Hookean sweeps of one network; returns a dict of results."""
    net, rep, mu_bar = build(box, L_over_lc, min_spacing, seed, modes)
    me = EnergyModel(net, terms=entropic_terms(net, KBT, modes))
    mh = EnergyModel(net, terms=matched_hookean_terms(net, KBT, modes))
    st = me.terms[0]
    G0e, G0h = linear_response(me).G, linear_response(mh).G
    log(f"network box {box:g} μm, L/ℓc {L_over_lc:g}: {net.n_filaments} filaments, {net.n_nodes} nodes, "
        f"{st.n_elements} spans; L0 median {np.median(st.L0):.4f} μm; μ = k0·L0 median {mu_bar:.4g} pN; "
        f"G_0 = {G0e:.6g} (entropic) / {G0h:.6g} (Hookean) pN/μm")
    log("  entropic (continuation):")
    swe, Ge, info = continuation_sweep(me, gammas, tol, log=log, min_step=MIN_STEP_LOCK)
    log("  Hookean (continuation):")
    swh, Gh, info_h = continuation_sweep(mh, gammas, tol, log=log)
    if swh.gammas.size != gammas.size:
        raise SystemExit(f"the Hookean sweep ended early: {info_h['stop_reason']}")
    t_h = info_h["wall_s"]
    # state at the largest strain reached by the entropic sweep
    gr = info["gamma_reached"]
    F = simple_shear(gr)
    d = me.bond_vectors(st, me.displacements(info["x_reached"]), F)
    ell = np.hypot(d[:, 0, 0], d[:, 0, 1])
    ext = (ell - st.L0) / (st.L_arc - st.L0)
    tau = st.tension(ell)[0]

    def stretch_share(m, x, g):
        p = m.partition(x, simple_shear(g))
        s_, b_ = sum(p["stretch"].values()), sum(p["bend"].values())
        return s_ / (s_ + b_)

    ie = len(swe.gammas) - 1
    return dict(net=net, rep=rep, mu_bar=mu_bar, st=st, G0e=G0e, G0h=G0h, swe=swe, Ge=Ge, info=info,
                swh=swh, Gh=Gh, t_h=t_h, tme=swe.tangent_modulus() if swe.gammas.size > 1 else np.full(1, np.nan),
                tmh=swh.tangent_modulus(), ext=ext, tau=tau, n_dof=me.n_free,
                share_e=stretch_share(me, swe.states[ie], swe.gammas[ie]),
                share_h=stretch_share(mh, swh.states[ie], swh.gammas[ie]),
                share_h_end=stretch_share(mh, swh.states[-1], swh.gammas[-1]), box=box, L_over_lc=L_over_lc,
                modes=modes)


def plot(results, path):
    from semiflex.viz.figures import plt, save_figure
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4.6), squeeze=False)
    for ax, r in zip(axes[0], results):
        G0 = r["G0e"]
        ge, gh = r["swe"].gammas, r["swh"].gammas
        ax.semilogy(np.r_[0.0, ge], np.r_[1.0, r["Ge"] / G0], "o-", color="tab:red",
                    label=f"entropic ({'planar, m = 1' if r['modes'] == 1 else '(2.16) as printed, m = 2'}): exact tangent")
        if ge.size > 1:
            ax.semilogy(ge, r["tme"] / G0, "x", color="tab:red", ms=7, label="entropic: dσ/dγ (finite diff.)")
        ax.semilogy(np.r_[0.0, gh], np.r_[1.0, r["Gh"] / G0], "s-", color="tab:blue", ms=4,
                    label="Hookean μ = k0·L0: exact tangent")
        ax.semilogy(gh, r["tmh"] / G0, "+", color="tab:blue", ms=8, label="Hookean: dσ/dγ (finite diff.)")
        gr = r["info"]["gamma_reached"]
        if gr > ge[-1] + 1e-9:   # strain-locked: mark the last equilibrium at the top of the axes
            top = 3.0 * max(np.nanmax(r["Ge"] / G0), np.nanmax(r["Gh"] / G0))
            ax.set_ylim(top=top)
            ax.axvline(gr, color="tab:red", ls=":", lw=1)
            ax.semilogy([gr], [top / 1.3], "^", color="tab:red", ms=9,
                        label=f"entropic strain-locked at γ* ≈ {gr:.4f} (G_γ/G_0 ~ {r['info']['G_reached'] / G0:.0e})")
        ax.set_xlabel("shear strain γ")
        ax.set_ylabel("G_γ / G_0")
        ax.set_title(f"L = {L_FIL:g} μm, L_p = {LP:g} μm, L/ℓc = {r['L_over_lc']:g}, box {r['box']:g} μm\n"
                     f"G_0 = {G0:.3g} pN/μm", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="upper left" if gr <= ge[-1] + 1e-9 else "lower right")
    save_figure(fig, path)


def _table(r):
    G0 = r["G0e"]
    ne = len(r["swe"].gammas)
    lines = []
    for i, g in enumerate(r["swh"].gammas):
        if i < ne:
            e1, e2, s1 = f"{r['Ge'][i] / G0:.4g}", f"{r['tme'][i] / G0:.4g}", f"{r['swe'].stress[i]:.4g}"
        else:
            e1 = e2 = s1 = "—"
        lines.append(f"| {g:.2f} | {e1} | {e2} | {r['Gh'][i] / G0:.4g} | {r['tmh'][i] / G0:.4g} | {s1} | "
                     f"{r['swh'].stress[i]:.4g} |")
    return "\n".join(lines)


def _section(title, r, tol):
    st, info, rep, net = r["st"], r["info"], r["rep"], r["net"]
    L0 = st.L0
    gr = info["gamma_reached"]
    ge = r["swe"].gammas
    reached = (f"reached γ = {gr:.4f} (all {len(r['swh'].gammas)} strains)" if len(ge) == len(r["swh"].gammas)
               else f"stopped at γ = {gr:.4f}: the network is strain-locked there ({info['stop_reason']})")
    return f"""## {title}

* Network: box {r['box']:g} μm, L/ℓ_c target {r['L_over_lc']:g} (ℓ_c of all crossings {rep.l_c:.4f} μm),
  {net.n_filaments} filaments, {net.n_nodes} nodes ({r['n_dof']} DOF), {st.n_elements} spans; span rest
  length L0 median {np.median(L0):.4f} μm (range {L0.min():.4f}–{L0.max():.4f}); thermal slack
  (L_arc − L0)/L0 = m L0/(12L_p): median {np.median((st.L_arc - L0) / L0):.2e}.
* Matched Hookean μ = k0·L0: median {r['mu_bar']:.4g} pN (ℓ_b = √(κ/μ) = {np.sqrt(st.kappa[0] / r['mu_bar']) * 1e3:.2f} nm).
* G_0 = {r['G0e']:.6g} pN/μm (entropic), {r['G0h']:.6g} pN/μm (Hookean): relative difference
  {abs(r['G0e'] / r['G0h'] - 1):.1e}.
* Entropic sweep: {reached}; {info['substeps']} accepted sub-steps, {info['rejected']} rejected,
  {info['newton_iterations']} Newton iterations, {info['wall_s']:.1f} s. Hookean continuation: {r['t_h']:.1f} s
  (incl. linear responses). Newton tol {tol:g}.

G_γ/G_0 with G_0 = {r['G0e']:.6g} pN/μm ("exact": linear response about each converged state; "dσ/dγ":
`StrainSweep.tangent_modulus`, central differences between recorded strains, one-sided at the ends);
σ in pN/μm.

| γ | entropic exact | entropic dσ/dγ | Hookean exact | Hookean dσ/dγ | σ entropic | σ Hookean |
|---|---|---|---|---|---|---|
{_table(r)}

* Last entropic equilibrium γ = {gr:.4f}: G_γ/G_0 = {info['G_reached'] / r['G0e']:.4g}{" (near-singular Hessian: order of magnitude only)" if gr > ge[-1] + 1e-9 else ""}; span extension
  (ℓ − L0)/(L_arc − L0) max {np.nanmax(r['ext']):.6f}, {int(np.sum(r['ext'] > 0.9))} spans beyond 0.9 of their
  slack; max tension {np.nanmax(r['tau']):.4g} pN, min {np.nanmin(r['tau']):.4g} pN (Euler-limited compression).
* Stretching share of the elastic energy at γ = {ge[-1]:.2f}: {r['share_e']:.3f} (entropic), {r['share_h']:.3f}
  (Hookean); Hookean at γ = {r['swh'].gammas[-1]:.2f}: {r['share_h_end']:.3f}.
"""


def _reading(name, r):
    ge, gh = r["swe"].gammas, r["swh"].gammas
    k = len(ge) - 1
    dev = np.abs(r["Ge"] / r["Gh"][:k + 1] - 1)
    agree = ge[: int(np.argmax(dev > 0.01))] if np.any(dev > 0.01) else ge
    locked = r["info"]["gamma_reached"] < gh[-1] - 1e-9
    txt = (f"* Network {name}: same G_0; G_γ of the two laws agree within 1 % "
           + (f"up to γ = {agree[-1]:.2f}" if agree.size else "only at γ → 0")
           + f". At γ = {ge[k]:.2f}: G_γ/G_0 = {r['Ge'][k] / r['G0e']:.3g} (entropic) vs "
           f"{r['Gh'][k] / r['G0e']:.3g} (Hookean).")
    if locked:
        txt += (f" The entropic network strain-locks at γ* ≈ {r['info']['gamma_reached']:.4f}: a "
                f"tension-bearing set of spans is at full extension (max (ℓ − L0)/(L_arc − L0) = "
                f"{np.nanmax(r['ext']):.6f}, max tension {np.nanmax(r['tau']):.3g} pN), the last equilibrium "
                f"has G_γ/G_0 ~ {r['info']['G_reached'] / r['G0e']:.0e} (near-singular Hessian: order of "
                f"magnitude only), and the continuation finds no equilibrium beyond it. The pure entropic law "
                f"has no enthalpic backbone compliance to take over. The Hookean network goes on to "
                f"G_γ/G_0 = {r['Gh'][-1] / r['G0e']:.3g} at γ = {gh[-1]:.2f}.")
    return txt


DERIVATION = """## The law for a planar filament, derived (vs the dissertation's (2.16)–(2.22))

A crosslink-to-crosslink span of contour length ℓ_arc, held at end-to-end distance ℓ along x under
tension τ, fluctuates transversely with m polarisations u_α(s), α = 1 … m: m = 1 for a filament
confined to the plane of a 2D network, m = 2 in space. The weakly bending energy is

    H = ½ ∫_0^ℓ Σ_α [ κ (u_α″)² + τ (u_α′)² ] ds.

With hinged ends (u = u″ = 0 at the crosslinks) the modes are u_α = Σ_n a_{α,n} sin(q_n s),
q_n = nπ/ℓ, and H = (ℓ/4) Σ_{α,n} (κq_n⁴ + τq_n²) a_{α,n}². Equipartition gives
⟨a_{α,n}²⟩ = 2k_BT/[ℓ(κq_n⁴ + τq_n²)], and the contour stored in the undulations is

    ℓ_arc − ℓ = ½ ∫_0^ℓ Σ_α ⟨(u_α′)²⟩ ds = ½ Σ_{α,n} (ℓ/2) q_n² ⟨a_{α,n}²⟩ = m (k_BT/2) Σ_{n≥1} 1/(κq_n² + τ).

With a² = τℓ²/κ and the Mittag-Leffler series Σ_{n≥1} 1/(n²π² + a²) = (a coth a − 1)/(2a²),
Σ_n 1/(κq_n² + τ) = (ℓ²/κ)(a coth a − 1)/(2a²) = (a coth a − 1)/(2τ), so

    ℓ_arc − ℓ = (m k_BT / 4τ) [ a coth a − 1 ],   a = √(τ/κ) ℓ.                                (*)

* m = 2 gives k_BT/(2τ)[a coth a − 1]: **(2.16) as printed is the three-dimensional law**
  (MacKintosh et al., two transverse polarisations), and (2.17), x_arc − x = (1/2φ)[x√φ coth(x√φ) − 1]
  with x = ℓ/L_p, φ = τL_p²/κ, is its dimensionless form. For the planar filaments of the 2D networks
  simulated here m = 1: x_arc − x = (1/4φ)[x√φ coth(x√φ) − 1], half the slack at every tension.
  Equivalently the m-mode law is (2.16) with k_BT → m k_BT/2 (L_p → 2L_p/m in the slack relation only).
* Rest length (τ → 0, (a coth a − 1)/a² = 1/3 − a²/45 + …): ℓ_arc − ℓ0 = m k_BT ℓ0²/(12κ) =
  **m ℓ0²/(12 L_p)**: ℓ0²/(12L_p) in 2D (the value guessed in issue #14 is right), ℓ0²/(6L_p) for the
  printed law.
* Small-force stiffness: from (*) at τ → 0, −dℓ = (m/4L_p)[(2ℓ0/3) dℓ − ℓ0⁴ dτ/(45κ)], so
  k0 = dτ/dℓ = **(180κ²/(m k_BT ℓ0⁴))(1 + m ℓ0/(6L_p))**: 180κ²/(k_BT ℓ0⁴) in 2D for ℓ0 ≪ L_p (the
  issue's k0 is right), MacKintosh's 90κ²/(k_BT ℓ0⁴) in 3D.
* Full extension (a → ∞, a coth a − 1 → a − 1): ℓ_arc − ℓ ≈ m k_BT ℓ/(4√(τκ)), i.e.
  τ ≈ m² k_BT² ℓ_arc²/(16κ (ℓ_arc − ℓ)²); compression: a → iπ as τ → −κπ²/ℓ², the Euler load.
* The fits (2.18)–(2.22) (Taylor series (2.18), the two-sided Padé-type forms (2.19)–(2.21), the
  tension fit (2.22)) approximate φ(x) of (2.17) and are not needed: `entropic_law` solves (*) exactly
  for either m (module notes of `src/semiflex/energy/entropic.py`).

**Which length carries the slack.** The fluctuating unit is the crosslink-to-crosslink span, so its
slack is m L0²/(12L_p) of the span's rest length L0. Giving every discretisation element its own slack
m ℓ_e²/(12L_p) instead sums to (Σ_e f_e²) m L0²/(12L_p) with f_e = ℓ_e/L0 — 1/k of the span's slack for
k equal elements — so the stiffening onset moved with the mesh. Now each element holds the share f_e of
its span and the span's law on it (τ_e(ℓ) = τ_span(ℓ/f_e), E_e(ℓ) = f_e E_span(ℓ/f_e)): elements in
series, at a common tension their lengths add up to the span's ℓ(τ) and their energies to E_span.

**Tests** (`tests/test_entropic.py`): (*) against the mode sum summed term by term (2·10⁵ modes plus
the tail; 1e-8 relative, tension and compression to 0.9 of the Euler load, m = 1 and 2); brentq on the
m-mode (2.17) (1e-9, x_arc = 0.01–10); quad of τ for E (1e-10); finite differences of τ, dτ/dℓ and of
the element law with span shares; the limits above; and one span of L0 = 0.6 μm (L_p = 2 μm) meshed into
1, 2, 4 and 8 unequal elements, interior nodes relaxed by an independent Newton solve, pulled from 0.5 L0
to 0.995 of full extension: end tension and energy equal the span law to ≤ 6e-12 (asserted 1e-6), where
the per-element slack would have held 0.50, 0.28 and 0.13 of the span's slack and 7.9×, 39× and 382×
the tension at 1 % of the slack (m = 1). A network built with 0, 1 and 3 interior nodes gets the same span
contour lengths, rest lengths and span stiffnesses (1e-12).
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--box", type=float, default=10.0)
    ap.add_argument("--L-over-lc", type=float, default=8.0)
    ap.add_argument("--dense-box", type=float, default=5.0, help="second, denser network (0: skip)")
    ap.add_argument("--dense-L-over-lc", type=float, default=10.0)
    ap.add_argument("--min-spacing", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gamma-max", type=float, default=0.3)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--transverse-modes", type=int, choices=(1, 2), default=1,
                    help="1: planar filament (2D, default); 2: (2.16) as printed (3D)")
    ap.add_argument("--out-png", default=os.path.join(ROOT, "docs", "figures", "entropic_stiffening.png"))
    ap.add_argument("--out-md", default=os.path.join(ROOT, "docs", "results_entropic.md"))
    a = ap.parse_args()
    t_all = time.perf_counter()
    gam = np.linspace(0.0, a.gamma_max, a.steps + 1)[1:]
    m = a.transverse_modes
    results = [run_config(a.box, a.L_over_lc, a.min_spacing, a.seed, gam, a.tol, m)]
    if a.dense_box > 0:
        results.append(run_config(a.dense_box, a.dense_L_over_lc, a.min_spacing, a.seed, gam, a.tol, m))
    os.makedirs(os.path.dirname(os.path.abspath(a.out_png)), exist_ok=True)
    plot(results, a.out_png)
    rel = os.path.relpath(a.out_png, os.path.dirname(os.path.abspath(a.out_md)))
    cmd = (f"python benchmarks/entropic_stiffening.py --box {a.box:g} --L-over-lc {a.L_over_lc:g} "
           f"--dense-box {a.dense_box:g} --dense-L-over-lc {a.dense_L_over_lc:g} --min-spacing {a.min_spacing:g} "
           f"--seed {a.seed} --gamma-max {a.gamma_max:g} --steps {a.steps} --tol {a.tol:g} --transverse-modes {m}")
    st = results[0]["st"]
    reading = "\n".join(_reading(n, r) for n, r in zip("AB", results))
    sections = "\n".join(_section(t, r, a.tol) for t, r in
                          zip(("Network A (sparse): to γ = %g" % a.gamma_max, "Network B (denser)"), results))
    law = {1: "planar (one transverse mode, the default)", 2: "(2.16) as printed (two transverse modes, 3D)"}[m]
    md = f"""# Entropic (MacKintosh) stretching: strain stiffening

Generated by `benchmarks/entropic_stiffening.py` ({time.strftime('%Y-%m-%d')}, Python
{platform.python_version()}, {platform.machine()}, CPU only, total wall time {time.perf_counter() - t_all:.0f} s):

    {cmd}

Monodisperse isotropic Mikado networks of F-actin: L = {L_FIL:g} μm, L_p = {LP:g} μm (κ = L_p k_BT =
{st.kappa[0]:.4g} pN·μm², k_BT = {KBT:g} pN·μm), pinned crosslinks, spans shorter than {a.min_spacing:g} μm
dropped, `interior_nodes = 0` (one element per crosslink span). Law: {law}, m = {m}. No μ is chosen:
entropic `EnergyModel(net, terms=entropic_terms(net, transverse_modes={m}))` with
L_arc = L0 + m L0²/(12L_p) per crosslink-to-crosslink span (stress free as built); Hookean comparison
`matched_hookean_terms(net, transverse_modes={m})`, μ = k0·L0 per span with
k0 = 180κ²/(m k_BT L0⁴)(1 + m L0/(6L_p)), so both have the same G_0. Simple shear in {a.steps} recorded
steps to γ = {a.gamma_max:g}, damped Newton. The derivation of the law is at the end of this page.

![G_γ/G_0 vs γ]({rel})

{sections}
## Reading

{reading}

Spans cannot exceed L_arc, whose slack is only m L0/(12L_p) ≈ 0.1–1 % of their length, so once a
tension-bearing path forms the entropic tangent modulus rises faster than the Hookean one;
compressed spans saturate at their Euler load −κπ²/L², so compression is softer than Hookean (the
entropic network can be slightly softer at intermediate strains, where stiffening is still mostly
geometric: bending → stretching). The planar law has half the slack of the printed 3D one and twice
its small-force stiffness, so the same network stiffens more and locks earlier with m = 1 (with the
default arguments, rerun 2026-12-24 on the package continuation: `--transverse-modes 2` gives G_γ/G_0 = 27.4 instead of 30.1 for network A
at γ = 0.3 and strain locking of network B at γ* ≈ 0.1144 instead of 0.1098).

## Solver notes

* Both laws are swept by `semiflex.protocols.stiffen.strain_stiffening` (tangent predictor, Newton
  corrector, step halving where the predicted start overstretches a span or Newton fails); G_γ is
  its exact K, the linear response about each equilibrium.

{DERIVATION}"""
    atomic_write_text(a.out_md, md)
    print(f"wrote {a.out_png} and {a.out_md} ({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
