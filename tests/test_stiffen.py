"""Nonlinear shear elasticity (issue 19; semiflex.protocols.stiffen, semiflex.generate.lattice):
the exact differential modulus K(γ) against closed forms (the triangular spring lattice, whose
affine deformation is its equilibrium at every strain), against finite differences of σ(γ) on a
random network, against the linear response at γ → 0; stress control against strain control;
continuation through a failed corrector step; the critical strain of a diluted lattice."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from networks import TINY_TOML
from semiflex import Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.config import spec_from_dict
from semiflex.energy.model import EnergyModel
from semiflex.errors import ConfigError, InputError
from semiflex.generate import build_from_spec, build_network
from semiflex.generate.lattice import diluted_triangular, line_period
from semiflex.protocols import stiffen
from semiflex.protocols.stiffen import critical_strain, prestress_sweep, strain_grid, strain_stiffening
from semiflex.solve.minimize import minimize_newton
from semiflex.solve.response import linear_response

SP = Species("f", 1.0, 1e-6, Monodisperse(1.0))


@pytest.fixture(scope="module")
def tiny():
    net, _ = build_network(spec_from_dict(tomllib.loads(TINY_TOML)))
    return EnergyModel(net)


def _lattice_stress(gamma, a=1.0, mu=1.0):
    """Cauchy stress (2, 2) of the triangular Hookean spring lattice (bond a, spring k = μ/a)
    under the affine simple shear γ (complex γ allowed, for complex-step derivatives)."""
    s = np.zeros((2, 2), dtype=complex)
    for th in (0.0, np.pi / 3, 2 * np.pi / 3):
        d0 = a * np.array([np.cos(th), np.sin(th)])
        d = np.array([d0[0] + gamma * d0[1], d0[1]])
        ell = np.sqrt(d @ d)
        f = mu * (ell - a) / a
        s += f * np.outer(d, d) / ell
    return s / (np.sqrt(3.0) / 2 * a * a)


def test_triangular_lattice_is_the_spring_lattice():
    """p = 1: G = √3 k/4, C11 = 3√3 k/4, C12 = √3 k/4 (k = μ/a) to 1e-12; the lines close
    through the box after the number of bonds line_period says."""
    a = 0.7
    net, rep = diluted_triangular(6, a, 1.0, (SP,), seed=0)
    assert rep["bonds"] == rep["bonds_present"] == 3 * net.n_nodes
    assert line_period((2, 0), (12, 6)) == 6 and line_period((1, 1), (12, 6)) == 12
    k = SP.mu / a
    V = linear_response(EnergyModel(net)).voigt()
    np.testing.assert_allclose([V[0, 0], V[1, 1], V[0, 1], V[2, 2]],
                               [3 * np.sqrt(3) / 4 * k, 3 * np.sqrt(3) / 4 * k, np.sqrt(3) / 4 * k, np.sqrt(3) / 4 * k],
                               rtol=1e-12)
    with pytest.raises(InputError):
        diluted_triangular(6, a, 1.0, (SP,), rows=5)


def test_lattice_finite_strain_matches_closed_form():
    """The undiluted triangular lattice deforms affinely at every strain, so σ(γ) is the sum over
    its three bonds and K = dσ_xy/dγ its complex-step derivative: the sweep's σ_xy, σ_xx, σ_yy and
    exact K agree to 1e-9 up to γ = 0.5; σ_yy = 9/(32√3)·k·γ² to second order (the normal stress
    of Hookean springs: tension, a negative rheometer normal stress)."""
    net, _ = diluted_triangular(6, 1.0, 1.0, (SP,), seed=0)
    c = strain_stiffening(EnergyModel(net), strain_grid(0.5, 5), tol=1e-10)
    assert c.converged and c.gamma.size == 5
    for g, s_xy, s_xx, s_yy, K in zip(c.gamma, c.sigma, c.sigma_xx, c.sigma_yy, c.K):
        S = _lattice_stress(g).real
        K_exact = (_lattice_stress(g + 1e-30j)[0, 1].imag / 1e-30)
        np.testing.assert_allclose([s_xy, s_xx, s_yy], [S[0, 1], S[0, 0], S[1, 1]], rtol=1e-9, atol=1e-13)
        assert K == pytest.approx(K_exact, rel=1e-9)
    small = strain_stiffening(EnergyModel(net), [1e-3], tol=1e-10)
    assert small.sigma_yy[0] / 1e-6 == pytest.approx(9 / (32 * np.sqrt(3)), rel=2e-3)
    assert small.normal_stress[0] < 0


def test_K_at_small_strain_is_the_linear_modulus(tiny):
    c = strain_stiffening(tiny, [1e-10])
    G = linear_response(tiny).G
    assert c.G0 == G
    assert c.K[0] == pytest.approx(G, rel=1e-8)
    assert c.sigma[0] == pytest.approx(G * 1e-10, rel=1e-6)


def test_K_matches_finite_difference_of_stress(tiny):
    """On a random Mikado network K at γ = 0.2 (non-affine, prestressed) equals the central
    difference of σ(γ) between relaxed states at γ ± 1e-4, to 1e-5."""
    c = strain_stiffening(tiny, strain_grid(0.2, 4), keep_states=True, tol=1e-10)
    assert c.converged
    x, g = c.states[-1], c.gamma[-1]

    def sigma(gg):
        F = np.array([[1.0, gg], [0.0, 1.0]])
        # 1e-11: this network's round-off floor of the residual is 1–2e-12 on every backend
        # (measured at γ = 0.2001: 1.4–2.2e-12 after the third iteration), so 1e-12 passed by chance
        r = minimize_newton(tiny, F, x, tol=1e-11)
        assert r.converged
        return tiny.gradient_F(r.x, F)[0, 1] / tiny.area

    h = 1e-4
    fd = (sigma(g + h) - sigma(g - h)) / (2 * h)
    assert c.K[-1] == pytest.approx(fd, rel=1e-5)
    assert c.K[-1] > 1.5 * c.G0   # the network has stiffened
    np.testing.assert_allclose(sum(v for v in c.K_parts.values()), 1.0, rtol=1e-8)


@pytest.mark.slow
def test_stress_control_agrees_with_strain_control(tiny):
    """A prestress sweep at the stresses the strain sweep recorded lands on the same strains and
    the same K, to 1e-6."""
    c = strain_stiffening(tiny, strain_grid(0.2, 2), tol=1e-10)
    s = prestress_sweep(tiny, c.sigma, tol=1e-10)
    assert s.converged and s.control == "stress"
    np.testing.assert_allclose(s.gamma, c.gamma, rtol=1e-6)
    np.testing.assert_allclose(s.K, c.K, rtol=1e-6)
    np.testing.assert_allclose(s.sigma, c.sigma, rtol=1e-6)


def test_stress_control_at_small_prestress_reaches_every_point():
    """At |γ| < 5e-3 the prestress step accepted residual forces up to 0.5·μ·1e-8 (its boundary-
    force test, clipped), which the linear response about that state refused (it needs
    tol·μ·|γ|): this log-spaced sweep ended at its second point with exit 3 (audit, stop 36). The
    Newton step now meets both tests; the small-σ0 end of the curve is G0."""
    doc = tomllib.loads(TINY_TOML)
    doc["species"][0]["density"] = {"L_over_lambda": 10.0}
    doc["discretization"] = {"max_segment_lb": 0}
    net, _ = build_network(spec_from_dict(doc))
    m = EnergyModel(net)
    sig = stiffen.grid(0.05, 3, "log")
    s = prestress_sweep(m, sig)
    assert s.converged, s.stop_reason
    assert abs(s.gamma[1]) < 5e-3
    assert s.K[0] == pytest.approx(s.G0, rel=1e-3)
    np.testing.assert_allclose(s.sigma, sig, rtol=1e-5)


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_continuation_halves_a_failed_step(tiny, monkeypatch):
    """A step whose start lies outside the energy's domain (here: the first two Newton calls are
    made to raise, as an entropic span past full extension does) is halved, and a corrector that
    runs out of iterations is continued from its last iterate; either way the sweep reaches every
    strain at the same equilibria."""
    from semiflex.errors import NumericalError

    ref = strain_stiffening(tiny, strain_grid(0.1, 2), tol=1e-10)
    real = stiffen.minimize_newton
    calls = {"n": 0}

    def flaky(*a, **kw):
        calls["n"] += 1
        if calls["n"] <= 2:
            raise NumericalError("outside the domain (test)")
        return real(*a, **kw)

    monkeypatch.setattr(stiffen, "minimize_newton", flaky)
    c = strain_stiffening(tiny, strain_grid(0.1, 2), tol=1e-10)
    assert c.rejected >= 2 and c.converged
    assert c.substeps > ref.substeps
    np.testing.assert_allclose(c.K, ref.K, rtol=1e-7)
    np.testing.assert_allclose(c.sigma, ref.sigma, rtol=1e-7)

    def short(*a, **kw):  # every corrector stops after 1 iteration, unconverged unless continued
        kw["maxiter"] = 1 if kw.get("maxiter") == stiffen.NEWTON_MAXITER else kw.get("maxiter")
        return real(*a, **kw)

    monkeypatch.setattr(stiffen, "minimize_newton", short)
    d = strain_stiffening(tiny, strain_grid(0.1, 2), tol=1e-10)
    assert d.converged and d.snaps > 0
    np.testing.assert_allclose(d.K, ref.K, rtol=1e-6)


def test_an_unstable_corrected_state_is_halved_not_accepted(tiny, monkeypatch):
    """A corrector that converges near the predictor to a state without a linear response (a
    saddle: E_uu indefinite) is refused and the step halved; it must not be taken for an
    off-branch equilibrium and accepted (that path once crashed on it, with SNAP_AFTER = 1)."""
    ref = strain_stiffening(tiny, strain_grid(0.1, 2), tol=1e-10)
    real = stiffen._Branch._stable
    calls = {"n": 0}

    def unstable_once(self, r, g):
        calls["n"] += 1
        if calls["n"] == 2 and r is not None:  # the first corrected state of the sweep
            return None
        return real(self, r, g)

    monkeypatch.setattr(stiffen._Branch, "_stable", unstable_once)
    c = strain_stiffening(tiny, strain_grid(0.1, 2), tol=1e-10)
    assert c.converged and c.rejected >= 1 and c.substeps > ref.substeps
    np.testing.assert_allclose(c.K, ref.K, rtol=1e-7)


def test_branch_end_is_reported_not_hidden(tiny, monkeypatch):
    """A corrector that never converges ends the sweep with converged False and a reason, the
    points before it kept."""
    real = stiffen.minimize_newton

    def dies(model, F, *a, **kw):
        r = real(model, F, *a, **kw)
        if F[0, 1] > 0.15:
            import dataclasses
            return dataclasses.replace(r, converged=False)
        return r

    monkeypatch.setattr(stiffen, "minimize_newton", dies)
    c = strain_stiffening(tiny, strain_grid(0.3, 3), min_step=1e-3, keep_states=True)
    assert not c.converged and "branch ends" in c.stop_reason
    assert c.gamma.tolist() == [pytest.approx(0.1)]
    # the last equilibrium reached lies between the last recorded strain and the failing one; it is
    # an equilibrium there, and its K is the linear response about it
    assert 0.1 < c.gamma_reached <= 0.15 + 1e-12
    assert c.gamma_reached == pytest.approx(float(c.stop_reason.split("beyond γ = ")[1].split(" ")[0]), rel=1e-5)
    F = simple_shear(c.gamma_reached)
    assert np.abs(tiny.value_and_gradient(c.state_reached, F)[1]).max() < 1e-5 * max(sp.mu for sp in tiny.network.species)
    assert c.K_reached == pytest.approx(linear_response(tiny, F, c.state_reached).G, rel=1e-9)
    assert c.to_dict()["gamma_reached"] == c.gamma_reached


def test_critical_strain_brackets_the_onset():
    """A diluted triangular lattice below the isostatic point (p = 0.6, z ≈ 3.6) with small
    bending stiffness: γ_c is where K crosses √(G0·G_born), checked by independent sweeps to
    0.9 γ_c and 1.1 γ_c; above γ_c stretching carries most of K; the exponent of K ∝ (γ − γ_c)^f comes out of its fit with points."""
    sp = Species("f", 1.0, 1e-4, Monodisperse(1.0))
    net, _ = diluted_triangular(12, 1.0, 0.6, (sp,), seed=3)
    m = EnergyModel(net)
    c = strain_stiffening(m, strain_grid(0.4, 16), keep_states=True)
    assert c.converged
    cs = critical_strain(m, c, rtol=1e-3)
    assert 0 < cs.gamma_c < 0.4
    lo, hi = cs.bracket
    assert hi - lo <= 1e-3 * hi
    assert cs.K_threshold == pytest.approx(np.sqrt(c.G0 * c.G0_born))
    below = strain_stiffening(m, [0.9 * cs.gamma_c])
    above = strain_stiffening(m, [1.1 * cs.gamma_c])
    assert below.K[0] < cs.K_threshold <= above.K[0]
    assert above.K[0] > 2 * below.K[0]   # K rises steeply through the onset
    assert above.K_parts["stretch"][0] > 0.5
    assert cs.fit_points >= 3 and 0.3 < cs.exponent < 1.5


def test_input_checks(tiny):
    with pytest.raises(InputError):
        strain_stiffening(tiny, [0.2, 0.1])
    with pytest.raises(InputError):
        strain_grid(0.0, 5)
    with pytest.raises(InputError):
        strain_grid(1.0, 5, "cubic")
    np.testing.assert_allclose(strain_grid(1.0, 3, "log"), [1e-3, np.sqrt(1e-3), 1.0])
    c = strain_stiffening(tiny, strain_grid(0.1, 2))
    with pytest.raises(InputError):
        critical_strain(tiny, c)  # no states kept


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_cli_stiffen_json_csv_figure(tmp_path, capsys):
    """`semiflex stiffen` gives the documented keys, G0 equal to `semiflex shear`'s G, a CSV with
    the same numbers and a figure; a stress-controlled run at the recorded stresses agrees."""
    import json

    from semiflex.cli import main

    cfg = tmp_path / "net.toml"
    cfg.write_text(TINY_TOML)
    fig = tmp_path / "k.png"
    assert main(["stiffen", str(cfg), "--max-strain", "0.1", "--points", "2", "--json", "-o", str(fig)]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("G0", "gamma", "sigma", "K", "sigma_xx", "sigma_yy", "converged", "n_dof", "wall_s"):
        assert k in d
    assert d["converged"] and len(d["gamma"]) == len(d["K"]) == 2
    assert fig.exists() and fig.stat().st_size > 0
    rows = (tmp_path / "k.csv").read_text().strip().splitlines()
    head = rows[0].split(",")
    last = dict(zip(head, map(float, rows[-1].split(","))))
    assert last["gamma"] == d["gamma"][-1] and last["K"] == d["K"][-1] and last["sigma_yy"] == d["sigma_yy"][-1]
    assert main(["shear", str(cfg), "--json"]) == 0
    G = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["G"]
    assert d["G0"] == pytest.approx(G, rel=1e-12)
    assert main(["stiffen", str(cfg), "--control", "stress", "--max-stress", repr(d["sigma"][-1]), "--points", "2",
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["gamma"][-1] == pytest.approx(d["gamma"][-1], rel=1e-4)   # both at the solver's default tolerance
    assert main(["stiffen", str(cfg), "--control", "stress"]) == 2   # no --max-stress: refused
    capsys.readouterr()
    # --max-strain does not bound a stress-controlled sweep: refused, not ignored (audit, stop 36)
    assert main(["stiffen", str(cfg), "--control", "stress", "--max-stress", "0.01", "--max-strain", "0.01"]) == 2
    assert "--max-strain is for strain control" in capsys.readouterr().err


def test_negative_strains_and_the_even_normal_stress(tiny):
    """A sweep to −γ is the sweep of the mirrored loading: on the triangular lattice (symmetric
    under x → −x) σ_xy is odd and σ_yy even to 1e-12; the even part of the normal stress of the
    random network is positive (the Mikado network pulls the plates together, as semiflexible
    networks do) and grows like γ relative to σ at small strain."""
    from semiflex.protocols.stiffen import even_normal_stress

    net, _ = diluted_triangular(6, 1.0, 1.0, (SP,), seed=0)
    lat = EnergyModel(net)
    p, q = strain_stiffening(lat, [0.1, 0.2], tol=1e-10), strain_stiffening(lat, [-0.1, -0.2], tol=1e-10)
    np.testing.assert_allclose(q.sigma, -p.sigma, rtol=1e-12)
    np.testing.assert_allclose(q.sigma_yy, p.sigma_yy, rtol=1e-12)
    np.testing.assert_allclose(q.K, p.K, rtol=1e-12)
    g = [0.01, 0.02]
    ev = even_normal_stress(strain_stiffening(tiny, g), strain_stiffening(tiny, [-x for x in g]))
    assert np.all(ev["ratio"] > 0)
    assert ev["ratio"][1] / ev["ratio"][0] == pytest.approx(2.0, rel=0.3)
    with pytest.raises(InputError):
        strain_stiffening(tiny, [0.1, -0.1])


def _entropic_network(W: float, L_over_lc: float):
    """(spec, network, build report) of an F-actin Mikado network (L = 2 μm, L_p = 17 μm) in a
    W μm box at L/ℓ_c, one element per crosslink span, spans below 0.05 μm dropped (seed 1)."""
    doc = {"seed": 1, "box": {"W": W}, "species": [{"name": "actin", "mu": 1.0, "Lp": 17.0,
           "lengths": {"kind": "mono", "L": 2.0}, "density": {"L_over_lc": L_over_lc}}],
           "discretization": {"interior_nodes": 0, "max_segment_lb": 0}, "crosslinks": {"min_spacing": 0.05}}
    spec = spec_from_dict(doc)
    net, rep = build_network(spec)
    return spec, net, rep


@pytest.mark.slow
def test_study_tasks_and_files():
    """The shipped studies load with both presets; the stiffen task runs on a [lattice]
    configuration (its lattice, species and seed) and with the entropic law."""
    from importlib.resources import files

    from semiflex.study import load_study
    from semiflex.study_tasks import TASKS

    for name in ("critical_strain", "critical_strain_mikado", "stiffening"):
        for preset in ("quick", "full"):
            assert load_study(files("semiflex") / "studies" / f"{name}.toml", preset).runs
    # the stiffen task on a [lattice] configuration sweeps the lattice that LatticeSpec builds
    lat = spec_from_dict({"seed": 3, "lattice": {"kind": "triangular", "n": 12, "a": 1.0, "p": 0.6},
                          "species": [{"name": "b", "mu": 1.0, "l_b": 0.01}]})
    lnet, lrep = build_from_spec(lat)
    t = TASKS["stiffen"]
    m = t.run(lnet, lrep, lat, t.parse_options({"max_strain": 0.4, "points": 16, "critical": True}))
    net, _ = diluted_triangular(12, 1.0, 0.6, [lat.species], seed=3)
    assert m["n_dof"] == EnergyModel(net).n_free == EnergyModel(lnet).n_free
    assert 0 < m["gamma_c"] < 0.4 and len(m["K"]) == 16
    spec, net, rep = _entropic_network(4.0, 8.0)
    t = TASKS["stiffen"]
    e = t.run(net, rep.to_dict(), spec, t.parse_options({"law": "entropic", "max_strain": 0.05, "points": 2}))
    h = t.run(net, rep.to_dict(), spec, t.parse_options({"max_strain": 0.05, "points": 2}))
    assert e["G0"] != h["G0"] and e["K_over_G0"][-1] > 0
    # the matched Hookean law has the entropic law's linear modulus span by span: the same G0
    # (its linear response), and a tangent modulus of its own at finite strain
    mh = t.run(net, rep.to_dict(), spec, t.parse_options({"law": "matched_hookean", "max_strain": 0.05, "points": 2}))
    assert mh["G0"] == pytest.approx(e["G0"], rel=1e-6) and mh["G0"] != h["G0"]
    assert mh["K"][-1] != e["K"][-1]
    # two transverse polarisations ((2.16) as printed) hold twice the slack: softer spans, a smaller
    # G0 (k0 ∝ 1/m: the bending part of G0 is the same, so the ratio lies between 1/2 and 1), for both
    # laws alike; the Hookean law has no modes to set
    e2 = t.run(net, rep.to_dict(), spec, t.parse_options({"law": "entropic", "transverse_modes": 2,
                                                          "max_strain": 0.05, "points": 2}))
    mh2 = t.run(net, rep.to_dict(), spec, t.parse_options({"law": "matched_hookean", "transverse_modes": 2,
                                                           "max_strain": 0.05, "points": 2}))
    assert 0.5 < e2["G0"] / e["G0"] < 0.99
    assert mh2["G0"] == pytest.approx(e2["G0"], rel=1e-6)
    with pytest.raises(InputError, match="transverse_modes"):
        t.run(net, rep.to_dict(), spec, t.parse_options({"transverse_modes": 2, "max_strain": 0.05, "points": 2}))
    with pytest.raises(ConfigError):
        t.parse_options({"transverse_modes": 3})
    # dσ/dγ by finite differences of the recorded stresses approaches the exact tangent K
    f = t.run(net, rep.to_dict(), spec, t.parse_options({"law": "entropic", "max_strain": 0.05, "points": 11}))
    np.testing.assert_allclose(f["dsigma_dgamma_over_G0"][1:-1], f["K_over_G0"][1:-1], rtol=1e-2)
    assert f["dsigma_dgamma_over_G0"][5] != f["K_over_G0"][5]  # computed, not copied


def _bond_sum_stress(d0s, gamma, mu, volume):
    """Cauchy stress (D, D) of Hookean bonds d0s (n, D) (k = μ/|d0|) under the affine simple
    shear γ along x with gradient y (complex γ for complex-step derivatives), per ``volume``."""
    D = d0s.shape[1]
    s = np.zeros((D, D), dtype=complex)
    for d0 in d0s:
        d = d0.astype(complex)
        d[0] = d0[0] + gamma * d0[1]
        ell = np.sqrt(d @ d)
        L0 = np.sqrt(d0 @ d0)
        s += mu * (ell - L0) / L0 * np.outer(d, d) / ell
    return s / volume


def test_rotated_springs_and_fcc_finite_strain():
    """Two Bravais filament lattices that deform affinely at every strain, against their bond sums:
    springs at ±45° (the square lattice turned by 45°, 4 bonds of length b√2 in a 2b × 2b box) and
    the 3D FCC nearest-neighbour lattice (σ_zz too); σ and K to 1e-9 at γ = 0.3."""
    from semiflex.box import Box
    from semiflex.generate.lattice import diluted_lattice
    from semiflex.generate.lattice3d import diluted_fcc

    b = 0.8
    sites = np.array([[0, 0], [1, 1]])
    net, _ = diluted_lattice(Box(2 * b, 2 * b), sites, (2, 2), (b, b), np.array([[1, 1], [1, -1]]), b * np.sqrt(2),
                             1.0, (SP,), np.random.default_rng(0))
    d0s = b * np.array([[1, 1], [1, 1], [1, -1], [1, -1]], float)
    c = strain_stiffening(EnergyModel(net), [0.15, 0.3], tol=1e-10)
    for g, S, K in zip(c.gamma, c.stress, c.K):
        np.testing.assert_allclose(S, _bond_sum_stress(d0s, g, SP.mu, 4 * b * b).real, rtol=1e-9, atol=1e-14)
        assert K == pytest.approx(_bond_sum_stress(d0s, g + 1e-30j, SP.mu, 4 * b * b)[0, 1].imag / 1e-30, rel=1e-9)
    fcc, _ = diluted_fcc(2, 1.0, 1.0, (SP,), seed=0)
    c3 = strain_stiffening(EnergyModel(fcc), [0.3], tol=1e-10)
    nn = np.array([[s1, s2, 0] for s1 in (1, -1) for s2 in (1, -1)] + [[s1, 0, s2] for s1 in (1, -1) for s2 in (1, -1)]
                  + [[0, s1, s2] for s1 in (1, -1) for s2 in (1, -1)], float) * 0.5   # 12 neighbours, a = 1
    per_site = _bond_sum_stress(nn, 0.3, SP.mu, 0.25) / 2   # each bond shared by two sites; 4 sites per a³
    np.testing.assert_allclose(c3.stress[0], per_site.real, rtol=1e-9, atol=1e-14)
    assert c3.sigma_zz is not None and c3.sigma_zz[0] == pytest.approx(per_site[2, 2].real, rel=1e-9)
    K3 = _bond_sum_stress(nn, 0.3 + 1e-30j, SP.mu, 0.25)[0, 1].imag / 2e-30
    assert c3.K[0] == pytest.approx(K3, rel=1e-9)


@pytest.mark.slow
def test_stiffen_lock_makes_the_end_of_the_branch_a_result():
    """Task option ``lock``: a dense entropic network whose continuation ends before max_strain
    (strain locking: no equilibrium beyond γ*, steps down to 1e-7) is a result, γ* = gamma_end
    beyond the last recorded strain with K there far above the recorded ones; without ``lock``
    the same sweep is a failed run; a sweep that gets to max_strain has locked = 0 and
    gamma_end = max_strain. ``lock`` with ``symmetric`` is refused."""
    from semiflex.errors import ConvergenceError, InputError
    from semiflex.study_tasks import TASKS

    spec, net, rep = _entropic_network(3.5, 10.0)
    t = TASKS["stiffen"]
    opts = {"law": "entropic", "max_strain": 0.1, "points": 2}  # locks at γ* ≈ 0.057 (measured)
    m = t.run(net, rep.to_dict(), spec, t.parse_options({**opts, "lock": True}))
    assert m["locked"] == 1.0 and m["gammas"][-1] < m["gamma_end"] < 0.1
    assert m["K_reached_over_G0"] > 100 * max(m["K_over_G0"]) and "no stable equilibrium" in m["stop_reason"]
    with pytest.raises(ConvergenceError, match="the branch ends"):
        t.run(net, rep.to_dict(), spec, t.parse_options(opts))
    h = t.run(net, rep.to_dict(), spec, t.parse_options({"max_strain": 0.05, "points": 2, "lock": True}))
    assert h["locked"] == 0.0 and h["gamma_end"] == pytest.approx(0.05, rel=1e-12)
    with pytest.raises(InputError, match="symmetric = false"):
        t.run(net, rep.to_dict(), spec, t.parse_options({**opts, "lock": True, "symmetric": True}))


def test_stiffen_lock_reports_where_the_branch_ended(tiny, monkeypatch):
    """The plumbing of ``lock`` (fast; the real strain-locking sweep is the slow test above): a
    sweep whose branch ends is a result with γ* and K there; another early stop (a solver
    failure) is still a failed run."""
    import dataclasses

    from semiflex.errors import ConvergenceError
    from semiflex.protocols import stiffen
    from semiflex.study_tasks import TASKS

    real = stiffen.strain_stiffening
    ends = {"reason": "no stable equilibrium found beyond γ = 0.0512 (...): the branch ends"}

    def ended(model, grid, **kw):
        assert kw.get("min_step") == 1e-7  # lock approaches γ* closely
        c = real(model, grid[:1])
        return dataclasses.replace(c, converged=False, stop_reason=ends["reason"], gamma_reached=0.0512,
                                   K_reached=7.0 * c.G0)

    monkeypatch.setattr(stiffen, "strain_stiffening", ended)
    t = TASKS["stiffen"]
    spec = None
    net = tiny.network
    m = t.run(net, {"l_c": 0.1}, spec, t.parse_options({"max_strain": 0.1, "points": 2, "lock": True}))
    assert (m["locked"], m["gamma_end"], len(m["gammas"])) == (1.0, 0.0512, 1)
    assert m["K_reached_over_G0"] == pytest.approx(7.0, rel=1e-12)
    ends["reason"] = "Newton did not converge"
    with pytest.raises(ConvergenceError, match="Newton did not converge"):
        t.run(net, {"l_c": 0.1}, spec, t.parse_options({"max_strain": 0.1, "points": 2, "lock": True}))


def test_entropic_law_meshes_spans_by_its_own_bending_length():
    """The ℓ_b rule of the default mesh used √(κ/μ) with the species' nominal μ, which the
    entropic law ignores: at L_p = 17 μm that put about one element on every span and G0 came
    out 14–18 % below the mesh-converged value (audit, stop 36). The task now meshes the same
    placement by the law's ℓ_b = √(κ/k0L0): G0 within 1 % of 16 elements per span, for either
    law; a configuration with the rule off keeps its own mesh."""
    from semiflex.generate import build_from_spec
    from semiflex.study_tasks import TASKS

    base = {"seed": 1, "box": {"W": 4.0}, "crosslinks": {"mode": "pin", "min_spacing": 0.05},
            "species": [{"name": "actin", "mu": 1.0, "Lp": 17.0, "lengths": {"kind": "mono", "L": 2.0},
                         "density": {"L_over_lc": 8.0}}]}
    t = TASKS["stiffen"]

    def G0(doc, law):
        spec = spec_from_dict(doc)
        net, rep = build_from_spec(spec)
        out = t.run(net, rep, spec, t.parse_options({"law": law, "max_strain": 0.002, "points": 1}))
        return out["G0"], out["n_dof"]

    fine = {**base, "discretization": {"interior_nodes": 15, "max_segment_lb": 0}}
    ref, n_ref = G0(fine, "entropic")
    for law in ("entropic", "matched_hookean"):
        g, n = G0(base, law)
        assert g == pytest.approx(ref, rel=1e-2), law
    coarse = {**base, "discretization": {"interior_nodes": 0, "max_segment_lb": 0}}
    g1, n1 = G0(coarse, "entropic")
    assert n1 < n_ref / 5 and g1 < 0.8 * ref  # one element per span, as configured


def test_both_controls_report_their_correctors_and_responses(tiny):
    """Strain and stress sweeps report their points, and the iterations (with the residual) of
    every corrector and the stages of every linear response on the way: a 3D stress sweep ran
    for minutes showing nothing after its first linear response."""
    seen = {"strain": [], "stress": []}
    c = strain_stiffening(tiny, [0.02, 0.05], progress=seen["strain"].append)
    prestress_sweep(tiny, c.sigma[:1], progress=seen["stress"].append)
    for control, reports in seen.items():
        stages = {p.stage for p in reports}
        assert {"stiffen", "minimise", "response"} <= stages, (control, stages)
        assert [p.done for p in reports if p.stage == "stiffen"] == ([1, 2] if control == "strain" else [1])
        assert any("residual" in p.info for p in reports if p.stage == "minimise"), control
