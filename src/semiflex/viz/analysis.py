"""Figures of the deformation analyses (:mod:`semiflex.analysis`): every function takes
analysis results and returns a matplotlib Figure (in the program's backend, see semiflex.viz.figures);
save with :func:`semiflex.viz.figures.save_figure` (atomic).

* :func:`plot_nonaffinity` — Γ(r) vs r/ℓ_c, log–log, several curves (Figs. 3.8, 4.4).
* :func:`plot_gamma_map` — a grid map (Γ, length density, B) as an image with colour bar,
  optionally a species' filaments overlaid (Fig. 4.5).
* :func:`plot_map_correlation` — cross-correlation function vs distance (Fig. 4.6).
* :func:`plot_displacement_field` — Fig. 3.7: network in grey, horizontal displacement
  / (γ L_y) as colour, non-affine displacement glyphs at a seeded random subset of nodes.
* :func:`plot_partition` — energy fractions per term × species, per-filament inset (Fig. 4.3).
* :func:`plot_buckling_map` — B per box and the autocorrelation lag map of 1 − B (Figs. 5.8–5.9).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm, TwoSlopeNorm
from matplotlib.tri import Triangulation

SPECIES_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")


def _fig_ax(ax, figsize):
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
        return fig, ax
    return ax.figure, ax


def _draw_segments(ax, net, mask=None, *, color="0.6", lw=0.4, alpha=1.0, zorder=1):
    """Reference chain segments (and their periodic copies reaching into the box)."""
    nodes, d0, sfil = net.segments
    keep = np.ones(len(sfil), bool) if mask is None else mask
    start = net.box.wrap(net.positions[nodes[keep, 0]])
    segs = np.stack([start, start + d0[keep]], axis=1)
    L = net.box.lengths
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            sh = np.array([i * L[0], j * L[1]])
            lo = segs.min(axis=1) + sh
            hi = segs.max(axis=1) + sh
            vis = np.all(hi >= 0, axis=1) & np.all(lo <= L, axis=1)
            if vis.any():
                ax.add_collection(LineCollection(segs[vis] + sh, colors=color, linewidths=lw,
                                                 alpha=alpha, zorder=zorder))


def _box_frame(ax, box):
    ax.set_xlim(0, box.Lx)
    ax.set_ylim(0, box.Ly)
    ax.set_aspect("equal")
    ax.set_xlabel("x (μm)")
    ax.set_ylabel("y (μm)")


# ----------------------------------------------------------------------------- Γ(r)
def plot_nonaffinity(profiles, ax=None, *, labels=None, x: str = "r/lc", errorbars: bool = True,
                     title: str | None = None, reference_slope: float | None = -2.0):
    """Γ(r) (3.13) of one or several :class:`~semiflex.analysis.nonaffinity.NonaffinityProfile`
    on log–log axes, against r/ℓ_c (``x="r/lc"``) or r in μm (``x="r"``). A dashed
    r^``reference_slope`` guide (the uncorrelated large-r limit Γ ∝ r⁻²) is drawn if set,
    over the outer third of the first profile, and beside it the log–log slope fitted to that
    same range of the data (so the guide is not mistaken for a fit)."""
    if not isinstance(profiles, (list, tuple)):
        profiles = [profiles]
    labels = [p.label for p in profiles] if labels is None else list(labels)
    fig, ax = _fig_ax(ax, (5.5, 4.2))
    for k, (p, lab) in enumerate(zip(profiles, labels)):
        ok = np.isfinite(p.nonaffinity) & (p.nonaffinity > 0)
        xv = (p.r_over_lc if x == "r/lc" else p.r)[ok]
        yv = p.nonaffinity[ok]
        c = f"C{k}"
        if errorbars:
            ax.errorbar(xv, yv, yerr=p.sem[ok], fmt="o-", ms=3.5, lw=1.2, color=c, label=lab or None,
                        capsize=2)
        else:
            ax.plot(xv, yv, "o-", ms=3.5, color=c, label=lab or None)
    if reference_slope is not None and profiles:
        p = profiles[0]
        ok = np.isfinite(p.nonaffinity) & (p.nonaffinity > 0)
        xv = (p.r_over_lc if x == "r/lc" else p.r)[ok]
        if xv.size > 2:
            k0 = -max(2, xv.size // 3)
            x0, x1 = xv[k0], xv[-1]
            y0 = p.nonaffinity[ok][k0] * 2
            fit = np.polyfit(np.log(xv[k0:]), np.log(p.nonaffinity[ok][k0:]), 1)[0]
            ax.plot([x0, x1], [y0, y0 * (x1 / x0) ** reference_slope], "k--", lw=0.8,
                    label=f"guide ∝ r^{reference_slope:g} (uncorrelated limit); fitted slope here: {fit:.2f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("r / ℓ_c" if x == "r/lc" else "r (μm)")
    ax.set_ylabel("Γ(r) = ⟨(θ − θ_affine)²⟩ / γ²")
    ax.grid(True, which="both", alpha=0.25)
    if any(labels) or reference_slope is not None:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig


# ----------------------------------------------------------------------------- maps
def plot_gamma_map(result, ax=None, *, net=None, overlay_species=None, log: bool | None = None,
                   cmap: str = "coolwarm", label: str | None = None, title: str | None = None,
                   vmin=None, vmax=None):
    """A grid map as an image with colour bar: a :class:`~semiflex.analysis.maps.GammaMap`
    (log colour scale by default), a :class:`~semiflex.analysis.maps.DensityMap`, or any
    object with ``values`` and ``box``. ``net`` + ``overlay_species`` draws that species'
    filaments as thick white lines (the impurities of Fig. 4.5)."""
    values = np.asarray(result.values, float)
    box = result.box
    is_gamma = hasattr(result, "rel_width")
    if log is None:
        log = is_gamma
    finite = values[np.isfinite(values)]
    norm = None
    if log and finite.size and np.all(finite > 0):
        norm = LogNorm(vmin=vmin or finite.min(), vmax=vmax or finite.max())
        vmin = vmax = None
    if label is None:
        if is_gamma:
            label = f"Γ at r = {result.r:.3g} μm ({result.r / result.l_c:.2g} ℓ_c)"
        elif hasattr(result, "species") and hasattr(result, "total_length"):
            unit = "μm⁻¹" if values.ndim == 2 else "μm⁻²"
            label = f"length density of {result.species} ({unit})"
        else:
            label = ""
    if values.ndim == 3:
        if ax is not None or overlay_species is not None:
            raise ValueError("a 3D map is drawn as z-slices in its own figure, without overlay")
        fig = _plot_slices(values, box, cmap=cmap, norm=norm, vmin=vmin, vmax=vmax, label=label)
        if title:
            fig.suptitle(title)
        return fig
    fig, ax = _fig_ax(ax, (5.6, 4.8))
    im = ax.imshow(values, origin="lower", extent=(0, box.Lx, 0, box.Ly), cmap=cmap, norm=norm,
                   vmin=vmin, vmax=vmax, interpolation="nearest")
    if net is not None and overlay_species is not None:
        from semiflex.analysis.nonaffinity import species_index

        si = species_index(net, overlay_species)
        _, _, sfil = net.segments
        _draw_segments(ax, net, net.filament_species[sfil] == si, color="white", lw=2.2, zorder=3)
    _box_frame(ax, box)
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    cb.set_label(label)
    if title:
        ax.set_title(title)
    return fig


def slice_indices(nz: int, n_slices: int = 4) -> list[int]:
    """Up to ``n_slices`` evenly spaced z-slab indices of a 3D map with nz slabs."""
    return sorted({int(k) for k in np.linspace(0, nz - 1, min(n_slices, nz)).round()})


def _plot_slices(values, box, *, cmap, norm=None, vmin=None, vmax=None, label: str = "", n_slices: int = 4,
                 axes=None, fig=None):
    """A 3D map (nz, ny, nx) as z-slabs side by side, one colour scale: each panel is the
    slab z ∈ [iz·Lz/nz, (iz+1)·Lz/nz) seen along z, drawn over the box's x–y extent."""
    nz = values.shape[0]
    ks = slice_indices(nz, n_slices)
    if axes is None:
        fig, axes = plt.subplots(1, len(ks), figsize=(3.3 * len(ks) + 1.2, 3.6), layout="constrained",
                                 squeeze=False)
        axes = axes[0]
    finite = values[np.isfinite(values)]
    if norm is None and finite.size:
        vmin = finite.min() if vmin is None else vmin
        vmax = finite.max() if vmax is None else vmax
    hz = box.Lz / nz
    im = None
    for ax, k in zip(axes, ks):
        im = ax.imshow(values[k], origin="lower", extent=(0, box.Lx, 0, box.Ly), cmap=cmap, norm=norm,
                       vmin=None if norm is not None else vmin, vmax=None if norm is not None else vmax,
                       interpolation="nearest")
        _box_frame(ax, box)
        ax.set_title(f"z ∈ [{k * hz:.3g}, {(k + 1) * hz:.3g}) μm", fontsize=9)
    fig.colorbar(im, ax=list(axes), fraction=0.046, pad=0.04).set_label(label)
    return fig


def plot_map_correlation(corr, ax=None, *, label: str | None = None, title: str | None = None):
    """Radially averaged cross-correlation C(|Δ|) of two maps (Fig. 4.6), with the Pearson
    coefficient and its Fisher-z interval in the legend."""
    fig, ax = _fig_ax(ax, (5.0, 3.8))
    lab = label or (f"ρ = {corr.pearson:.3f} [{corr.ci_low:.3f}, {corr.ci_high:.3f}], n = {corr.n}")
    ax.plot(corr.distance, corr.function, "o-", ms=3.5, label=lab)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("distance |Δ| (μm)")
    ax.set_ylabel("cross-correlation C(|Δ|)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.25)
    if title:
        ax.set_title(title)
    return fig


# ----------------------------------------------------------------------------- Fig. 3.7
def plot_displacement_field(net, u, F=None, ax=None, *, strain: float | None = None,
                            per_unit_strain: bool = False, n_glyphs: int = 400, seed: int = 0,
                            max_color_nodes: int = 20000, glyph_scale: float | None = None,
                            title: str | None = None, cmap: str = "RdBu_r"):
    """Fig. 3.7: horizontal displacement of every node normalised by the affine
    displacement at the top boundary, [(F − I)·X + u]_x / (γ L_y), as a colour map
    (triangulated over at most ``max_color_nodes`` seeded-random nodes); the network in
    grey; the non-affine displacements u as glyphs at ``n_glyphs`` seeded-random nodes, all
    rescaled by one factor (``glyph_scale``; default: longest glyph = 6 % of L_y).

    per_unit_strain=True: u is δu/δγ and F is ignored (δF = simple shear), γ = 1."""
    from semiflex.analysis.nonaffinity import SHEAR_DF, check_field, strain_of

    u = check_field(net, u)
    if per_unit_strain:
        dF = SHEAR_DF
        g = 1.0
    else:
        if F is None:
            raise ValueError("give F, or per_unit_strain=True")
        dF = np.asarray(F, float) - np.eye(2)
        g = strain_of(F) if strain is None else float(strain)
    X = net.box.wrap(net.positions)
    disp_x = (X @ dF.T)[:, 0] + u[:, 0]
    val = disp_x / (g * net.box.Ly)
    rng = np.random.default_rng(seed)
    n = net.n_nodes
    fig, ax = _fig_ax(ax, (6.4, 5.4))
    idx = np.arange(n) if n <= max_color_nodes else np.sort(rng.choice(n, max_color_nodes, replace=False))
    # periodic images within a margin around the box, with the displacement of the image
    # (F − I)(X + s) + u, so the colour map reaches the box edges
    L = net.box.lengths
    margin = 0.08 * L
    px, pv = [X[idx]], [val[idx]]
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            if i == 0 and j == 0:
                continue
            sh = np.array([i * L[0], j * L[1]])
            Y = X[idx] + sh
            near = np.all((Y > -margin) & (Y < L + margin), axis=1)
            px.append(Y[near])
            pv.append(val[idx][near] + (dF @ sh)[0] / (g * net.box.Ly))
    P = np.concatenate(px)
    V = np.concatenate(pv)
    tri = Triangulation(P[:, 0], P[:, 1])
    pts = P[tri.triangles]
    edge = np.max(np.linalg.norm(pts - np.roll(pts, 1, axis=1), axis=2), axis=1)
    tri.set_mask(edge > 0.25 * L.min())
    inside = val[idx]
    cs = ax.tripcolor(tri, V, shading="gouraud", cmap=cmap,
                      norm=TwoSlopeNorm(vcenter=0.5, vmin=min(-0.05, float(inside.min())),
                                        vmax=max(1.05, float(inside.max()))), zorder=0)
    _draw_segments(ax, net, color="0.35", lw=0.35, alpha=0.8, zorder=2)
    k = min(int(n_glyphs), n)
    gi = np.sort(rng.choice(n, k, replace=False))
    ug = u[gi]
    mag = np.hypot(ug[:, 0], ug[:, 1])
    scale = (0.06 * net.box.Ly / mag.max() if mag.max() > 0 else 1.0) if glyph_scale is None else glyph_scale
    ax.quiver(X[gi, 0], X[gi, 1], ug[:, 0] * scale, ug[:, 1] * scale, angles="xy", scale_units="xy",
              scale=1.0, width=0.003, color="k", zorder=3)
    _box_frame(ax, net.box)
    cb = fig.colorbar(cs, ax=ax, fraction=0.046, pad=0.04)
    cb.set_label("horizontal displacement / (γ L_y)")
    ax.set_title(title or f"displacement field; glyphs: non-affine u × {scale:.3g}")
    return fig


# ----------------------------------------------------------------------------- partition
def plot_partition(part, ax=None, *, title: str | None = None, inset: bool = True, bins: int = 30):
    """Fig. 4.3-style energy partition of an
    :class:`~semiflex.analysis.partition.EnergyPartition`: bars of E_term,species / E_total;
    inset: histograms of the stretching and bending energy per filament (per γ² for linear
    results), by species, log-spaced."""
    fig, ax = _fig_ax(ax, (6.0, 4.4))
    fr = part.fractions()
    keys = list(fr)
    names = [f"{t}\n{s}" if s is not None else t for t, s in keys]
    colors = []
    for t, s in keys:
        i = part.species.index(s) if s in part.species else -1
        base = SPECIES_COLORS[i % len(SPECIES_COLORS)] if i >= 0 else "0.5"
        colors.append(base)
    hatches = ["" if t == "stretch" else "//" if t == "bend" else ".." for t, _ in keys]
    bars = ax.bar(range(len(keys)), [fr[k] for k in keys], color=colors, edgecolor="k", lw=0.6)
    for b, h in zip(bars, hatches):
        b.set_hatch(h)
    ax.set_xticks(range(len(keys)))
    ax.set_xticklabels(names, fontsize=8)
    ax.set_ylabel("fraction of total energy")
    ax.set_ylim(0, 1.0)
    unit = "per γ² (pN·μm)" if part.linear else "(pN·μm)"
    ax.set_title(title or f"energy partition; E_total = {part.total:.3g} {unit}")
    if inset:
        ins = ax.inset_axes([0.55, 0.45, 0.42, 0.5])
        allv = np.concatenate([part.stretch_per_filament, part.bend_per_filament])
        pos = allv[allv > 0]
        if pos.size:
            edges = np.geomspace(pos.min(), pos.max() * 1.0001, bins + 1)
            for i, s in enumerate(part.species):
                m = part.filament_species == i
                c = SPECIES_COLORS[i % len(SPECIES_COLORS)]
                for arr, ls in ((part.stretch_per_filament[m], "-"), (part.bend_per_filament[m], "--")):
                    a = arr[arr > 0]
                    if a.size:
                        ins.hist(a, bins=edges, histtype="step", color=c, ls=ls,
                                 label=f"{s} {'stretch' if ls == '-' else 'bend'}")
            ins.set_xscale("log")
            ins.set_yscale("log")
            ins.set_xlabel(f"energy per filament {unit}", fontsize=7)
            ins.set_ylabel("filaments", fontsize=7)
            ins.tick_params(labelsize=6)
            ins.legend(fontsize=6)
    return fig


# ----------------------------------------------------------------------------- buckling
def plot_buckling_map(bmap, *, title: str | None = None, clip: float = 2.0):
    """Figs. 5.8–5.9: left, B (5.10) per box (colour clipped to [−clip, clip] — B of a
    box is a ratio of small energy changes and can be far outside [0, 1]); right, the
    normalised autocorrelation of 1 − B over box lags Δ (zero lag in the centre; the colour
    range is set by the non-zero lags, C(0) = 1 saturates)."""
    box = bmap.box
    if np.ndim(bmap.B) == 3:
        return _plot_buckling_map_3d(bmap, title=title, clip=clip)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    im = a1.imshow(np.clip(bmap.B, -clip, clip), origin="lower", extent=(0, box.Lx, 0, box.Ly),
                   cmap="viridis", interpolation="nearest")
    _box_frame(a1, box)
    fig.colorbar(im, ax=a1, fraction=0.046, pad=0.04).set_label("B (5.10)")
    a1.set_title(f"B per box; whole network B = {bmap.B_total:.3g}")
    C = np.fft.fftshift(bmap.b_corr_map)
    ny, nx = C.shape
    hx, hy = box.Lx / nx, box.Ly / ny
    ext = (-(nx // 2) * hx - hx / 2, (nx - nx // 2 - 1) * hx + hx / 2,
           -(ny // 2) * hy - hy / 2, (ny - ny // 2 - 1) * hy + hy / 2)
    off = np.abs(bmap.b_corr_map.ravel()[1:])
    off = off[np.isfinite(off)]
    cmax = float(off.max()) if off.size and off.max() > 0 else 1.0
    im2 = a2.imshow(C, origin="lower", extent=ext, cmap="RdBu_r", vmin=-cmax, vmax=cmax,
                    interpolation="nearest")
    a2.set_aspect("equal")
    a2.set_xlabel("Δx (μm)")
    a2.set_ylabel("Δy (μm)")
    fig.colorbar(im2, ax=a2, fraction=0.046, pad=0.04).set_label("autocorrelation of 1 − B")
    a2.set_title("spatial correlation of B")
    if title:
        fig.suptitle(title)
    return fig


def _plot_buckling_map_3d(bmap, *, title: str | None, clip: float):
    """3D B map: four z-slabs of B (clipped to [−clip, clip]) and the radially averaged
    autocorrelation of 1 − B against the lag |Δ| (μm)."""
    box = bmap.box
    ks = slice_indices(np.shape(bmap.B)[0])
    fig, axes = plt.subplots(1, len(ks) + 1, figsize=(3.3 * (len(ks) + 1) + 1.2, 3.6), layout="constrained",
                             squeeze=False)
    axes = axes[0]
    _plot_slices(np.clip(bmap.B, -clip, clip), box, cmap="viridis", label="B (5.10)", axes=axes[:-1], fig=fig)
    ac = axes[-1]
    if np.size(bmap.b_corr):
        ac.plot(bmap.b_corr_distance, bmap.b_corr, "o-", ms=3)
    ac.axhline(0.0, color="0.6", lw=0.6)
    ac.set_xlabel("|Δ| (μm)")
    ac.set_ylabel("autocorrelation of 1 − B")
    ac.set_title("spatial correlation of B", fontsize=9)
    fig.suptitle(title or f"B per box (z-slabs); whole network B = {bmap.B_total:.3g}")
    return fig
