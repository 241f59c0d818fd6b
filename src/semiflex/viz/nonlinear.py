"""Figures of nonlinear shear (semiflex.protocols.stiffen): the rheologist's two standard panels
(K/G0 against γ; K against σ on log–log axes with the σ^{3/2} guide of entropic stiffening) and
the normal stress ratio σ_yy/σ_xy against γ."""

from __future__ import annotations

import numpy as np

from semiflex.units import modulus_unit

from semiflex.viz.figures import plt


def plot_stiffening(curve, title: str = "", critical=None, even=None):
    """Figure of a :class:`~semiflex.protocols.stiffen.StiffeningCurve`: (a) K/G0 vs γ (log y),
    (b) K vs σ (log–log; σ^{3/2} guide through the point of largest σ; positive σ and K only),
    (c) σ_yy/σ_xy vs γ (tension positive; the rheometer's normal stress is −σ_yy). ``critical``:
    a :class:`~semiflex.protocols.stiffen.CriticalStrain` to mark γ_c; ``even``: the dict of
    :func:`~semiflex.protocols.stiffen.even_normal_stress`, drawn in (c) beside the one-sign
    ratio (which carries the sample's odd, anisotropic part). Returns the figure."""
    from matplotlib.ticker import NullFormatter

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    g = np.r_[0.0, curve.gamma]
    K = np.r_[curve.G0, curve.K]
    G0 = curve.G0
    pos = K > 0
    ax[0].semilogy(g[pos], K[pos] / G0, "o-", ms=3, color="tab:blue", label="K / G0 (exact)")
    if np.any(~pos):
        ax[0].semilogy(g[~pos], np.abs(K[~pos]) / G0, "x", color="tab:red", label="|K| / G0 where K < 0")
    ax[0].semilogy(g, np.r_[curve.G0_born, curve.K_born] / G0, ":", color="gray", label="affine part E_γγ/A / G0")
    if critical is not None and np.isfinite(critical.gamma_c):
        ax[0].axvline(critical.gamma_c, color="tab:green", ls="--", lw=1,
                      label=f"γ_c = {critical.gamma_c:.4g}")
    ax[0].set_xlabel("shear strain γ")
    ax[0].set_ylabel("K / G0")
    ax[0].legend(fontsize=8)
    s, k = curve.sigma, curve.K
    ok = (s > 0) & (k > 0)
    ax[1].loglog(s[ok], k[ok], "o-", ms=3, color="tab:blue", label="K(σ)")
    if ok.any():
        i = int(np.argmax(np.where(ok, s, -np.inf)))
        ss = np.geomspace(s[ok].min(), s[i], 20)
        ax[1].loglog(ss, k[i] * (ss / s[i]) ** 1.5, "--", color="gray", label=r"$\propto \sigma^{3/2}$")
        ax[1].axhline(G0, color="tab:orange", lw=0.8, label="G0")
    unit = modulus_unit(curve.stress.shape[1])
    ax[1].set_xlabel(f"shear stress σ ({unit})")
    ax[1].set_ylabel(f"K ({unit})")
    ax[1].legend(fontsize=8)
    ratio = np.divide(curve.sigma_yy, curve.sigma, out=np.full_like(curve.sigma, np.nan), where=curve.sigma != 0)
    ax[2].plot(curve.gamma, ratio, "o-", ms=3, color="tab:purple",
               label="σ_yy / σ_xy" + (" (one sign of γ)" if even is not None else ""))
    if even is not None:
        ax[2].plot(even["gamma"], even["ratio"], "s-", ms=3, color="tab:green",
                   label="even part: ½[σ_yy(γ) + σ_yy(−γ)] / σ")
    ax[2].axhline(0.0, color="k", lw=0.6)
    ax[2].set_xlabel("shear strain γ")
    ax[2].set_ylabel("σ_yy / σ_xy  (> 0: the network pulls the plates together)")
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    for a in (ax[0].yaxis, ax[1].xaxis, ax[1].yaxis):
        a.set_minor_formatter(NullFormatter())
    ctl = "strain" if curve.control == "strain" else "stress"
    fig.suptitle((title + "\n" if title else "") + f"{ctl}-controlled sweep, {curve.gamma.size} equilibria, "
                 f"G0 = {G0:.4g}; {'complete' if curve.converged else 'ended early: ' + curve.stop_reason[:80]}",
                 fontsize=10)
    fig.tight_layout()
    return fig
