"""Elastic force fields of a sheared network for the overdamped integrator.

A field gives, at non-affine displacements x (n_free,) and simple shear γ
(F = I + γ e_x e_yᵀ, Lees–Edwards):

* ``evaluate(x, γ)`` → the model's :class:`~semiflex.energy.model.Evaluation` at
  F = I + γ e_x e_yᵀ (``grad`` ∂E/∂x pN, ``dE_dgamma`` ∂E/∂γ pN·μm, ``energy`` pN·μm);
* ``jacobian(x, γ)`` → (E_xx CSR, E_xγ (n_free,), E_γγ) — the exact second derivatives;
* ``version`` — an integer that changes whenever the energy function itself changes (a
  crosslink broke or bound: the model's parameter version), so the integrator knows its
  factorisation is stale.

:class:`PermanentField` wraps an :class:`~semiflex.energy.model.EnergyModel` (pins or
permanent springs). :class:`LabileField` holds the bond states of the model's crosslink
springs (:class:`~semiflex.kinetics.bonds.Bonds`) and runs Bell's-law breaking and
rebinding (Chapter 6) in physical time alongside the dynamics: in a step of length Δt every
bonded site breaks with probability 1 − exp(−k_off(f) Δt), k_off(f) = k0 exp(f δ/k_BT)
(6.13), and every open site binds with probability 1 − exp(−k_on Δt), at zero force (rest
vector set to its current separation, Sec. 6.2.1). The probabilities use the forces at the
start of the step (first-order operator splitting), so Δt must keep them small: the
largest per-step probability is tracked in ``max_probability``.
"""

from __future__ import annotations

import numpy as np

from semiflex.box import simple_shear
from semiflex.errors import InputError

__all__ = ["PermanentField", "LabileField"]

_SHEAR = 1  # F01 in the row-major flattening of F


class PermanentField:
    """E(x, γ) of an :class:`~semiflex.energy.model.EnergyModel` under simple shear."""

    def __init__(self, model):
        self.model = model
        self.n_free = model.n_free
        self.area = model.area
        self.Ly = float(model.network.box.Ly)
        self.dof_map = model.dof_map
        self.dim = int(getattr(model, "dim", 2))
        # the stretching modulus μ of the species (every stretch law has one, entropic too)
        self.force_scale = float(max(sp.mu for sp in model.network.species))

    @property
    def version(self) -> int:
        return self.model.version

    def evaluate(self, x, gamma):
        return self.model.evaluate(x, simple_shear(gamma, self.dim))

    def jacobian(self, x, gamma):
        H, HuF, HFF = self.model.second_derivatives(x, simple_shear(gamma, self.dim))
        return H, HuF[:, _SHEAR], float(HFF[_SHEAR, _SHEAR])

    def partition(self, x, gamma) -> dict:
        return self.model.partition(x, simple_shear(gamma, self.dim))


class LabileField:
    """Spring-crosslinked network whose crosslinks break and rebind in physical time.

    Parameters
    ----------
    bonds : the :class:`~semiflex.kinetics.bonds.Bonds` of the network (its model's crosslink
        states and rest vectors change in place).
    kinetics : a :class:`~semiflex.kinetics.bell.Kinetics`; ``p_off`` = k0 and ``p_on`` =
        k_on are rates in 1/s here, ``delta`` and ``kBT`` as in Bell's law.
    rng : numpy Generator (seeded by the caller for reproducible runs).
    """

    def __init__(self, bonds, kinetics, rng: np.random.Generator):
        self.bonds = bonds
        self.kinetics = kinetics
        self.rng = rng
        self.n_free = bonds.n_free
        self.area = bonds.model.area
        self.Ly = float(bonds.network.box.Ly)
        self.dof_map = bonds.dof_map
        self.dim = bonds.dim
        self.force_scale = float(max(sp.mu for sp in bonds.network.species))
        self.max_probability = 0.0
        self.n_breaks = 0
        self.n_binds = 0

    @classmethod
    def unloaded(cls, model, kinetics, rng: np.random.Generator) -> "LabileField":
        """All sites at their reference rest vectors, each bonded with the unloaded stationary
        probability k_on/(k_on + k_off) — a stress-free start in the kinetic steady state."""
        from semiflex.kinetics.bonds import Bonds

        bonds = Bonds(model)
        bonds.set_state(rng.random(bonds.n_sites) < kinetics.bonded_fraction_unloaded, bonds.r0)
        return cls(bonds, kinetics, rng)

    @property
    def model(self):
        """The EnergyModel with the current bond states."""
        return self.bonds.model

    @property
    def version(self) -> int:
        return self.bonds.model.version

    @property
    def bonded_fraction(self) -> float:
        return float(self.bonds.active.mean()) if self.bonds.n_sites else 0.0

    def evaluate(self, x, gamma):
        return self.bonds.model.evaluate(x, simple_shear(gamma, self.dim))

    def jacobian(self, x, gamma):
        H, HuF, HFF = self.model.second_derivatives(x, simple_shear(gamma, self.dim))
        return H, HuF[:, _SHEAR], float(HFF[_SHEAR, _SHEAR])

    def partition(self, x, gamma) -> dict:
        return self.model.partition(x, simple_shear(gamma, self.dim))

    def kinetic_step(self, x, gamma, dt: float) -> int:
        """Break and rebind sites over a time step dt (s) with the forces at (x, γ); returns
        the number of sites that changed state."""
        se = self.bonds
        if dt <= 0:
            raise InputError(f"time step must be positive, got {dt!r}")
        F = simple_shear(gamma, self.dim)
        r = se.spring_vectors(x, F)
        if se.central:  # |f| = k | |r| − ℓ0 | (springs with rest lengths: 3D rods)
            f = se.k * np.abs(np.linalg.norm(r, axis=1) - se.r0)
        else:
            f = se.k * (np.hypot(r[:, 0], r[:, 1]) if self.dim == 2 else np.linalg.norm(r, axis=1))
        k_off = self.kinetics.off_rates(f)
        p = np.where(se.active, -np.expm1(-k_off * dt), -np.expm1(-self.kinetics.p_on * dt))
        self.max_probability = max(self.max_probability, float(p.max(initial=0.0)))
        flip = self.rng.random(p.size) < p
        if not np.any(flip):
            return 0
        brk = flip & se.active
        bind = flip & ~se.active
        active = se.active.copy()
        r0 = se.r0.copy()
        if np.any(bind) and se.central:  # bind at zero force: the rest length it has now
            r0[bind] = np.linalg.norm(r[bind], axis=1)
        elif np.any(bind):
            # bind at zero force: F·r0 + W·u = 0  →  r0 = −F⁻¹ (W·u)
            wu = r[bind] - (F @ r0[bind].T).T
            r0[bind] = -np.linalg.solve(F, wu.T).T
        active[brk] = False
        active[bind] = True
        se.set_state(active, r0)  # one parameter change (one version) per step
        self.n_breaks += int(brk.sum())
        self.n_binds += int(bind.sum())
        return int(flip.sum())
