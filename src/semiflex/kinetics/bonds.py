"""The labile crosslinks of a spring network: bond states held by the energy model.

A labile crosslink site is an element of the model's crosslink term whose ``active`` flag
(bonded or open) and rest state change during a run: the rest vector ``d0`` = r0 of a
zero-rest-length spring (:class:`~semiflex.energy.terms.CrosslinkSpring`, the planar
networks), or the rest length ``rest`` = ℓ0 of a central spring
(:class:`~semiflex.energy.terms.CentralCrosslinkSpring`, 3D rods joined across their gap). :class:`Bonds` reads them from the model and
writes them with :meth:`~semiflex.energy.model.EnergyModel.set_parameters`, so the one
energy engine evaluates the network in every state (any filament law: entropic stretching
with labile crosslinks is the same code path), and the model's ``version`` counts the
changes. A site rebound at a deformed state gets the rest state at which its force is zero
there: r0 = −F⁻¹ W·u (Sec. 6.2.1), or ℓ0 = the spring's current length.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from semiflex.energy.model import EnergyModel, affine
from semiflex.energy.terms import CentralCrosslinkSpring, CrosslinkSpring
from semiflex.errors import InputError

__all__ = ["Bonds"]


class Bonds:
    """Bond states of the crosslink springs of ``model``.

    Parameters
    ----------
    model : an :class:`EnergyModel` of a ``crosslink_mode == "spring"`` network (2D or 3D) with
        a :class:`CrosslinkSpring` or :class:`CentralCrosslinkSpring` term named "crosslink"
        (any filament terms). It is not changed: the states live in a copy (:attr:`model`,
        sharing its Hessian pattern).
    active : (n_xl,) initial bond states (default: the model's crosslink term's).
    r0 : the initial rest states (default the term's): (n_xl, D) rest vectors, μm, of
        zero-rest-length springs; (n_xl,) rest lengths ℓ0, μm, of central springs (:attr:`central`).
    """

    def __init__(self, model: EnergyModel, active=None, r0=None):
        if model.network.crosslink_mode != "spring":
            raise InputError("labile crosslinks need a spring-crosslinked network (crosslinks.mode = 'spring')")
        names = [t.name for t in model.terms]
        if names.count("crosslink") != 1:
            raise InputError(f"labile crosslinks need one crosslink term, the model has {names}")
        xl = model.term("crosslink")
        if type(xl) not in (CrosslinkSpring, CentralCrosslinkSpring):
            raise InputError("labile crosslinks need crosslink springs (CrosslinkSpring or CentralCrosslinkSpring), "
                             f"got {type(xl).__name__}")
        self.base = model
        self.reference = xl  # the sites as built (their r0 is the network's)
        #: True for central springs (rest lengths), False for zero-rest-length ones (rest vectors)
        self.central = type(xl) is CentralCrosslinkSpring
        self.model = model.with_terms(model.terms)
        n, D = xl.n_elements, model.dim
        self.dim = D
        act = xl.active if active is None else np.asarray(active, bool)
        rr = (xl.rest if self.central else xl.d0[:, 0, :]) if r0 is None else np.asarray(r0, float)
        shape = (n,) if self.central else (n, D)
        if act.shape != (n,) or rr.shape != shape:
            raise InputError(f"bond states need shapes ({n},) and {shape}")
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
        """The rest states (μm, read-only): (n_xl, D) rest vectors r0 of zero-rest-length
        springs, (n_xl,) rest lengths ℓ0 of central springs."""
        t = self.model.term("crosslink")
        return t.rest if self.central else t.d0[:, 0, :]

    @property
    def d0(self) -> np.ndarray:
        """(n_xl, D) reference vectors of the bond vectors r = F·d0 + W·u, μm (the rest vectors
        r0 of zero-rest-length springs; the fixed gaps c_b − c_a of central ones)."""
        return self.model.term("crosslink").d0[:, 0, :]

    @property
    def k(self) -> np.ndarray:
        """(n_xl,) spring constants, pN/μm."""
        return self.model.term("crosslink").k

    # ------------------------------------------------------------------ changes
    def set(self, i, *, active=None, r0=None) -> None:
        """Set the state (``active``) and/or rest state (``r0``: a rest vector, (D,) or (m, D) μm,
        or a central spring's rest length, μm) of the site(s) ``i`` in the model."""
        values = {}
        if active is not None:
            values["active"] = active
        if r0 is not None and self.central:
            values["rest"] = np.asarray(r0, float)
        elif r0 is not None:
            values["d0"] = np.asarray(r0, float).reshape(-1, 1, self.dim) if np.ndim(i) else np.asarray(r0, float)
        if values:
            self.model.set_parameters("crosslink", i, **values)

    def copy_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.active.copy(), self.r0.copy()

    def set_state(self, active, r0) -> None:
        if self.central:
            self.model.set_parameters("crosslink", None, active=np.asarray(active, bool),
                                      rest=np.asarray(r0, float))
            return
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
        """(n_xl, D) r = F·d0 + W·u of every site (open ones too), μm."""
        return (self._Bx @ np.asarray(x, float)).reshape(-1, self.dim) + affine(np.asarray(F, float), self.d0)

