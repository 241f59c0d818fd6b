"""Energy terms as parameter tables with a local law (the OpenMM-force pattern).

Every term owns arrays over its elements: ``nodes`` (n_el, m) node indices, ``weights``
(n_el, V, m) and ``d0`` (n_el, V, D) — D = 2, or 3 for a network in a periodic cube —
such that the element's V bond vectors are

    d[e, v] = F · d0[e, v] + Σ_m weights[e, v, m] · u[nodes[e, m]]            (docs/architecture.md)

i.e. linear in the non-affine displacements u and in the cell deformation F. A term only
implements its scalar law: energy, ∂E/∂d and ∂²E/∂d² per element, given d. The model
(:mod:`semiflex.energy.model`) lifts these to the flat DOF vector, so gradients and sparse
Hessians of all terms come from one assembly routine. ``group`` (n_el,) labels each
element for the energy partition (the species of its filament, or −1 for crosslinks).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from semiflex.errors import InputError, NumericalError


def _ro(a, dtype=float):
    a = np.ascontiguousarray(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Term:
    """Base: the geometry table. Subclasses add parameters and ``law``."""

    nodes: np.ndarray
    weights: np.ndarray
    d0: np.ndarray
    group: np.ndarray

    name = "term"

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", _ro(self.nodes, np.int64))
        object.__setattr__(self, "weights", _ro(self.weights))
        object.__setattr__(self, "d0", _ro(self.d0))
        object.__setattr__(self, "group", _ro(self.group, np.int64))
        n, m = self.nodes.shape
        if (self.weights.ndim != 3 or self.d0.ndim != 3 or self.weights.shape[0] != n or self.weights.shape[2] != m
                or self.d0.shape[:2] != (n, self.weights.shape[1]) or self.d0.shape[2] not in (2, 3)):
            raise InputError(f"{self.name}: inconsistent element table shapes {self.nodes.shape}, "
                             f"{self.weights.shape}, {self.d0.shape}")

    @property
    def n_elements(self) -> int:
        return int(self.nodes.shape[0])

    def law(self, d: np.ndarray, order: int = 2):
        """Return (energy (n,), dE/dd (n, V, D) or None, d²E/dd² (n, V, D, V, D) or None)."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class HookeanStretch(Term):
    """Stretching Σ k/2 (|d| − ℓ0)², k = μ/ℓ0 per segment (2.13, 2.25). Parameters:
    ``mu`` (n,) stretching modulus (pN) of the filament, ℓ0 = |d0| (μm)."""

    mu: np.ndarray = None

    name = "stretch"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "mu", _ro(self.mu))

    @cached_property
    def rest_length(self) -> np.ndarray:
        """ℓ0 = |d0| (n,), μm (computed once per term: its arrays are read-only)."""
        return _ro(_length(self.d0[:, 0, :]))

    @cached_property
    def spring_constant(self) -> np.ndarray:
        """k = μ/ℓ0 (n,), pN/μm."""
        return _ro(self.mu / self.rest_length)

    def law(self, d, order=2):
        L0 = self.rest_length
        k = self.spring_constant
        v = d[:, 0, :]
        ell = _length(v)
        ext = ell - L0
        e = 0.5 * k * ext * ext
        if order == 0:
            return e, None, None
        if order == 1:
            return e, ((k * ext) / ell)[:, None, None] * v[:, None, :], None
        nhat = v / ell[:, None]
        g = (k * ext)[:, None, None] * nhat[:, None, :]
        # K = k [ (1 − ℓ0/ℓ) I + (ℓ0/ℓ) n̂ n̂ᵀ ]
        a = k * (1.0 - L0 / ell)
        b = k * L0 / ell
        K = b[:, None, None] * nhat[:, :, None] * nhat[:, None, :]
        for i in range(v.shape[1]):
            K[:, i, i] += a
        return e, g, K[:, None, :, None, :]


@dataclass(frozen=True, eq=False)
class Bending(Term):
    """Bending Σ κ/(2 ℓ̄) (θ − θ0)² over consecutive segment pairs (2.25), ℓ̄ = (|d0_1| +
    |d0_2|)/2, θ0 the reference angle (0 for straight filaments). Parameter ``kappa`` (n,)
    bending modulus, pN·μm².

    * 2D: the signed turning angle θ = atan2(d1 × d2, d1 · d2) — smooth at θ = 0, unlike the
      arccos form (2.1–2.6).
    * 3D: the angle between the segments, θ = atan2(|d1 × d2|, d1 · d2) ∈ [0, π]. θ itself has
      a cone point at θ = 0, but θ² is smooth there: the energy is written as a function of
      c = cos θ = d1·d2/(|d1||d2|), E = (k_b/2) g(c), g(c) = (arccos c − θ0)², whose derivatives
      g′ = −2(θ − θ0)/sin θ and g″ = 2[sin θ − (θ − θ0) cos θ]/sin³ θ are evaluated by their
      Taylor series in θ² for θ0 = 0 and θ < 0.1 (no division by |d1 × d2|; finite and exact to
      round-off at θ = 0), and ∇c, ∇²c are those of the unit vectors. A reference angle below
      :data:`STRAIGHT_3D` (1e-8 rad: the round-off of the segment vectors of a straight rod)
      counts as straight, θ0 = 0. A bent reference (θ0 > 0) has a genuine kink at θ = 0 and at
      θ = π, where the law refuses the state (NumericalError)."""

    kappa: np.ndarray = None

    name = "bend"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "kappa", _ro(self.kappa))

    @cached_property
    def stiffness(self) -> np.ndarray:
        """k_b = κ/ℓ̄, pN·μm."""
        l1 = _length(self.d0[:, 0])
        l2 = _length(self.d0[:, 1])
        return _ro(self.kappa / (0.5 * (l1 + l2)))

    @cached_property
    def curved(self) -> bool:
        """True if any element has a bent reference (θ0 ≠ 0)."""
        return bool(np.any(self.theta0 != 0))

    @cached_property
    def theta0(self) -> np.ndarray:
        if self.d0.shape[2] == 3:
            th0 = _angle_3d(self.d0[:, 0], self.d0[:, 1])
            return _ro(np.where(th0 < STRAIGHT_3D, 0.0, th0))
        return _ro(_turning_angle(self.d0[:, 0], self.d0[:, 1]))

    def law(self, d, order=2):
        if d.shape[2] == 3:
            return self._law_3d(d, order)
        kb = self.stiffness
        d1, d2 = d[:, 0, :], d[:, 1, :]
        dth = _turning_angle(d1, d2)
        if self.curved:
            # wrap θ − θ0 into [−π, π] where it left it (a straight reference never does:
            # atan2 is in [−π, π], and wrapping every angle would cost small angles their
            # relative precision: mod(θ + π) − π has an absolute error of an ulp of π)
            dth = dth - self.theta0
            out = np.abs(dth) > np.pi
            if np.any(out):
                dth[out] = np.mod(dth[out] + np.pi, 2 * np.pi) - np.pi
        e = 0.5 * kb * dth * dth
        if order == 0:
            return e, None, None
        r1 = d1[:, 0] ** 2 + d1[:, 1] ** 2
        r2 = d2[:, 0] ** 2 + d2[:, 1] ** 2
        # θ = φ(d2) − φ(d1), ∇φ(d) = (−d_y, d_x)/|d|²; the gradient written entry by entry
        # (no stacked temporaries: the kinetics evaluate it once or twice per event)
        c = kb * dth
        c1 = c / r1
        c2 = c / r2
        g = np.empty(d.shape)
        g[:, 0, 0] = c1 * d1[:, 1]
        g[:, 0, 1] = -c1 * d1[:, 0]
        g[:, 1, 0] = -c2 * d2[:, 1]
        g[:, 1, 1] = c2 * d2[:, 0]
        if order == 1:
            return e, g, None
        g1 = np.stack([d1[:, 1], -d1[:, 0]], axis=1) / r1[:, None]
        g2 = np.stack([-d2[:, 1], d2[:, 0]], axis=1) / r2[:, None]
        gth = np.stack([g1, g2], axis=1)  # (n, 2, 2)
        K = kb[:, None, None, None, None] * gth[:, :, :, None, None] * gth[:, None, None, :, :]
        # ∇²φ(d) = [[2xy, y²−x²], [y²−x², −2xy]] / |d|⁴ ; θ has −∇²φ(d1) and +∇²φ(d2)
        for v, dv, rv, sign in ((0, d1, r1, -1.0), (1, d2, r2, 1.0)):
            x, y = dv[:, 0], dv[:, 1]
            c = sign * kb * dth / (rv * rv)
            K[:, v, 0, v, 0] += c * 2 * x * y
            K[:, v, 1, v, 1] -= c * 2 * x * y
            K[:, v, 0, v, 1] += c * (y * y - x * x)
            K[:, v, 1, v, 0] += c * (y * y - x * x)
        return e, g, K

    def _law_3d(self, d, order):
        kb, th0 = self.stiffness, self.theta0
        d1, d2 = d[:, 0, :], d[:, 1, :]
        th = _angle_3d(d1, d2)
        e = 0.5 * kb * (th - th0) ** 2
        if order == 0:
            return e, None, None
        r1, r2 = _length(d1), _length(d2)
        u, v = d1 / r1[:, None], d2 / r2[:, None]
        c = np.einsum("ij,ij->i", u, v)
        gp, gpp = _bend_g_derivatives(th, th0)
        w1 = v - c[:, None] * u
        w2 = u - c[:, None] * v
        gc = np.stack([w1 / r1[:, None], w2 / r2[:, None]], axis=1)  # ∇c: (n, 2, 3)
        h = 0.5 * kb
        g = (h * gp)[:, None, None] * gc
        if order == 1:
            return e, g, None
        eye = np.eye(3)
        P1 = eye - u[:, :, None] * u[:, None, :]
        P2 = eye - v[:, :, None] * v[:, None, :]
        H11 = -(u[:, :, None] * w1[:, None, :] + w1[:, :, None] * u[:, None, :] + c[:, None, None] * P1) \
            / (r1 * r1)[:, None, None]
        H22 = -(v[:, :, None] * w2[:, None, :] + w2[:, :, None] * v[:, None, :] + c[:, None, None] * P2) \
            / (r2 * r2)[:, None, None]
        H12 = (P2 - u[:, :, None] * w2[:, None, :]) / (r1 * r2)[:, None, None]  # ∂(∂c/∂d1)/∂d2
        Hc = np.empty((d.shape[0], 2, 3, 2, 3))
        Hc[:, 0, :, 0, :], Hc[:, 1, :, 1, :] = H11, H22
        Hc[:, 0, :, 1, :], Hc[:, 1, :, 0, :] = H12, np.swapaxes(H12, 1, 2)
        K = (h * gpp)[:, None, None, None, None] * gc[:, :, :, None, None] * gc[:, None, None, :, :] \
            + (h * gp)[:, None, None, None, None] * Hc
        return e, g, K


#: reference angles (rad) below this are a straight reference (θ0 = 0) in the 3D bending law
STRAIGHT_3D = 1e-8
#: below this angle (rad) g′ and g″ of a straight reference come from their Taylor series:
#: the series' truncation (θ¹²) and the direct formulas' cancellation (ε/θ²) are both ≲ 1e-13
_BEND_SERIES_MAX = 0.1
# θ/sin θ and (sin θ − θ cos θ)/sin³ θ as polynomials in θ², from θ⁰ to θ¹⁰
_TH_OVER_SIN = (1.0, 1 / 6, 7 / 360, 31 / 15120, 127 / 604800, 73 / 3421440)
_SIN_MINUS = (1 / 3, 2 / 15, 2 / 63, 4 / 675, 2 / 2079, 2764 / 19348875)


def _bend_g_derivatives(th, th0):
    """g′(c) and g″(c) of g(c) = (arccos c − θ0)² at θ = arccos c (3D bending law)."""
    sn, cs = np.sin(th), np.cos(th)
    series = (th0 == 0.0) & (th < _BEND_SERIES_MAX)
    t2 = th * th
    gp = np.empty_like(th)
    gpp = np.empty_like(th)
    gp[series] = -2.0 * np.polynomial.polynomial.polyval(t2[series], _TH_OVER_SIN)
    gpp[series] = 2.0 * np.polynomial.polynomial.polyval(t2[series], _SIN_MINUS)
    o = ~series
    if np.any(o):
        if np.any(sn[o] <= 1e-8):
            raise NumericalError("bend (3D): a bent reference element is straight or folded back "
                                 "(θ = 0 or π): its angle energy has a kink there")
        dth = th[o] - th0[o]
        gp[o] = -2.0 * dth / sn[o]
        gpp[o] = 2.0 * (sn[o] - dth * cs[o]) / sn[o] ** 3
    return gp, gpp


def _length(v: np.ndarray) -> np.ndarray:
    """|v| of each row of v (n, D): hypot in 2D (as every stored 2D result was computed),
    the square root of the sum of squares in 3D."""
    if v.shape[1] == 2:
        return np.hypot(v[:, 0], v[:, 1])
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _angle_3d(d1, d2):
    """Angle between 3-vectors, θ = atan2(|d1 × d2|, d1 · d2) ∈ [0, π] (accurate near 0 and π)."""
    return np.arctan2(_length(np.cross(d1, d2)), np.einsum("ij,ij->i", d1, d2))


def _turning_angle(d1, d2):
    cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    dot = d1[..., 0] * d2[..., 0] + d1[..., 1] * d2[..., 1]
    return np.arctan2(cross, dot)


@dataclass(frozen=True, eq=False)
class CrosslinkSpring(Term):
    """Zero-rest-length crosslink springs Σ k/2 |r|² (2.26 with x_c0 = 0, 6.2–6.7), with
    r = F·r0 + (1−ξ_b)u_k + ξ_b u_l − (1−ξ_a)u_i − ξ_a u_j joining interpolated points
    of two segments. Parameter ``k`` (n,) pN/μm; ``active`` (n,) bool (labile crosslinks:
    an open site has no energy)."""

    k: np.ndarray = None
    active: np.ndarray = None

    name = "crosslink"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "k", _ro(self.k))
        act = np.ones(self.n_elements, bool) if self.active is None else self.active
        object.__setattr__(self, "active", _ro(act, bool))

    def law(self, d, order=2):
        k = np.where(self.active, self.k, 0.0)
        v = d[:, 0, :]
        D = v.shape[1]
        r2 = v[:, 0] ** 2 + v[:, 1] ** 2 if D == 2 else np.einsum("ij,ij->i", v, v)
        e = 0.5 * k * r2
        if order == 0:
            return e, None, None
        g = k[:, None, None] * v[:, None, :]
        if order == 1:
            return e, g, None
        K = np.zeros((k.size, 1, D, 1, D))
        for i in range(D):
            K[:, 0, i, 0, i] = k
        return e, g, K


@dataclass(frozen=True, eq=False)
class CentralCrosslinkSpring(HookeanStretch):
    """Crosslink springs with a rest length, Σ k/2 (|r| − ℓ0)² (central forces), joining
    interpolated points of two segments like :class:`CrosslinkSpring`: the crosslinks of 3D
    rods that do not touch (rest length = their distance of closest approach, ≤ the capture
    distance). Parameters ``k`` (n,) pN/μm; ``d0`` = r0, the reference vector c_b − c_a
    (μm, non-zero); ``rest`` (n,) the rest lengths ℓ0, μm (default |r0|; a labile crosslink
    rebound at a deformed state gets the length it has there); ``active`` (n,) bool (labile
    crosslinks: an open site has no energy). Implemented as Hookean stretching with μ = k ℓ0,
    under the crosslink's name; only its length is resisted, so a crosslink adds one
    constraint (a pin adds D)."""

    k: np.ndarray = None
    active: np.ndarray = None
    rest: np.ndarray = None

    name = "crosslink"

    def __post_init__(self) -> None:
        k = _ro(self.k)
        r0 = _length(np.asarray(self.d0, float)[:, 0, :])
        if np.any(~(r0 > 0)):
            raise InputError("a central crosslink spring needs a non-zero rest vector r0")
        rest = r0 if self.rest is None else np.asarray(self.rest, float)
        if rest.shape != r0.shape or np.any(~(rest > 0)):
            raise InputError(f"central crosslink springs need positive rest lengths, shape {r0.shape}")
        act = np.ones(r0.size, bool) if self.active is None else self.active
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "rest", _ro(rest))
        object.__setattr__(self, "active", _ro(act, bool))
        object.__setattr__(self, "mu", k * rest)
        super().__post_init__()

    @cached_property
    def rest_length(self) -> np.ndarray:
        """ℓ0 (n,), μm: ``rest``."""
        return self.rest

    @cached_property
    def spring_constant(self) -> np.ndarray:
        """k (n,) of the bonded sites (μ/ℓ0, the arithmetic of HookeanStretch), 0 at open ones, pN/μm."""
        k = self.mu / self.rest_length
        return _ro(k if bool(self.active.all()) else np.where(self.active, k, 0.0))


def network_terms(net) -> list[Term]:
    """The energy terms of a :class:`~semiflex.network.Network`: stretching and bending of
    every filament (species moduli; no bending for a central-force species, κ = 0), plus
    crosslink springs for spring networks."""
    terms: list[Term] = []
    mu = np.array([s.mu for s in net.species])
    kappa = np.array([s.kappa for s in net.species])
    snodes, sd0, sfil = net.segments
    sgroup = net.filament_species[sfil]
    n = snodes.shape[0]
    terms.append(HookeanStretch(nodes=snodes, weights=np.broadcast_to([[-1.0, 1.0]], (n, 1, 2)),
                                d0=sd0[:, None, :], group=sgroup, mu=mu[sgroup]))
    bnodes, bd0, bfil = net.bends
    bent = kappa[net.filament_species[bfil]] > 0  # central-force species (κ = 0) have no bending elements
    if not bent.all():
        bnodes, bd0, bfil = bnodes[bent], bd0[bent], bfil[bent]
    if bnodes.shape[0]:
        bgroup = net.filament_species[bfil]
        nb = bnodes.shape[0]
        W = np.broadcast_to([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]], (nb, 2, 3))
        terms.append(Bending(nodes=bnodes, weights=W, d0=bd0, group=bgroup, kappa=kappa[bgroup]))
    if net.crosslink_mode == "spring" and net.n_crosslinks:
        seg = net.xl_segments
        fr = net.xl_frac
        nodes = np.concatenate([snodes[seg[:, 0]], snodes[seg[:, 1]]], axis=1)
        W = np.stack([-(1 - fr[:, 0]), -fr[:, 0], 1 - fr[:, 1], fr[:, 1]], axis=1)[:, None, :]
        if np.any(net.xl_r0 != 0):  # crosslinks between rods that do not touch (3D): rest lengths
            terms.append(CentralCrosslinkSpring(nodes=nodes, weights=W, d0=net.xl_r0[:, None, :],
                                                group=np.full(net.n_crosslinks, -1), k=net.xl_k))
        else:
            terms.append(CrosslinkSpring(nodes=nodes, weights=W, d0=net.xl_r0[:, None, :],
                                         group=np.full(net.n_crosslinks, -1), k=net.xl_k))
    return terms
