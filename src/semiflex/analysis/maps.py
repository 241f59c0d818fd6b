"""Spatial maps on an n×n grid (n×n×n in 3D): local non-affinity Γ (Fig. 4.5), local length
density of a species, and their spatial correlation (Fig. 4.6).

Grid convention (used by every map here and in :mod:`semiflex.analysis.buckling`): the
*reference* box is divided into ny × nx equal boxes (default 18 × 18); ``map[iy, ix]``
covers x ∈ [ix·Lx/nx, (ix+1)·Lx/nx), y ∈ [iy·Ly/ny, (iy+1)·Ly/ny), so ``imshow(map,
origin="lower", extent=(0, Lx, 0, Ly))`` draws it in place. In 3D the box is divided into
nz × ny × nx boxes and ``map[iz, iy, ix]`` adds z ∈ [iz·Lz/nz, (iz+1)·Lz/nz). Positions are
binned periodically (wrapped into the box).

Local non-affinity (Fig. 4.5). As in the dissertation, Γ is computed *within each box*
as Γ = ⟨Δθ²⟩/γ² over node pairs at one separation r (default 1.3 ℓ_c, the value of
Fig. 4.5); here the pairs are those with reference minimum-image separation |r0| in
[r(1 − w), r(1 + w)] (w = ``rel_width``, default 0.25), restricted to nodes of one species
if asked (the matrix in Fig. 4.5), and a pair belongs to the box containing its midpoint
X_i + r0/2. Δθ is :func:`~semiflex.analysis.nonaffinity.angle_deviation` (exact finite-
strain form, or the linearised form for per-unit-strain fields). Every node is an anchor
(all pairs are used) unless ``max_anchors`` subsamples them (seeded).

Local length density. Σ (length of the species' filament inside the box) / box area, μm⁻¹ (3D: / box volume, μm⁻²).
Each straight segment is cut exactly at the grid lines it crosses and every piece is
deposited in the box that contains it (exact up to roundoff).

Correlation (Fig. 4.6). :func:`map_correlation` gives the Pearson coefficient of two maps
over the boxes where both are finite, with a Fisher-z 95 % interval tanh(atanh ρ ±
z_{0.975}/√(n − 3)). Neighbouring boxes are correlated (the non-affinity correlation length
is ~ the filament length), so the effective n is smaller than the number of boxes and the
interval is optimistic. :func:`correlation_function` gives the periodic cross-correlation
C(Δ) = ⟨δa(x) δb(x + Δ)⟩ / (σ_a σ_b) on the grid (FFT) and its radial average vs |Δ| (μm),
the "spatial correlation function" plotted in Fig. 4.6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy  # scipy.stats loads on first use (SciPy ≥ 1.9): only the confidence band needs it
from scipy.spatial import cKDTree

from semiflex.analysis.nonaffinity import (angle_deviation, annulus_pairs, check_field, crosslink_spacing,
                                           select_nodes, species_index, strain_of)
from semiflex.errors import InputError


# ----------------------------------------------------------------------------- grid
def grid_shape(n_grid, dim: int = 2) -> tuple:
    """The map shape, axes reversed: (ny, nx) in 2D, (nz, ny, nx) in 3D, from an int n (n per
    side) or per-axis counts (nx, ny) / (nx, ny, nz)."""
    if np.ndim(n_grid) == 0:
        counts = [int(n_grid)] * dim
    else:
        counts = [int(v) for v in n_grid]
        if len(counts) != dim:
            raise InputError(f"a {dim}D grid needs {dim} box counts (nx, ny{', nz' if dim == 3 else ''}), "
                             f"got {n_grid!r}")
    if min(counts) < 1:
        raise InputError(f"grid must have at least 1 box per side, got {n_grid!r}")
    return tuple(reversed(counts))


def box_index(box, X, n_grid) -> tuple:
    """Grid indices of positions X (..., D), wrapped periodically, in the map's axis order:
    (iy, ix) in 2D, (iz, iy, ix) in 3D."""
    shape = grid_shape(n_grid, box.dim)
    W = box.wrap(X)
    L = box.lengths
    idx = [np.minimum((W[..., a] / L[a] * n).astype(np.int64), n - 1) for a, n in enumerate(reversed(shape))]
    return tuple(reversed(idx))


def _flat_index(box, X, n_grid) -> np.ndarray:
    """Index into the raveled map (C order) of the box containing each position."""
    return np.ravel_multi_index(box_index(box, X, n_grid), grid_shape(n_grid, box.dim))


def grid_sum(box, X, weights, n_grid) -> np.ndarray:
    """Σ weights per grid box of positions X (n, D): a map of :func:`grid_shape`."""
    shape = grid_shape(n_grid, box.dim)
    return np.bincount(_flat_index(box, X, n_grid), weights=weights, minlength=int(np.prod(shape))).reshape(shape)


def grid_centers(box, n_grid) -> tuple:
    """Box-centre coordinates per axis, μm: (x (nx,), y (ny,)) in 2D, (x, y, z (nz,)) in 3D."""
    shape = grid_shape(n_grid, box.dim)
    return tuple((np.arange(n) + 0.5) * L / n for n, L in zip(reversed(shape), box.lengths))


def cell_measure(box, n_grid) -> float:
    """Area (μm², 2D) or volume (μm³, 3D) of one grid box."""
    return box.measure / float(np.prod(grid_shape(n_grid, box.dim)))


# ----------------------------------------------------------------------------- Γ map
@dataclass(frozen=True)
class GammaMap:
    """Local non-affinity Γ per grid box (Fig. 4.5).

    values : (ny, nx) (3D: (nz, ny, nx)) Γ = ⟨Δθ²⟩/γ² of the pairs whose midpoint lies in the
        box (NaN where fewer than ``min_pairs`` pairs); dimensionless.
    n_pairs : pairs per box, the same shape.
    r : pair separation used, μm; rel_width : half-width of the accepted |r0| window / r.
    l_c : crosslink spacing, μm; strain : γ of the normalisation (1 for linear fields).
    species : name of the species whose nodes were used (None = all nodes).
    """

    values: np.ndarray
    n_pairs: np.ndarray
    box: object
    r: float
    rel_width: float
    l_c: float
    strain: float
    linear: bool
    species: str | None
    global_value: float

    @property
    def extent(self):
        return (0.0, self.box.Lx, 0.0, self.box.Ly)


def gamma_map(net, u, F=None, *, strain: float | None = None, linear: bool = False, n_grid=18,
              r: float | None = None, r_over_lc: float = 1.3, rel_width: float = 0.25,
              species=None, l_c: float | None = None, min_pairs: int = 5,
              max_anchors: int | None = None, seed: int = 0) -> GammaMap:
    """Γ in each box of an n×n (3D: n×n×n) grid (Fig. 4.5; module docstring for the pair rule).

    u : (n_nodes, D) non-affine displacements (μm) at deformation F (D, D), or with
    ``linear=True`` the per-unit-strain field δu/δγ (F then unused). r defaults to
    ``r_over_lc``·ℓ_c."""
    u = check_field(net, u, planar=False)
    if linear:
        g = 1.0
    else:
        if F is None:
            raise InputError("a finite-strain Γ map needs the deformation F (or linear=True)")
        F = np.asarray(F, float)
        g = strain_of(F) if strain is None else float(strain)
        if g == 0:
            raise InputError("Γ needs a nonzero strain")
    l_c = crosslink_spacing(net) if l_c is None else float(l_c)
    r = r_over_lc * l_c if r is None else float(r)
    lo, hi = r * (1 - rel_width), r * (1 + rel_width)
    if hi >= 0.5 * net.box.lengths.min():
        raise InputError("pair separation window reaches half the shortest box side")
    cand = select_nodes(net, None, species)
    X = net.box.wrap(net.positions[cand])
    tree = cKDTree(X, boxsize=net.box.lengths)
    n = cand.size
    if max_anchors is not None and max_anchors < n:
        anchors = np.sort(np.random.default_rng(seed).choice(n, int(max_anchors), replace=False))
    else:
        anchors = np.arange(n)
    i, j, r0 = annulus_pairs(X, net.box, lo, hi, anchors, tree)
    uc = u[cand]
    dth = angle_deviation(r0, uc[j] - uc[i], F, linear=linear)
    val = dth * dth / g**2
    mid = X[i] + 0.5 * r0
    s = grid_sum(net.box, mid, val, n_grid)
    c = grid_sum(net.box, mid, np.ones_like(val), n_grid)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.where(c >= min_pairs, s / np.maximum(c, 1), np.nan)
    name = None if species is None else net.species[species_index(net, species)].name
    return GammaMap(m, c.astype(np.int64), net.box, float(r), float(rel_width), l_c, float(g), bool(linear),
                    name, float(val.mean()) if val.size else float("nan"))


# ----------------------------------------------------------------------------- density map
@dataclass(frozen=True)
class DensityMap:
    """Local length density of one species per grid box, μm of filament per μm² (μm⁻¹).

    values : (ny, nx) (3D: (nz, ny, nx), μm⁻²); total_length : Σ over the map × box area
        (μm); source : "network"
    (load-bearing chain segments) or "filaments" (full source polylines incl. dangling ends)."""

    values: np.ndarray
    box: object
    species: str
    total_length: float
    source: str

    @property
    def extent(self):
        return (0.0, self.box.Lx, 0.0, self.box.Ly)


def _deposit(box, starts, vecs, n_grid) -> np.ndarray:
    """Exact length of straight pieces (start (n, D), vector (n, D), unwrapped) per grid box:
    every piece is cut at the grid lines it crosses and each sub-piece, which lies in one
    box, is deposited at its (wrapped) midpoint."""
    h = box.lengths / np.array(grid_shape(n_grid, box.dim)[::-1], float)
    starts = np.asarray(starts, float)
    vecs = np.asarray(vecs, float)
    n = starts.shape[0]
    ts = [np.zeros(n), np.ones(n)]
    segs = [np.arange(n), np.arange(n)]
    for ax in range(box.dim):
        a = np.floor(starts[:, ax] / h[ax])
        b = np.floor((starts[:, ax] + vecs[:, ax]) / h[ax])
        lo = np.minimum(a, b).astype(np.int64)
        k = np.abs(b - a).astype(np.int64)
        e = np.repeat(np.arange(n), k)
        m = lo[e] + 1 + (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k))
        ts.append(np.clip((m * h[ax] - starts[e, ax]) / vecs[e, ax], 0.0, 1.0))
        segs.append(e)
    t = np.concatenate(ts)
    e = np.concatenate(segs)
    o = np.lexsort((t, e))
    t, e = t[o], e[o]
    same = e[1:] == e[:-1]
    t1, t2, e = t[:-1][same], t[1:][same], e[:-1][same]
    length = np.linalg.norm(vecs, axis=1)
    mid = starts[e] + (0.5 * (t1 + t2))[:, None] * vecs[e]
    return grid_sum(box, mid, (t2 - t1) * length[e], n_grid)


def length_density_map(net, species, *, n_grid=18, source: str = "network") -> DensityMap:
    """Σ (length of ``species`` filament in each box) / box area, μm⁻¹ (3D: / box volume,
    μm⁻²; periodic).

    source="network": the load-bearing chain segments (``net.segments``); "filaments": the
    full source polylines, dangling ends included."""
    si = species_index(net, species)
    if source == "network":
        nodes, d0, sfil = net.segments
        keep = net.filament_species[sfil] == si
        starts = net.positions[nodes[keep, 0]]
        vecs = d0[keep]
    elif source == "filaments":
        fs = net.source
        ef = fs.edge_filament
        st = fs.edge_start_index
        keep = fs.species[ef] == si
        starts = fs.vertices[st[keep]]
        vecs = fs.vertices[st[keep] + 1] - starts
    else:
        raise InputError(f"source must be 'network' or 'filaments', got {source!r}")
    lengths = _deposit(net.box, starts, vecs, n_grid)
    return DensityMap(lengths / cell_measure(net.box, n_grid), net.box, net.species[si].name, float(lengths.sum()), source)


# ----------------------------------------------------------------------------- correlation
@dataclass(frozen=True)
class MapCorrelation:
    """Spatial correlation of two grid maps (Fig. 4.6).

    pearson : Pearson coefficient over the n boxes where both maps are finite.
    ci_low, ci_high : Fisher-z interval at ``confidence`` (boxes treated as independent).
    n : boxes used. distance : (k,) radial lag |Δ| (μm); function : (k,) radially averaged
    normalised cross-correlation C(|Δ|) (C(0) = pearson up to the NaN filling).
    lag_map : the maps' shape, C(Δ) with zero lag at index 0 (periodic, numpy FFT order).
    """

    pearson: float
    ci_low: float
    ci_high: float
    n: int
    confidence: float
    distance: np.ndarray
    function: np.ndarray
    lag_map: np.ndarray


def fisher_interval(rho: float, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Fisher-z confidence interval of a Pearson coefficient from n samples."""
    if n <= 3 or not np.isfinite(rho):
        return float("nan"), float("nan")
    z = np.arctanh(np.clip(rho, -1 + 1e-15, 1 - 1e-15))
    h = scipy.stats.norm.ppf(0.5 + confidence / 2) / np.sqrt(n - 3)
    return float(np.tanh(z - h)), float(np.tanh(z + h))


def correlation_function(a, b, box, *, n_bins: int | None = None):
    """Periodic normalised cross-correlation of two maps of the same shape ((ny, nx) in 2D,
    (nz, ny, nx) in 3D): returns (distance (k,) μm, radial average (k,), lag map (the maps'
    shape, zero lag at index 0)). NaN boxes count as the mean (δ = 0)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.shape != b.shape or a.ndim != box.dim:
        raise InputError(f"maps must be {box.dim}D arrays of the same shape (one axis per box dimension), "
                         f"got {a.shape} and {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 2:
        raise InputError("fewer than 2 boxes where both maps are finite")
    da = np.where(ok, a - a[ok].mean(), 0.0)
    db = np.where(ok, b - b[ok].mean(), 0.0)
    sa, sb = da[ok].std(), db[ok].std()
    if sa == 0 or sb == 0:
        raise InputError("a map is constant; its correlation is undefined")
    C = np.fft.ifftn(np.conj(np.fft.fftn(da)) * np.fft.fftn(db)).real / ok.sum() / (sa * sb)
    h = box.lengths[::-1] / np.array(a.shape, float)  # box sides in the maps' axis order
    lags = np.meshgrid(*(np.fft.fftfreq(n, 1.0 / n) * hk for n, hk in zip(a.shape, h)), indexing="ij")
    D = np.sqrt(sum(g * g for g in lags))
    step = float(h.min())
    kmax = int(np.floor(D.max() / step)) + 1 if n_bins is None else int(n_bins)
    k = np.minimum(np.rint(D / step).astype(np.int64), kmax - 1)
    cnt = np.bincount(k.ravel(), minlength=kmax)
    s = np.bincount(k.ravel(), weights=C.ravel(), minlength=kmax)
    dsum = np.bincount(k.ravel(), weights=D.ravel(), minlength=kmax)
    good = cnt > 0
    return dsum[good] / cnt[good], s[good] / cnt[good], C


def map_correlation(a, b, box, *, confidence: float = 0.95) -> MapCorrelation:
    """Pearson correlation of two maps (e.g. Γ and impurity length density) with a Fisher-z
    interval, and their spatial cross-correlation function (Fig. 4.6)."""
    a = np.asarray(getattr(a, "values", a), float)
    b = np.asarray(getattr(b, "values", b), float)
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    if n < 3:
        raise InputError(f"only {n} boxes where both maps are finite; need ≥ 3")
    x, y = a[ok], b[ok]
    if x.std() == 0 or y.std() == 0:
        raise InputError("a map is constant over the usable boxes; its correlation is undefined")
    rho = float(np.corrcoef(x, y)[0, 1])
    lo, hi = fisher_interval(rho, n, confidence)
    d, f, C = correlation_function(a, b, box)
    return MapCorrelation(rho, lo, hi, n, float(confidence), d, f, C)
