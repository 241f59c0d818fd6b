"""The labile crosslinks of a spring network: bond states held by the energy model.

A labile crosslink site is an element of the model's crosslink term
(:class:`~semiflex.energy.terms.CrosslinkSpring`) whose ``active`` flag (bonded or open) and
rest vector ``d0`` = r0 change during a run. :class:`Bonds` reads them from the model and
writes them with :meth:`~semiflex.energy.model.EnergyModel.set_parameters`, so the one
energy engine evaluates the network in every state (any filament law: entropic stretching
with labile crosslinks is the same code path), and the model's ``version`` counts the
changes. A site rebound at a deformed state gets r0 such that its force is zero there,
r0 = −F⁻¹ W·u (Sec. 6.2.1).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from semiflex.energy.model import EnergyModel, affine
from semiflex.energy.terms import CrosslinkSpring
from semiflex.errors import InputError

__all__ = ["Bonds"]


class Bonds:
    """Bond states of the crosslink springs of ``model``.

    Parameters
    ----------
    model : an :class:`EnergyModel` of a ``crosslink_mode == "spring"`` network (2D or 3D) with
        a :class:`CrosslinkSpring` term named "crosslink" (any filament terms). It is not
        changed: the states live in a copy (:attr:`model`, sharing its Hessian pattern).
    active : (n_xl,) initial bond states (default: the model's crosslink term's).
    r0 : (n_xl, D) initial rest vectors, μm (default: the term's d0, the network's xl_r0).
    """

    def __init__(self, model: EnergyModel, active=None, r0=None):
        if model.network.crosslink_mode != "spring":
            raise InputError("labile crosslinks need a spring-crosslinked network (crosslinks.mode = 'spring')")
        names = [t.name for t in model.terms]
        if names.count("crosslink") != 1:
            raise InputError(f"labile crosslinks need one crosslink term, the model has {names}")
        xl = model.term("crosslink")
        if type(xl) is not CrosslinkSpring:
            raise InputError("labile crosslinks need zero-rest-length crosslink springs (CrosslinkSpring)")
        self.base = model
        self.reference: CrosslinkSpring = xl  # the sites as built (their r0 is the network's)
        self.model = model.with_terms(model.terms)
        n, D = xl.n_elements, model.dim
        self.dim = D
        act = xl.active if active is None else np.asarray(active, bool)
        rr = xl.d0[:, 0, :] if r0 is None else np.asarray(r0, float)
        if act.shape != (n,) or rr.shape != (n, D):
            raise InputError(f"bond states need shapes ({n},) and ({n}, {D})")
        self.set_state(act, rr)
        self._Bx = self.model.bond_operator("crosslink")
        self._ref_model = None

    # ------------------------------------------------------------------ views
    @property
    def network(self):
        return self.model.network

    @property
    def n_free(self) -> int:
        return self.model.n_free

    @property
    def dof_map(self) -> np.ndarray:
        return self.model.dof_map

    @property
    def n_sites(self) -> int:
        return self.reference.n_elements

    @property
    def active(self) -> np.ndarray:
        """(n_xl,) bool, read-only: bonded sites."""
        return self.model.term("crosslink").active

    @property
    def r0(self) -> np.ndarray:
        """(n_xl, D) rest vectors r0 (μm, read-only)."""
        return self.model.term("crosslink").d0[:, 0, :]

    @property
    def k(self) -> np.ndarray:
        """(n_xl,) spring constants, pN/μm."""
        return self.model.term("crosslink").k

    # ------------------------------------------------------------------ changes
    def set(self, i, *, active=None, r0=None) -> None:
        """Set the state (``active``) and/or rest vector (``r0``, (D,) or (m, D) μm) of the
        site(s) ``i`` in the model."""
        values = {}
        if active is not None:
            values["active"] = active
        if r0 is not None:
            values["d0"] = np.asarray(r0, float).reshape(-1, 1, self.dim) if np.ndim(i) else np.asarray(r0, float)
        if values:
            self.model.set_parameters("crosslink", i, **values)

    def copy_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.active.copy(), self.r0.copy()

    def set_state(self, active, r0) -> None:
        self.model.set_parameters("crosslink", None, active=np.asarray(active, bool),
                                  d0=np.asarray(r0, float)[:, None, :])

    def reference_model(self) -> EnergyModel:
        """A model with every site bonded at its reference r0 (the fixed Hessian pattern with
        every spring's stiffness in it): the given model if all its springs are bonded."""
        if self._ref_model is None:
            if bool(np.all(self.reference.active)):
                self._ref_model = self.base
            else:
                terms = [t if t.name != "crosslink" else
                         dataclasses.replace(self.reference, active=np.ones(self.n_sites, bool)) for t in self.base.terms]
                self._ref_model = self.base.with_terms(terms)
        return self._ref_model

    # ------------------------------------------------------------------ geometry
    def jacobian(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Free-DOF indices and weights of site i: r_a = Σ w·x[idx_a] + (F r0)_a.
        Returns (idx (D, 4) with −1 for pinned, w (4,))."""
        nodes = self.reference.nodes[i]
        w = self.reference.weights[i, 0]
        dm = self.model.dof_map
        D = self.dim
        return np.stack([dm[D * nodes + a] for a in range(D)]), w

    def spring_vectors(self, x, F) -> np.ndarray:
        """(n_xl, D) r = F·r0 + W·u of every site (open ones too), μm."""
        return (self._Bx @ np.asarray(x, float)).reshape(-1, self.dim) + affine(np.asarray(F, float), self.r0)

