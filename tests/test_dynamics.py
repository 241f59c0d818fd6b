"""Overdamped dynamics and rheology (issue: viscous drag, oscillatory rheology).

Analytic checks: slender-body drag, the slowest bending mode of a hinged span
τ = ζ⊥ ℓ⁴/(κ π⁴) (eigenproblem and time domain), the harmonic fit; cross-checks: the
time-domain G′, G″ against the exact frequency-domain solution (R1) over decades, G′(ω→0)
against the static linear response, strain vs stress control, step strain/stress limits,
labile crosslinks' extra low-frequency dissipation.
"""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.dynamics import (Drag, LabileField, OverdampedIntegrator, PermanentField, StepLoad, drag_matrix,
                               fit_harmonics, frequency_response, oscillate, relaxation_modes, step_strain,
                               step_stress)
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import Bending, HookeanStretch
from semiflex.errors import InputError
from semiflex.solve.response import linear_response


# ------------------------------------------------------------------ drag
def test_slender_body_formula():
    d = Drag.slender_body(eta=1e-3, diameter=0.01, length=10.0)
    lg = np.log(1000.0)
    assert d.zeta_perp == pytest.approx(4 * np.pi * 1e-3 / (lg + 0.84), rel=1e-14)
    assert d.zeta_par == pytest.approx(2 * np.pi * 1e-3 / (lg - 0.20), rel=1e-14)
    assert 0.5 < d.zeta_par / d.zeta_perp < 0.7  # the slender-rod limit is 1/2
    with pytest.raises(InputError):
        Drag.slender_body(eta=-1.0)
    with pytest.raises(InputError):
        Drag.slender_body(diameter=1.0, length=2.0)  # not slender


@pytest.mark.parametrize("eta", [1e250, 1e7, 1e-300])
def test_viscosity_outside_its_range_is_refused(eta):
    """At η = 1e250 the drag overflowed inside LAPACK, which printed into the --json output, and
    the command exited 0; the viscosity now has a stated range (semiflex.limits)."""
    with pytest.raises(InputError, match="outside its stated range"):
        Drag.slender_body(eta=eta)
    Drag.slender_body(eta=1e6)
    Drag.slender_body(eta=1e-6)


@pytest.mark.parametrize("zeta", [1e300, 1e-300])
def test_friction_outside_its_range_is_refused(zeta):
    with pytest.raises(InputError, match="zeta_perp.*outside its stated range"):
        Drag(zeta_perp=zeta, zeta_par=1.0)
    with pytest.raises(InputError, match="zeta_par.*outside its stated range"):
        Drag(zeta_perp=1.0, zeta_par=zeta)


class _Chain:
    """A bare 'network' for a hand-made model: one straight filament of n segments."""

    def __init__(self, n_nodes, L):
        self.n_nodes = n_nodes
        self.filament_nodes = np.array([0])
        self.box = Box.square(4 * L)
        self.species = (Species.from_bending_length("f", 1.0, 0.05, Monodisperse(L)),)


def chain_model(n=40, L=1.0, mu=1.0, kappa=0.01, angle=0.3):
    """Straight chain of n segments of total length L along direction ``angle``."""
    t = np.array([np.cos(angle), np.sin(angle)])
    h = L / n
    seg = np.stack([np.arange(n), np.arange(1, n + 1)], axis=1)
    st = HookeanStretch(nodes=seg, weights=np.broadcast_to([[-1.0, 1.0]], (n, 1, 2)),
                        d0=np.broadcast_to(h * t, (n, 1, 2)), group=np.zeros(n, int), mu=np.full(n, mu))
    bn = np.stack([np.arange(n - 1), np.arange(1, n), np.arange(2, n + 1)], axis=1)
    be = Bending(nodes=bn, weights=np.broadcast_to([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]], (n - 1, 2, 3)),
                 d0=np.broadcast_to(h * t, (n - 1, 2, 2)), group=np.zeros(n - 1, int), kappa=np.full(n - 1, kappa))
    m = EnergyModel(_Chain(n + 1, L), terms=[st, be], pinned=0)
    end = m.dof_map[[2 * n, 2 * n + 1]]  # hinge the far end too
    return m, end, t


def test_drag_matrix_translation_forces():
    """Rigid translation along / across the filament: total drag ζ∥ L and ζ⊥ L."""
    m, _, t = chain_model(n=10, L=2.0, angle=0.7)
    drag = Drag(zeta_perp=3.0, zeta_par=1.0)
    D = drag_matrix(m, drag)
    assert abs(D - D.T).max() == 0
    n = np.array([-t[1], t[0]])
    for v, z in ((t, 1.0), (n, 3.0)):
        x = m.flatten(np.tile(v, (m.network.n_nodes, 1)))
        f = D @ x
        # the pinned node's share (half a segment) is missing from the free DOFs
        total = f.reshape(-1, 2).sum(axis=0)
        assert total == pytest.approx(z * (2.0 - 0.1) * v, rel=1e-12)
    assert np.all(np.linalg.eigvalsh(D.toarray()) > 0)


# ------------------------------------------------------------------ analytic relaxation time
def test_hinged_span_slowest_bending_mode():
    """τ = ζ⊥ ℓ⁴/(κ π⁴) for the slowest bending mode of a span hinged at both ends."""
    L, kappa, zp = 1.5, 0.02, 2e-3
    m, end, t = chain_model(n=60, L=L, kappa=kappa)
    drag = Drag(zeta_perp=zp, zeta_par=zp / 2)
    D = drag_matrix(m, drag)
    lam, V = relaxation_modes(m, D, k=3, fixed=end)
    tau = zp * L ** 4 / (kappa * np.pi ** 4)
    assert 1 / lam[0] == pytest.approx(tau, rel=2e-3)  # discretisation error ~ (π/n)²/6
    assert 1 / lam[1] == pytest.approx(tau / 16, rel=1e-2)  # second mode: (2π/ℓ)⁴
    # the mode is transverse: sin(π s/ℓ) shape
    keep = np.setdiff1d(np.arange(m.n_free), end)
    x = np.zeros(m.n_free)
    x[keep] = V[:, 0]
    u = m.displacements(x)
    s = np.linspace(0, L, 61)
    nvec = np.array([-t[1], t[0]])
    tr = u @ nvec
    shape = np.sin(np.pi * s / L)
    assert abs(np.corrcoef(tr, shape)[0, 1]) > 0.9999
    # time domain: start in the mode, integrate with BDF2, fit the exponential decay
    field = PermanentField(m)
    integ = OverdampedIntegrator(field, D, StepLoad(0.0), fixed=end, rtol=1e-8)
    integ.x[:] = 1e-3 * x / np.abs(x).max()
    amp = [integ.x @ (D @ x)]
    h = tau / 100
    for _ in range(200):
        integ.step(h)
        amp.append(integ.x @ (D @ x))
    tt = h * np.arange(201)
    rate = -np.polyfit(tt[20:], np.log(np.abs(amp[20:])), 1)[0]
    assert 1 / rate == pytest.approx(tau, rel=0.02)
    assert 1 / rate == pytest.approx(1 / lam[0], rel=2e-3)


def test_block_times_growth_and_cap():
    from semiflex.dynamics import block_times

    t = block_times(1e-3, 1.0, steps_per_block=4)
    h = np.diff(t)
    assert t[0] == 0 and t[-1] == 1.0 and np.all(h > 0)
    assert h[0] == pytest.approx(1e-3) and h[4] == pytest.approx(2e-3)
    c = block_times(1e-3, 1.0, steps_per_block=4, h_max=0.01)
    assert np.diff(c).max() <= 0.01 + 1e-15 and c[-1] == 1.0
    with pytest.raises(InputError):
        block_times(1.0, 0.5)


# ------------------------------------------------------------------ harmonic fit
def test_fit_harmonics_recovers_coefficients():
    w = 3.0
    t = np.linspace(0, 2 * 2 * np.pi / w, 257)[:-1]
    y = 0.3 + 0.01 * t + 2.0 * np.sin(w * t) - 0.5 * np.cos(w * t) + 0.1 * np.sin(3 * w * t) + 0.02 * np.cos(2 * w * t)
    H = fit_harmonics(t, y, w, 3)
    np.testing.assert_allclose(H, [2.0 - 0.5j, 0.02j, 0.1], atol=1e-12)


# ------------------------------------------------------------------ networks
@pytest.fixture(scope="module")
def net_model():
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    # two elements per crosslink span (the mesh before the ℓ_b rule): these tests check the
    # integrators and the frequency/time-domain identities, which hold on any mesh; the
    # default mesh has 3.5× the DOF and made this file 3.4× slower (docs/results_mesh.md)
    net, _ = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8.0),), seed=2,
                                       max_segment_lb=0, interior_nodes=1))
    m = EnergyModel(net)
    D = drag_matrix(m, Drag.slender_body())
    lam, _ = relaxation_modes(m, D, k=1)
    return net, m, D, lam[0]


@pytest.mark.slow
def test_frequency_domain_limits(net_model):
    net, m, D, lam = net_model
    lr = linear_response(m)
    G = frequency_response(m, D, [1e-6 * lam, 1e9 * lam])
    assert G[0].real == pytest.approx(lr.G, rel=1e-6)
    assert abs(G[0].imag) < 1e-5 * lr.G
    assert G[1].real == pytest.approx(lr.G_born, rel=1e-4)
    # G′ rises and G″ is positive (dissipation) in between
    w = np.geomspace(1e-2, 1e6, 15) * lam
    Gw = frequency_response(m, D, w)
    assert np.all(np.diff(Gw.real) > -1e-12 * lr.G_born) and np.all(Gw.imag > 0)


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_time_domain_matches_frequency_domain_over_decades(net_model):
    """Acceptance: within 2 % over ≥ 3 decades, and G′(ω→0) = static G within 1 %."""
    net, m, D, lam = net_model
    field = PermanentField(m)
    w = np.array([1e-2, 1.0, 1e2, 1e4]) * lam  # six decades
    exact = frequency_response(m, D, w)
    for wi, ex in zip(w, exact):
        o = oscillate(field, D, wi, 1e-4, steps_per_cycle=48)
        assert abs(o.G_star - ex) / abs(ex) < 0.02, (wi, o.G_star, ex)
        assert abs(o.G_loss - ex.imag) < 0.02 * abs(ex)
        assert o.transient_cycles >= 1 and o.transient_change <= 1e-3
    lr = linear_response(m)
    o0 = oscillate(field, D, 1e-3 * lam, 1e-4, steps_per_cycle=32)
    assert o0.G_storage == pytest.approx(lr.G, rel=0.01)


@pytest.mark.slow
def test_bdf2_is_second_order(net_model):
    """Halving the time step divides the error against (R1) by ~4 (measured 3.9–4.1)."""
    net, m, D, lam = net_model
    field = PermanentField(m)
    w = 100 * lam
    ex = frequency_response(m, D, [w])[0]
    err = [abs(oscillate(field, D, w, 1e-4, steps_per_cycle=n, rtol=1e-9).G_star - ex) / abs(ex)
           for n in (16, 32, 64)]
    assert 3.3 < err[0] / err[1] < 4.7 and 3.3 < err[1] / err[2] < 4.7


def test_stress_control_gives_the_same_modulus(net_model):
    net, m, D, lam = net_model
    field = PermanentField(m)
    w = 10 * lam
    ex = frequency_response(m, D, [w])[0]
    sig0 = 1e-4 * abs(ex)
    o = oscillate(field, D, w, sig0, control="stress", steps_per_cycle=48)
    assert abs(o.G_star - ex) / abs(ex) < 0.02


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_step_strain_and_step_stress_limits(net_model):
    net, m, D, lam = net_model
    lr = linear_response(m)
    field = PermanentField(m)
    r = step_strain(field, D, 1e-4, t_first=1e-4 / lam, t_end=20 / lam)
    assert r.modulus[0] == pytest.approx(lr.G_born, rel=1e-3)  # affine at t = 0⁺ (to O(γ0))
    assert r.modulus[-1] == pytest.approx(lr.G, rel=1e-3)
    assert np.all(np.diff(r.modulus) <= 1e-6 * lr.G_born)  # monotone relaxation (to the step tolerance)
    c = step_stress(field, D, 1e-4 * lr.G, t_first=1e-4 / lam, t_end=20 / lam)
    assert c.compliance[0] == pytest.approx(1 / lr.G_born, rel=1e-3)  # elastic (affine) jump
    assert c.compliance[-1] == pytest.approx(1 / lr.G, rel=1e-3)  # then the smooth viscous creep
    assert np.all(np.diff(c.compliance) >= -1e-6 / lr.G)


@pytest.mark.slow
def test_laos_higher_harmonics_grow_with_amplitude(net_model):
    net, m, D, lam = net_model
    field = PermanentField(m)
    small = oscillate(field, D, lam, 1e-4, steps_per_cycle=32, n_harmonics=3, measure_cycles=1)
    large = oscillate(field, D, lam, 0.1, steps_per_cycle=32, n_harmonics=3, measure_cycles=1)
    assert small.intensity_ratios[2] < 1e-3
    assert large.intensity_ratios[2] > 20 * small.intensity_ratios[2]
    assert large.lissajous_strain.shape == large.lissajous_stress.shape == (33,)


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_labile_crosslinks_add_low_frequency_dissipation():
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=8.0),),
                                       crosslinks=CrosslinkSpec(mode="spring", k=100.0), max_segment=0.1, seed=4))
    from semiflex.kinetics.bell import Kinetics

    m = EnergyModel(net)
    D = drag_matrix(m, Drag.slender_body())
    w = 0.5  # rad/s, far below every drag relaxation rate
    perm = oscillate(PermanentField(m), D, w, 1e-3, steps_per_cycle=32)
    kin = Kinetics(p_off=0.5, p_on=2.0)
    lab = oscillate(LabileField.unloaded(m, kin, np.random.default_rng(1)), D, w, 1e-3, steps_per_cycle=48,
                    measure_cycles=4)
    assert perm.tan_delta < 0.01
    assert lab.tan_delta > 10 * perm.tan_delta  # unbinding at ~ω dissipates
    assert lab.G_loss > 5 * lab.G_stderr  # not noise
    assert lab.n_events > 0 and lab.bonded_fraction == pytest.approx(0.8, abs=0.06)


def test_a_non_finite_residual_at_the_predictor_halves_the_step(net_model, monkeypatch):
    """A residual that is NaN at the first iteration of a step (nothing to go back to) splits
    the step, and after max_split halvings ends in ConvergenceError — it was an
    UnboundLocalError (the retreat used the previous iterate, which the first has not got)."""
    from semiflex.errors import ConvergenceError

    net, m, D, lam = net_model
    integ = OverdampedIntegrator(PermanentField(m), D, StepLoad(1e-4))
    real = integ._residual
    calls = {"n": 0}

    def nan_first(*a, **k):
        calls["n"] += 1
        Rx, Rg, dEg, E, gmax = real(*a, **k)
        return Rx * np.nan, Rg, dEg, E, gmax

    monkeypatch.setattr(integ, "_residual", nan_first)
    with pytest.raises(ConvergenceError, match="halvings"):
        integ.step(0.1 / lam)
    assert integ.n_splits == integ.max_split and calls["n"] == integ.max_split + 1  # depth first: the first half fails
    monkeypatch.setattr(integ, "_residual", real)
    integ.step(0.1 / lam)  # the same integrator, with finite residuals, steps on
    assert np.isfinite(integ.x).all()


def test_bad_inputs(net_model):
    net, m, D, lam = net_model
    field = PermanentField(m)
    with pytest.raises(InputError):
        OverdampedIntegrator(field, D, StepLoad(1e-3), control="torque")
    with pytest.raises(InputError):
        OverdampedIntegrator(field, D[:10, :10], StepLoad(1e-3))
    integ = OverdampedIntegrator(field, D, StepLoad(1e-3))
    with pytest.raises(InputError):
        integ.step(-1.0)
    with pytest.raises(InputError):
        oscillate(field, D, 1.0, 0.0)
    with pytest.raises(InputError):
        frequency_response(m, D, [-1.0])


def test_entropic_stretching_in_the_overdamped_dynamics(net_model):
    """A term added to the EnergyModel reaches the dynamics too (issue 17): with entropic
    stretching, the slow-oscillation storage modulus G′(ω → 0) of the time domain is the
    static linear response of the entropic model, not of the Hookean one."""
    from semiflex.energy.entropic import entropic_terms

    net, m, D, lam = net_model
    me = EnergyModel(net, entropic_terms(net))
    Ge = linear_response(me).G
    Gh = linear_response(m).G
    assert abs(Ge - Gh) > 1e-3 * Gh  # the two laws give different networks
    o = oscillate(PermanentField(me), D, 1e-3 * lam, 1e-5, steps_per_cycle=32)
    assert o.G_storage == pytest.approx(Ge, rel=2e-3)


def test_relaxation_modes_are_reproducible(net_model):
    """ARPACK from a fixed start vector: two calls give the same rates and modes bit for bit
    (with its own random start they differed in the last digits, and so did every step
    response timed by the slowest rate)."""
    net, m, D, lam = net_model
    a, Va = relaxation_modes(m, D, k=2)
    b, Vb = relaxation_modes(m, D, k=2)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(Va, Vb)
    assert a[0] == pytest.approx(lam, rel=1e-10)


def test_labile_dynamics_of_a_planar_network_lifted_into_3d_is_the_planar_one():
    """Labile crosslinks in D dimensions (Bonds, LabileField): a planar spring network lifted
    into a 3D box (every bond vector gets a zero z component; the 3D bending law) under the same
    oscillatory strain and the same random draws breaks and rebinds the same sites and gives the
    planar G′, G″ per unit height (the z forces of an in-plane state are exactly zero); so does the
    kinetic Monte Carlo re-equilibration (Equilibrator) after breaks and a rebinding."""
    import dataclasses
    from types import SimpleNamespace

    from semiflex.kinetics.bell import Kinetics
    from semiflex.kinetics.bonds import Bonds
    from semiflex.kinetics.equilibrium import Equilibrator
    from semiflex.solve import linalg as _la

    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    net2, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=6.0),),
                                        crosslinks=CrosslinkSpec(mode="spring", k=100.0), max_segment=0.2, seed=4))
    m2 = EnergyModel(net2)
    Lz = 2.0
    lift = [dataclasses.replace(t, d0=np.concatenate([t.d0, np.zeros(t.d0.shape[:2] + (1,))], axis=2))
            for t in m2.terms]
    net3 = SimpleNamespace(n_nodes=net2.n_nodes, filament_nodes=net2.filament_nodes, species=net2.species,
                           box=Box(net2.box.Lx, net2.box.Ly, Lz), crosslink_mode="spring",
                           positions=np.c_[net2.positions, np.full(net2.n_nodes, 0.5 * Lz)])
    m3 = EnergyModel(net3, lift, pinned=m2.pinned)
    assert m3.dim == 3 and m3.term("crosslink").d0.shape[2] == 3
    kin = Kinetics(p_off=0.5, p_on=2.0)
    out = []
    for m in (m2, m3):
        D = drag_matrix(m, Drag.slender_body())
        field = LabileField.unloaded(m, kin, np.random.default_rng(1))
        out.append((oscillate(field, D, 0.5, 1e-3, steps_per_cycle=16, measure_cycles=2), field))
    (o2, f2), (o3, f3) = out
    assert o2.n_events > 20 and o3.n_events == o2.n_events
    np.testing.assert_array_equal(f3.bonds.active, f2.bonds.active)
    # moduli per area (2D, pN/μm) and per volume (3D, pN/μm²): the slab of height Lz carries G2/Lz
    assert o3.G_storage * Lz == pytest.approx(o2.G_storage, rel=1e-11)  # measured 6e-15
    assert o3.G_loss * Lz == pytest.approx(o2.G_loss, rel=1e-11)  # measured 3e-14 (7309 events at 32 steps per cycle; 6356 at 16)
    # the kinetic Monte Carlo re-equilibration is D-generic too: the same breaks and a rebinding
    # under stress control relax the lifted network to the planar state, for every method (to a tight
    # tolerance: the shift ε·I scales with the median diagonal, which the z DOFs change)
    for method in ("lowrank", "refactor", "pcg") + (("update",) if _la.resolve_backend("auto") == "cholmod" else ()):
        eqs = []
        for m in (m2, m3):
            eq = Equilibrator(Bonds(m), control="stress", force=0.02, method=method, tol=1e-11)
            assert eq.relax().converged
            for i, bonded in ((0, False), (7, False), (12, False), (7, True)):
                eq.set_bond(i, bonded)
                assert eq.relax().converged
            eqs.append(eq)
        e2, e3 = eqs
        assert abs(e2.gamma) > 1e-3 and e3.gamma == pytest.approx(e2.gamma, rel=1e-8)
        u2, u3 = e2.x.reshape(-1, 2), e3.x.reshape(-1, 3)
        # displacements along the soft modes a break leaves are set by the shift (differs): 1e-6
        np.testing.assert_allclose(u3[:, :2], u2, rtol=0, atol=1e-6 * np.abs(u2).max())
        assert e3.evaluation().energy == pytest.approx(e2.evaluation().energy, rel=1e-9)
        assert np.abs(u3[:, 2]).max() < 1e-12  # no force out of the plane
        np.testing.assert_allclose(e3.spring_forces()[:, :2], e2.spring_forces(), rtol=0, atol=1e-7)


def test_labile_field_with_central_springs_uses_their_force_and_rebinds_at_zero_force():
    """Labile central springs (3D rods across their gaps) in physical time: Bell's rates see
    k | |r| − ℓ0 | (not k|r|, which a zero-rest-length spring would have), and a site that
    rebinds gets its current length as rest length (zero force); the stress-free start has no
    force at all."""
    from networks import rods3d_spring_network
    from semiflex.box import simple_shear
    from semiflex.kinetics.bell import Kinetics

    net = rods3d_spring_network()
    m = EnergyModel(net)
    kin = Kinetics(p_off=2.0, p_on=2.0, delta=0.05)
    field = LabileField.unloaded(m, kin, np.random.default_rng(2))
    b = field.bonds
    assert b.central and np.all(b.r0 > 0)
    x = np.zeros(b.n_free)
    rng_state = field.rng.bit_generator.state
    seen = {}
    orig = kin.off_rates
    field.kinetics = type("K", (), {"off_rates": lambda self, f: seen.setdefault("f", f) * 0 + orig(f),
                                    "p_on": kin.p_on})()
    field.kinetic_step(x, 0.0, 1e-3)
    assert np.abs(seen["f"]).max() < 1e-9  # the reference state: every spring at its rest length
    field.rng.bit_generator.state = rng_state
    seen.clear()
    gamma = 0.05
    active0 = b.active.copy()
    n = field.kinetic_step(x, gamma, 0.2)
    r = b.spring_vectors(x, simple_shear(gamma, 3))
    ell = np.linalg.norm(r, axis=1)
    f = seen["f"]
    assert f.max() > 0.01 and np.all(f >= 0)
    np.testing.assert_allclose(f, b.k * np.abs(ell - b.reference.rest) * 1.0, rtol=1e-12,
                               err_msg="Bell's law must see the central force")
    new = b.active & ~active0
    assert n > 0 and new.any()
    np.testing.assert_allclose(b.r0[new], ell[new], rtol=1e-15)  # rebound at zero force
    ev = m.with_terms(b.model.terms).evaluate(x, simple_shear(gamma, 3))
    assert ev.parts["crosslink"] == pytest.approx(
        0.5 * float(np.sum(np.where(b.active, b.k * (ell - b.r0) ** 2, 0.0))), rel=1e-12)


@pytest.mark.slow
def test_labile_rheology_of_3d_rods_without_events_is_the_permanent_one():
    """Labile central springs in an oscillation (3D rods; the rheology protocol accepts them
    now): with every site bonded and rates far below the drive (no event in the run), the
    labile field's G′, G″ are the permanent network's, cycle for cycle, and its transient ends
    by the permanent network's rule (a cycle without events is deterministic)."""
    from networks import rods3d_spring_network
    from semiflex.kinetics.bell import Kinetics

    net = rods3d_spring_network()
    m = EnergyModel(net)
    D = drag_matrix(m, Drag.slender_body())
    lab = LabileField.unloaded(m, Kinetics(p_off=1e-9, p_on=1e-3), np.random.default_rng(1))
    assert lab.bonds.central and lab.bonds.active.all()
    # this network drifts (test_a_drifting_oscillation_is_not_a_steady_state): a loose
    # tolerance, so that both end the transient as soon as the changes shrink
    kw = dict(steps_per_cycle=32, measure_cycles=1, min_transient=2, max_cycles=6, transient_tol=1e9)
    o_lab = oscillate(lab, D, 10.0, 1e-3, **kw)
    o_per = oscillate(PermanentField(m), D, 10.0, 1e-3, **kw)
    assert o_lab.n_events == 0 and lab.bonds.active.all()
    assert o_lab.transient_cycles == o_per.transient_cycles >= 2
    assert o_lab.G_storage == pytest.approx(o_per.G_storage, rel=1e-9)
    assert o_lab.G_loss == pytest.approx(o_per.G_loss, rel=1e-9)


@pytest.mark.slow
def test_a_drifting_oscillation_is_not_a_steady_state():
    """A 3D network of floppy rods under oscillatory shear drifts: its G* changes by about
    4e-4 |G*| per cycle for tens of cycles, below the 1e-3 tolerance, and its G′ was reported
    10 % off the exact (R1) with exit status 0. The changes do not shrink, so it is refused;
    a labile copy without events is refused alike (it used to get a fixed one-cycle transient)."""
    from networks import rods3d_spring_network
    from semiflex.kinetics.bell import Kinetics

    net = rods3d_spring_network()
    m = EnergyModel(net)
    D = drag_matrix(m, Drag.slender_body())
    with pytest.raises(InputError, match="did not reach a steady state.*not shrinking: G. drifts"):
        oscillate(PermanentField(m), D, 10.0, 1e-3, steps_per_cycle=32, max_cycles=6)
    lab = LabileField.unloaded(m, Kinetics(p_off=1e-9, p_on=1e-3), np.random.default_rng(1))
    with pytest.raises(InputError, match="did not reach a steady state"):
        oscillate(lab, D, 10.0, 1e-3, steps_per_cycle=32, max_cycles=6)



def test_zero_modes_are_no_relaxation_time(net_model):
    """A network with floppy parts (3D rods held by single springs) has zero modes whose rates
    are round-off of either sign, ±2e-14 /s, whose 1/λ = −4.8e13 s the rheology protocol took
    for the slowest relaxation time. They are a NotRigidError now (the protocol then leaves the
    time out); a rigid network's rates are unchanged, the smallest far above the round-off bound."""
    from networks import rods3d_spring_network
    from semiflex.errors import NotRigidError

    m3 = EnergyModel(rods3d_spring_network())
    with pytest.raises(NotRigidError, match="zero modes"):
        relaxation_modes(m3, drag_matrix(m3, Drag.slender_body()), k=1)
    net, m, D, lam = net_model
    rates, _ = relaxation_modes(m, D, k=2)
    assert rates[0] == pytest.approx(lam, rel=1e-10) and rates[0] > 1e3 * m.n_free * np.finfo(float).eps


@pytest.mark.parametrize("omega", [1.0, 1e-20, 1e-300, 1e200])
def test_the_harmonic_fit_keeps_its_signal_at_any_frequency(omega):
    """The trend column was t − ⟨t⟩ unscaled: once a period exceeded ~1e14 s the sin and cos
    columns were round-off beside it, and `semiflex rheology --omega 1e-300` reported
    G′ = G″ = 0 with exit 0 (static G 0.752). The trend is now in units of the record's span."""
    from semiflex.dynamics.rheology import fit_harmonics

    t = np.linspace(0.0, 3 * 2 * np.pi / omega, 193)
    y = 0.7 + 0.02 * (t / t[-1]) + 0.4 * np.sin(omega * t) + 0.1 * np.cos(omega * t)
    A = fit_harmonics(t, y, omega)[0]
    assert A.real == pytest.approx(0.4, rel=1e-9) and A.imag == pytest.approx(0.1, rel=1e-8)


@pytest.mark.slow
def test_the_relaxation_modulus_is_the_modal_sum_from_its_first_time():
    """G(t) after a step strain against the exact Σ_k β_k²/λ_k e^{−λ_k t} of (E_xx, D) (dense,
    2 268 DOF). With the first step tied to ω alone (0.6 τ₁ at ω = 1 rad/s) G(t) was 3 % high at
    its first time and then 0.7 % below G(∞); the grid now starts at 1e-3 τ₁ and the first
    steps' start-up error is not reported."""
    import scipy.linalg as sla

    from semiflex.dynamics.drag import drag_matrix
    from semiflex.protocols.rheology import _drag, rheology_config_from_dict, run_rheology

    sp = Species.from_bending_length("actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=8.0),), seed=2,
                                       max_segment_lb=0, interior_nodes=1))
    cfg = rheology_config_from_dict({"omega": [1.0], "amplitude": 1e-4, "steps_per_cycle": 32,
                                     "frequency_domain": False})
    out = run_rheology(net, cfg)
    m = EnergyModel(net)
    H, HuF, HFF = m.second_derivatives(m.zeros(), np.eye(2))
    D = drag_matrix(m, _drag(net, {}))
    lam, V = sla.eigh(H.toarray(), D.toarray() if hasattr(D, "toarray") else D)
    beta = V.T @ HuF[:, 1]  # the xy column: simple shear
    Ginf = (HFF[1, 1] - np.sum(beta**2 / lam)) / m.area
    t, G = np.asarray(out["relaxation"]["t"]), np.asarray(out["relaxation"]["G"])
    exact = Ginf + np.exp(-np.outer(t, lam)) @ (beta**2 / lam) / m.area
    assert t[1] < 0.05 / lam[0]  # it starts well before the slowest relaxation time
    assert np.max(np.abs(G - exact) / exact) < 1e-3
    assert np.all(G[1:] > Ginf) and np.all(np.diff(G[1:]) <= 1e-12 * G[1])  # monotone, above G(∞)


def test_an_amplitude_at_the_force_round_off_is_refused_with_the_reason():
    """γ0 = 1e-8 asks the residual test for forces below 1e-15 pN, round-off: the step 'diverged'
    and the message did not say why; it now names the amplitude."""
    from semiflex.errors import ConvergenceError
    from semiflex.protocols.rheology import rheology_config_from_dict, run_rheology

    sp = Species.from_bending_length("actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=8.0),), seed=2,
                                       max_segment_lb=0, interior_nodes=1))
    cfg = rheology_config_from_dict({"omega": [1.0], "amplitude": 1e-8, "steps_per_cycle": 32,
                                     "frequency_domain": False, "relaxation": False})
    with pytest.raises(ConvergenceError, match="amplitude this small"):
        run_rheology(net, cfg)


def test_the_static_modulus_of_a_floppy_network_is_zero_with_the_reason():
    """`semiflex rheology` reported the raw E_γγ − E_γu E_uu⁻¹ E_uγ of a floppy 3D rod network
    (−6.7e-16 pN/μm²) as its G_static; it now applies the floppiness test of every shear
    measurement: 0, with the reason. A rigid network keeps its linear-response G."""
    from networks import rods3d_spring_network

    from semiflex.protocols.rheology import static_moduli

    m = EnergyModel(rods3d_spring_network())
    s = static_moduli(m)
    assert s["G_static"] == 0.0 and "floppy" in s["static_note"] and s["G_born"] > 0
    sp = Species.from_bending_length("actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=8.0),), seed=2))
    rigid = EnergyModel(net)
    assert static_moduli(rigid)["G_static"] == pytest.approx(linear_response(rigid).G, rel=1e-12)
