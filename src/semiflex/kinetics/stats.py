"""Breakage statistics of a labile-crosslink run (Sec. 6.4, Figs. 6.10–6.12).

* :func:`break_autocorrelation` — same-filament autocorrelation ⟨B_Δt⟩ (6.15–6.17):
  B_{i,t} = 1 if filament i has a crosslink breaking in time bin t. The dissertation's
  bins are the simulation steps; for event-driven runs give a bin width.
* :func:`pair_distribution` — distances between breaks that happen within windows of
  ``window`` consecutive breaks (Fig. 6.11: 300 steps collapsed), counted in annuli and
  normalised by the annulus area (pairs per unit area, P(r)) and by the uniform value
  (g(r) = 1 for uncorrelated positions). Distances use the Lees–Edwards minimum image.
* :func:`force_change_field` — the change of every bonded crosslink's force vector caused
  by one break (Fig. 6.12), from a snapshot recorded by the engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from semiflex.errors import InputError

__all__ = ["BreakAutocorrelation", "PairDistribution", "ForceChangeField", "break_autocorrelation",
           "pair_distribution", "force_change_field", "breaks"]


def breaks(rec) -> dict[str, np.ndarray]:
    """The unbinding events of a record: {t, step, site, f, fx, fy, x, y} arrays (and fz, z
    of a 3D run)."""
    ev = rec.events
    sel = ev["kind"] == -1
    return {k: np.asarray(ev[k])[sel] for k in ev if k != "kind"}


def _planar(box, what: str) -> None:
    """The spatial statistics are planar (annuli, the xy Lees–Edwards image): refuse a 3D run."""
    if len(box) != 2:
        raise InputError(f"{what} is planar (2D runs); this run is {len(box)}D")


@dataclass(frozen=True)
class BreakAutocorrelation:
    """⟨B_{t+Δ} B_t⟩ per filament (6.17) vs lag.

    lags : (n,) lags in bins; dt : (n,) lags in simulation time; raw : the average of
    B_{i,t+Δ}·B_{i,t} over filaments i and bins t (raw[0] = ⟨B⟩); baseline : ⟨B⟩², the
    value for uncorrelated breaks; normalized : raw/⟨B⟩² (1 = no correlation);
    pearson : (raw − ⟨B⟩²)/(⟨B⟩ − ⟨B⟩²) (1 at Δ = 0, 0 = no correlation).
    """

    lags: np.ndarray
    dt: np.ndarray
    raw: np.ndarray
    baseline: float
    normalized: np.ndarray
    pearson: np.ndarray
    bin_width: float
    n_bins: int
    n_filaments: int
    n_breaks: int


def break_autocorrelation(rec, *, max_lag: int = 50, bin_width: float | None = None,
                          t_range: tuple[float, float] | None = None) -> BreakAutocorrelation:
    """Same-filament break autocorrelation (6.15–6.17).

    Bins: the engine's steps (dissertation scheme: ``bin_width=None``) or time bins of
    ``bin_width`` (event-driven runs; default: twice the mean time between breaks). Each break
    counts for both filaments of its crosslink. ``t_range`` restricts
    the breaks used (e.g. the loaded window).
    """
    b = breaks(rec)
    t = b["t"]
    sel = np.ones(t.size, bool) if t_range is None else (t >= t_range[0]) & (t <= t_range[1])
    t, step, site = t[sel], b["step"][sel], b["site"][sel]
    nf = int(rec.n_filaments)
    if t.size < 2:
        raise InputError("break autocorrelation needs at least 2 breaks")
    if bin_width is None and rec.kinetics["scheme"] == "dissertation":
        bins = step - step.min()
        width = float((t.max() - t.min()) / max(1, bins.max()))
    else:
        if bin_width is None:
            bin_width = float((t.max() - t.min()) / t.size) * 2.0
        width = float(bin_width)
        if not width > 0:
            raise InputError(f"bin_width must be positive, got {bin_width}")
        bins = np.floor((t - t.min()) / width).astype(np.int64)
    n_bins = int(bins.max()) + 1
    fil = np.asarray(rec.xl_filaments)[site]  # (n, 2)
    # unique (filament, bin) occurrences: B_{i,t} ∈ {0, 1}
    key = np.unique(np.concatenate([fil[:, 0] * n_bins + bins, fil[:, 1] * n_bins + bins]))
    f_of = key // n_bins
    b_of = key % n_bins
    mean_B = key.size / (nf * n_bins)
    counts = np.zeros(max_lag + 1)
    order = np.lexsort((b_of, f_of))
    f_of, b_of = f_of[order], b_of[order]
    starts = np.flatnonzero(np.concatenate([[True], f_of[1:] != f_of[:-1]]))
    ends = np.concatenate([starts[1:], [f_of.size]])
    for s, e in zip(starts, ends):
        bb = b_of[s:e]
        d = bb[None, :] - bb[:, None]
        d = d[(d >= 0) & (d <= max_lag)]
        counts += np.bincount(d, minlength=max_lag + 1)[: max_lag + 1]
    lags = np.arange(max_lag + 1)
    n_terms = nf * np.maximum(n_bins - lags, 1)
    raw = counts / n_terms
    base = mean_B**2
    norm = raw / base if base > 0 else np.full_like(raw, np.nan)
    pear = (raw - base) / (mean_B - base) if mean_B > base else np.full_like(raw, np.nan)
    return BreakAutocorrelation(lags, lags * width, raw, float(base), norm, pear, width, n_bins, nf, int(t.size))


@dataclass(frozen=True)
class PairDistribution:
    """Break pairs per unit area vs distance (Fig. 6.11).

    r : bin centres, μm; edges : bin edges; pairs : pair counts per bin (all windows);
    density : pairs per unit area per window, P(r) = pairs / (2πr dr · n_windows);
    g : density relative to uniform, pairs_in_window / area; n_windows, window.
    """

    r: np.ndarray
    edges: np.ndarray
    pairs: np.ndarray
    density: np.ndarray
    g: np.ndarray
    n_windows: int
    window: int
    positions: np.ndarray = field(repr=False)
    g_sites: np.ndarray | None = None

    @property
    def excess(self) -> np.ndarray | None:
        """g(r)/g_sites(r): the correlation of breaks beyond that of the crosslink sites
        themselves (sites lie on filaments, so their own g(r) > 1 at short range)."""
        return None if self.g_sites is None else self.g / self.g_sites


def _min_image(d, gamma, L):
    """Lees–Edwards minimum image of separations d (n, 2) in a cell sheared by γ."""
    s = d.copy()
    s[:, 0] -= gamma * s[:, 1]
    s -= np.round(s / L) * L
    s[:, 0] += gamma * s[:, 1]
    return s


def pair_distribution(rec, *, window: int = 300, r_max: float | None = None, n_bins: int = 40,
                      t_range: tuple[float, float] | None = None,
                      distinct_sites: bool = False, site_positions=None) -> PairDistribution:
    """Pair-distance distribution of breaks within windows of ``window`` consecutive breaks.

    ``distinct_sites``: leave out pairs of breaks of the *same* site (a crosslink that
    rebinds and breaks again within the window), which otherwise pile up at r ≈ 0.
    ``site_positions`` (n_sites, 2): also compute ``g_sites``, the same normalised pair
    density of *all* sites (what breaks at random sites would give)."""
    _planar(rec.box, "pair_distribution")
    b = breaks(rec)
    t = b["t"]
    sel = np.ones(t.size, bool) if t_range is None else (t >= t_range[0]) & (t <= t_range[1])
    pos = np.stack([b["x"][sel], b["y"][sel]], axis=1)
    sites = b["site"][sel]
    tt = t[sel]
    L = np.asarray(rec.box, float)
    r_max = 0.5 * float(L.min()) if r_max is None else float(r_max)
    edges = np.linspace(0.0, r_max, n_bins + 1)
    pairs = np.zeros(n_bins)
    uniform = 0.0
    nw = 0
    ser = rec.series
    for s in range(0, pos.shape[0] - window + 1, window):
        p = pos[s:s + window]
        tm = tt[s:s + window].mean()
        g = float(np.interp(tm, ser["t"], ser["gamma"]))
        i, j = np.triu_indices(p.shape[0], 1)
        if distinct_sites:
            st = sites[s:s + window]
            keep = st[i] != st[j]
            i, j = i[keep], j[keep]
        d = _min_image(p[j] - p[i], g, L)
        r = np.hypot(d[:, 0], d[:, 1])
        pairs += np.histogram(r, edges)[0]
        uniform += i.size / (L[0] * L[1])
        nw += 1
    if nw == 0:
        raise InputError(f"need at least {window} breaks for one window, have {pos.shape[0]}")
    area = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    density = pairs / area / nw
    g = pairs / area / uniform
    g_sites = None
    if site_positions is not None:
        sp_ = np.asarray(site_positions, float)
        cnt = np.zeros(n_bins)
        n = sp_.shape[0]
        for a in range(0, n, 256):  # all distinct pairs, in chunks
            d = sp_[None, a:a + 256, :] - sp_[:, None, :]
            d = d.reshape(-1, 2)
            d = _min_image(d, 0.0, L)
            r = np.hypot(d[:, 0], d[:, 1]).reshape(n, -1)
            ii = np.arange(n)[:, None]
            jj = np.arange(a, min(a + 256, n))[None, :]
            cnt += np.histogram(r[ii < jj], edges)[0]
        g_sites = cnt / area / (n * (n - 1) / 2 / (L[0] * L[1]))
    return PairDistribution(0.5 * (edges[1:] + edges[:-1]), edges, pairs, density, g, nw, window, pos, g_sites)


@dataclass(frozen=True)
class ForceChangeField:
    """Force changes of all bonded crosslinks caused by one break (Fig. 6.12).

    site : the broken site(s); positions : (n_xl, 2) site positions, μm (at the break);
    df : (n_xl, 2) force change vectors (after − before), pN (0 at open sites);
    f_broken : force vector of the broken crosslink before it broke; distance : (n_xl,)
    distance of every site from the (first) broken one; profile : (r, mean |Δf|) by annulus.
    """

    t: float
    sites: tuple
    positions: np.ndarray = field(repr=False)
    df: np.ndarray = field(repr=False)
    f_broken: np.ndarray
    distance: np.ndarray = field(repr=False)
    profile: tuple = field(repr=False)


def force_change_field(snapshot: dict, positions: np.ndarray, box, gamma: float = 0.0,
                       n_bins: int = 20) -> ForceChangeField:
    """Δf field of a snapshot recorded with ``EngineOptions(snapshot_breaks=...)``.

    ``positions``: site positions (e.g. :meth:`LabileSimulation.site_positions` or the
    reference crossing points) used to measure distances."""
    before = np.asarray(snapshot["before"])
    after = np.asarray(snapshot["after"])
    sites = tuple(int(s) for s in snapshot["sites"])
    df = after - before
    for s in sites:
        df[s] = 0.0  # the broken one: its own change is −f (shown separately)
    pos = np.asarray(positions, float)
    L = np.asarray(box.lengths if hasattr(box, "lengths") else box, float)
    _planar(L, "force_change_field")
    d = _min_image(pos - pos[sites[0]], gamma, L)
    dist = np.hypot(d[:, 0], d[:, 1])
    mag = np.hypot(df[:, 0], df[:, 1])
    edges = np.linspace(0, 0.5 * L.min(), n_bins + 1)
    idx = np.digitize(dist, edges) - 1
    ok = (idx >= 0) & (idx < n_bins) & (np.abs(before).sum(axis=1) + np.abs(after).sum(axis=1) > 0)
    ok[list(sites)] = False  # the broken sites' Δf is set to 0 above: not a change of a bonded one
    prof = np.array([mag[ok & (idx == k)].mean() if np.any(ok & (idx == k)) else np.nan for k in range(n_bins)])
    return ForceChangeField(float(snapshot["t"]), sites, pos, df, before[sites[0]].copy(), dist,
                            (0.5 * (edges[1:] + edges[:-1]), prof))
