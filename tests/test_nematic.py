"""Tests of semiflex.protocols.nematic (dissertation Chapter 5, Appendix B).

Independent references: explicit tensor rotation identities; the isotropic floppy-mode
equation 1/(n x) = E_3(x) solved separately; the G ∝ ρ⁷ scaling claimed in Sec. 5.3; the
small-strain limit of the finite-strain affine modulus (= 5.7); the affine (unrelaxed)
energy of a built network, E(u = 0, F); and the sign of the director strain under shear.
Network-level tests use small boxes; the margins are set from the values measured in
docs/results_nematic.md (stated next to each assertion).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, optimize, special

from semiflex import theory as th
from semiflex.protocols import nematic as nm
from semiflex.box import rotated_shear
from semiflex.energy.model import EnergyModel
from semiflex.errors import ConfigError, InputError
from semiflex.solve.response import linear_response

L = 2.0


# ----------------------------------------------------------------------------- pure functions
def test_director_frame_rotation_of_affine_tensor():
    rho = 20.0
    C0 = th.affine_elastic_tensor(1.0, rho, L, 0.6, 0.0)
    for d in (0.3, -1.1, 2.0):
        Cd = th.affine_elastic_tensor(1.0, rho, L, 0.6, d)
        np.testing.assert_allclose(nm.director_frame(Cd, d), C0, rtol=1e-9, atol=1e-12 * np.abs(C0).max())
    # rotation by θ then by −θ is the identity
    R = nm.director_frame(nm.director_frame(C0, 0.7), -0.7)
    np.testing.assert_allclose(R, C0, rtol=1e-12, atol=1e-12 * np.abs(C0).max())
    with pytest.raises(InputError):
        nm.director_frame(np.zeros((2, 2)), 0.0)


def test_bending_length_for_inverts_L_over_lambda():
    lb = nm.bending_length_for(L, 25.0, 5.0)
    assert lb == pytest.approx(L * (5.0 / 25.0 ** (4 / 3)) ** 3)  # 6.4e-4 μm for L = 2
    assert th.L_over_lambda(L, L / 25.0, lb) == pytest.approx(5.0, rel=1e-12)


def test_positive_phi_stretches_the_director():
    # φ is measured from the shear direction to the director (semiflex.box)
    for d in (0.0, 0.4):
        e = np.array([np.cos(d), np.sin(d)])
        for phi, sign in ((np.pi / 4, +1), (-np.pi / 4, -1)):
            F = rotated_shear(0.01, phi, d)
            assert sign * (np.linalg.norm(F @ e) - 1.0) > 4e-3


def test_floppy_modes_isotropic_limit():
    rho = th.rho_for_L_over_lc(25.0, L=L)
    sol = nm.floppy_mode_solution(0.0, rho, L)
    assert sol.solved and sol.f_N == 0.5
    assert sol.n_N == pytest.approx(2 * rho * L * L / np.pi, rel=1e-12)
    assert sol.ell_min_N == pytest.approx(sol.ell_min_I, rel=1e-8)
    # independent solution of 1/(n x) = E_3(x), smallest root
    n = sol.n_N
    x_ref = optimize.brentq(lambda x: 1.0 / (n * x) - special.expn(3, x), 1e-4, 0.5)
    assert sol.ell_min_N / sol.ell_N == pytest.approx(x_ref, rel=1e-8)
    # dense limit ℓ_min → 2ℓ_c²/L (E_3(0) = 1/2)
    dense = nm.floppy_mode_solution(0.0, 2000.0, L)
    assert dense.ell_min_N == pytest.approx(2 * dense.ell_N / dense.n_N, rel=0.01)
    # the two crossing models differ only through n_c: isotropic 2ρL²/π (5.1) against the
    # two-class count ρL²(1 − f) = ρL²/2 at S = 0; same equations otherwise
    two = nm.floppy_mode_solution(0.0, rho, L, "two_class")
    assert two.n_N == two.n_I == pytest.approx(rho * L * L / 2, rel=1e-12)
    x_two = optimize.brentq(lambda x: 1.0 / (two.n_N * x) - special.expn(3, x), 1e-4, 0.5)
    assert two.ell_min_N / two.ell_N == pytest.approx(x_two, rel=1e-8)


def test_floppy_modes_rho7_scaling():
    G = [nm.floppy_mode_solution(0.5, r, L).G for r in (300.0, 600.0)]
    assert np.log(G[1] / G[0]) / np.log(2.0) == pytest.approx(7.0, abs=0.1)  # measured 7.02


def test_floppy_modes_fall_faster_with_S_than_affine():
    rho = th.rho_for_L_over_lc(25.0, L=L)
    S = np.array([0.2, 0.4, 0.6, 0.7, 0.8])
    fm = nm.floppy_mode_G_ratio(S, rho, L)
    fm2 = nm.floppy_mode_G_ratio(S, rho, L, "two_class")
    aff = np.array([th.g_affine_nematic(1.0, rho, L, s, 0.0) for s in S]) / th.g_affine_monodisperse_rho(1.0, rho, L)
    assert np.all(np.diff(fm) < 0) and np.all(np.diff(fm2) < 0)
    assert np.all(fm < aff) and np.all(fm2 < fm)
    # S = 0.7 independently: (5.9) with the tail integrals ∫ P(ℓ) ℓ⁻³ dℓ by quadrature (not
    # E_3) and a 2D root solve started from the dense limit ℓ_min = 2ℓ_c/n, on the same n, ℓ_c
    def ref_G(sol):
        tail = lambda a, lc: integrate.quad(lambda x: np.exp(-x / lc) / lc * x ** -3.0, a, np.inf)[0]

        def f(t):
            aN, aI = np.exp(t)
            return [-3 * np.log(aN) - np.log(sol.n_N * tail(aI, sol.ell_I)),
                    -3 * np.log(aI) - np.log(sol.n_I * tail(aN, sol.ell_N))]

        t0 = np.log([2 * sol.ell_N / sol.n_N, 2 * sol.ell_I / sol.n_I])
        aN, aI = np.exp(optimize.fsolve(f, t0, xtol=1e-13))
        return sol.rho * (sol.f_N / aN ** 3 + (1 - sol.f_N) / aI ** 3)

    s0, s7 = nm.floppy_mode_solution(0.0, rho, L), nm.floppy_mode_solution(0.7, rho, L)
    assert fm[3] == pytest.approx(ref_G(s7) / ref_G(s0), rel=1e-6)


def test_floppy_modes_no_solution_when_too_sparse():
    rho = th.rho_for_L_over_lc(6.0, L=L)  # n_c ≈ 5 < 8.7: the floppy-mode picture has no solution
    sol = nm.floppy_mode_solution(0.0, rho, L)
    assert not sol.solved and np.isnan(sol.G)
    with pytest.raises(InputError):
        nm.floppy_mode_solution(1.0, rho, L)
    with pytest.raises(InputError):
        nm.floppy_mode_solution(0.3, rho, L, crossings="three_class")


def test_affine_tangent_modulus_small_strain_and_symmetry():
    rho = th.rho_for_L_over_lc(30.0, L=L, S=0.7)
    for phi in (0.0, 0.3, np.pi / 4, -np.pi / 4):
        assert nm.affine_tangent_modulus(1.0, rho, L, 0.7, [0.0], phi)[0] == pytest.approx(
            th.g_affine_nematic(1.0, rho, L, 0.7, phi), rel=1e-9)
    g = np.array([1e-3, 1e-2])
    Gp = nm.affine_tangent_modulus(1.0, rho, L, 0.7, g, np.pi / 4)
    Gm = nm.affine_tangent_modulus(1.0, rho, L, 0.7, g, -np.pi / 4)
    # E(γ, φ) = E(−γ, −φ): the difference is odd in γ, linear at small γ, and tension stiffens
    d = (Gp - Gm) / th.g_affine_nematic(1.0, rho, L, 0.7, np.pi / 4)
    assert d[0] > 0 and d[1] / d[0] == pytest.approx(10.0, rel=0.01)
    np.testing.assert_allclose(nm.affine_tangent_modulus(1.0, rho, L, 0.7, -g, -np.pi / 4), Gp, rtol=1e-10)


# ----------------------------------------------------------------------------- networks
@pytest.fixture(scope="module")
def affine_net():
    """S = 0.7, ℓ_b = 0.1 μm, target L/λ = 30 in a 5 μm box (~27k DOF)."""
    net, rep = nm.build_nematic(5.0, L, 0.1, 0.7, L_over_lambda=30.0, seed=0)
    return net, rep, linear_response(EnergyModel(net))


@pytest.fixture(scope="module")
def sparse_net():
    """S = 0.7, ℓ_b = 0.012 μm, target L/λ = 6 in a 5 μm box (~6k DOF)."""
    net, rep = nm.build_nematic(5.0, L, 0.012, 0.7, L_over_lambda=6.0, seed=0)
    return net, rep


def test_affine_energy_of_network_matches_finite_strain_affine_theory(affine_net):
    net, rep, _ = affine_net
    p = nm.nematic_parameters(net)
    model = EnergyModel(net)
    h = 1e-3
    for phi in (np.pi / 4, -np.pi / 4):
        g0 = 0.02
        E = [model.energy(model.zeros(), rotated_shear(g, phi, p["director"])) / model.area
             for g in (g0 - h, g0, g0 + h)]
        G_born = (E[0] - 2 * E[1] + E[2]) / h ** 2
        G_th = nm.affine_tangent_modulus(p["mu"], p["rho"], L, p["S"], [g0], phi)[0]
        assert G_born == pytest.approx(G_th, rel=0.05)  # one 5 μm sample: measured +0.9 %, +1.1 %


def test_elastic_constants_of_affine_network(affine_net):
    net, rep, lr = affine_net
    ec = nm.elastic_constants(net, rep, response=lr)
    assert ec.L_over_lambda > 25
    assert ec.S == pytest.approx(rep.S_measured, rel=1e-9)
    # exact-affine (Born) tensor of this sample equals (5.6) at the sample's S and director
    for k, v in ec.born_ratios().items():
        assert v == pytest.approx(1.0, abs=0.08), k  # measured 0.968–1.049
    # relaxation lowers every constant, by 10–25 % at L/λ ≈ 30 (the ≤ 10 % regime needs
    # L/λ ≳ 60–100, see the study appB_elastic); here 0.787–0.856
    for k, v in ec.ratios().items():
        assert 0.65 < v < 1.0, k
    # Born term is an upper bound of the relaxed moduli
    for k in ("C1111", "C2222", "C1212"):
        assert ec.measured[k] <= ec.born[k] * (1 + 1e-9)
    # the lab shear modulus equals C1212 rotated back
    G_lab = nm.director_frame(ec.C, -ec.director)[0, 1, 0, 1]
    assert G_lab == pytest.approx(lr.G, rel=1e-10)
    # nominal order: S and director of the species
    en = nm.elastic_constants(net, rep, response=lr, order="nominal")
    assert en.S == 0.7 and en.director == 0.0


def test_G_of_phi_nearly_independent_for_affine_network(affine_net, sparse_net):
    net, rep, lr = affine_net
    phis = np.linspace(0, np.pi / 2, 8, endpoint=False)
    sc = nm.shear_modulus_vs_angle(net, phis, rep, response=lr)
    assert np.all(sc.G <= sc.G_born * (1 + 1e-9))
    # this sample: spread (max−min)/mean of G/G_aff = 0.11; benchmark (box 8, 3 seeds) in docs
    assert sc.spread < 0.2
    net2, rep2 = sparse_net
    sc2 = nm.shear_modulus_vs_angle(net2, phis, rep2)
    assert sc2.ratio.mean() < 0.5 * sc.ratio.mean()  # measured 0.29 vs 0.84
    assert sc2.spread > 1.5 * sc.spread  # measured 0.35 (L/λ = 5.7) vs 0.11 (L/λ = 30)


@pytest.mark.slow
def test_delta_G_gamma_affine_small_sparse_grows(affine_net, sparse_net):
    net, rep, _ = affine_net
    dA = nm.delta_G_gamma(net, [0.0, 0.0005, 0.001], rep)
    p = nm.nematic_parameters(net)
    base = (nm.affine_tangent_modulus(1.0, p["rho"], L, p["S"], [0.001], np.pi / 4)
            - nm.affine_tangent_modulus(1.0, p["rho"], L, p["S"], [0.001], -np.pi / 4))[0] / dA.G_affine
    # at γ = 0 the two moduli are identical (exact linear response), and at γ = 0.001 the
    # difference of the affine network is the finite-strain affine value (≈ 0.004 G_aff)
    assert dA.G_plus[0] == pytest.approx(dA.G_minus[0], rel=1e-9)
    assert abs(dA.relative_delta[-1]) < 0.01  # measured 0.0037
    assert dA.relative_delta[-1] == pytest.approx(base, rel=0.5)  # baseline 0.0039
    # exact tangent and finite-difference tangent agree at small strain
    np.testing.assert_allclose(dA.G_plus_fd[1:], dA.G_plus[1:], rtol=2e-3)

    net2, rep2 = sparse_net
    dS = nm.delta_G_gamma(net2, [0.0, 0.0005, 0.001, 0.002, 0.004, 0.006, 0.008, 0.01], rep2)
    rel = dS.relative_delta
    assert rel[0] == pytest.approx(0.0, abs=1e-9)
    assert rel[2] > 0 and rel[-1] > 5 * rel[2]  # grows with γ
    assert rel[-1] > 0.1  # measured 0.011 at γ = 0.001, 0.23 at γ = 0.01 (affine baseline 0.039)
    rho2 = nm.nematic_parameters(net2)["rho"]
    base2 = (nm.affine_tangent_modulus(1.0, rho2, L, dS.S, [0.01], np.pi / 4)
             - nm.affine_tangent_modulus(1.0, rho2, L, dS.S, [0.01], -np.pi / 4))[0] / dS.G_affine
    assert rel[-1] > 2 * base2
    # compression (φ = −π/4) softens and moves energy from stretching to bending
    assert dS.G_minus[-1] < dS.G_minus[1]
    assert dS.stretch_minus[-1] < dS.stretch_minus[1] and dS.stretch_plus[-1] >= dS.stretch_plus[1] - 1e-3


def test_buckling_strains(sparse_net):
    net, _ = sparse_net
    b = nm.buckling_strains(net)
    p = nm.nematic_parameters(net)
    assert b["gamma_c_l_max"] == pytest.approx(2 * np.pi ** 2 * (p["l_b"] / b["l_max"]) ** 2)
    assert b["l_max"] >= b["l_95"] > 0 and b["gamma_c_l_max"] <= b["gamma_c_l_95"]
    assert b["l_c_director"] > 0


def test_input_checks(sparse_net):
    net, rep = sparse_net
    with pytest.raises(InputError):
        nm.delta_G_gamma(net, [0.001, 0.0005])
    with pytest.raises(InputError):
        nm.nematic_parameters(net, order="measured")
    with pytest.raises(InputError):
        nm.build_nematic(5.0, L, 0.012, 0.7)


# ----------------------------------------------------------------------------- sign of φ (Sec. 5.3)
# A strongly nematic, non-affine network (S ≈ 0.9, director along x, L/λ ≈ 6.5, 4 μm box,
# ~7k DOF) given as a study configuration, so the API and the study task see the same network.
_STRONG = {"seed": 0, "box": {"W": 4.0},
           "species": [{"name": "f", "mu": 1.0, "l_b": 0.012, "lengths": {"kind": "mono", "L": L},
                        "orientation": {"kind": "nematic", "S": 0.9},
                        "density": {"L_over_lambda": 6.0}}]}
_GAMMAS = [0.001, 0.01, 0.02]


@pytest.fixture(scope="module")
def strong_nematic():
    """The network and quasi-static Newton sweeps at φ = +π/4 and −π/4 (library API)."""
    from semiflex.generate import build_network
    from semiflex.config import spec_from_dict
    from semiflex.protocols.shear import strain_sweep

    net, rep = build_network(spec_from_dict(_STRONG))
    model = EnergyModel(net)
    sweeps = {}
    for phi in (np.pi / 4, -np.pi / 4):
        sw = strain_sweep(model, _GAMMAS, method="newton", phi=phi)
        sw.require_converged()
        sweeps[phi] = sw
    return net, rep, model, sweeps


def _affine_secant(p, gamma, phi):
    """σ_aff(γ)/γ = (1/γ) ∫_0^γ G_γ,aff dγ' of the finite-strain affine network (Simpson)."""
    g = np.linspace(0.0, gamma, 41)
    return integrate.simpson(nm.affine_tangent_modulus(p["mu"], p["rho"], L, p["S"], g, phi), x=g) / gamma


def test_compressive_branch_softens(strong_nematic):
    """Sec. 5.3: shearing at φ = −π/4 compresses the filaments along n̂ and the non-affine
    network softens by buckling; φ = +π/4 stretches them. Checked by geometry (the director
    e_x is shortened by the F the sweep applied), by the relaxed filaments themselves, and by
    the secant moduli σ/γ at finite strain."""
    net, rep, model, sw = strong_nematic
    p = nm.nematic_parameters(net)
    assert p["S"] > 0.85 and abs(p["director"]) < 0.03 and nm._L_over_lambda(p, rep) < 8  # measured 0.882, 0.017, 6.5
    ex = np.array([1.0, 0.0])
    st = model.terms[0]
    d0 = st.d0[:, 0, :]
    along = np.abs(d0[:, 0]) > np.cos(np.pi / 8) * np.hypot(d0[:, 0], d0[:, 1])  # segments within π/8 of n̂
    for phi, sign in ((np.pi / 4, +1), (-np.pi / 4, -1)):
        s = sw[phi]
        assert s.phi == phi and s.director == 0.0
        for g, x in zip(s.gammas, s.states):
            F = rotated_shear(g, phi)
            assert sign * (np.linalg.norm(F @ ex) - 1.0) > 0.4 * g   # |F e_x|² = 1 ± γ + γ²/2
            # this F is the one the sweep equilibrated at: the residual force is the solver's,
            # far below the affine force of the same F
            _, grad = model.value_and_gradient(x, F)
            _, grad_aff = model.value_and_gradient(model.zeros(), F)
            assert np.abs(grad).max() < 1e-4 * np.abs(grad_aff).max()
            # the relaxed filaments along the director are stretched (+) or shortened (−)
            dd = model.bond_vectors(st, model.displacements(x), F)[:, 0, :]
            strain = np.hypot(dd[:, 0], dd[:, 1]) / np.hypot(d0[:, 0], d0[:, 1]) - 1.0
            assert sign * strain[along].mean() > 0
    g = np.asarray(_GAMMAS)
    sec_p = sw[np.pi / 4].stress / g
    sec_m = sw[-np.pi / 4].stress / g
    # measured secant moduli (pN/μm): +π/4 2.14 → 2.39 → 2.57, −π/4 2.07 → 1.45 → 0.87
    assert sec_m[-1] < 0.6 * sec_p[-1]       # the compressive branch is the soft one (0.34)
    assert sec_m[-1] < 0.6 * sec_m[0]        # ... and it softens with strain (0.42)
    assert sec_p[-1] > sec_p[0]              # the tension branch does not
    # far more than the geometric (affine) asymmetry of the same strain (≈ 8 % at γ = 0.02)
    aff = 1.0 - _affine_secant(p, g[-1], -np.pi / 4) / _affine_secant(p, g[-1], np.pi / 4)
    assert 0.0 < aff < 0.15
    assert 1.0 - sec_m[-1] / sec_p[-1] > 4 * aff


@pytest.mark.slow
def test_study_tasks_use_the_same_phi(strong_nematic, tmp_path):
    """The study tasks (what the fig5_* studies run) mean the same φ as the library: the
    'sweep' task at φ = −π/4 (Figs. 5.5, 5.7) reproduces the API's compressive sweep, and
    the 'delta_G' task's G_plus/G_minus are the +π/4/−π/4 sweeps, so ΔG_γ > 0 (Fig. 5.4)."""
    from semiflex.study import run_task

    _, _, _, sw = strong_nematic
    base = {"id": "sweep_minus", "config": _STRONG, "task": "sweep",
            "task_options": {"gammas": _GAMMAS, "phi": -np.pi / 4}}
    r = run_task(base, str(tmp_path))
    assert r["status"] == "done", r["reason"]
    np.testing.assert_allclose(r["metrics"]["stress"], sw[-np.pi / 4].stress, rtol=1e-9)
    np.testing.assert_allclose(r["metrics"]["G_tangent_fd"], sw[-np.pi / 4].tangent_modulus(), rtol=1e-9)
    # the task's tangent is exact: the linear response about each deformed equilibrium
    from semiflex.box import rotated_shear
    from semiflex.energy.model import EnergyModel
    from semiflex.solve.response import linear_response

    net = strong_nematic[0]
    model, d = EnergyModel(net), float(net.species[0].orientation.director)
    exact = {ph: [linear_response(model, F=rotated_shear(g, ph, d), x=x).shear_modulus(ph, d)
                  for g, x in zip(sw[ph].gammas, sw[ph].states)] for ph in (np.pi / 4, -np.pi / 4)}
    np.testing.assert_allclose(r["metrics"]["G_tangent"], exact[-np.pi / 4], rtol=1e-9)
    # … and agrees with the central difference of σ at the interior strains
    np.testing.assert_allclose(r["metrics"]["G_tangent"][1:-1], sw[-np.pi / 4].tangent_modulus()[1:-1], rtol=0.1)
    r = run_task({**base, "id": "dG", "task": "delta_G", "task_options": {"gammas": _GAMMAS}}, str(tmp_path))
    assert r["status"] == "done", r["reason"]
    m = r["metrics"]
    np.testing.assert_allclose(m["G_plus"], exact[np.pi / 4], rtol=1e-9)
    np.testing.assert_allclose(m["G_minus"], exact[-np.pi / 4], rtol=1e-9)
    np.testing.assert_allclose(m["G_plus_fd"], sw[np.pi / 4].tangent_modulus(), rtol=1e-9)
    assert m["delta_G_first"] > 0 and m["delta_G_over_G_affine"][-1] > m["delta_G_first"]


def test_fig5_studies_request_the_branches_they_show():
    """The fig5_* study files (read as plain TOML): Fig. 5.7 runs the compressive branch
    φ = −π/4 only; every Fig. 5.5 series runs the φ its label names."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "src" / "semiflex" / "studies"
    doc7 = tomllib.loads((root / "fig5_7.toml").read_text())
    assert {s["options"]["phi"] for s in doc7["series"]} == {-np.pi / 4}
    doc5 = tomllib.loads((root / "fig5_5.toml").read_text())
    assert len(doc5["series"]) == 4
    for s in doc5["series"]:
        phi = s["options"]["phi"]
        assert abs(abs(phi) - np.pi / 4) < 1e-15
        assert ("φ = +π/4" if phi > 0 else "φ = −π/4") in s["label"]


def test_elastic_task_and_the_floppy_model_option_report_the_protocols_numbers(affine_net, sparse_net):
    """The study task `elastic` (study appB_elastic) reports protocols.nematic.elastic_constants
    component by component; `linear` with floppy_model = true (study fig5_3) reports the
    floppy-mode ratio (5.9) at the network's ρ, L and requested S, and G over it."""
    from semiflex.study_tasks import TASKS

    net, rep, lr = affine_net
    ec = nm.elastic_constants(net, rep, response=lr)
    t = TASKS["elastic"]
    m = t.run(net, rep.to_dict(), None, t.parse_options({}))
    for k in ("C1111", "C2222", "C1212", "C1122"):
        assert m[k] == pytest.approx(ec.measured[k], rel=1e-9)
        assert m[f"{k}_over_affine"] == pytest.approx(ec.ratios()[k], rel=1e-9)
        assert m[f"{k}_born_over_affine"] == pytest.approx(ec.born_ratios()[k], rel=1e-9)
        assert m[f"{k}_affine"] * m[f"{k}_over_affine"] == pytest.approx(m[k], rel=1e-12)
    assert m["max_deviation"] == pytest.approx(ec.max_deviation, rel=1e-12) and m["S"] == ec.S
    with pytest.raises(ConfigError, match="order"):
        t.parse_options({"order": "measured"})
    lin = TASKS["linear"]
    net2, rep2 = sparse_net
    m2 = lin.run(net2, rep2.to_dict(), None, lin.parse_options({"floppy_model": True}))
    p = nm.nematic_parameters(net2, order="nominal")
    r = nm.floppy_mode_G_ratio(0.7, p["rho"], L)[0]
    assert 0 < r < 1 and m2["floppy_ratio"] == pytest.approx(r, rel=1e-12)
    assert m2["G_over_floppy"] == pytest.approx(m2["G"] / r, rel=1e-12)
    assert "floppy_ratio" not in lin.run(net2, rep2.to_dict(), None, lin.parse_options({}))
