"""Tests of the shear protocols (semiflex.protocols): strain sweeps and measure_shear.

Independent references used here: the exact linear-response modulus (one Hessian solve)
for energies and fits of quasi-static sweeps solved by Newton; finite differences of the
swept equilibrium energy for the reported stress (envelope theorem: dE*/dγ = ∂E/∂γ at
equilibrium); the harmonic energy partition of linear response against the partition of
a Newton equilibrium at γ = 1e-5; and the known physics of the two limits — dense networks
store their energy in stretching, networks near the rigidity threshold in bending.
"""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, ConvergenceError, InputError, Monodisperse, NotRigidError, Species
from semiflex.box import shear_axes
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.protocols.measure import measure_shear
from semiflex.protocols.shear import energy_modulus, strain_sweep
from semiflex.solve.response import linear_response

ACTIN = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))


def build(L_over_lambda, seed=1, W=4.0, **kw):
    net, rep = build_network(NetworkSpec(Box.square(W), (ACTIN,), (Density(L_over_lambda=L_over_lambda),),
                                         seed=seed, **kw))
    return net, rep, EnergyModel(net)


@pytest.fixture(scope="module")
def mid():
    """L/λ = 8 pinned network (≈4000 DOF): both stretching and bending matter."""
    net, rep, m = build(8)
    return net, rep, m, linear_response(m)


@pytest.fixture(scope="module")
def dense():
    """L/λ = 30 (≈34000 DOF in a 4 μm box): the affine, stretching-dominated regime."""
    net, rep, m = build(30)
    return net, rep, m


@pytest.fixture(scope="module")
def sparse():
    """L/λ = 2.3, just above the rigidity threshold: the first seed that percolates."""
    for seed in range(1, 20):
        try:
            net, rep, m = build(2.3, seed=seed)
        except NotRigidError:
            continue
        return net, rep, m
    pytest.fail("no seed in 1..19 gave a rigid network at L/λ = 2.3")


@pytest.fixture(scope="module")
def springs():
    sp = Species.from_bending_length("actin", 1.0, 0.05, Monodisperse(2.0))
    net, rep = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8),), seed=1,
                                         crosslinks=CrosslinkSpec(mode="spring", k=10.0), max_segment=0.3))
    return net, rep, EnergyModel(net)


# ------------------------------------------------------------------ strain sweeps
def test_sweep_energy_is_half_G_gamma_squared(mid):
    _, _, m, lr = mid
    gammas = np.array([1e-4, 3e-4, 1e-3])
    up = strain_sweep(m, gammas)
    down = strain_sweep(m, -gammas)
    assert up.converged and down.converged
    np.testing.assert_array_equal(up.gammas, gammas)
    quad = 0.5 * lr.G * m.area * gammas**2
    np.testing.assert_allclose(up.energy, quad, rtol=1e-3)
    np.testing.assert_allclose(down.energy, quad, rtol=1e-3)
    # the deviation is the cubic term (odd in γ): it cancels in the symmetric mean, leaving O(γ²)
    np.testing.assert_allclose(0.5 * (up.energy + down.energy), quad, rtol=1e-4)
    dev = up.energy / quad - 1
    assert dev[2] / dev[0] == pytest.approx(10.0, rel=0.05)
    # small-strain stress σ = Gγ (+ O(γ²))
    np.testing.assert_allclose(up.stress, lr.G * gammas, rtol=3e-3)
    assert up.area == m.area and up.phi == 0.0 and len(up.steps) == len(up.states) == 3


@pytest.mark.parametrize("gammas", [[1e-3, 2e-3, 3e-3, 4e-3], [-2e-3, -1e-3, 1e-3, 2e-3]])
def test_modulus_fit_recovers_G(mid, gammas):
    _, _, m, lr = mid
    sw = strain_sweep(m, gammas)
    assert sw.modulus_fit() == pytest.approx(lr.G, rel=1e-5)
    # a pure quadratic fit absorbs the cubic term into G when all strains have one sign
    if min(gammas) > 0:
        assert abs(sw.modulus_fit(degree=2) / lr.G - 1) > 1e-3


@pytest.mark.parametrize("phi", [0.0, np.pi / 6])
def test_sweep_stress_is_energy_derivative(mid, phi):
    """σ = (1/A) dE/dγ reported by the sweep vs a Richardson central difference of the
    swept equilibrium energies, in the nonlinear regime (γ = 0.05)."""
    _, _, m, _ = mid
    h = 1e-4
    sw = strain_sweep(m, 0.05 + h * np.arange(-2, 3), phi=phi)
    sw.require_converged()
    E = sw.energy
    d1 = (E[3] - E[1]) / (2 * h)
    d2 = (E[4] - E[0]) / (4 * h)
    fd = (4 * d1 - d2) / 3 / m.area
    assert sw.stress[2] == pytest.approx(fd, rel=1e-6)
    # the tangent modulus from the stresses is the second derivative of the energies
    Gt = sw.tangent_modulus()[2]
    assert Gt == pytest.approx((E[3] - 2 * E[2] + E[1]) / h**2 / m.area, rel=1e-3)


def test_sweep_refuses_fit_when_unconverged(mid):
    _, _, m, _ = mid
    sw = strain_sweep(m, [0.01, 0.02], method="lbfgsb", maxiter=2)
    assert not sw.converged
    with pytest.raises(ConvergenceError):
        sw.modulus_fit()
    with pytest.raises(ConvergenceError):
        sw.tangent_modulus()
    with pytest.raises(InputError):
        strain_sweep(m, [0.01], method="cg")
    with pytest.raises(InputError):
        strain_sweep(m, [3.0])
    with pytest.raises(InputError):
        energy_modulus(m, 0.0)


# ------------------------------------------------------------------ measure_shear
def fractions(s):
    return np.array([s.stretch_fraction, s.bend_fraction, s.crosslink_fraction])


def check_summary(s, net, m):
    """Consistency of one ShearSummary; its partition holds the energy of the measured state
    per unit strain²: ½ G A exactly for linear response, ≈ ½ G A for an equilibrium at γ."""
    assert fractions(s).sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(fractions(s) >= 0)
    assert 0 < s.G <= s.G_born
    assert s.converged and s.n_dof == m.n_free and s.n_filaments == net.n_filaments
    # the partition dict is consistent with the fractions
    part = s.partition
    tot = {k: (sum(v.values()) if isinstance(v, dict) else v) for k, v in part.items()}
    E = sum(tot.values())
    assert tot["stretch"] / E == pytest.approx(s.stretch_fraction, rel=1e-12)
    assert tot["bend"] / E == pytest.approx(s.bend_fraction, rel=1e-12)
    gamma2 = 1.0  # per unit strain² for every method (to_dict names it partition_per_strain2)
    assert s.to_dict()["partition_per_strain2"] is part and "partition" not in s.to_dict()
    # linear: G = E_γγ − E_γu E_uu⁻¹ E_uγ loses about G_born/G digits to cancellation (E does
    # not: a sum of non-negative element energies); 1e-12 per unit of that ratio, 1e-10 at least
    rel = max(1e-10, 1e-12 * s.G_born / s.G) if s.method == "linear" else 1e-3
    assert E == pytest.approx(0.5 * s.G * m.area * gamma2, rel=rel)


def test_measure_shear_dense_is_stretch_dominated(dense):
    net, rep, m = dense
    s = measure_shear(net, rep.to_dict(), method="linear", model=m)
    check_summary(s, net, m)
    assert s.method == "linear" and s.crosslink_fraction == 0.0
    assert s.stretch_fraction > 0.9
    assert s.G / s.G_born > 0.8  # nearly affine
    assert s.L_over_lambda > 15


def test_measure_shear_near_threshold_is_bend_dominated(sparse):
    net, rep, m = sparse
    s = measure_shear(net, rep.to_dict(), method="linear", model=m)
    check_summary(s, net, m)
    assert s.bend_fraction > 0.9
    assert s.G / s.G_born < 0.05  # strongly non-affine


# dense: a 34k-DOF Newton solve (7 s), a long check; the three others keep the comparison in
# the default run, from the bend-dominated to the mixed regime and with crosslink springs
@pytest.mark.parametrize("which", [pytest.param("dense", marks=pytest.mark.slow), "mid", "sparse", "springs"])
def test_linear_partition_matches_newton_partition(request, which):
    """The harmonic partition ½ δdᵀKδd of linear response equals the energy partition of a
    Newton equilibrium at γ = 1e-5 (fractions to 1e-3), and G agrees."""
    net, rep, m = request.getfixturevalue(which)[:3]
    lin = measure_shear(net, rep.to_dict(), method="linear", model=m)
    new = measure_shear(net, rep.to_dict(), method="newton", strain=1e-5, model=m)
    check_summary(lin, net, m)
    check_summary(new, net, m)
    np.testing.assert_allclose(fractions(new), fractions(lin), rtol=0, atol=1e-3)
    assert new.G == pytest.approx(lin.G, rel=1e-3)
    assert new.method == "newton" and new.strain == 1e-5 and lin.strain == 0.0
    assert new.extras["G_linear"] == lin.G
    if which == "springs":
        assert lin.crosslink_fraction > 0.01  # soft crosslinks take part of the energy


@pytest.mark.parametrize("phi", [np.pi / 6])
def test_partition_at_angle(mid, phi):
    """Shear at angle φ: G(φ) from the elastic tensor, and the harmonic partition of the
    relaxed field for that direction equals the Newton partition at γ = 1e-5."""
    net, rep, m, lr = mid
    lin = measure_shear(net, rep.to_dict(), method="linear", model=m, phi=phi)
    new = measure_shear(net, rep.to_dict(), method="newton", strain=1e-5, model=m, phi=phi)
    check_summary(lin, net, m)
    check_summary(new, net, m)
    assert lin.G == pytest.approx(lr.shear_modulus(phi), rel=1e-12)
    assert new.G == pytest.approx(lin.G, rel=1e-3)
    # the exact affine modulus reported is the Born tensor's along this direction, for every method
    t, n = shear_axes(phi, float(net.species[0].orientation.director))
    assert lin.G_born == pytest.approx(lr.along(t, n, born=True), rel=1e-12)
    assert new.G_born == pytest.approx(lin.G_born, rel=1e-12)
    assert abs(lin.G_born - lr.G_born) > 1e-3 * lr.G_born  # the angle changes it
    np.testing.assert_allclose(fractions(new), fractions(lin), rtol=0, atol=1e-3)
    base = measure_shear(net, rep.to_dict(), method="linear", model=m)
    assert abs(lin.G - base.G) > 1e-3 * base.G  # a different direction is really measured


def test_linear_partition_is_independent_of_the_model_instance(mid):
    """The partition is a property of the network, not of which node is pinned."""
    net, rep, m, _ = mid
    a = measure_shear(net, rep.to_dict(), model=m)
    b = measure_shear(net, rep.to_dict(), model=EnergyModel(net, pinned=int(net.filament_nodes[-1])))
    assert b.G == pytest.approx(a.G, rel=1e-8)
    np.testing.assert_allclose(fractions(b), fractions(a), atol=1e-8)


def test_measure_shear_rejects_bad_arguments(mid):
    net, rep, m, _ = mid
    with pytest.raises(InputError):
        measure_shear(net, rep.to_dict(), method="fire", model=m)
    with pytest.raises(InputError):
        measure_shear(net, rep.to_dict(), method="newton", strain=5.0, model=m)
    with pytest.raises(InputError):
        measure_shear(net, rep.to_dict(), method="newton", strain=0.0, model=m)


#: a spanning but floppy network at the rigidity threshold (the master-curve study's L/λ = 1.8, seed 4)
FLOPPY_DOC = {"seed": 4, "box": {"W": 12.0}, "crosslinks": {"min_spacing": 0.003},
              "species": [{"name": "actin", "mu": 1.0, "l_b": 0.012, "lengths": {"kind": "mono", "L": 2.0},
                           "density": {"L_over_lambda": 1.8}}]}


def test_a_floppy_spanning_network_has_no_energy_fractions():
    """At the rigidity threshold a spanning cluster can be floppy: G and the relaxed energy are
    round-off of the Born term and G is reported as 0. The split of that round-off energy into
    stretching and bending is round-off too: before, this network (the master-curve study's
    L/λ = 1.8, seed 4) reported stretch_fraction = −1.58 and bend_fraction = 2.58 with exit
    status 0. Now the fractions are NaN (null in JSON) and there is no partition."""
    from semiflex.config import spec_from_dict
    from semiflex.generate import build_from_spec
    from semiflex.jsonio import plain

    net, rep = build_from_spec(spec_from_dict(FLOPPY_DOC))
    s = measure_shear(net, rep)
    assert s.extras["floppy"] is True and s.G == 0.0
    assert abs(s.extras["G_raw"]) < 1e-10 * s.G_born  # the raw value is round-off of the Born term
    assert np.isnan([s.stretch_fraction, s.bend_fraction, s.crosslink_fraction]).all()
    assert s.partition == {}
    out = plain(s.to_dict())
    assert out["stretch_fraction"] is None and out["bend_fraction"] is None


def test_quantities_of_a_floppy_networks_field_are_refused(tmp_path, capsys):
    """Γ(r), the displacement-field ratio, C_ijkl and the `analyze` maps are made from the
    non-affine field, which for a floppy spanning cluster is round-off. Before, the study tasks
    reported them (and the raw round-off G, e.g. −1.7e-13) with exit status 0; now they are
    refused with the reason (a study run fails with it; the command exits non-zero)."""
    import json

    from semiflex.cli import main
    from semiflex.config import spec_from_dict
    from semiflex.generate import build_from_spec
    from semiflex.protocols.measure import require_rigid
    from semiflex.study_tasks import TASKS

    spec = spec_from_dict(FLOPPY_DOC)
    net, rep = build_from_spec(spec)
    for name in ("nonaffinity", "field", "elastic", "sweep", "delta_G", "buckling"):
        t = TASKS[name]
        with pytest.raises(NotRigidError, match="floppy"):
            t.run(net, rep, spec, t.parse_options({}))
    # the Newton energy modulus of the same network is round-off too (it gave G = 1.3e-15,
    # 'rigid', stretch fraction 0.996); now G = 0, floppy, no fractions
    s = measure_shear(net, rep, method="newton")
    assert s.G == 0.0 and s.extras["floppy"] is True and np.isnan(s.stretch_fraction)
    # a rigid network passes the same check
    ok = {**FLOPPY_DOC, "species": [{**FLOPPY_DOC["species"][0], "density": {"L_over_lambda": 5.0}}]}
    net2, _ = build_from_spec(spec_from_dict(ok))
    m2 = EnergyModel(net2)
    require_rigid(m2, linear_response(m2), "Γ(r)")
    f = tmp_path / "floppy.toml"
    f.write_text(
        'seed = 4\n[box]\nW = 12.0\n[crosslinks]\nmin_spacing = 0.003\n[[species]]\nname = "actin"\nmu = 1.0\n'
        'l_b = 0.012\nlengths = { kind = "mono", L = 2.0 }\ndensity = { L_over_lambda = 1.8 }\n', encoding="utf-8")
    assert main(["analyze", str(f), "--what", "nonaffinity", "-o", str(tmp_path / "g.png"), "--json"]) != 0
    assert "floppy" in capsys.readouterr().err
    assert main(["shear", str(f), "--json"]) == 0  # shear reports it: G = 0, rigid false
    out = json.loads(capsys.readouterr().out)
    assert out["G"] == 0.0 and out["rigid"] is False


@pytest.mark.slow
def test_energy_modulus_of_a_nonlinear_network_warns():
    """Soft filaments (ℓ_b = 5e-4 μm at L/λ = 2.5) buckle below γ = 1e-3: the newton energy
    modulus there is the secant modulus, 6 % below the linear G, and was reported with
    converged = true and no word (audit, stop 36). It now warns; at γ = 1e-5 it does not."""
    import warnings

    from semiflex import Box, Monodisperse, Species
    from semiflex.errors import ModelWarning
    from semiflex.generate import Density, NetworkSpec, build_network

    sp = Species.from_bending_length("actin", 1.0, 5e-4, Monodisperse(2.0))
    net, rep = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=2.5),), seed=1))
    with pytest.warns(ModelWarning, match="nonlinear at this strain"):
        s = measure_shear(net, rep.to_dict(), method="newton")
    assert s.G < 0.99 * s.extras["G_linear"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        s = measure_shear(net, rep.to_dict(), method="newton", strain=1e-5)
    assert s.G == pytest.approx(s.extras["G_linear"], rel=1e-2)
