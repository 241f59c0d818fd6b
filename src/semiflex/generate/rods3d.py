"""Random straight rods in a periodic box in three dimensions, crosslinked where two rods (or
a rod and a periodic image of another) pass within a capture distance r_c of each other
(issue 18; the theory of the crossing statistics is in docs/theory_3d.md).

Two straight rods in 3D almost never intersect, so a crosslink is placed where their axes
come closest: the closest-approach points x_a(s_a) and x_b(s_b) of the two segments (image
shift n, gap g = x_a − x_b − n·L, |g| ≤ r_c). A pin joins the two rods at the midpoint of the
closest-approach segment: each rod is routed through that point (its polyline gets a vertex
there, kinked by an angle of order |g|/ℓ_c), so that both pass through one shared node and the
reference state is stress free. A spring joins the two straight rods at their closest points
with a central spring of rest length |g| (:class:`~semiflex.energy.terms.CentralCrosslinkSpring`:
only the distance is resisted, one constraint per crosslink where a pin gives three).

The search is a cell list over short pieces of the rods: every rod is cut into pieces of
length ≤ ℓ_p = max(2 r_c, L_max/64); their midpoints go into a periodic k-d tree
(``scipy.spatial.cKDTree`` with ``boxsize``), and the pairs of pieces closer than r_c + ℓ_p
are the candidates (two points at distance ≤ r_c lie in pieces whose midpoints are within
r_c + ℓ_p). Each candidate pair of rods and image is then solved exactly (closest points of
two segments, clamped to the rods), once. The cost is linear in the number of rods at fixed
density.

After the search the same steps as in 2D apply (:mod:`semiflex.generate.prune`): the
species rule, the minimum spacing along a rod, pruning of rods with < 2 crosslinks and the
cluster that wraps the box in all three directions; then the rods are kinked at the
surviving crosslinks and discretised (:func:`semiflex.generate.discretize.discretize`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError, NotRigidError
from semiflex.filaments import FilamentSet
from semiflex.generate.crossings import Crossings
from semiflex.generate.discretize import discretize
from semiflex.generate.prune import (apply_rule, enforce_min_spacing, mean_crosslink_spacing,
                                     prune_degree, spanning_cluster)
from semiflex.network import Network

__all__ = ["place_rods", "watson_directions", "find_contacts", "contact_gaps", "build_rod_network", "RodBuildReport",
           "nematic_order_3d"]

#: at most this many rod pieces go into the search (memory: ~100 bytes each)
MAX_PIECES = 50_000_000


def watson_directions(n: int, S: float, director, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) unit vectors from the Watson distribution f(u) ∝ exp(α (u·d)²) whose nematic
    order about ``director`` d is S (:func:`semiflex.theory.watson_alpha_for_order`): c = u·d
    by the inverse of its tabulated distribution function (4001 points, linear between them),
    the azimuth about d uniform."""
    from semiflex import theory

    d = np.asarray(director, float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
        raise InputError(f"the director must be a non-zero 3-vector, got {director!r}")
    d = d / np.linalg.norm(d)
    a = theory.watson_alpha_for_order(S)
    c = np.linspace(-1.0, 1.0, 4001)
    w = theory.watson_weight(c, a)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(c))])
    cos = np.interp(rng.uniform(0.0, cdf[-1], n), cdf, c)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    e1 = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    sin = np.sqrt(np.maximum(0.0, 1.0 - cos * cos))
    u = cos[:, None] * d + sin[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    return u / np.hypot.reduce(u, axis=1)[:, None]


def place_rods(box: Box, species, counts, rng: np.random.Generator, *, S: float = 0.0,
               director=(0.0, 0.0, 1.0)) -> FilamentSet:
    """Straight rods with uniform start points in the 3D ``box``, directions isotropic
    (uniform on the sphere; S = 0) or from the Watson distribution of nematic order S about
    ``director`` (:func:`watson_directions`), and lengths from each species' distribution.
    ``counts[i]`` rods of ``species[i]``. Same Generator state → identical output."""
    if box.dim != 3:
        raise InputError(f"place_rods needs a 3D box (Box(Lx, Ly, Lz)), got a {box.dim}D one")
    starts, dirs, lengths, sp = [], [], [], []
    for i, (s, n) in enumerate(zip(species, counts)):
        n = int(n)
        if n < 0:
            raise InputError(f"species {s.name!r}: rod count must be ≥ 0, got {n}")
        if n == 0:
            continue
        starts.append(rng.uniform(0.0, 1.0, size=(n, 3)) * box.lengths)
        if S == 0.0:
            v = rng.normal(size=(n, 3))
            dirs.append(v / np.hypot.reduce(v, axis=1)[:, None])
        else:
            dirs.append(watson_directions(n, S, director, rng))
        lengths.append(s.lengths.sample(rng, n))
        sp.append(np.full(n, i))
    if not starts:
        raise InputError("the network has no rods (all counts are 0)")
    starts, dirs, lengths = np.concatenate(starts), np.concatenate(dirs), np.concatenate(lengths)
    if np.any(~np.isfinite(lengths)) or np.any(lengths <= 0):
        raise InputError("rod lengths must be positive and finite")
    verts = np.empty((2 * starts.shape[0], 3))
    verts[0::2] = box.wrap(starts)
    verts[1::2] = verts[0::2] + lengths[:, None] * dirs
    return FilamentSet(box, np.arange(0, verts.shape[0] + 1, 2), verts, np.concatenate(sp))


def _closest_points(p0, u, la, q0, v, lb):
    """Arc positions (s, t) of the closest points of the segments p0 + s·u, s ∈ [0, la] and
    q0 + t·v, t ∈ [0, lb] (u, v unit vectors; all arrays (n, 3) or (n,)). The clamped
    minimisation of Ericson, Real-Time Collision Detection (2005), Sec. 5.1.9, vectorised."""
    w = p0 - q0
    b = np.einsum("ij,ij->i", u, v)
    d = np.einsum("ij,ij->i", u, w)
    e = np.einsum("ij,ij->i", v, w)
    den = 1.0 - b * b
    par = den <= 1e-12  # (nearly) parallel: any s; take the one the clamps below give from 0
    s = np.where(par, 0.0, np.clip((b * e - d) / np.where(par, 1.0, den), 0.0, la))
    t = b * s + e
    lo, hi = t < 0.0, t > lb
    t = np.clip(t, 0.0, lb)
    s = np.where(lo | hi, np.clip(b * t - d, 0.0, la), s)
    return s, t


def find_contacts(fs: FilamentSet, capture: float) -> Crossings:
    """Every pair of distinct straight rods of ``fs`` (a 3D set of 2-vertex filaments) whose
    axes, or those of a periodic image, come within ``capture`` μm: one contact per pair and
    image, at the closest-approach points. Needs capture + piece length < half the box."""
    box = fs.box
    if box.dim != 3:
        raise InputError("find_contacts needs rods in a 3D box")
    if not np.all(np.diff(fs.vertex_ptr) == 2):
        raise InputError("find_contacts handles straight rods (two vertices each)")
    rc = float(capture)
    if not (math.isfinite(rc) and rc > 0):
        raise InputError(f"the capture distance r_c must be a positive length in μm, got {capture!r}")
    ptr = fs.vertex_ptr
    p0 = fs.vertices[ptr[:-1]]
    L = fs.lengths
    u = (fs.vertices[ptr[:-1] + 1] - p0) / L[:, None]
    lp = max(2.0 * rc, float(L.max()) / 64.0)
    if rc + lp >= 0.5 * float(box.lengths.min()):
        raise InputError(f"capture distance {rc:g} μm (+ search piece {lp:.3g} μm) must stay below half "
                         f"the box side {float(box.lengths.min()):g} μm")
    npc = np.ceil(L / lp).astype(np.int64)
    if int(npc.sum()) > MAX_PIECES:
        raise InputError(f"the contact search would need {int(npc.sum()):.3g} rod pieces (at most "
                         f"{MAX_PIECES:.3g}): use fewer or shorter rods, or a larger capture distance")
    rod = np.repeat(np.arange(fs.n_filaments), npc)
    k = np.arange(rod.size) - np.repeat(np.cumsum(npc) - npc, npc)
    piece = L[rod] / npc[rod]
    mid = p0[rod] + ((k + 0.5) * piece)[:, None] * u[rod]  # unwrapped
    from scipy.spatial import cKDTree  # the search only: kept off the 2D import path

    tree = cKDTree(box.wrap(mid), boxsize=box.lengths)
    pairs = tree.query_pairs(rc + float(piece.max()), output_type="ndarray")
    if pairs.size == 0:
        return Crossings(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0),
                         np.zeros((0, 3), np.int64))
    i, j = pairs[:, 0], pairs[:, 1]
    sw = rod[i] > rod[j]
    i, j = np.where(sw, j, i), np.where(sw, i, j)
    a, b = rod[i], rod[j]
    # the image of b's piece nearest to a's: x_a = x_b + n·L
    n_img = np.rint((mid[i] - mid[j]) / box.lengths).astype(np.int64)
    # a rod meets its own periodic image (n ≠ 0) only if it is long; pieces of one rod in one
    # image are neighbours, not contacts. (a, a, n) and (a, a, −n) are one contact: keep n > 0
    same = a == b
    nz = np.any(n_img != 0, axis=1)
    first_nz = n_img[np.arange(n_img.shape[0]), np.argmax(n_img != 0, axis=1)]
    flip = same & nz & (first_nz < 0)
    i, j = np.where(flip, j, i), np.where(flip, i, j)
    n_img = np.where(flip[:, None], -n_img, n_img)
    keep = ~same | nz
    i, j, a, b, n_img = i[keep], j[keep], a[keep], b[keep], n_img[keep]
    # one contact per (a, b, image): a packed integer key (np.unique on rows sorts void
    # records, 7.6 s of 17 for 1e5 rods)
    K = int(np.abs(n_img).max()) if n_img.size else 0
    B = 2 * K + 1
    N = fs.n_filaments
    if float(N) * N * B**3 >= 2.0**62:
        raise InputError(f"{N} rods with image shifts up to {K}: too many to index")
    key = a * N + b
    for col in range(3):
        key = key * B + (n_img[:, col] + K)
    _, first = np.unique(key, return_index=True)
    a, b, n_img = a[first], b[first], n_img[first]
    q0 = p0[b] + n_img * box.lengths
    s, t = _closest_points(p0[a], u[a], L[a], q0, u[b], L[b])
    gap = (p0[a] + s[:, None] * u[a]) - (q0 + t[:, None] * u[b])
    near = np.hypot.reduce(gap, axis=1) <= rc
    c = Crossings(a[near], b[near], s[near], t[near], n_img[near])
    return c.subset(np.lexsort((c.sb, c.sa, c.fb, c.fa)))


def nematic_order_3d(directions: np.ndarray, director=None) -> float:
    """The order of unit vectors (N, 3) from Q = ⟨(3 n n − I)/2⟩: about ``director`` (3,),
    d·Q·d = ⟨P2(n·d)⟩, the S a build targets (negative for rods perpendicular to d, down to
    −1/2); without one, Q's largest eigenvalue (0 isotropic up to sampling, ~1/√N; 1 all
    parallel; it is not the target's S for S < 0: −0.3 measured as +0.21)."""
    n = np.asarray(directions, float)
    if n.shape[0] == 0:
        return float("nan")
    Q = 1.5 * np.einsum("ni,nj->ij", n, n) / n.shape[0] - 0.5 * np.eye(3)
    if director is not None:
        d = np.asarray(director, float)
        d = d / np.linalg.norm(d)
        return float(d @ Q @ d)
    return float(np.linalg.eigvalsh(Q)[-1])


@dataclass(frozen=True)
class RodBuildReport:
    """What the 3D build did. l_c: mean crosslink spacing of all contacts (before the species
    rule, spacing rule and pruning; compare docs/theory_3d.md), μm; l_c_network after;
    removed: counts per rule; density: placed rod length per volume, μm⁻²; S_measured: the
    3D nematic order of the placed rods."""

    n_placed: int
    n_contacts: int
    capture: float
    density: float
    l_c: float
    l_c_network: float
    removed: dict
    S_measured: float
    crosslinks_per_filament: float
    mean_length: float

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


def contact_gaps(fs: FilamentSet, c: Crossings) -> np.ndarray:
    """(n, 3) gap vectors x_a(s_a) − x_b(s_b) − shift·L of contacts on straight rods, μm."""
    return fs.point_at(c.fa, c.sa) - fs.point_at(c.fb, c.sb) - c.shift * fs.box.lengths


def contact_midpoints(fs: FilamentSet, c: Crossings) -> tuple[np.ndarray, np.ndarray]:
    """The midpoints of the contacts ``c`` (where their pins sit), in rod a's frame and in rod
    b's, (n, 3) each, μm."""
    m = fs.point_at(c.fa, c.sa) - 0.5 * contact_gaps(fs, c)
    return m, m - c.shift * fs.box.lengths


def _kinked(fs: FilamentSet, cr: Crossings) -> tuple[FilamentSet, Crossings]:
    """Rods routed through the midpoints of the contacts ``cr`` (one polyline vertex per
    contact end, the rod's own start and end kept), and the same crosslinks on the kinked
    polylines, whose two points now coincide: x_a(s_a) = x_b(s_b) + shift·L."""
    f = np.concatenate([cr.fa, cr.fb])
    s = np.concatenate([cr.sa, cr.sb])
    pt = np.concatenate(contact_midpoints(fs, cr))
    o = np.lexsort((s, f))
    nfil = fs.n_filaments
    nv = np.bincount(f, minlength=nfil) + 2
    vptr = np.concatenate([[0], np.cumsum(nv)])
    ptr = fs.vertex_ptr
    verts = np.empty((int(vptr[-1]), 3))
    verts[vptr[:-1]] = fs.vertices[ptr[:-1]]
    verts[vptr[1:] - 1] = fs.vertices[ptr[:-1] + 1]
    fo = f[o]
    rank = np.arange(fo.size) - np.searchsorted(fo, fo, side="left")  # order along the rod
    vidx = np.empty(f.size, np.int64)
    vidx[o] = vptr[fo] + 1 + rank
    verts[vidx] = pt
    k = FilamentSet(fs.box, vptr, verts, fs.species)
    arc = k.vertex_arc[vidx]
    return k, Crossings(cr.fa, cr.fb, arc[:cr.n], arc[cr.n:], cr.shift)


def build_rod_network(box: Box, species, counts, capture: float, *, seed: int | None = None,
                      rng: np.random.Generator | None = None, crosslinks=None, S: float = 0.0,
                      director=(0.0, 0.0, 1.0),
                      max_segment: float | None = None, interior_nodes: int = 1,
                      max_segment_lb: float = 1.0, max_elements_lb: int = 12, meta: dict | None = None,
                      min_elements_lb: int = 4  # generate.DEFAULT_MIN_ELEMENTS_LB
                      ) -> tuple[Network, RodBuildReport]:
    """A random network of straight rods in the 3D ``box`` (``counts[i]`` rods of
    ``species[i]``; isotropic, or of nematic order S about ``director``: :func:`place_rods`),
    pinned where two rods pass within ``capture`` μm (module docstring).
    ``crosslinks`` (a :class:`~semiflex.generate.CrosslinkSpec`): pins at the contact midpoints
    or central springs of stiffness k and rest length the contact distance (springs need
    ``max_segment``); its min_spacing (pins) and forbidden pairs apply. The discretisation settings are those of the 2D builder.
    ``meta``: entries added to the network's meta (e.g. the seed and counts of a NetworkSpec).
    Raises NotRigidError if no cluster wraps the box in all three directions."""
    from semiflex.generate import CrosslinkSpec, bending_length_segment

    xl = CrosslinkSpec() if crosslinks is None else crosslinks
    if xl.mode == "spring" and max_segment is None:
        raise InputError("a spring network needs max_segment (uniform segments, Sec. 6.2.1)")
    species = tuple(species)
    rng = np.random.default_rng(seed) if rng is None else rng
    fs = place_rods(box, species, counts, rng, S=S, director=director)
    from semiflex.generate import _warn_long_filaments  # (the package imports this module lazily)

    _warn_long_filaments(fs)
    c = find_contacts(fs, capture)
    n = fs.n_filaments
    removed = {}
    n_contacts = c.n
    l_c_all, _ = mean_crosslink_spacing(c, n, contact_midpoints(fs, c))
    c, removed["crosslinks_forbidden_pair"] = apply_rule(c, fs.species, xl.allowed_matrix(species))
    if xl.mode == "pin":
        c, removed["crosslinks_min_spacing"] = enforce_min_spacing(c, xl.min_spacing)
    else:
        removed["crosslinks_min_spacing"] = 0
    c, alive, removed["filaments_lt2_crosslinks"] = prune_degree(c, n)
    span, nclus = spanning_cluster(c, alive)
    if not span.any():
        raise NotRigidError(f"no cluster of crosslinked rods wraps the periodic box in all three "
                            f"directions ({int(alive.sum())} of {n} rods have ≥ 2 crosslinks): the "
                            "network is below rigidity percolation and its shear modulus is G = 0. "
                            "Increase the density or the capture distance.")
    removed["filaments_nonspanning"] = int(alive.sum() - span.sum())
    removed["clusters_nonspanning"] = nclus
    c = c.subset(span[c.fa] & span[c.fb])
    l_c_net, _ = mean_crosslink_spacing(c, n, contact_midpoints(fs, c))
    if xl.mode == "pin":
        kfs, kc, r0 = (*_kinked(fs, c), None)
    else:  # straight rods; a central spring of rest length |g| at each contact
        kfs, kc, r0 = fs, c, -contact_gaps(fs, c)
        if np.any(~(np.hypot.reduce(r0, axis=1) > 1e-9)):
            raise InputError("two rods touch exactly (distance < 1e-9 μm): a spring of that rest "
                             "length has no direction; use pins, or another seed")
    meta = {**(meta or {}), "source": "rods3d", "capture": float(capture), "S": float(S),
            "director": [float(v) for v in np.asarray(director, float)],
            "discretization": {"max_segment": max_segment, "interior_nodes": int(interior_nodes),
                               "max_segment_lb": float(max_segment_lb), "max_elements_lb": int(max_elements_lb),
                               "min_elements_lb": int(min_elements_lb)},
            "crosslinks": {"mode": xl.mode, "k": float(xl.k), "min_spacing": float(xl.min_spacing),
                           "forbidden": [list(p) for p in xl.forbidden]}}
    net = discretize(kfs, species, kc, span, mode=xl.mode, max_segment=max_segment,
                     interior_nodes=int(interior_nodes), meta=meta, k=xl.k,
                     lb_segment=(bending_length_segment(species, max_segment_lb, np.unique(fs.species[span]))
                                 if xl.mode == "pin" else None),
                     lb_max_elements=int(max_elements_lb), xl_r0=r0,
                     lb_min_elements=int(min_elements_lb),
                     lb_min_length=float(xl.min_spacing) if xl.mode == "pin" else 0.0)
    rep = RodBuildReport(n_placed=n, n_contacts=n_contacts, capture=float(capture),
                         density=float(fs.lengths.sum() / box.measure), l_c=float(l_c_all),
                         l_c_network=float(l_c_net), removed=removed,
                         S_measured=nematic_order_3d(fs.directions()[np.asarray(fs.species) == 0], director),
                         crosslinks_per_filament=float(2 * c.n / max(1, int(span.sum()))),
                         mean_length=float(fs.lengths.mean()))
    return net, rep
