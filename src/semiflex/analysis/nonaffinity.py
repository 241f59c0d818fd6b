"""Geometric non-affinity Γ(r) of a deformation field (3.13, Figs. 3.8, 4.4; Δ(r) of Sec. 5.3).

For a pair of nodes i, j separated in the reference state by the minimum-image vector
r0 = box.minimum_image(X_j − X_i) (|r0| < min(Lx, Ly)/2, so the image is unique), the
deformed separation is r = F·r0 + u_j − u_i, with u the *non-affine* node displacements
of :class:`~semiflex.energy.model.EnergyModel` (node x = F·X + u). The rotation of the
line joining the pair, minus the rotation under F alone, is

    Δθ = θ − θ_affine = angle(F·r0 + u_j − u_i) − angle(F·r0)          (exact, any strain)

and the normalised non-affinity (3.13) is Γ(r) = ⟨Δθ²⟩(r) / γ², the average over pairs
with |r0| in a bin around r. At linear order, for the per-unit-strain fields of
:func:`~semiflex.solve.response.linear_response` (δu = ``nonaffine_per_strain``, δF = ∂F/∂γ),

    δθ − δθ_affine = r0 × (δu_j − δu_i) / |r0|²                         (exact at O(γ))

so Γ(r) = ⟨(r0 × (δu_j − δu_i))²/|r0|⁴⟩ with no finite-strain error (:func:`nonaffinity_linear`).
Δ(r) of Sec. 5.3 is ⟨Δθ²⟩ = γ² Γ(r).

Pair sampling (efficient for 10⁵ nodes). Bins are logarithmic in |r0| from ℓ_c/10 to
min(Lx, Ly)/2. Enumerating every pair up to W/2 would give ~n²/4 pairs, so each bin b is
sampled *independently*: a seeded random subset of n_b anchor nodes is drawn (numpy
``Generator``, ``seed``) with n_b chosen so that the expected number of partners in the
annulus, n_b · n · π(r_{b+1}² − r_b²)/A, reaches ``pairs_per_bin`` (capped by ``max_anchors``
and by n: small-r bins are then exhaustive); all their partners in the annulus are found
with a periodic ``scipy.spatial.cKDTree`` (``boxsize``) and ``sparse_distance_matrix``. The
work per bin is O(pairs_per_bin), independent of n. Each unordered pair may enter twice
(as (i, j) and (j, i)) when both ends are anchors; Δθ² is symmetric, so this only
re-weights. The standard error reported takes the anchors as the sampling unit
(:func:`anchor_sem`): it is the scatter of Γ between sampling seeds, not the scatter between
network realisations (run several seeds of the network for that).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from semiflex.errors import InputError

#: δF = ∂F/∂γ of simple shear along x (F = [[1, γ], [0, 1]]).
SHEAR_DF = np.array([[0.0, 1.0], [0.0, 0.0]])


def shear_rate(dim: int) -> np.ndarray:
    """δF = ∂F/∂γ = e_x e_yᵀ of simple shear along x with gradient y, (dim, dim)
    (:data:`SHEAR_DF` in 2D)."""
    dF = np.zeros((dim, dim))
    dF[0, 1] = 1.0
    return dF


# ----------------------------------------------------------------------------- helpers
def crosslink_spacing(net) -> float:
    """ℓ_c of the load-bearing network (μm, (A.9)): :meth:`semiflex.network.Network.crosslink_spacing`."""
    return net.crosslink_spacing()


def node_species_mask(net) -> np.ndarray:
    """(n_nodes, n_species) bool: node lies on a filament chain of that species (a pinned
    crosslink node belongs to both of its filaments)."""
    fil = np.repeat(np.arange(net.n_filaments), np.diff(net.filament_ptr))
    sp = net.filament_species[fil]
    out = np.zeros((net.n_nodes, len(net.species)), bool)
    out[net.filament_nodes, sp] = True
    return out


def species_index(net, species) -> int:
    """Index of a species given by name or index."""
    names = [s.name for s in net.species]
    if isinstance(species, str):
        if species not in names:
            raise InputError(f"unknown species {species!r}; the network has {names}")
        return names.index(species)
    i = int(species)
    if not 0 <= i < len(names):
        raise InputError(f"species index {i} out of range (network has {len(names)} species)")
    return i


def select_nodes(net, nodes=None, species=None) -> np.ndarray:
    """Sorted node indices: all, an explicit index/bool array, or those on a species."""
    if nodes is not None and species is not None:
        raise InputError("give nodes or species, not both")
    if species is not None:
        return np.flatnonzero(node_species_mask(net)[:, species_index(net, species)])
    if nodes is None:
        return np.arange(net.n_nodes)
    nodes = np.asarray(nodes)
    if nodes.dtype == bool:
        if nodes.shape != (net.n_nodes,):
            raise InputError("a boolean node mask must have shape (n_nodes,)")
        return np.flatnonzero(nodes)
    return np.unique(nodes.astype(np.int64))


def strain_of(F) -> float:
    """Shear strain of a simple-shear F = I + γ t nᵀ (any direction): γ = ‖F − I‖_Frobenius."""
    F = np.asarray(F, float)
    return float(np.linalg.norm(F - np.eye(F.shape[0])))


def check_field(net, u, name="u", planar: bool = True) -> np.ndarray:
    """``u`` as a checked (n_nodes, D) field of ``net``. The analyses of pair geometry (Γ(r),
    maps, buckling) are planar (``planar``: a 3D network is an InputError); the energy
    partition is not."""
    D = net.box.dim
    if planar and D != 2:
        raise InputError(f"this analysis is planar (Sec. 3.3, 5.3); a {D}D network is not supported yet")
    u = np.asarray(u, float)
    if u.shape != (net.n_nodes, D):
        raise InputError(f"{name} must have shape (n_nodes, {D}) = ({net.n_nodes}, {D}), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise InputError(f"{name} has NaN/inf entries")
    return u


def angle_deviation(r0, du, F=None, *, linear=False) -> np.ndarray:
    """Δθ = θ − θ_affine (rad) of pairs with reference separations r0 (n, D) and relative
    non-affine displacement du = u_j − u_i (n, D).

    linear=True: δθ − δθ_affine = r0 × du / |r0|² (du per unit strain; exact at O(γ)).
    Otherwise exact: angle(F r0 + du) − angle(F r0) in (−π, π]. In 3D there is no sign: the
    angle between the deformed and the affine pair vector, |r0 × du|/|r0|² and
    atan2(|a × b|, a·b) (Γ uses Δθ², the same in 2D either way).
    """
    r0 = np.asarray(r0, float)
    du = np.asarray(du, float)
    if r0.shape[-1] == 3:
        if linear:
            return np.hypot.reduce(np.cross(r0, du), axis=1) / np.einsum("ij,ij->i", r0, r0)
        a = r0 @ np.asarray(F, float).T
        b = a + du
        return np.arctan2(np.hypot.reduce(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
    if linear:
        return (r0[:, 0] * du[:, 1] - r0[:, 1] * du[:, 0]) / np.einsum("ij,ij->i", r0, r0)
    a = r0 @ np.asarray(F, float).T
    b = a + du
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = np.einsum("ij,ij->i", a, b)
    return np.arctan2(cross, dot)


def annulus_pairs(X, box, r_lo, r_hi, anchors, tree=None):
    """All pairs (anchor a, node j) with r_lo ≤ |min-image(X_j − X_a)| < r_hi.

    X : (n, D) wrapped positions; anchors : indices into X. Returns (i, j, r0 (m, D))."""
    L = box.lengths
    tree = cKDTree(X, boxsize=L) if tree is None else tree
    if len(anchors) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, box.dim))
    atree = cKDTree(X[anchors], boxsize=L)
    rec = atree.sparse_distance_matrix(tree, r_hi, output_type="ndarray")
    keep = (rec["v"] >= r_lo) & (rec["v"] < r_hi) & (rec["v"] > 0)
    i = np.asarray(anchors)[rec["i"][keep]]
    j = rec["j"][keep].astype(np.int64)
    r0 = box.minimum_image(X[j] - X[i])
    return i.astype(np.int64), j, r0


def anchor_sem(g: np.ndarray, i: np.ndarray, anchors: np.ndarray) -> float:
    """Standard error of the pair mean ⟨g⟩ = Σ_a s_a / Σ_a n_a over the drawn anchors a (s_a, n_a:
    the sum of g and the number of pairs of anchor a, anchors without pairs included): the
    ratio estimator's cluster variance, na/(na − 1) Σ_a (s_a − ⟨g⟩ n_a)² / (Σ_a n_a)².

    The pairs of one anchor share its displacement and those of its filament, so treating
    pairs as independent (the standard error before stop 36) came out 3–16× smaller than the
    scatter of Γ between sampling seeds on 3D rods; the clusters are the sampling unit."""
    anchors = np.asarray(anchors)
    pos = np.searchsorted(anchors, i)  # anchors are sorted; i holds anchor indices
    s_a = np.bincount(pos, weights=g, minlength=anchors.size)
    n_a = np.bincount(pos, minlength=anchors.size).astype(float)
    if np.count_nonzero(n_a) < 2:
        return float("nan")
    na = anchors.size
    mean = s_a.sum() / n_a.sum()
    return float(np.sqrt(na / (na - 1) * np.sum((s_a - mean * n_a) ** 2)) / n_a.sum())


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True)
class NonaffinityProfile:
    """Γ(r) (3.13) of one deformation field.

    r_edges : (n_bins + 1,) bin edges of the reference pair separation |r0|, μm (log-spaced).
    r : (n_bins,) mean |r0| of the pairs in each bin, μm (NaN for an empty bin).
    nonaffinity : (n_bins,) Γ(r) = ⟨Δθ²⟩/γ², dimensionless (rad² per unit strain²).
    sem : (n_bins,) standard error of Γ from the scatter between anchors (:func:`anchor_sem`:
        the pairs of one anchor node are one cluster; spatial correlation between anchors is
        not included). NaN with fewer than 2 anchors that have pairs.
    n_pairs, n_anchors : (n_bins,) pairs used and anchor nodes drawn per bin.
    l_c : crosslink spacing used for the bins and for r/ℓ_c, μm.
    strain : γ used for the normalisation (1.0 for per-unit-strain linear fields).
    linear : True for the linearised measure of :func:`nonaffinity_linear`.
    seed : seed of the anchor sampling.
    """

    r_edges: np.ndarray
    r: np.ndarray
    nonaffinity: np.ndarray
    sem: np.ndarray
    n_pairs: np.ndarray
    n_anchors: np.ndarray
    l_c: float
    strain: float
    linear: bool
    seed: int
    label: str = ""
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def r_over_lc(self) -> np.ndarray:
        return self.r / self.l_c

    @property
    def delta(self) -> np.ndarray:
        """Δ(r) = ⟨Δθ²⟩ = γ² Γ(r) of Sec. 5.3, rad²."""
        return self.nonaffinity * self.strain**2

    def at(self, r: float) -> float:
        """Γ at separation r (μm), log-log interpolation between bin means."""
        ok = np.isfinite(self.r) & (self.nonaffinity > 0)
        if not ok.any():
            return float("nan")
        return float(np.exp(np.interp(np.log(r), np.log(self.r[ok]), np.log(self.nonaffinity[ok]))))

    def to_dict(self) -> dict:
        return {"r_edges": self.r_edges.tolist(), "r": self.r.tolist(),
                "nonaffinity": self.nonaffinity.tolist(), "sem": self.sem.tolist(),
                "n_pairs": self.n_pairs.tolist(), "l_c": self.l_c, "strain": self.strain,
                "linear": self.linear, "seed": self.seed, "label": self.label}


def default_edges(net, l_c, n_bins=16, r_min=None, r_max=None) -> np.ndarray:
    half = 0.5 * float(net.box.lengths.min())
    r_min = 0.1 * l_c if r_min is None else float(r_min)
    r_max = half if r_max is None else float(r_max)
    if r_max > half:
        raise InputError(f"r_max = {r_max} μm exceeds min(Lx, Ly)/2 = {half} μm "
                         "(the minimum image of a pair would not be unique)")
    if not 0 < r_min < r_max:
        raise InputError(f"need 0 < r_min < r_max, got {r_min}, {r_max}")
    return np.geomspace(r_min, r_max * (1 - 1e-12), int(n_bins) + 1)


def _profile(net, u, F, strain, linear, *, l_c, n_bins, r_min, r_max, edges, pairs_per_bin,
             max_anchors, min_anchors, seed, nodes, species, label) -> NonaffinityProfile:
    u = check_field(net, u, planar=False)  # Γ(r) is defined in any D (angle_deviation)
    if not np.isfinite(strain) or strain == 0:
        raise InputError("Γ(r) needs a nonzero strain γ (the field is divided by γ²)")
    l_c = crosslink_spacing(net) if l_c is None else float(l_c)
    edges = default_edges(net, l_c, n_bins, r_min, r_max) if edges is None else np.asarray(edges, float)
    if edges.max() > 0.5 * net.box.lengths.min():
        raise InputError("bin edges beyond half the shortest box side")
    cand = select_nodes(net, nodes, species)
    if cand.size < 2:
        raise InputError("need at least 2 nodes for pair statistics")
    X = net.box.wrap(net.positions[cand])
    uc = u[cand]
    tree = cKDTree(X, boxsize=net.box.lengths)
    rng = np.random.default_rng(seed)
    n = cand.size
    cap = n if max_anchors is None else min(n, int(max_anchors))
    nb = edges.size - 1
    G = np.full(nb, np.nan)
    S = np.full(nb, np.nan)
    R = np.full(nb, np.nan)
    NP = np.zeros(nb, np.int64)
    NA = np.zeros(nb, np.int64)
    for b in range(nb):
        lo, hi = edges[b], edges[b + 1]
        if net.box.dim == 2:
            per_anchor = n * np.pi * (hi * hi - lo * lo) / net.box.area
        else:  # nodes in a spherical shell
            per_anchor = n * (4.0 * np.pi / 3.0) * (hi**3 - lo**3) / net.box.measure
        na = int(min(cap, max(min_anchors, np.ceil(pairs_per_bin / max(per_anchor, 1e-300)))))
        anchors = np.sort(rng.choice(n, size=na, replace=False)) if na < n else np.arange(n)
        i, j, r0 = annulus_pairs(X, net.box, lo, hi, anchors, tree)
        NA[b] = na
        NP[b] = i.size
        if i.size == 0:
            continue
        dth = angle_deviation(r0, uc[j] - uc[i], F, linear=linear)
        g = dth * dth / strain**2
        G[b] = g.mean()
        S[b] = anchor_sem(g, i, anchors)
        R[b] = (np.hypot(r0[:, 0], r0[:, 1]) if r0.shape[1] == 2 else np.hypot.reduce(r0, axis=1)).mean()
    return NonaffinityProfile(edges, R, G, S, NP, NA, l_c, float(strain), bool(linear), int(seed), label,
                              {"n_nodes_used": int(n), "pairs_per_bin": int(pairs_per_bin)})


def nonaffinity(net, u, F, *, strain: float | None = None, l_c: float | None = None, n_bins: int = 16,
                r_min: float | None = None, r_max: float | None = None, edges=None,
                pairs_per_bin: int = 20000, max_anchors: int | None = None, min_anchors: int = 50,
                seed: int = 0, nodes=None, species=None, label: str = "") -> NonaffinityProfile:
    """Γ(r) = ⟨(θ − θ_affine)²⟩/γ² (3.13) of a finite deformation (u, F).

    Parameters
    ----------
    net : the :class:`~semiflex.network.Network`.
    u : (n_nodes, 2) non-affine node displacements, μm (``model.displacements(x)``).
    F : (2, 2) cell deformation.
    strain : γ for the normalisation; default ‖F − I‖ (the γ of any simple shear).
    l_c : crosslink spacing, μm (default :func:`crosslink_spacing`); bins run from
        ``r_min`` = ℓ_c/10 to ``r_max`` = min(Lx, Ly)/2 in ``n_bins`` log bins unless ``edges``.
    pairs_per_bin, max_anchors, min_anchors, seed : pair sampling (module docstring).
    nodes / species : restrict both ends of every pair to these nodes / a species' nodes.
    """
    F = np.asarray(F, float)
    g = strain_of(F) if strain is None else float(strain)
    return _profile(net, u, F, g, False, l_c=l_c, n_bins=n_bins, r_min=r_min, r_max=r_max, edges=edges,
                    pairs_per_bin=pairs_per_bin, max_anchors=max_anchors, min_anchors=min_anchors,
                    seed=seed, nodes=nodes, species=species, label=label)


def nonaffinity_linear(net, du, *, l_c: float | None = None, n_bins: int = 16,
                       r_min: float | None = None, r_max: float | None = None, edges=None,
                       pairs_per_bin: int = 20000, max_anchors: int | None = None,
                       min_anchors: int = 50, seed: int = 0, nodes=None, species=None,
                       label: str = "") -> NonaffinityProfile:
    """Γ(r) at linear order from a per-unit-strain non-affine field δu/δγ (n_nodes, 2), μm
    (``linear_response(model).nonaffine_per_strain``): Γ = ⟨(r0 × (δu_j − δu_i))²/|r0|⁴⟩.

    The affine rotation δθ_aff = r0 × δF r0/|r0|² cancels exactly, so δF is not needed;
    the result is the γ → 0 limit of :func:`nonaffinity`. Other parameters as there."""
    return _profile(net, du, None, 1.0, True, l_c=l_c, n_bins=n_bins, r_min=r_min, r_max=r_max,
                    edges=edges, pairs_per_bin=pairs_per_bin, max_anchors=max_anchors,
                    min_anchors=min_anchors, seed=seed, nodes=nodes, species=species, label=label)
