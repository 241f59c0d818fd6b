"""A new energy term written once, as a parameter table with a local law, reaches every
protocol (issue 17): linear response, Newton, stress control, the labile-crosslink kinetics
and the overdamped dynamics.

The term is defined here and nowhere else: a stretching law E = (k′/2)(ℓ − ℓ0)² + (c/4)(ℓ −
ℓ0)⁴ with k′ = 2μ/ℓ0. Its harmonic part is that of a HookeanStretch with twice the modulus,
so every linear quantity has an exactly known answer: the network with HookeanStretch(2μ).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import HookeanStretch, Term, network_terms
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.solve.response import linear_response
from semiflex.units import KBT


@dataclass(frozen=True, eq=False)
class StiffQuarticStretch(Term):
    """The new term: E = (k′/2) x² + (c/4) x⁴, x = |d| − ℓ0, k′ = 2μ/ℓ0 (pN/μm), c (pN/μm³)."""

    mu: np.ndarray = None
    c: float = 0.0

    name = "stretch"

    def law(self, d, order=2):
        L0 = np.linalg.norm(self.d0[:, 0, :], axis=1)
        k = 2.0 * self.mu / L0
        v = d[:, 0, :]
        ell = np.linalg.norm(v, axis=1)
        x = ell - L0
        e = 0.5 * k * x * x + 0.25 * self.c * x**4
        if order == 0:
            return e, None, None
        d1 = k * x + self.c * x**3  # dE/dℓ
        n = v / ell[:, None]
        g = (d1[:, None] * n)[:, None, :]
        if order == 1:
            return e, g, None
        d2 = k + 3 * self.c * x * x  # d²E/dℓ²
        nn = n[:, :, None] * n[:, None, :]
        K = d2[:, None, None] * nn + (d1 / ell)[:, None, None] * (np.eye(2) - nn)
        return e, g, K[:, None, :, None, :]


def _swap(terms, c: float):
    """The network's terms with the stretch replaced by the new law (same element table)."""
    out = list(terms)
    h = out[0]
    assert isinstance(h, HookeanStretch)
    out[0] = StiffQuarticStretch(nodes=h.nodes, weights=h.weights, d0=h.d0, group=h.group, mu=h.mu, c=c)
    return out


def _doubled(terms):
    out = list(terms)
    out[0] = replace(out[0], mu=2.0 * out[0].mu)
    return out


@pytest.fixture(scope="module")
def pin_net():
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    return build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8.0),), seed=3,
                                     max_segment_lb=0, interior_nodes=1))[0]


@pytest.fixture(scope="module")
def spring_net():
    kappa = 17 * KBT
    sp = Species("actin", kappa / 0.01**2, kappa, Monodisperse(3.0))
    return build_network(NetworkSpec(Box(5.0, 5.0), (sp,), (Density(count=50),),
                                     crosslinks=CrosslinkSpec(mode="spring", k=1e3), max_segment=0.3, seed=2))[0]


def test_linear_response_newton_and_stress_control(pin_net):
    from semiflex.protocols.shear import energy_modulus
    from semiflex.solve.stress import stress_equilibrium

    new = EnergyModel(pin_net, _swap(network_terms(pin_net), c=1e4))
    ref = EnergyModel(pin_net, _doubled(network_terms(pin_net)))
    lr, lr_ref = linear_response(new), linear_response(ref)
    assert lr.G == pytest.approx(lr_ref.G, rel=1e-10)
    np.testing.assert_allclose(lr.C, lr_ref.C, rtol=0, atol=1e-10 * lr_ref.G_born)
    assert abs(lr.G - linear_response(EnergyModel(pin_net)).G) > 0.05 * lr.G  # not the Hookean network
    em = energy_modulus(new, 1e-4, method="newton")
    assert em.G == pytest.approx(lr.G, rel=1e-4)
    sigma = 1e-5 * lr.G
    r = stress_equilibrium(new, sigma * pin_net.box.Lx, tol=1e-9)
    assert r.converged and r.gamma == pytest.approx(sigma / lr.G, rel=1e-3)


def test_kinetics_and_dynamics(spring_net, pin_net):
    from semiflex.dynamics import Drag, PermanentField, drag_matrix, oscillate, relaxation_modes
    from semiflex.kinetics.equilibrium import Equilibrator
    from semiflex.kinetics.bonds import Bonds
    from semiflex.solve.stress import stress_equilibrium

    terms = _swap(network_terms(spring_net), c=1e4)
    se = Bonds(EnergyModel(spring_net, terms), active=np.random.default_rng(1).random(spring_net.n_crosslinks) < 0.85)
    x = np.random.default_rng(2).normal(size=se.n_free) * 1e-5
    F = np.array([[1.0, 1e-3], [0.0, 1.0]])
    ev = se.model.evaluate(x, F)
    # the operator path against the element tables (energy) and central differences of them
    assert ev.energy == pytest.approx(se.model.energy(x, F), rel=1e-12)
    p = np.random.default_rng(3).normal(size=se.n_free)
    h = 1e-7
    fd = (se.model.energy(x + h * p, F) - se.model.energy(x - h * p, F)) / (2 * h)
    assert float(ev.grad @ p) == pytest.approx(fd, rel=1e-5)
    eq = Equilibrator(se, control="stress", force=0.3, tol=1e-7)
    assert eq.relax().converged
    ref = stress_equilibrium(se.model, 0.3, tol=1e-9)
    assert ref.converged and eq.gamma == pytest.approx(ref.gamma, rel=1e-6)
    # overdamped dynamics: G′(ω → 0) is the static linear response of the new term's network
    m = EnergyModel(pin_net, _swap(network_terms(pin_net), c=1e4))
    D = drag_matrix(m, Drag.slender_body())
    lam = relaxation_modes(m, D, k=1)[0][0]
    o = oscillate(PermanentField(m), D, 1e-3 * lam, 1e-5, steps_per_cycle=32)
    assert o.G_storage == pytest.approx(linear_response(m).G, rel=2e-3)
