"""Figures of the labile-crosslink chapter (Figs. 6.4–6.12). Each function returns the
Figure; save with :func:`semiflex.viz.figures.save_figure` (atomic). Times in simulation-time
units (1/p_off), strains dimensionless, forces pN."""

from __future__ import annotations

import numpy as np

from semiflex.viz.figures import plt

__all__ = ["plot_bonded_fraction", "plot_creep", "plot_creep_rate", "plot_recovery",
           "plot_recovery_ratio", "plot_energies", "plot_autocorrelation", "plot_pair_distribution",
           "plot_force_change"]

_COLORS = ("tab:red", "tab:green", "tab:blue", "tab:purple", "tab:orange", "tab:brown")


def _c(i):
    return _COLORS[i % len(_COLORS)]


def plot_bonded_fraction(runs, ax=None, *, title=None):
    """Fig. 6.4: N_b/N_total vs t for unloaded runs. ``runs``: (label, KineticResult) pairs;
    the stationary value p_on/(p_on + p_off) of each is drawn dashed."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for i, (label, rec) in enumerate(runs):
        ax.plot(rec.t, rec.bonded_fraction, color=_c(i), lw=0.8, label=label)
        k = rec.kinetics
        ax.axhline(k["p_on"] / (k["p_on"] + k["p_off"]), color=_c(i), ls="--", lw=0.8)
    ax.set_xlabel("simulation time")
    ax.set_ylabel(r"$N_b / N_{total}$")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    ax.set_title(title or "unloaded networks from 30 % bonded (dashed: $p_{on}/(p_{on}+p_{off})$)")
    return fig or ax.figure


def _flab(r) -> str:
    """'F = 10 pN', with the physical boundary force when F is defined otherwise
    (``force_definition = "strain_conjugate"``: boundary force F/L_y)."""
    fdef = getattr(r, "force_definition", "boundary")
    if fdef == "boundary":
        return f"F = {r.force:g} pN"
    return f"F = {r.force:g} pN (boundary {r.boundary_force:.3g} pN)"


def plot_creep(results, *, title=None):
    """Fig. 6.5: shear strain (top) and bonded fraction (bottom) vs t for several forces.
    ``results``: CreepResult objects."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    for i, r in enumerate(results):
        rec = r.record
        lab = _flab(r) + (f" (runaway unbinding: stopped at γ > max, t = {rec.t_final:.2g})"
                                       if r.yielded else "")
        a1.plot(rec.t, rec.gamma, color=_c(i), lw=0.9, label=lab)
        a2.plot(rec.t, rec.bonded_fraction, color=_c(i), lw=0.7)
        if not r.yielded:
            a2.axhline(r.bonded_fraction_mean_loaded, color=_c(i), ls=":", lw=0.8)
    steady = [r for r in results if not r.yielded]
    if steady and len(steady) < len(results):  # keep the steady runs readable
        a1.set_ylim(0, 1.3 * max(float(np.max(r.record.gamma)) for r in steady))
    k = results[0].record.kinetics
    a2.axhline(k["p_on"] / (k["p_on"] + k["p_off"]), color="k", ls="--", lw=0.8, label="unloaded value")
    a1.set_ylabel("shear strain γ")
    a1.legend(fontsize=8)
    a2.set_ylabel(r"$N_b / N_{total}$")
    a2.set_xlabel("simulation time")
    a2.legend(fontsize=8)
    a1.set_title(title or "creep under constant shear force")
    return fig


def plot_creep_rate(forces, rates, ax=None, *, yielded=None, title=None, xlabel="shear force F (pN)"):
    """Fig. 6.6: creep rate vs force on a log-linear plot."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.6, 4.2))
    yielded = [False] * len(forces) if yielded is None else list(yielded)
    fs = [f for f, y in zip(forces, yielded) if not y]
    rs = [r for r, y in zip(rates, yielded) if not y]
    ax.semilogy(fs, rs, "o-", color="tab:red", label="steady creep")
    fy = [f for f, y in zip(forces, yielded) if y]
    if fy:
        # a runaway has no creep rate: mark it at the top of the axis instead of a number
        top = 3.0 * max(rs) if rs else 1.0
        ax.semilogy(fy, [top] * len(fy), "x", ms=10, color="k", label="runaway unbinding (no steady creep)")
        ax.legend(fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("creep rate dγ/dt (per unit simulation time)")
    ax.set_title(title or "creep rate vs load")
    return fig or ax.figure


def plot_recovery(results, *, title=None):
    """Fig. 6.7: strain vs t for several loading times, with the fraction of original
    crosslinks left at release and the measured Δx_c (= vT), Δx_f."""
    fig, ax = plt.subplots(figsize=(6.8, 4.4))
    for i, r in enumerate(results):
        rec = r.record
        ax.plot(rec.t, rec.gamma, color=_c(i), lw=0.9,
                label=f"release at t = {r.t_release:g}: {100 * r.original_at_release:.0f} % original left, "
                      f"Δx_f/Δx_c = {r.recovery_ratio:.2f}")
        ax.axvline(r.t_release, color=_c(i), ls=":", lw=0.6)
        ax.axhline(r.residual_strain, color=_c(i), ls="--", lw=0.6)
    ax.set_xlabel("simulation time")
    ax.set_ylabel("shear strain γ")
    ax.legend(fontsize=7)
    ax.set_title(title or f"creep and recovery, {_flab(results[0])} (dashed: residual Δx_f)")
    return fig


def plot_recovery_ratio(by_force, by_time, *, title=None, xlabel="F (pN)"):
    """Fig. 6.8: Δx_f/Δx_c vs force at a fixed release time (left) and vs release time at
    a fixed force (right). Arguments: lists of CreepResult."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.6, 4.0))
    if by_force:
        _ratio_panel(a1, by_force, "force")
        a1.set_title(f"released at t = {_first(by_force).t_release:g}")
    a1.set_xlabel(xlabel)
    a1.set_ylabel(r"$\Delta x_f / \Delta x_c$")
    if by_time:
        _ratio_panel(a2, by_time, "t_release")
        a2.set_title(_flab(_first(by_time)))
    a2.set_xlabel("release time")
    a2.set_ylabel(r"$\Delta x_f / \Delta x_c$")
    fig.suptitle(title or "plastic residue over creep deformation")
    return fig


def plot_release_jumps(groups, *, title=None):
    """Fig. 6.7 check: elastic jump back at release over the loading jump, against the
    fraction of the original crosslinks left at release (mean ± s.e. over seeds, one line
    per force). ``groups``: lists of CreepResult (one list per force and release time)."""
    fig, ax = plt.subplots(figsize=(5.6, 4.0))
    by_force: dict[float, list] = {}
    for g in groups:
        by_force.setdefault(float(g[0].force), []).append(g)
    for i, (f, gs) in enumerate(sorted(by_force.items())):
        x, m, e = [], [], []
        for g in sorted(gs, key=lambda g: g[0].t_release):
            v = np.array([r.release_jump / r.elastic_strain for r in g])
            x.append(np.mean([r.original_at_release for r in g]))
            m.append(v.mean())
            e.append(v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0)
        ax.errorbar(x, m, yerr=e, fmt="o-", color=_c(i), capsize=3, label=f"F = {f:g} pN")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.invert_xaxis()
    ax.set_xlabel(r"fraction of original crosslinks left at release")
    ax.set_ylabel("jump back at release / loading jump")
    ax.legend(fontsize=8)
    ax.set_title(title or "elastic jump back after holds of increasing length")
    return fig


def _first(group):
    g = group[0]
    return g[0] if isinstance(g, (list, tuple)) else g


def _ratio_panel(ax, groups, key):
    """Mean ± standard error of Δx_f/Δx_c over seeds (each entry: a CreepResult or a list
    of them for several seeds), with the measured-creep variant dashed."""
    xs, m, e, m2 = [], [], [], []
    for g in groups:
        g = list(g) if isinstance(g, (list, tuple)) else [g]
        v = np.array([r.recovery_ratio for r in g])
        v2 = np.array([r.residual_strain / r.creep_strain_measured for r in g])
        xs.append(getattr(g[0], key))
        m.append(np.nanmean(v))
        e.append(np.nanstd(v, ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0)
        m2.append(np.nanmean(v2))
    ax.errorbar(xs, m, yerr=e, fmt="o-", color="tab:red", capsize=3, label=r"$\Delta x_c = vT$")
    ax.plot(xs, m2, "s--", color="tab:gray", ms=4, label=r"$\Delta x_c$ measured")
    ax.legend(fontsize=8)


def plot_energies(results, *, title=None):
    """Fig. 6.9: stretching, bending, crosslink energies and the work of the load vs t,
    one panel per run."""
    n = len(results)
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 2.6 * n), sharex=True, squeeze=False)
    for ax, r in zip(axes[:, 0], results):
        s = r.record.series
        ax.plot(s["t"], s["work"], color="k", lw=1.0, label="work by load")
        ax.plot(s["t"], s["E_stretch"], color="tab:red", lw=0.9, label="stretching")
        ax.plot(s["t"], s["E_bend"], color="tab:blue", lw=0.9, label="bending")
        ax.plot(s["t"], s["E_crosslink"], color="tab:green", lw=0.9, label="crosslinks")
        if r.t_release is not None:
            ax.axvline(r.t_release, color="gray", ls=":", lw=0.6)
        ax.set_ylabel("energy (pN·μm)")
        ax.set_title(f"F = {r.force:g} pN, release at t = {r.t_release}", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("simulation time")
    fig.suptitle(title or "strain energy and work done by the load")
    return fig


def plot_autocorrelation(ac, ax=None, *, title=None):
    """Fig. 6.10: same-filament break autocorrelation ⟨B_Δt⟩ normalised by ⟨B⟩² (1 = none)."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.8, 4.0))
    ax.plot(ac.dt[1:], ac.normalized[1:], "o-", ms=3, color="tab:blue", label=r"$\langle B_{t+\Delta t}B_t\rangle/\langle B\rangle^2$")
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="uncorrelated")
    ax.set_xlabel("Δt (simulation time)")
    ax.set_ylabel("normalised autocorrelation")
    ax.legend(fontsize=8)
    ax.set_title(title or f"same-filament break autocorrelation ({ac.n_breaks} breaks, "
                          f"{ac.n_filaments} filaments)")
    return fig or ax.figure


def plot_pair_distribution(pd, box, *, l_c=None, title=None):
    """Fig. 6.11: break pairs per unit area vs distance (left, with g(r)) and the break
    positions of one window (right)."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    a1.plot(pd.r, pd.g, "o-", ms=3, color="tab:red", label="breaks, g(r)")
    if pd.g_sites is not None:
        a1.plot(pd.r, pd.g_sites, "s-", ms=3, color="tab:gray", label="all crosslink sites")
        a1.plot(pd.r, pd.excess, "^-", ms=3, color="tab:blue", label="breaks / sites (excess)")
        a1.legend(fontsize=8)
    a1.axhline(1.0, color="k", ls="--", lw=0.8)
    if l_c:
        a1.axvline(l_c, color="gray", ls=":", lw=0.8, label=f"ℓ_c = {l_c:.2f} μm")
        a1.legend(fontsize=8)
    a1.set_ylim(bottom=0)
    a1.set_xlabel("pair distance r (μm)")
    a1.set_ylabel("g(r) = pairs per area / uniform")
    a1.set_title(f"windows of {pd.window} breaks ({pd.n_windows} windows)")
    p = pd.positions[: pd.window]
    a2.plot(p[:, 0], p[:, 1], ".", ms=3, color="tab:red")
    a2.set_xlim(0, box[0])
    a2.set_ylim(0, box[1])
    a2.set_aspect("equal")
    a2.set_xlabel("x (μm)")
    a2.set_ylabel("y (μm)")
    a2.set_title(f"positions of {p.shape[0]} consecutive breaks")
    fig.suptitle(title or "spatial correlation of crosslink breakage")
    return fig


def plot_force_change(field, box, *, zoom: float | None = 3.0, title=None):
    """Fig. 6.12: force-change vectors of every bonded crosslink after one break (whole
    network left, close-up right). The broken crosslink's own force is drawn in blue."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    pos, df = field.positions, field.df
    s0 = field.sites[0]
    mag = np.hypot(df[:, 0], df[:, 1])
    scale = max(float(np.hypot(*field.f_broken)), float(mag.max()), 1e-30)
    for ax, z in zip(axes, (None, zoom)):
        ax.quiver(pos[:, 0], pos[:, 1], df[:, 0], df[:, 1], color="tab:red", angles="xy",
                  scale_units="xy", scale=scale / (0.6 if z else 2.0), width=0.003)
        ax.quiver([pos[s0, 0]], [pos[s0, 1]], [field.f_broken[0]], [field.f_broken[1]], color="tab:blue",
                  angles="xy", scale_units="xy", scale=scale / (0.6 if z else 2.0), width=0.006)
        ax.set_aspect("equal")
        if z:
            ax.set_xlim(pos[s0, 0] - z, pos[s0, 0] + z)
            ax.set_ylim(pos[s0, 1] - z, pos[s0, 1] + z)
            ax.set_title(f"close-up (±{z:g} μm)")
        else:
            ax.set_xlim(0, box[0])
            ax.set_ylim(0, box[1])
            ax.set_title(f"whole network, t = {field.t:.3g}")
        ax.set_xlabel("x (μm)")
        ax.set_ylabel("y (μm)")
    fig.suptitle(title or f"crosslink force changes after one break (blue: broken, |f| = "
                          f"{np.hypot(*field.f_broken):.3g} pN; max |Δf| = {mag.max():.3g} pN)")
    return fig
