"""Tests of the solvers (semiflex.solve): minimisers, linear response, error handling.

Independent references used here: the two minimisers against each other (sparse Newton
vs scipy's L-BFGS-B, which share only the energy and gradient), the exact linear-response
modulus against finite-strain energy moduli from both, the sparse factorisations
(CHOLMOD, PARDISO, cholespy, SuperLU) against each other, and the symmetries a rotation-invariant energy at
zero prestress imposes on the elastic tensor (C_ijkl = C_jikl = C_klij, Born bound G ≤ G_born).
"""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import (Box, ConvergenceError, InputError, Monodisperse, Nematic, NumericalError,
                      Species)
from semiflex.box import rotated_shear, simple_shear
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.protocols.measure import measure_shear
from semiflex.protocols.shear import energy_modulus
from semiflex.solve.linalg import NotPositiveDefinite, SymmetricSolver, available_backends
from semiflex.solve.minimize import minimize_lbfgsb, minimize_newton
from semiflex.solve.response import linear_response

LBFGS_TOL = 5e-5  # L-BFGS-B is slow on these stiff problems; 5e-5 keeps energies to ~3e-7
NEWTON_TOL = 1e-9

needs_cholmod = pytest.mark.skipif("cholmod" not in available_backends(), reason="scikit-sparse missing")
needs_cholespy = pytest.mark.skipif("cholespy" not in available_backends(), reason="cholespy missing")
needs_pardiso = pytest.mark.skipif("pardiso" not in available_backends(), reason="pypardiso missing")
#: the backends installed here other than SuperLU, which every one of them is checked against
CHOLESKY = [b for b in available_backends() if b != "superlu"]


# ------------------------------------------------------------------ networks
@pytest.fixture(scope="module")
def spring():
    """Spring network, 1384 DOF: soft crosslinks (k = 10 pN/μm) and uniform 0.3 μm segments
    keep L-BFGS-B's iteration count in the hundreds."""
    sp = Species.from_bending_length("actin", 1.0, 0.05, Monodisperse(2.0))
    net, rep = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8),), seed=1,
                                         crosslinks=CrosslinkSpec(mode="spring", k=10.0), max_segment=0.3))
    m = EnergyModel(net)
    assert 1000 <= m.n_free <= 3000
    return net, rep, m


@pytest.fixture(scope="module")
def pin():
    """Pinned isotropic network (≈4000 DOF, crosslinks as shared nodes)."""
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    net, rep = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8),), seed=1))
    return net, rep, EnergyModel(net)


@pytest.fixture(scope="module")
def nematic():
    """Pinned nematic network (S = 0.6, director along x): G(φ) depends strongly on φ."""
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0), orientation=Nematic(0.6))
    net, rep = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8),), seed=1))
    return net, rep, EnergyModel(net)


@pytest.fixture(scope="module")
def lbfgs_cache(spring):
    """L-BFGS-B equilibria of the spring network, computed once per strain."""
    _, _, m = spring
    cache = {}

    def get(gamma):
        if gamma not in cache:
            cache[gamma] = minimize_lbfgsb(m, simple_shear(gamma), tol=LBFGS_TOL)
        return cache[gamma]

    return get


# ------------------------------------------------------------------ minimisers agree
@pytest.mark.parametrize("gamma", [1e-3, 0.05])
def test_newton_and_lbfgsb_agree(spring, lbfgs_cache, gamma):
    _, _, m = spring
    F = simple_shear(gamma)
    rn = minimize_newton(m, F, tol=NEWTON_TOL).require()
    rl = lbfgs_cache(gamma).require()
    assert rn.residual <= NEWTON_TOL and rl.residual <= LBFGS_TOL
    assert rn.method == "newton" and rl.method == "lbfgsb"
    assert rn.energy > 0
    assert rl.energy == pytest.approx(rn.energy, rel=1e-6)
    assert rn.energy <= rl.energy * (1 + 1e-12)  # both are the same minimum; Newton is tighter
    # same state: x differs by at most ~residual/stiffness; 5e-3 of the non-affine field
    assert np.abs(rl.x - rn.x).max() <= 5e-3 * np.abs(rn.x).max()
    # the reported energy and residual describe the returned state
    E, g = m.value_and_gradient(rn.x, F)
    assert rn.energy == pytest.approx(E, rel=1e-14)
    assert rn.residual == pytest.approx(np.abs(g).max() / rn.force_scale, rel=1e-12)
    assert rn.force_scale == pytest.approx(1.0 * gamma)  # μ_max·|F − I|_max


def test_newton_is_quadratic_near_the_minimum(pin):
    """At small strain the energy is nearly quadratic: Newton needs only a few steps."""
    _, _, m = pin
    r = minimize_newton(m, simple_shear(1e-3), tol=NEWTON_TOL).require()
    assert r.iterations <= 6
    assert r.n_factorizations >= r.iterations


def test_newton_roundoff_floor_is_below_1e9(pin):
    """Plain Newton steps (no line search) from Newton's own end point push the residual
    of the pinned network at γ = ±1e-4 below 1e-9: that is where roundoff stops them."""
    _, _, m = pin
    solver = SymmetricSolver()
    for gamma in (1e-4, -1e-4):
        F = simple_shear(gamma)
        r = minimize_newton(m, F).require()
        x = r.x
        for _ in range(2):
            _, g = m.value_and_gradient(x, F)
            x = x - solver.factor(m.hessian(x, F))(g)
        _, g = m.value_and_gradient(x, F)
        assert np.abs(g).max() / r.force_scale <= 1e-9


def test_newton_reaches_tight_tolerance(pin):
    _, _, m = pin
    for gamma in (1e-4, -1e-4):
        r = minimize_newton(m, simple_shear(gamma), tol=1e-9)
        assert r.converged, r.message


# ------------------------------------------------------------------ linear response
@pytest.mark.parametrize("which", ["pin", "spring"])
def test_linear_response_equals_newton_energy_modulus(request, which):
    _, _, m = request.getfixturevalue(which)
    lr = linear_response(m)
    em = energy_modulus(m, 1e-4, method="newton")
    assert em.converged
    assert lr.G > 0
    assert em.G == pytest.approx(lr.G, rel=1e-3)
    # ±γ differ at O(γ) (a finite sample is not centrosymmetric); their mean cancels that
    assert abs(em.G_plus - em.G_minus) <= 1e-2 * lr.G
    assert lr.n_dof == m.n_free


def test_linear_response_equals_lbfgsb_energy_modulus(spring, lbfgs_cache):
    _, _, m = spring
    lr = linear_response(m)
    rp, rm = lbfgs_cache(1e-4).require(), lbfgs_cache(-1e-4).require()
    G = (rp.energy + rm.energy) / (m.area * 1e-4**2)
    assert G == pytest.approx(lr.G, rel=1e-3)


@pytest.mark.parametrize("backend", CHOLESKY)
@pytest.mark.parametrize("which", ["pin", "spring"])
def test_backends_agree(request, which, backend):
    _, _, m = request.getfixturevalue(which)
    a = linear_response(m, backend=backend)
    b = linear_response(m, backend="superlu")
    assert (a.backend, b.backend) == (backend, "superlu")
    assert b.G == pytest.approx(a.G, rel=1e-8)
    np.testing.assert_allclose(b.C, a.C, rtol=0, atol=1e-8 * np.abs(a.C).max())
    np.testing.assert_allclose(b.nonaffine_per_strain, a.nonaffine_per_strain, rtol=0,
                               atol=1e-7 * np.abs(a.nonaffine_per_strain).max())


@pytest.mark.parametrize("which", ["pin", "spring", "nematic"])
def test_elastic_tensor_symmetries_and_born_bound(request, which):
    _, _, m = request.getfixturevalue(which)
    lr = linear_response(m)
    C, Cb = lr.C, lr.C_born
    s = np.abs(C).max()
    assert C.shape == (2, 2, 2, 2)
    np.testing.assert_allclose(C, C.transpose(1, 0, 2, 3), rtol=0, atol=1e-8 * s)  # minor
    np.testing.assert_allclose(C, C.transpose(0, 1, 3, 2), rtol=0, atol=1e-8 * s)  # minor
    np.testing.assert_allclose(C, C.transpose(2, 3, 0, 1), rtol=0, atol=1e-8 * s)  # major
    np.testing.assert_allclose(Cb, Cb.transpose(1, 0, 2, 3), rtol=0, atol=1e-8 * np.abs(Cb).max())
    assert C[0, 1, 0, 1] == lr.G
    assert Cb[0, 1, 0, 1] == lr.G_born
    assert 0 < lr.G <= lr.G_born
    # relaxation only lowers the energy of any deformation: C_born − C is positive semidefinite
    w = np.linalg.eigvalsh((Cb - C).reshape(4, 4))
    assert w.min() >= -1e-8 * s
    # the relaxed tensor of a rigid network is positive on symmetric strains
    P = np.array([[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1]], float)  # (ε00, ε01, ε11) → F − I
    assert np.linalg.eigvalsh(P.T @ C.reshape(4, 4) @ P).min() > 0


def test_nonaffine_field_relaxes_the_affine_state(pin):
    """δu/δγ from linear response is the first-order equilibrium: at γ = 1e-6 the state
    γ·δu/δγ has residual forces O(γ²), far below the affine state's."""
    _, _, m = pin
    lr = linear_response(m)
    g = 1e-6
    F = simple_shear(g)
    x1 = m.flatten(g * lr.nonaffine_per_strain)
    _, g_aff = m.value_and_gradient(m.zeros(), F)
    _, g_lin = m.value_and_gradient(x1, F)
    assert np.abs(g_lin).max() <= 1e-4 * np.abs(g_aff).max()
    assert np.all(lr.nonaffine_per_strain[m.pinned] == 0)


@pytest.mark.parametrize("phi", [np.pi / 6, np.pi / 4])
def test_shear_modulus_at_angle_matches_rotated_energy_modulus(nematic, phi):
    _, _, m = nematic
    lr = linear_response(m)
    assert lr.shear_modulus(0.0) == pytest.approx(lr.G, rel=1e-12)
    assert lr.shear_modulus(np.pi / 2) == pytest.approx(lr.G, rel=1e-9)  # t, n → n, −t
    Gphi = lr.shear_modulus(phi)
    assert abs(Gphi - lr.G) > 0.2 * lr.G  # nematic: the angle matters, so the check bites
    em = energy_modulus(m, 1e-4, method="newton", phi=phi)
    assert em.G == pytest.approx(Gphi, rel=1e-3)


# ------------------------------------------------------------------ non-convergence
def test_lbfgsb_maxiter_not_converged(spring):
    _, _, m = spring
    r = minimize_lbfgsb(m, simple_shear(0.01), maxiter=3)
    assert r.converged is False
    assert r.residual > 1e-6
    with pytest.raises(ConvergenceError, match="lbfgsb"):
        r.require("a modulus")


def test_newton_maxiter_not_converged(spring):
    _, _, m = spring
    r = minimize_newton(m, simple_shear(0.3), maxiter=1)
    assert r.converged is False and r.iterations == 1
    with pytest.raises(ConvergenceError):
        r.require()


@pytest.mark.parametrize("method,kw", [("lbfgsb", {"maxiter": 2}), ("newton", {"maxiter": 1})])
def test_measure_shear_refuses_unconverged(spring, method, kw):
    net, rep, m = spring
    with pytest.raises(ConvergenceError):
        measure_shear(net, rep.to_dict(), method=method, strain=0.05, model=m, **kw)
    with pytest.raises(ConvergenceError):
        energy_modulus(m, 0.05, method=method, **kw)


def test_energy_modulus_without_require_reports_unconverged(spring):
    _, _, m = spring
    em = energy_modulus(m, 0.05, method="lbfgsb", require=False, maxiter=2)
    assert em.converged is False and em.residual > 1e-6


# ------------------------------------------------------------------ indefinite Hessian
@pytest.mark.parametrize("backend", available_backends())
def test_newton_through_indefinite_hessian(spring, lbfgs_cache, backend):
    """At γ = 0.3 the affine starting state compresses filaments: E_uu is indefinite there,
    so Newton must shift it. It must still reach a minimum at least as low as L-BFGS-B's."""
    _, _, m = spring
    F = simple_shear(0.3)
    with pytest.raises(NotPositiveDefinite):
        SymmetricSolver(backend).factor(m.hessian(m.zeros(), F))
    rn = minimize_newton(m, F, tol=1e-6, backend=backend)
    assert rn.converged and rn.residual <= 1e-6, rn.message
    rl = lbfgs_cache(0.3).require()
    assert rn.energy <= rl.energy * (1 + 1e-6)
    # Newton's end point is a minimum, not a saddle: the Hessian there is positive definite
    SymmetricSolver(backend).factor(m.hessian(rn.x, F))


def test_newton_end_game_is_fast_through_an_indefinite_start(spring):
    """Through the indefinite start at γ = 0.3 the shift τ must rise above zero and shrink as
    the minimum nears (the ladder of solve.linalg.SHIFT): the last steps are Newton steps
    with a vanishing shift, so each of the last two cuts the residual at least 100× on the
    way to a tight tolerance (a shift kept at the scale of the soft modes gives the slow,
    linear end game that 1e-10 would take tens of iterations to reach)."""
    _, _, m = spring
    trace = []

    def seen(p):
        if p.stage == "minimise" and p.total is None:
            trace.append((p.info["shift"], p.info["residual"]))

    r = minimize_newton(m, simple_shear(0.3), tol=1e-10, progress=seen)
    assert r.converged, r.message
    shifts = [s for s, _ in trace]
    res = [x for _, x in trace]
    assert max(shifts) > 0.0 and shifts[-1] < 1e-3 * max(shifts)
    assert res[-1] <= 1e-10 and res[-2] <= 1e-2 * res[-3] and res[-1] <= 1e-2 * res[-2]


# ------------------------------------------------------------------ bad input
def test_nan_displacements(pin):
    """From the code: value_and_gradient and hessian check for NaN/inf and raise
    NumericalError; a NaN starting point therefore stops both minimisers."""
    _, _, m = pin
    x = m.zeros()
    x[7] = np.nan
    F = simple_shear(0.01)
    with pytest.raises(NumericalError):
        m.value_and_gradient(x, F)
    with pytest.raises(NumericalError):
        m.hessian(x, F)
    with pytest.raises(NumericalError):
        minimize_newton(m, F, x0=x)
    with pytest.raises(NumericalError):
        minimize_lbfgsb(m, F, x0=x)


def test_nan_displacements_energy_raises(pin):
    _, _, m = pin
    x = m.zeros()
    x[7] = np.nan
    with pytest.raises(NumericalError):
        m.energy(x, simple_shear(0.01))


@pytest.mark.parametrize("F", [np.eye(3), np.ones(4), np.array([[1.0, np.nan], [0.0, 1.0]]),
                               np.array([[1.0, np.inf], [0.0, 1.0]]), [[1.0, 0.1]]])
def test_bad_deformation_raises_input_error(pin, F):
    _, _, m = pin
    x = m.zeros()
    for call in (m.energy, m.value_and_gradient, m.gradient_F, m.hessian, m.mixed, m.partition,
                 m.term_energies):
        with pytest.raises(InputError):
            call(x, F)
    if np.shape(F) == (2, 2):
        for run in (minimize_newton, minimize_lbfgsb):
            with pytest.raises(InputError):
                run(m, F)


@pytest.mark.parametrize("run", [minimize_newton, minimize_lbfgsb])
def test_minimizers_reject_bad_F_shape(pin, run):
    _, _, m = pin
    with pytest.raises(InputError):
        run(m, np.eye(3))


def test_bad_dof_vector_raises_input_error(pin):
    _, _, m = pin
    for x in (np.zeros(m.n_free + 2), np.zeros((m.n_free, 1)), np.zeros(3)):
        with pytest.raises(InputError):
            m.energy(x, np.eye(2))
    with pytest.raises(InputError):
        minimize_newton(m, np.eye(2), tol=0.0)
    with pytest.raises(InputError):
        SymmetricSolver("umfpack")


def test_rotated_shear_is_simple_shear_rotated():
    """rotated_shear(γ, φ) = R(−φ) simple_shear(γ) R(−φ)ᵀ: φ runs from the shear direction to
    the director, here along x (semiflex.box; used by the angle test above)."""
    for phi in (0.0, np.pi / 6, 1.0):
        R = np.array([[np.cos(phi), np.sin(phi)], [-np.sin(phi), np.cos(phi)]])
        np.testing.assert_allclose(rotated_shear(0.1, phi), R @ simple_shear(0.1) @ R.T, atol=1e-15)


@pytest.mark.parametrize("backend", available_backends())
def test_symmetric_solver_checks_symmetry(backend):
    """A non-symmetric matrix is refused (CHOLMOD would silently use one triangle), a
    symmetric one solves exactly, and NaN entries are named as such."""
    import scipy.sparse as sp

    rng = np.random.default_rng(3)
    n = 40
    B = sp.random(n, n, density=0.1, random_state=4, format="csr")
    A = (B @ B.T + sp.identity(n)).tocsr()
    b = rng.standard_normal(n)
    x = SymmetricSolver(backend).factor(A)(b)
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-10)
    N = A.tolil()
    N[0, 5] += 1e-3  # one entry off by 1e-3 of the diagonal scale breaks symmetry
    with pytest.raises(InputError, match="not symmetric"):
        SymmetricSolver(backend).factor(N.tocsr())
    A2 = A.copy()
    A2.data[0] = np.nan
    with pytest.raises(NumericalError, match="NaN"):
        SymmetricSolver(backend).factor(A2)


class _LoggingSolver:
    """A SymmetricSolver that records (iteration's matrix, shift, accepted) for every factorisation;
    ``cheap``: what it reports as failures_are_cheap."""

    def __init__(self, cheap: bool):
        self._s = SymmetricSolver("superlu")
        self.failures_are_cheap = cheap
        self.log: list = []
        self.backend = "superlu"

    @property
    def n_factorizations(self):
        return self._s.n_factorizations

    def factor(self, A, shift=0.0):
        try:
            out = self._s.factor(A, shift=shift)
        except NotPositiveDefinite:
            self.log.append((id(A), shift, False))
            raise
        self.log.append((id(A), shift, True))
        return out


def test_newton_keeps_a_shift_that_could_not_fall():
    """An iteration whose τ/3 was refused is followed by one that starts at τ itself (no τ/3
    probe), on a network whose buckled filaments keep E_uu indefinite for several iterations;
    galloping (dear refusals) and climbing (cheap ones) find the same rungs, hence the same
    equilibrium bit for bit (test_newton_gallops_only_where_refusals_are_dear)."""
    sp_ = Species.from_bending_length("F-actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp_,), (Density(L_over_lambda=8.0),), seed=3))
    m = EnergyModel(net)
    s = _LoggingSolver(cheap=True)
    r = minimize_newton(m, simple_shear(0.1), solver=s)
    assert r.converged
    its = []  # per iteration (one matrix each): the factorisations tried, in order
    for key, tau, ok in s.log:
        if not its or its[-1][0] != key:
            its.append((key, []))
        its[-1][1].append((tau, ok))
    held = probed = 0
    for (_, a), (_, b) in zip(its[:-1], its[1:]):
        accepted = [t for t, ok in a if ok]
        if a[0][0] > 0 and a[0][1] is False and accepted:  # τ/3 refused: τ or more was kept
            assert b[0][0] == accepted[-1]  # the next one starts there, no τ/3 probe
            held += 1
        elif a[0][0] > 0 and a[0][1] is True and b[0][0] > 0:
            assert b[0][0] < a[0][0]  # after a τ that fell, the next probes τ/3 again
            probed += 1
    assert held >= 1 and probed >= 1  # both branches exercised


def test_all_backends_certify_definiteness_and_follow_the_same_newton_path():
    """SuperLU in symmetric mode gives the inertia by its pivots: an indefinite matrix is refused
    as by CHOLMOD (and cholespy), so damped Newton shifts at the same iterations and every backend
    reaches the same equilibrium (before, SuperLU took unshifted steps on indefinite Hessians and
    ended in another equilibrium: the demo's Newton G differed by 0.2–4 %)."""
    import scipy.sparse as sp

    from semiflex.box import simple_shear
    from semiflex.generate import Density, NetworkSpec, build_network
    from semiflex.energy.model import EnergyModel
    from semiflex.solve.linalg import NotPositiveDefinite, SymmetricSolver, available_backends
    from semiflex.solve.minimize import minimize_newton
    from semiflex import Box, Monodisperse, Species

    n = 12
    L = sp.diags([2 * np.ones(n), -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1])
    A = sp.kronsum(L, L).tocsc()
    lam = np.linalg.eigvalsh(A.toarray())
    for backend in available_backends():
        SymmetricSolver(backend).factor(A)  # positive definite: accepted
        with pytest.raises(NotPositiveDefinite):
            SymmetricSolver(backend).factor(A, shift=-0.5 * (lam[2] + lam[3]))  # two negative eigenvalues
    if len(available_backends()) < 2:
        return
    sp_ = Species.from_bending_length("F-actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    # 3 μm (7568 DOF): 12 iterations, 27 factorisations climbing the shift (4 μm: 16 and 34, 2.5× the time)
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp_,), (Density(L_over_lambda=6.0),), seed=1))
    m = EnergyModel(net)
    r = {b: minimize_newton(m, simple_shear(0.05), backend=b) for b in available_backends()}
    for b in available_backends():
        assert r[b].converged
        assert r[b].iterations == r["superlu"].iterations, b
        assert r[b].energy == pytest.approx(r["superlu"].energy, rel=1e-12), b
        np.testing.assert_allclose(r[b].x, r["superlu"].x, atol=1e-9, err_msg=b)


def test_newton_refuses_a_saddle_but_accepts_zero_modes():
    """A stationary point with negative curvature is not reported as an equilibrium; zero modes
    (flat directions) are no negative curvature."""
    from semiflex.solve.minimize import _positive_semidefinite

    import scipy.sparse as sp

    solver = SymmetricSolver("auto")
    n = 10
    L = sp.diags([2 * np.ones(n), -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1]).tocsc()
    lam0 = np.linalg.eigvalsh(L.toarray())[0]
    assert _positive_semidefinite(solver, L)
    assert _positive_semidefinite(solver, (L - lam0 * sp.identity(n)).tocsc())  # singular, PSD
    assert not _positive_semidefinite(solver, (L - 1.5 * lam0 * sp.identity(n)).tocsc())  # a negative eigenvalue


# ------------------------------------------------------------------ backend choice (issue 16)
def _grid(n=12, periodic=False):
    """2D grid Laplacian (n² DOF; DOF pairs 2k, 2k+1 are neighbours, so every 2×2 diagonal block
    is positive definite): Dirichlet → positive definite, periodic → one exact zero mode."""
    import scipy.sparse as sp

    d = [2 * np.ones(n), -np.ones(n - 1), -np.ones(n - 1)]
    L = sp.diags(d + ([[-1.0], [-1.0]] if periodic else []), [0, -1, 1] + ([n - 1, -(n - 1)] if periodic else []))
    return sp.kronsum(L, L).tocsc()


def test_auto_prefers_cholmod_then_pardiso_then_cholespy_then_superlu_and_records_it(monkeypatch, pin):
    """``auto`` runs the first installed of CHOLMOD (scikit-sparse), PARDISO (pypardiso),
    cholespy, SuperLU; the linear response and the provenance record name the one that ran (the
    handles are hidden in-process to reach every branch)."""
    import semiflex.solve.linalg as la
    from semiflex.provenance import linear_solver

    _, _, m = pin
    expect = ("cholmod" if la._cholmod is not None else "pardiso" if la._HAS_PARDISO
              else "cholespy" if la._cholespy is not None else "superlu")
    assert la.resolve_backend("auto") == expect
    monkeypatch.setattr(la, "_cholmod", None)
    if la._HAS_PARDISO:
        assert la.available_backends()[0] == "pardiso"
        assert linear_response(m).backend == "pardiso" and linear_solver()["backend"] == "pardiso"
        assert "PARDISO" in linear_solver()["method"]
    monkeypatch.setattr(la, "_HAS_PARDISO", False)
    with pytest.raises(InputError, match="pypardiso"):
        SymmetricSolver("pardiso")
    if la._cholespy is not None:
        assert la.available_backends() == ["cholespy", "superlu"]
        assert la.resolve_backend("auto") == "cholespy"
        lr = linear_response(m)
        assert lr.backend == "cholespy"
        assert linear_solver()["backend"] == "cholespy" and "cholespy" in linear_solver()["method"]
        with pytest.raises(InputError, match="scikit-sparse"):
            la.resolve_backend("cholmod")
    monkeypatch.setattr(la, "_cholespy", None)
    assert la.available_backends() == ["superlu"]
    assert linear_response(m).backend == "superlu" and linear_solver()["backend"] == "superlu"
    with pytest.raises(InputError, match="cholespy"):
        SymmetricSolver("cholespy")


@needs_cholespy
def test_cholespy_backend_solves_shifts_and_refuses_like_cholmod():
    """Solutions for one and several right-hand sides, A + shift·I, and refusals that come from
    CHOLMOD inside cholespy — not from the 2×2-block pre-check, which these matrices pass: one
    negative eigenvalue, and an exact zero mode (periodic grid Laplacian, λ = 0 to round-off)."""
    import scipy.sparse as sp

    from semiflex.solve.linalg import _check_pair_blocks

    A = _grid()
    n = A.shape[0]
    lam = np.linalg.eigvalsh(A.toarray())
    rng = np.random.default_rng(0)
    B = rng.standard_normal((n, 3))
    solve = SymmetricSolver("cholespy").factor(A.tocsr())
    np.testing.assert_allclose(A @ solve(B), B, rtol=0, atol=1e-12 * np.abs(B).max())
    np.testing.assert_allclose(A @ solve(B[:, 0]), B[:, 0], rtol=0, atol=1e-12 * np.abs(B).max())
    shifted = SymmetricSolver("cholespy").factor(A, shift=0.5)
    np.testing.assert_allclose((A + 0.5 * sp.identity(n)) @ shifted(B), B, rtol=0, atol=1e-12 * np.abs(B).max())
    indefinite = (A - 0.5 * (lam[0] + lam[1]) * sp.identity(n)).tocsc()
    for M, shift in ((indefinite, 0.0), (A, -0.5 * (lam[0] + lam[1])), (_grid(periodic=True), 0.0)):
        _check_pair_blocks(M + shift * sp.identity(n))  # passes: the refusal below is CHOLMOD's
        with pytest.raises(NotPositiveDefinite, match="cholespy"):
            SymmetricSolver("cholespy").factor(M, shift=shift)


@needs_pardiso
def test_pardiso_backend_solves_shifts_refuses_and_reuses_its_analysis():
    """PARDISO (MKL) through one SymmetricSolver: one and several right-hand sides, A + shift·I,
    a matrix whose diagonal is not stored (shifted to positive definite), a new pattern after
    another (analysed again), refusals of indefinite matrices that the 2×2-block pre-check
    passes, and a stale factor refused rather than used. (An exact zero mode whose round-off
    pivot comes out positive is factorised, as by scikit-sparse's CHOLMOD: the module's note.)"""
    import scipy.sparse as sp

    from semiflex.solve.linalg import _check_pair_blocks

    A = _grid()
    n = A.shape[0]
    lam = np.linalg.eigvalsh(A.toarray())
    B = np.random.default_rng(0).standard_normal((n, 3))
    tol = 1e-12 * np.abs(B).max()
    s = SymmetricSolver("pardiso")
    solve = s.factor(A.tocsr())
    np.testing.assert_allclose(A @ solve(B), B, rtol=0, atol=tol)
    np.testing.assert_allclose(A @ solve(B[:, 0]), B[:, 0], rtol=0, atol=tol)
    ref = SymmetricSolver("superlu").factor(A)(B)
    np.testing.assert_allclose(solve(B), ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())
    shifted = s.factor(A, shift=0.5)
    np.testing.assert_allclose((A + 0.5 * sp.identity(n)) @ shifted(B), B, rtol=0, atol=tol)
    with pytest.raises(NumericalError, match="after the solver factorised another"):
        solve(B)  # the handle holds the shifted factor now
    # no stored diagonal: [[0, 1], [1, 0]] blocks, + 2·I has eigenvalues 1 and 3
    k = np.arange(8)
    off = sp.csc_matrix((np.ones(8), (k, k ^ 1)), shape=(8, 8))
    assert off.diagonal().tolist() == [0.0] * 8 and off.nnz == 8
    x = s.factor(off, shift=2.0)(np.arange(8.0))
    np.testing.assert_allclose((off + 2 * sp.identity(8)) @ x, np.arange(8.0), rtol=0, atol=1e-12)
    indefinite = (A - 0.5 * (lam[0] + lam[1]) * sp.identity(n)).tocsc()
    for M, shift in ((indefinite, 0.0), (A, -0.5 * (lam[0] + lam[1]))):
        _check_pair_blocks(M, shift)  # passes: the refusal below is PARDISO's
        with pytest.raises(NotPositiveDefinite, match="PARDISO"):
            s.factor(M, shift=shift)
    solve = s.factor(A)  # the analysis of A's pattern again, after the others: still exact
    np.testing.assert_allclose(A @ solve(B), B, rtol=0, atol=tol)


@needs_pardiso
def test_pardiso_refusal_threshold_matches_superlus_inertia():
    """Where A + τI stops being positive definite, PARDISO refuses it exactly where SuperLU's
    pivots (the inertia, Sylvester) turn negative: at τ = −λ_min ± 1e-6·|λ_min|."""
    import scipy.sparse as sp

    rng = np.random.default_rng(5)
    n = 60
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = np.linspace(1.0, 3.0, n)
    w[7] = -0.4
    A = sp.csc_matrix(np.round((Q * w) @ Q.T, 14))
    A = (A + A.T) / 2
    lmin = np.linalg.eigvalsh(A.toarray())[0]
    for backend in ("pardiso", "superlu"):
        SymmetricSolver(backend).factor(A, shift=-lmin * (1 + 1e-6))
        with pytest.raises(NotPositiveDefinite):
            SymmetricSolver(backend).factor(A, shift=-lmin * (1 - 1e-6))


@needs_cholespy
def test_cholespy_refusal_prints_nothing():
    """CHOLMOD inside cholespy prints "CHOLMOD warning: not positive definite" with C's printf on
    standard output at every refusal (damped Newton provokes them on purpose), which would land
    in the middle of ``--json`` output; semiflex switches SuiteSparse's printing off."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np, scipy.sparse as sp\n"
            "from semiflex.solve.linalg import SymmetricSolver, NotPositiveDefinite, CHOLESPY_SILENT\n"
            "A = sp.csc_matrix(np.array([[2.0, 0, 3.0, 0], [0, 2.0, 0, 0], [3.0, 0, 2.0, 0], [0, 0, 0, 1.0]]))\n"
            "try:\n    SymmetricSolver('cholespy').factor(A)\nexcept NotPositiveDefinite:\n"
            "    import sys; sys.stderr.write('refused %s' % CHOLESPY_SILENT)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ))
    assert r.returncode == 0 and r.stderr.strip().endswith("refused True"), r.stderr
    assert r.stdout == ""


def test_the_shift_policy_ladder_and_regulariser():
    """semiflex.solve.linalg.SHIFT, the one shift policy: the escalation ladder finds the first
    rung (1e-10 × mean|diag| × 3^k) above a negative eigenvalue; the regulariser is 1e-10 of
    the median diagonal, which a stiff minority does not move, and climbs only to the
    round-off level 1e-10 × mean|diag| — a matrix that needs more has negative curvature."""
    import scipy.sparse as sp

    from semiflex.solve.linalg import SHIFT, NotPositiveDefinite

    rng = np.random.default_rng(3)
    n = 30
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = np.linspace(1.0, 2.0, n)
    w[4] = -0.3
    A = sp.csc_matrix(((Q * w) @ Q.T + ((Q * w) @ Q.T).T) / 2)
    s = SHIFT.scale(A)
    assert s == pytest.approx(np.abs(A.diagonal()).mean())
    solver = SymmetricSolver("superlu")
    _, tau = SHIFT.escalate(lambda t: solver.factor(A, shift=t), A)
    k = int(np.ceil(np.log(0.3 / (1e-10 * s)) / np.log(3.0)))
    ladder = 1e-10 * s * 3.0 ** np.arange(k - 1, k + 2)
    assert tau == pytest.approx(ladder[ladder > 0.3][0], rel=1e-12)
    # from a previous τ the ladder starts at τ/3: one rung down, then back up
    _, tau2 = SHIFT.escalate(lambda t: solver.factor(A, shift=t), A, tau=tau)
    assert tau2 == pytest.approx(tau, rel=1e-12)
    assert not SHIFT.semidefinite(solver, A)
    with pytest.raises(NotPositiveDefinite):
        SHIFT.regularised(lambda t: solver.factor(A, shift=t), A)
    # a singular semidefinite matrix with a stiff minority: ε from the median, not the mean
    d = np.r_[np.zeros(2), np.ones(n - 7), np.full(5, 1e6)]
    B = sp.csc_matrix(sp.diags(d))
    assert SHIFT.typical(B) == 1.0 and SHIFT.scale(B) > 1e5
    _, eps = SHIFT.regularised(lambda t: solver.factor(B, shift=t), B)
    assert eps == pytest.approx(1e-10)
    assert SHIFT.semidefinite(solver, B)


@pytest.mark.parametrize("start", [0.0, 3.0])
def test_galloping_finds_the_rung_climbing_finds_in_fewer_factorisations(start):
    """SHIFT.escalate(gallop=True) returns the rung the one-by-one climb returns (the first at
    which A + τI factorises and the step is accepted), with the same τ to the last bit, in
    fewer factorisations when many rungs are refused; the last matrix factorised is the one
    returned (a backend may keep only its latest factor); no rung at all is refused alike.
    Its speed (cholespy's 0.35 s refusals): benchmarks/bench_newton_shift.py --backend."""
    import scipy.sparse as sp

    from semiflex.solve.linalg import SHIFT

    rng = np.random.default_rng(3)
    n = 30
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    for lam_min in (-0.3, -1e-6, -40.0, 0.5):
        w = np.linspace(1.0, 2.0, n)
        w[4] = lam_min
        A = sp.csc_matrix(((Q * w) @ Q.T + ((Q * w) @ Q.T).T) / 2)
        solver = SymmetricSolver("superlu")
        first = None  # the lowest rung that factorises (the climb's answer without `accept`)
        for reject_first in (False, True):
            got = {}
            for gallop in (False, True):
                calls = []

                def factor(t):
                    calls.append(t)
                    solver.factor(A, shift=t)
                    return t

                def accept(t):  # optionally refuse the lowest rung that factorises
                    return not (reject_first and t == first)
                out, tau = SHIFT.escalate(factor, A, tau=start, accept=accept, gallop=gallop)
                first = tau if first is None else first
                assert out == tau and calls[-1] == tau
                got[gallop] = (tau, len(calls))
            assert got[True][0] == got[False][0]  # bit for bit
            assert got[True][0] > -lam_min
            if got[False][1] > 8:  # many refusals: galloping is cheaper
                assert got[True][1] < got[False][1]
    # refused at every rung, either way
    B = sp.lil_matrix(sp.identity(n))  # eigenvalues ±1e20 from a hollow 2×2 block, beyond the top rung (1e18)
    B[0, 0] = B[1, 1] = 0.0
    B[0, 1] = B[1, 0] = 1e20
    B = sp.csc_matrix(B)
    for gallop in (False, True):
        with pytest.raises(NotPositiveDefinite, match="did not factorise"):
            SHIFT.escalate(lambda t: SymmetricSolver("superlu").factor(B, shift=t), B, gallop=gallop)


def test_a_cold_start_bisects_below_the_gershgorin_rung_and_keeps_its_results():
    """From τ = 0 a refused matrix is bisected between rung 0 and the first rung above the
    Gershgorin bound (positive definite there, not probed): the same rung as the climb, bit for
    bit, in at most ⌈log₂ of that rung⌉ + 2 factorisations; with ``keeps_results`` the rung
    returned is not factorised again (its result is the one its own call returned)."""
    import math

    import scipy.sparse as sp

    from semiflex.solve.linalg import SHIFT

    rng = np.random.default_rng(5)
    n = 40
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    for lam_min in (-1e-7, -2e-3, -0.3, -40.0):
        w = np.linspace(1.0, 3.0, n)
        w[7] = lam_min
        A = sp.csc_matrix(((Q * w) @ Q.T + ((Q * w) @ Q.T).T) / 2)
        tg = SHIFT.gershgorin(A)
        assert tg > -lam_min  # a bound on the most negative eigenvalue
        dense = A.toarray() + (tg * (1 + 1e-12)) * np.eye(n)
        assert np.linalg.eigvalsh(dense).min() > 0
        got = {}
        for mode in ("climb", "gallop", "keep"):
            calls = []

            def factor(t):
                calls.append(t)
                SymmetricSolver("superlu").factor(A, shift=t)
                return ("factor of", t, len(calls))
            out, tau = SHIFT.escalate(factor, A, gallop=mode != "climb", keeps_results=mode == "keep")
            assert out[1] == tau
            got[mode] = (tau, len(calls), out[2])
        assert got["gallop"][0] == got["keep"][0] == got["climb"][0]
        k = got["climb"][1] - 1  # the rung found
        rungs = [0.0, SHIFT.negligible * SHIFT.scale(A)]
        while rungs[-1] <= tg:
            rungs.append(SHIFT.grow * rungs[-1])
        assert got["keep"][1] <= math.ceil(math.log2(len(rungs) - 1)) + 1
        assert got["keep"][1] <= got["gallop"][1] <= got["keep"][1] + 1  # at most the final refactorisation
        if k > 8:
            assert got["keep"][1] < got["climb"][1]
        assert got["keep"][2] <= got["keep"][1]  # its own call's result, possibly not the last call


def test_newton_gallops_only_where_refusals_are_dear():
    """minimize_newton gallops with cholespy and SuperLU, whose refusals cost a full
    factorisation, and climbs with scikit-sparse's CHOLMOD; the equilibrium is the same bit for
    bit, and the number of factorisations falls on a buckling network."""
    from semiflex.solve.minimize import minimize_newton

    assert not SymmetricSolver("superlu").failures_are_cheap
    if "cholmod" in available_backends():
        assert SymmetricSolver("cholmod").failures_are_cheap
    sp_ = Species.from_bending_length("actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    # a 3 μm box (12 318 DOF): 26 factorisations climbing, 18 galloping (4 μm: 28 and 18, 3× the time)
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp_,), (Density(L_over_lambda=8.0),), seed=1))
    m = EnergyModel(net)
    F = simple_shear(0.05)
    runs = {}
    for cheap in (True, False):
        solver = SymmetricSolver("superlu")
        solver.__class__ = type("S", (SymmetricSolver,), {"failures_are_cheap": cheap})
        r = minimize_newton(m, F, solver=solver)
        assert r.converged
        runs[cheap] = (r.x, solver.n_factorizations)
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    assert runs[False][1] < runs[True][1]
