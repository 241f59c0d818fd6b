"""Figures (matplotlib). Functions take results and return the Figure; saving goes through
:func:`save_figure`, which writes atomically. Importing this module leaves matplotlib's backend
as the program chose it (a notebook keeps its inline figures); the ``semiflex`` command draws
with Agg (``MPLBACKEND``, set by :func:`semiflex.cli.main`)."""

from __future__ import annotations

import os

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import LinearSegmentedColormap, to_rgba_array

from semiflex.errors import InputError
from semiflex.atomic import atomic_path

SPECIES_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")


def _segments_xy(net, u=None, F=None, gamma_shift=True):
    nodes, d0, sfil = net.segments
    F = np.eye(2) if F is None else F
    X = net.positions @ F.T
    if u is not None:
        X = X + u
    start = X[nodes[:, 0]]
    end = start + d0 @ F.T
    if u is not None:
        end = end + u[nodes[:, 1]] - u[nodes[:, 0]]
    return np.stack([start, end], axis=1), sfil


VIEW_MARGIN = 0.05  # × the view's size: a copy this far outside the view cannot reach into it


def _draw_images(ax, segs, colors, lw, box, F, view):
    """Draw the segments ``segs`` (n, 2, 2), μm, and their periodic copies (the 3 × 3 images of
    the cell F·box) that reach into ``view`` = (xmin, xmax, ymin, ymax), μm, as one collection,
    image after image in the same order as nine. A copy wholly outside the view (by more than
    VIEW_MARGIN of its size, far more than half a line width) would only be clipped: leaving it
    out changes no pixel and saves most of the drawing time (9× fewer paths)."""
    L = box.lengths
    a1 = F @ np.array([L[0], 0.0])
    a2 = F @ np.array([0.0, L[1]])
    n = segs.shape[0]
    colors = to_rgba_array(colors)
    colors = np.broadcast_to(colors, (n, 4)) if colors.shape[0] == 1 else colors
    lw = np.broadcast_to(np.asarray(lw, float), (n,))
    x0, x1, y0, y1 = view
    m = VIEW_MARGIN * max(x1 - x0, y1 - y0)
    lo, hi = segs.min(axis=1), segs.max(axis=1)
    parts = []
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            sh = i * a1 + j * a2
            keep = np.flatnonzero((hi[:, 0] + sh[0] >= x0 - m) & (lo[:, 0] + sh[0] <= x1 + m)
                                  & (hi[:, 1] + sh[1] >= y0 - m) & (lo[:, 1] + sh[1] <= y1 + m))
            parts.append((segs[keep] + sh, keep))
    keep = np.concatenate([k for _, k in parts])
    # autolim=False: the callers set the limits to the view (the data limits of 10⁵ paths cost seconds)
    ax.add_collection(LineCollection(np.concatenate([s for s, _ in parts]), colors=colors[keep],
                                     linewidths=lw[keep]), autolim=False)


def plot_network_3d(net, ax=None, *, title=None, show_crosslinks=True, elev: float = 22.0,
                    azim: float = -55.0):
    """A 3D network in perspective (matplotlib's 3D axes): every segment drawn from its first
    node's position in the box along its reference vector d0 (so a segment that crosses a face
    sticks out of it, as the filament continues through the periodic image), coloured by
    species, the box's edges drawn, pins marked. ``elev``, ``azim``: the view, degrees."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    if net.box.dim != 3:
        raise InputError(f"plot_network_3d draws 3D networks; this one is {net.box.dim}D (plot_network)")
    fig = None
    if ax is None:
        fig = plt.figure(figsize=(6.4, 6.0))
        ax = fig.add_subplot(projection="3d")
    nodes, d0, sfil = net.segments
    start = net.positions[nodes[:, 0]]
    segs = np.stack([start, start + d0], axis=1)
    sp = net.filament_species[sfil]
    colors = [SPECIES_COLORS[k % len(SPECIES_COLORS)] for k in sp]
    ax.add_collection3d(Line3DCollection(segs, colors=colors, linewidths=0.5))
    if show_crosslinks and net.n_crosslinks and net.crosslink_mode == "pin":
        p = net.positions[np.unique(net.xl_node)]
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.6, color="k", alpha=0.5, depthshade=False)
    L = net.box.lengths
    for a in (0, 1, 2):  # the 12 edges of the box
        b, c = [k for k in (0, 1, 2) if k != a]
        for u in (0.0, L[b]):
            for v in (0.0, L[c]):
                e = np.zeros((2, 3))
                e[:, b], e[:, c] = u, v
                e[1, a] = L[a]
                ax.plot(e[:, 0], e[:, 1], e[:, 2], "k-", lw=0.8)
    ax.set_xlim(0, L[0])
    ax.set_ylim(0, L[1])
    ax.set_zlim(0, L[2])
    ax.set_box_aspect(tuple(L))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (μm)")
    ax.set_ylabel("y (μm)")
    ax.set_zlabel("z (μm)")
    ax.set_title(title or f"{net.n_filaments} rods, {net.n_crosslinks} crosslinks")
    return fig or ax.figure


def plot_displacement_field_3d(net, u, *, n_glyphs: int = 600, seed: int = 0, title=None,
                               elev: float = 22.0, azim: float = -55.0):
    """A 3D network (grey, :func:`plot_network_3d`) with its non-affine displacement field u
    (n_nodes, 3) μm (e.g. δu/δγ per unit strain of the linear response) as arrows at
    ``n_glyphs`` seeded-random nodes (its mean, a rigid translation, removed), coloured by |u| and
    all scaled by one factor: an arrow of
    the 95th percentile of |u| is 8 % of the largest box side, longer ones are capped at twice
    that (the colour still says |u|; the colour bar ends at the percentile)."""
    from semiflex.analysis.nonaffinity import check_field

    u = check_field(net, u, planar=False)
    if net.box.dim != 3:
        raise InputError("plot_displacement_field_3d draws 3D networks (planar: viz.analysis.plot_displacement_field)")
    fig = plt.figure(figsize=(6.8, 6.0))
    ax = fig.add_subplot(projection="3d")
    plot_network_3d(net, ax, show_crosslinks=False, elev=elev, azim=azim)
    for c in ax.collections:
        c.set_color("0.75")
        c.set_linewidth(0.35)
    rng = np.random.default_rng(seed)
    k = min(int(n_glyphs), net.n_nodes)
    gi = np.sort(rng.choice(net.n_nodes, k, replace=False))
    X = net.box.wrap(net.positions[gi])
    ug = u[gi] - u.mean(axis=0)  # a rigid translation (the pinned node's choice) is no deformation
    mag = np.hypot.reduce(ug, axis=1)
    ref = float(np.quantile(mag, 0.95)) if mag.size else 0.0  # a few soft spots move far more
    ref = ref if ref > 0 else (float(mag.max()) if mag.size and mag.max() > 0 else 1.0)
    scale = 0.08 * float(np.max(net.box.lengths)) / ref
    shown = ug * (scale * np.minimum(1.0, 2.0 * ref / np.maximum(mag, 1e-300)))[:, None]  # capped at 2× ref
    cmap = plt.get_cmap("viridis")
    norm = plt.Normalize(0.0, ref)
    ax.quiver(X[:, 0], X[:, 1], X[:, 2], shown[:, 0], shown[:, 1], shown[:, 2],
              colors=cmap(norm(mag)), linewidths=0.8, arrow_length_ratio=0.25)
    cb = fig.colorbar(plt.cm.ScalarMappable(cmap=cmap, norm=norm), ax=ax, fraction=0.035, pad=0.08, extend="max")
    cb.set_label("|u| (μm per unit strain)")
    ax.set_title(title or f"non-affine displacement: arrows × {scale:.3g} (capped at 2× the 95th percentile "
                          f"{ref:.3g} μm), {net.n_filaments} rods", fontsize=9)
    return fig


def plot_network(net, ax=None, *, title=None, show_crosslinks=True):
    """Filaments coloured by species, box drawn, crosslinks marked (Figs. 2.2, 4.1, 5.1); a 3D
    network is drawn by :func:`plot_network_3d`."""
    if net.box.dim == 3:
        return plot_network_3d(net, ax, title=title, show_crosslinks=show_crosslinks)
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 6))
    segs, sfil = _segments_xy(net)
    sp = net.filament_species[sfil]
    colors = [SPECIES_COLORS[s % len(SPECIES_COLORS)] for s in sp]
    lw = np.where(sp == 0, 0.6, 1.4)
    _draw_images(ax, segs, colors, lw, net.box, np.eye(2), (0.0, net.box.Lx, 0.0, net.box.Ly))
    if show_crosslinks and net.n_crosslinks:
        if net.crosslink_mode == "pin":
            p = net.positions[np.unique(net.xl_node)]
        else:
            p = net.box.wrap(net.source.point_at(net.filament_source[net.xl_filaments[:, 0]], net.xl_arc[:, 0]))
        ax.plot(p[:, 0], p[:, 1], ".", ms=1.5, color="k", alpha=0.6)
    Lx, Ly = net.box.Lx, net.box.Ly
    ax.plot([0, Lx, Lx, 0, 0], [0, 0, Ly, Ly, 0], "k-", lw=1.2)
    ax.set_xlim(0, Lx)
    ax.set_ylim(0, Ly)
    ax.set_aspect("equal")
    ax.set_xlabel("x (μm)")
    ax.set_ylabel("y (μm)")
    handles = [plt.Line2D([], [], color=SPECIES_COLORS[i % 5], label=s.name) for i, s in enumerate(net.species)]
    ax.legend(handles=handles, loc="upper right", fontsize=8)
    ax.set_title(title or f"{net.n_filaments} filaments, {net.n_crosslinks} crosslinks")
    return fig or ax.figure


#: bending (blue) → both (dark grey) → stretching (red): visible at its centre on white
ENERGY_CMAP = LinearSegmentedColormap.from_list("bend_stretch", ["#2166ac", "#404040", "#b2182b"])


def plot_energy_map(net, model, x, F, per_term, ax=None, *, title=None, zoom=None):
    """Deformed network coloured by the stretching share of each segment's energy
    (red = stretching, blue = bending, dark grey = both), like the close-up of Fig. 5.1.

    Line width and opacity grow as √(energy per unit length / its maximum), so the elements
    that store the energy stand out whatever the mesh; the colour map is dark at its centre,
    so segments that share their energy between the two modes stay visible on white."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 6))
    u = model.displacements(x)
    segs, sfil = _segments_xy(net, u=u, F=F)
    nseg = segs.shape[0]
    es = per_term.get("stretch", np.zeros(nseg))
    eb_seg = np.zeros(nseg)
    if "bend" in per_term:
        bnodes, _, _ = net.bends
        # bends are consecutive segment pairs: bend k couples segments s_k and s_k + 1
        snodes, _, sf = net.segments
        same = np.flatnonzero(sf[1:] == sf[:-1])
        eb = per_term["bend"]
        np.add.at(eb_seg, same, 0.5 * eb)
        np.add.at(eb_seg, same + 1, 0.5 * eb)
    tot = es + eb_seg
    frac = np.where(tot > 0, es / np.where(tot > 0, tot, 1), 0.5)
    _, d0, _ = net.segments
    dens = tot / np.maximum(np.hypot(d0[:, 0], d0[:, 1]), 1e-300)  # energy per length, pN
    w = dens / dens.max() if dens.max() > 0 else np.ones(nseg)
    cmap = ENERGY_CMAP
    colors = cmap(frac)
    colors[:, 3] = 0.25 + 0.75 * np.sqrt(w)
    lw = 0.4 + 2.0 * np.sqrt(w)
    corners = np.array([[0, 0], [net.box.Lx, 0], [net.box.Lx, net.box.Ly], [0, net.box.Ly], [0, 0]]) @ F.T
    if zoom is not None:
        cx, cy, half = zoom
        view = (cx - half, cx + half, cy - half, cy + half)
    else:
        view = (corners[:, 0].min(), corners[:, 0].max(), 0.0, net.box.Ly)
    _draw_images(ax, segs, colors, lw, net.box, F, view)
    ax.plot(corners[:, 0], corners[:, 1], "k-", lw=1)
    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (μm)")
    ax.set_ylabel("y (μm)")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    cb = (fig or ax.figure).colorbar(sm, ax=ax, fraction=0.046, pad=0.04)
    cb.set_label("stretching share of the segment's energy (0 = bending, 1 = stretching);\n"
                 "line width and opacity ∝ √(energy per length / its maximum)", fontsize=8)
    ax.set_title(title or "energy partition", fontsize=9, loc="left", wrap=True)
    return fig or ax.figure


def save_figure(fig, path, dpi=150):
    """Save atomically (temp file + rename), then close the figure. The format comes from
    the extension, which must be one matplotlib writes (png, pdf, svg, …)."""
    ext = os.path.splitext(os.fspath(path))[1].lower().lstrip(".")
    formats = fig.canvas.get_supported_filetypes()
    if ext not in formats:
        plt.close(fig)
        raise InputError(f"cannot write figure {path}: the extension must name an image format, "
                         f"one of {', '.join(sorted(formats))}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
