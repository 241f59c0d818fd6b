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

import numpy as np

from semiflex.errors import InputError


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

    @property
    def rest_length(self) -> np.ndarray:
        return _length(self.d0[:, 0, :])

    def law(self, d, order=2):
        L0 = self.rest_length
        k = self.mu / L0
        v = d[:, 0, :]
        ell = _length(v)
        ext = ell - L0
        e = 0.5 * k * ext * ext
        if order == 0:
            return e, None, None
        nhat = v / ell[:, None]
        g = (k * ext)[:, None, None] * nhat[:, None, :]
        if order == 1:
            return e, g, None
        # K = k [ (1 − ℓ0/ℓ) I + (ℓ0/ℓ) n̂ n̂ᵀ ]
        a = k * (1.0 - L0 / ell)
        b = k * L0 / ell
        K = b[:, None, None] * nhat[:, :, None] * nhat[:, None, :]
        for i in range(v.shape[1]):
            K[:, i, i] += a
        return e, g, K[:, None, :, None, :]


@dataclass(frozen=True, eq=False)
class Bending(Term):
    """Bending Σ κ/(2 ℓ̄) (θ − θ0)² over consecutive segment pairs (2.25), with the turning
    angle θ = atan2(d1 × d2, d1 · d2) — smooth at θ = 0, unlike the arccos form (2.1–2.6).
    ℓ̄ = (|d0_1| + |d0_2|)/2, θ0 the reference angle (0 for straight filaments).
    Parameter ``kappa`` (n,) bending modulus, pN·μm²."""

    kappa: np.ndarray = None

    name = "bend"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.d0.shape[2] != 2:
            raise InputError("bend: this law is the planar turning angle; a 3D bending law is not "
                             "implemented yet")
        object.__setattr__(self, "kappa", _ro(self.kappa))

    @property
    def stiffness(self) -> np.ndarray:
        """k_b = κ/ℓ̄, pN·μm."""
        l1 = np.hypot(self.d0[:, 0, 0], self.d0[:, 0, 1])
        l2 = np.hypot(self.d0[:, 1, 0], self.d0[:, 1, 1])
        return self.kappa / (0.5 * (l1 + l2))

    @property
    def theta0(self) -> np.ndarray:
        return _turning_angle(self.d0[:, 0], self.d0[:, 1])

    def law(self, d, order=2):
        kb = self.stiffness
        d1, d2 = d[:, 0, :], d[:, 1, :]
        dth = _turning_angle(d1, d2) - self.theta0
        dth = np.mod(dth + np.pi, 2 * np.pi) - np.pi
        e = 0.5 * kb * dth * dth
        if order == 0:
            return e, None, None
        r1 = d1[:, 0] ** 2 + d1[:, 1] ** 2
        r2 = d2[:, 0] ** 2 + d2[:, 1] ** 2
        # θ = φ(d2) − φ(d1), ∇φ(d) = (−d_y, d_x)/|d|²
        g1 = np.stack([d1[:, 1], -d1[:, 0]], axis=1) / r1[:, None]
        g2 = np.stack([-d2[:, 1], d2[:, 0]], axis=1) / r2[:, None]
        gth = np.stack([g1, g2], axis=1)  # (n, 2, 2)
        g = (kb * dth)[:, None, None] * gth
        if order == 1:
            return e, g, None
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


def _length(v: np.ndarray) -> np.ndarray:
    """|v| of each row of v (n, D): hypot in 2D (as every stored 2D result was computed),
    the square root of the sum of squares in 3D."""
    if v.shape[1] == 2:
        return np.hypot(v[:, 0], v[:, 1])
    return np.sqrt(np.einsum("ij,ij->i", v, v))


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


def network_terms(net) -> list[Term]:
    """The energy terms of a :class:`~semiflex.network.Network`: stretching and bending of
    every filament (species moduli), plus crosslink springs for spring networks."""
    terms: list[Term] = []
    mu = np.array([s.mu for s in net.species])
    kappa = np.array([s.kappa for s in net.species])
    snodes, sd0, sfil = net.segments
    sgroup = net.filament_species[sfil]
    n = snodes.shape[0]
    terms.append(HookeanStretch(nodes=snodes, weights=np.broadcast_to([[-1.0, 1.0]], (n, 1, 2)),
                                d0=sd0[:, None, :], group=sgroup, mu=mu[sgroup]))
    bnodes, bd0, bfil = net.bends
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
        terms.append(CrosslinkSpring(nodes=nodes, weights=W, d0=net.xl_r0[:, None, :],
                                     group=np.full(net.n_crosslinks, -1), k=net.xl_k))
    return terms
