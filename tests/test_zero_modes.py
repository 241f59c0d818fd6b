"""Linear response of networks whose E_uu has zero modes that shear does not drive (a rigid
sub-cluster hinged at one pin): the moduli are finite, the Schur complement with the
pseudo-inverse. Checked against a dense eigen-decomposition and against Newton equilibria."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from semiflex.generate import build_network
from semiflex.config import spec_from_dict
from semiflex.energy.model import EnergyModel
from semiflex.solve.linalg import NotPositiveDefinite, SymmetricSolver, available_backends
from semiflex.solve.response import linear_response


def _net(seed, ratio=10.0, frac=0.35, target=3.0):
    doc = {"seed": seed, "box": {"W": 4.0}, "species": [{"name": "a", "mu": 1.0, "l_b": 0.012,
           "lengths": {"kind": "bidisperse", "L_short": 1.0, "ratio": ratio, "long_length_fraction": frac},
           "density": {"L_over_lambda": target}}],
           "discretization": {"max_segment_lb": 0.0, "interior_nodes": 1}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # filaments longer than the box: intended here
        return build_network(spec_from_dict(doc))[0]


def _dense_pinv_moduli(model):
    H, HuF, HFF = model.second_derivatives(model.zeros(), np.eye(2))
    w, V = np.linalg.eigh(H.toarray())
    keep = w > 1e-13 * w.max()  # exact zeros (±1e-14 relative); soft bending modes start near 1e-10
    B = V.T @ HuF
    null = V[:, ~keep].T @ HuF
    C = (HFF - B[keep].T @ (B[keep] / w[keep, None])) / model.area
    return C, int((~keep).sum()), float(np.abs(null).max() / np.abs(HuF).max())


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("seed, ratio, frac, target", [(37, 10.0, 0.35, 3.0), (17, 5.0, 0.36, 3.5)])
def test_hinged_zero_modes_give_the_pseudo_inverse_modulus(seed, ratio, frac, target, backend):
    net = _net(seed, ratio, frac, target)
    model = EnergyModel(net)
    H, _, _ = model.second_derivatives(model.zeros(), np.eye(2))
    if backend in ("cholespy", "pardiso"):
        # CHOLMOD's simplicial factor and PARDISO refuse an exact zero mode only when round-off
        # makes its pivot ≤ 0 (measured, both: seed 37 refused, seed 17 not); either way the moduli
        # below must be the pseudo-inverse ones, and linear_response must not let the zero mode into Y
        try:
            SymmetricSolver(backend).factor(H)
        except NotPositiveDefinite:
            pass
    else:
        with pytest.raises(NotPositiveDefinite):  # E_uu really is singular, and the backend says so
            SymmetricSolver(backend).factor(H)
    C, n_null, coupling = _dense_pinv_moduli(model)
    assert n_null >= 1 and coupling < 1e-8  # zero modes, not driven by the cell deformation
    lr = linear_response(model, backend=backend)
    if lr.zero_modes:
        assert lr.zero_modes["residual"] <= 1e-9 and lr.zero_modes["iterations"] < 100
    else:  # a factor that accepted the singular E_uu: its solution must not lie along a zero mode
        assert backend in ("cholespy", "pardiso")
        Y = -lr.nonaffine_basis
        q = np.einsum("ij,ij->j", Y, H @ Y) / np.einsum("ij,ij->j", Y, Y)
        assert q.min() > 1e-12 * np.median(H.diagonal())
    assert lr.G > 1e-3 * lr.G_born  # a rigid network, not G = 0
    np.testing.assert_allclose(lr.C.reshape(4, 4), C, rtol=0, atol=1e-6 * C[1, 1])
    # Newton at a small finite strain (damped: it does not need E_uu⁻¹) agrees
    from semiflex.protocols.shear import energy_modulus

    em = energy_modulus(model, 1e-4, method="newton")
    assert em.G == pytest.approx(lr.G, rel=2e-3)


@pytest.mark.parametrize("seed, ratio, frac, target", [(37, 10.0, 0.35, 3.0), (17, 5.0, 0.36, 3.5)])
def test_the_non_affine_field_of_a_hinged_network_is_the_minimum_norm_one(seed, ratio, frac, target):
    """With zero modes the non-affine field is −E_uu⁺E_uF (no component along the modes, which
    shear does not drive). The preconditioned CG amplifies round-off along them by 1/ε: with
    the earlier ε (1e-12 × the median diagonal) the field came out 5–11× off the pseudo-inverse
    one on these networks (Γ maps, the non-affine ratio) while G was right to 1e-11; with the
    shift policy's ε (1e-11 × the mean) it is within 3e-7. Checked against a dense
    eigen-decomposition, for every backend that takes the pseudo-inverse path."""
    model = EnergyModel(_net(seed, ratio, frac, target))
    H, HuF, _ = model.second_derivatives(model.zeros(), np.eye(2))
    w, V = np.linalg.eigh(H.toarray())
    keep = w > 1e-13 * w.max()
    Y = V[:, keep] @ ((V[:, keep].T @ HuF) / w[keep, None])
    N = V[:, ~keep]
    for be in available_backends():
        lr = linear_response(model, backend=be)
        if not lr.zero_modes:
            continue
        Yl = -lr.nonaffine_basis
        assert np.abs(N.T @ Yl).max() <= 1e-5 * np.abs(Y).max()  # no zero-mode component
        np.testing.assert_allclose(Yl, Y, rtol=0, atol=1e-5 * np.abs(Y).max())
        np.testing.assert_allclose(model.flatten(lr.nonaffine_per_strain), -Y[:, 1], rtol=0,
                                   atol=1e-5 * np.abs(Y).max())


def test_positive_definite_networks_are_unchanged(tmp_path):
    net = _net(1, 5.0, 0.36, 8.0)
    lr = linear_response(EnergyModel(net))
    assert lr.zero_modes == {}


@pytest.mark.parametrize("amplitude", [1e3, 1e9])
def test_a_factor_that_accepts_a_zero_mode_cannot_pollute_the_response(amplitude):
    """A factorisation that accepts the singular E_uu returns a solution with an arbitrary
    component along a zero mode (what CHOLMOD's simplicial LLᵀ may do when round-off leaves the
    mode's pivot positive: the component is (v·b)/pivot, round-off over round-off). E_uF has no
    component along the mode, so the moduli stay the pseudo-inverse ones; a component that
    dominates the solution (pivot far below the coupling's round-off) is caught by the Rayleigh
    quotient of the solution, and linear_response takes the pseudo-inverse path."""
    net = _net(37, 10.0, 0.35, 3.0)
    model = EnergyModel(net)
    H, _, _ = model.second_derivatives(model.zeros(), np.eye(2))
    w, V = np.linalg.eigh(H.toarray())
    keep = w > 1e-13 * w.max()
    v = V[:, ~keep][:, 0]

    class Accepting(SymmetricSolver):
        def factor(self, A, shift=0.0):
            if shift > 0:
                return super().factor(A, shift=shift)

            def solve(b):  # the pseudo-inverse solution plus a zero-mode component
                b = np.asarray(b, float)
                y = V[:, keep] @ ((V[:, keep].T @ b) / w[keep, None])
                return y + amplitude * np.outer(v, np.ones(b.shape[1]))
            return solve

    C, n_null, _ = _dense_pinv_moduli(model)
    lr = linear_response(model, solver=Accepting("superlu"))
    np.testing.assert_allclose(lr.C.reshape(4, 4), C, rtol=0, atol=1e-6 * C[1, 1])
    if amplitude > 1e6:  # the solution is the zero mode: refused, pseudo-inverse path
        assert lr.zero_modes and "zero mode" in lr.zero_modes["reason"]
    else:
        assert lr.zero_modes == {}


def test_pseudo_inverse_iteration_stops_at_its_round_off_floor():
    """The composite matrix of Fig. 4.2 at L/λ = 1 (ℓ_b = 0.001 μm, 18 804 DOF, no impurities,
    seed 0) has E_uu singular for every backend. Its pseudo-inverse iteration settles in five
    iterations at a change of 1–4e-12 × the Born term, which is round-off of E_FF − E_Fu Y and
    lay on either side of the old stopping rule (1e-12 × Born) by chance: the same converged
    modulus was reported with one backend and refused with another. It must now come out with
    every backend, the same to 1e-6, with the floor reached named, and equal to the modulus
    from the element energies of its own relaxed field."""
    from semiflex.protocols import composite as cp

    Gs = []
    for be in available_backends():
        m = cp.composite_point(10.0, 1.0, 0.0, 0, backend=be)
        assert m.rigid
        tot = sum(sum(d.values()) for d in m.energies.values())
        assert 2 * tot / 10.0 ** 2 == pytest.approx(m.G, rel=1e-6)
        Gs.append(m.G)
    assert max(Gs) == pytest.approx(min(Gs), rel=1e-6)
    # the response itself: the zero-mode path ran and says how it stopped, with a small floor
    # (PARDISO factorises this E_uu, its zero-mode pivot positive by round-off, and its solution
    # passes the Rayleigh-quotient test: the direct path, whose G is checked against the others)
    net = cp.build_composite(10.0, 1.0, 0.0, seed=0)[0]
    for be in available_backends():
        lr = linear_response(EnergyModel(net), backend=be)
        if be == "pardiso" and not lr.zero_modes:
            assert lr.G == pytest.approx(min(Gs), rel=1e-6)
            continue
        assert lr.zero_modes["stopped"] in ("change below tolerance", "round-off floor"), lr.zero_modes
        assert lr.zero_modes["floor"] <= 1e-10 * lr.G_born
        assert lr.G == pytest.approx(min(Gs), rel=1e-6)


def test_soft_modes_far_below_the_shift_are_resolved():
    """E_uu with exact zero modes and soft modes at 1e-3 … 10 × the shift ε of the regularised
    factorisation (the Fig. 4.6 full-preset network at L/λ = 1, ℓ_b = 0.001 μm has such bending
    modes). The moduli need every soft mode: contribution b²/λ each. The iterated Tikhonov step
    contracts by ε/(λ + ε), 0.999 per iteration for λ = 1e-3 ε, and cannot settle in 100
    iterations; conjugate gradients preconditioned by the same factor must give the exact
    pseudo-inverse moduli. E_uu is diagonal so that its soft eigenvalues are exact, not round-off;
    the coupling is built so that the exact moduli are the identity / A."""
    import scipy.sparse as sp

    from semiflex.solve.linalg import SHIFT
    from semiflex.solve.response import _response_with_zero_modes

    rng = np.random.default_rng(4)
    n = 60
    w = rng.uniform(0.5, 2.0, n)
    soft = np.array([1e-3, 1e-2, 0.1, 1.0, 10.0]) * SHIFT.regularise
    w[:3] = 0.0  # exact zero modes, not coupled to the cell deformation
    for _ in range(3):  # relative to the mean diagonal the shift policy uses (a fixed point)
        w[3:8] = soft * SHIFT.scale(sp.diags(w))
    B = rng.normal(size=(n, 4)) * np.sqrt(w)[:, None]  # b_k ~ √λ_k: every mode contributes O(1)
    B[:3] = 0.0
    live = w > 0
    Schur = B[live].T @ (B[live] / w[live, None])
    A = 2.5
    HFF = Schur + np.eye(4)
    for be in available_backends():
        C, Y, info = _response_with_zero_modes(SymmetricSolver(be), sp.diags(w).tocsc(), B, HFF, A, "test")
        np.testing.assert_allclose(C, np.eye(4) / A, rtol=0, atol=1e-9)
        assert info["iterations"] < 30, info
        assert np.abs(Y[:3]).max() == 0.0  # the zero modes are never touched


def test_ill_conditioned_consistent_system_is_refused_not_called_floppy():
    """A rigid network whose E_uu is too ill-conditioned for the pseudo-inverse iteration must
    not come out as floppy (G = 0, a wrong number): the 8 μm Mikado network at L/λ = 2.5, seed 5,
    meshed with 32 equal elements per crosslink span (elements down to 1e-4 μm), has a linear
    response on 8 and 16 elements per span (G ≈ 4.1e-4 pN/μm). On it, CG on E_uu Y = E_uF gets
    the residual to 3e-7 of |E_uF| (consistent: no driven zero mode) and then diverges before C
    settles. That is a ConvergenceError, not a NotRigidError."""
    import scipy.sparse as sp

    from semiflex import Box, Monodisperse, Species
    from semiflex.errors import ConvergenceError
    from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
    from semiflex.solve.response import _response_with_zero_modes

    sp_ = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    spec = NetworkSpec(Box(8.0, 8.0), (sp_,), (Density(L_over_lambda=2.5),), seed=5,
                       crosslinks=CrosslinkSpec(min_spacing=0.003), interior_nodes=31, max_segment_lb=0)
    model = EnergyModel(build_network(spec)[0])
    H, HuF, HFF = model.second_derivatives(np.zeros(model.n_free), np.eye(2))
    with pytest.raises(ConvergenceError, match="not floppy"):
        _response_with_zero_modes(SymmetricSolver("auto"), sp.csc_matrix(H), HuF, HFF, model.area, "test")


def test_stiff_springs_are_refused_not_reported_floppy(tmp_path, capsys):
    """Spring crosslinks of k = 1e9 pN/μm on μ = 1 pN filaments set E_uu's median diagonal, so
    the zero-mode threshold ε (1e-10 of it) lies above the softest bending mode (1e-4 pN/μm):
    the direct solve was diverted, the pseudo-inverse path found no solution, and `shear`
    printed G = 0, 'floppy', exit 0, where a dense solve gives G = 0.1606 pN/μm (audit, stop 36).
    The disagreement between the paths is now refused; k = 1e8 is measured as before."""
    from semiflex.cli import main
    from semiflex.errors import NumericalError

    def doc(k):
        return {"seed": 2, "box": {"W": 5.0},
                "species": [{"name": "actin", "mu": 1.0, "l_b": 0.02, "lengths": {"kind": "mono", "L": 2.0},
                             "density": {"L_over_lc": 10.0}}],
                "crosslinks": {"mode": "spring", "k": k, "min_spacing": 0.0},
                "discretization": {"max_segment": 0.1}}

    net, _ = build_network(spec_from_dict(doc(1e8)))
    G8 = linear_response(EnergyModel(net)).G
    assert 0.15 < G8 < 0.17
    net, _ = build_network(spec_from_dict(doc(1e9)))
    with pytest.raises(NumericalError, match="too ill-conditioned to decide"):
        linear_response(EnergyModel(net))
    cfg = tmp_path / "k.toml"
    cfg.write_text('seed = 2\n[box]\nW = 5.0\n[[species]]\nname = "actin"\nmu = 1.0\nl_b = 0.02\n'
                   'lengths = { kind = "mono", L = 2.0 }\ndensity = { L_over_lc = 10.0 }\n'
                   '[crosslinks]\nmode = "spring"\nk = 1e9\nmin_spacing = 0.0\n[discretization]\nmax_segment = 0.1\n')
    assert main(["shear", str(cfg), "--json"]) == 2
    err = capsys.readouterr().err
    assert "too ill-conditioned to decide" in err
    assert err.strip().endswith("(input: k.toml)")  # a batch of runs must say which input it was
