"""Rheology figures: G′, G″ vs ω (log–log), Lissajous loops, relaxation modulus G(t).
Each function returns the Figure; save with :func:`semiflex.viz.figures.save_figure` (atomic).
Moduli in pN/μm (2D) or pN/μm² (3D: a summary's ``dim``), ω in rad/s, t in s."""

from __future__ import annotations

import numpy as np

from semiflex.units import modulus_unit
from semiflex.viz.figures import plt

__all__ = ["plot_spectrum", "plot_lissajous", "plot_relaxation", "plot_rheology", "plot_labile_spectra",
           "plot_step_creep"]


def plot_spectrum(summary: dict, ax=None, *, label_suffix=""):
    """G′ (filled) and G″ (open) from the time domain; the exact frequency-domain solution
    as lines when present; the static G dashed."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.6, 4.2))
    w = np.asarray(summary["omega"])
    ax.loglog(w, np.abs(summary["G_storage"]), "o", color="tab:blue", label=f"G′ (time domain){label_suffix}")
    ax.loglog(w, np.abs(summary["G_loss"]), "s", mfc="none", color="tab:red", label=f"G″ (time domain){label_suffix}")
    fd = summary.get("frequency_domain")
    if fd:
        ax.loglog(w, np.abs(fd["G_storage"]), "-", color="tab:blue", lw=1, label="G′ exact (R1)")
        ax.loglog(w, np.abs(fd["G_loss"]), "-", color="tab:red", lw=1, label="G″ exact (R1)")
    return _finish(ax, fig, summary, "affine (Born) modulus", "ω (rad/s)",
                   f"G′, G″ ({modulus_unit(summary.get('dim', 2))})")


def _finish(ax, fig, summary, born_label, xlabel, ylabel):
    """Static and affine reference lines, labels, legend; the figure."""
    if summary.get("G_static"):
        ax.axhline(summary["G_static"], color="k", ls="--", lw=0.8, label="static G")
    if summary.get("G_born"):
        ax.axhline(summary["G_born"], color="grey", ls=":", lw=0.8, label=born_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)
    return fig if fig is not None else ax.figure


def plot_lissajous(points, ax=None, *, max_curves: int = 4):
    """Elastic Lissajous loops σ(t)/σ_max vs γ(t)/γ0 over the last cycle of each frequency."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(4.2, 4.2))
    pick = np.unique(np.linspace(0, len(points) - 1, min(max_curves, len(points))).round().astype(int))
    for i in pick:
        p = points[i]
        g, s = p.lissajous_strain, p.lissajous_stress
        ax.plot(g / np.abs(g).max(), s / np.abs(s).max(), lw=1, label=f"ω = {p.omega:.3g} rad/s, tan δ = {p.tan_delta:.2f}")
    ax.set_xlabel("γ / γ_max")
    ax.set_ylabel("σ / σ_max")
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    return fig if fig is not None else ax.figure


def plot_relaxation(summary: dict, ax=None):
    """Relaxation modulus G(t) = σ(t)/γ0 after a step strain (semi-log t)."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.6, 4.2))
    r = summary["relaxation"]
    t, G = np.asarray(r["t"]), np.asarray(r["G"])
    ax.semilogx(t[1:], G[1:], "-", color="tab:purple", label="G(t), step strain")
    return _finish(ax, fig, summary, "affine (Born) modulus, t = 0⁺", "t (s)",
                   f"G(t) ({modulus_unit(summary.get('dim', 2))})")


def plot_rheology(summary: dict, *, title: str | None = None):
    """Three panels: spectrum, Lissajous loops, relaxation modulus (when computed)."""
    n = 3 if "relaxation" in summary else 2
    fig, axs = plt.subplots(1, n, figsize=(5.2 * n, 4.4))
    plot_spectrum(summary, axs[0])
    plot_lissajous(summary["_points"], axs[1])
    if n == 3:
        plot_relaxation(summary, axs[2])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_labile_spectra(curves, *, title: str | None = None):
    """G′ and G″ vs ω for several unbinding rates. ``curves``: (k_off, omegas, G′, G″) with
    k_off None for permanent crosslinks; the ω = k_off positions are marked."""
    fig, axs = plt.subplots(1, 2, figsize=(10.4, 4.4), sharex=True)
    colors = ("k", "tab:blue", "tab:green", "tab:red", "tab:purple")
    for i, (k, w, g1, g2) in enumerate(curves):
        c = colors[i % len(colors)]
        lab = "permanent" if k is None else f"k_off = {k:g} /s"
        axs[0].loglog(w, np.abs(g1), "o-", color=c, ms=4, label=lab)
        axs[1].loglog(w, np.abs(g2), "s-", color=c, ms=4, mfc="none", label=lab)
        if k is not None:
            for ax in axs:
                ax.axvline(k, color=c, ls=":", lw=0.8)
    axs[0].set_ylabel("G′ (pN/μm)")
    axs[1].set_ylabel("G″ (pN/μm)")
    for ax in axs:
        ax.set_xlabel("ω (rad/s)")
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_step_creep(curves, *, G_born=None, G_static=None, title: str | None = None):
    """Creep compliance J(t) = γ(t)/σ0 (μm/pN) after a step stress, log–log. ``curves``:
    (label, t, J) triples; 1/G_affine (the instantaneous affine jump) and 1/G (permanent
    crosslinks, t → ∞) as reference lines."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    colors = ("k", "tab:blue", "tab:green", "tab:red", "tab:purple")
    for i, (lab, t, J) in enumerate(curves):
        ax.loglog(t[1:], J[1:], "-", color=colors[i % len(colors)], label=lab)
    if G_born:
        ax.axhline(1 / G_born, color="grey", ls=":", lw=0.8, label="1/G_affine: elastic jump at t = 0⁺")
    if G_static:
        ax.axhline(1 / G_static, color="k", ls="--", lw=0.8, label="1/G static")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("J(t) = γ/σ0 (μm/pN)")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig
