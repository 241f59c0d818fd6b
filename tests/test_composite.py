"""Tests of semiflex.protocols.composite (dissertation Chapter 4).

Independent references: the species rules of Sec. 4.2 (κ_I = 250κ, L_I = 5L, no MT–MT
crosslinks) read back from the built network; the matrix ℓ_c recomputed from a matrix-only
build of the same seed; the identity 2ΣE_quad/A = G of the harmonic energy partition; the
τ → 0 limit of the regularised response on a network with a known exact zero mode. The
physics assertions (Figs. 4.2–4.3) use margins set from docs/results_composite.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from semiflex.protocols import composite as cp
from semiflex.generate import build_network
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError, NotRigidError
from semiflex.solve.response import linear_response

L = 2.0
W = 10.0


def test_species_and_spec_rules():
    m, imp = cp.composite_species(L, 0.001)
    assert imp.kappa == pytest.approx(250 * m.kappa) and imp.mu == m.mu
    assert imp.lengths.L == pytest.approx(5 * L) and m.lengths.L == L
    assert (m.name, imp.name) == ("actin", "mt")
    spec = cp.composite_spec(W, 1.0, 0.16, seed=3)
    assert spec.counts()[1] == 16 and spec.crosslinks.forbidden == (("mt", "mt"),)
    spec0 = cp.composite_spec(W, 1.0, 0.0, seed=3)
    assert len(spec0.species) == 1 and spec0.crosslinks.forbidden == ()
    with pytest.raises(InputError):
        cp.composite_spec(W, 1.0, -0.1)


def test_no_mt_mt_crosslinks_and_same_matrix():
    net, rep, spec, lc = cp.build_composite(W, 1.0, 0.64, seed=1)
    sp = net.filament_species[net.xl_filaments]
    assert np.any((sp == 0) & (sp[:, ::-1] == 1))  # MT–actin crosslinks exist
    assert not np.any((sp[:, 0] == 1) & (sp[:, 1] == 1))  # never MT–MT
    assert rep.removed["crosslinks_forbidden_pair"] > 0
    # the matrix filaments are identical with and without impurities (placed first) ...
    net0, rep0 = build_network(cp.composite_spec(W, 1.0, 0.0, seed=1))
    n0 = rep0.n_placed
    src, src0 = net.source, net0.source
    np.testing.assert_array_equal(src.vertices[: 2 * n0], src0.vertices)
    # ... so the matrix ℓ_c (all matrix–matrix crossings) equals the matrix-only build's l_c
    assert lc == pytest.approx(rep0.l_c, rel=1e-12)
    assert rep.l_c != pytest.approx(lc, rel=1e-3)  # the all-species ℓ_c would be wrong


def test_robust_response_on_network_with_dangling_zero_mode():
    # ℓ_b = 0.002 μm, L/λ = 1.5, 4 impurities in a 12 μm box, seed 0: a 5-node piece hangs on
    # one pin (an exact zero mode of E_uu, decoupled from shear). Whether a factorisation
    # notices depends on roundoff along its pivot order (CHOLMOD with AMD refused E_uu, with
    # METIS it returns a pivot of 1e-19 of the largest; SuperLU never refuses): either way the
    # answer must be the same, because the mode does not couple to shear
    # the mesh of two elements per span (max_segment_lb = 0), on which this network was found
    spec = dataclasses.replace(cp.composite_spec(12.0, 1.5, 4 / 144, seed=0, l_b=0.002),
                               max_segment_lb=0, interior_nodes=1)
    lc, _ = cp.matrix_crosslink_spacing(spec)
    net, rep = build_network(spec)
    model = EnergyModel(net)
    try:
        plain, detected = linear_response(model), False
    except NotRigidError:
        plain, detected = None, True
    lr, reg = cp.robust_linear_response(model)
    assert reg == detected and lr.G > 0
    if plain is not None:
        assert plain.G == pytest.approx(lr.G, rel=1e-3)
    # converged in τ: the smaller shifts of the module agree to 1e-3, and a 100× larger
    # shift is still within 2 % (G is linear in τ there)
    big = linear_response(model, solver=cp._ShiftedSolver("auto", 1e-10 * float(np.abs(
        model.hessian(model.zeros(), np.eye(2)).diagonal()).mean())))
    assert big.G == pytest.approx(lr.G, rel=0.02)
    m = cp.measure_composite(net, rep, lc)
    assert m.regularized == detected and m.rigid and m.G == pytest.approx(lr.G)


@pytest.fixture(scope="module")
def sparse_series():
    """Matrix at L/λ ≈ 1 (ℓ_b = 0.001 μm, L/ℓ_c ≈ 6.7): 0, 8 and 32 impurities, seeds 0 and 1."""
    return {(s, N): cp.composite_point(W, 1.0, N / W ** 2, s) for s in (0, 1) for N in (0, 8, 32)}


def test_energy_partition_sums_to_G(sparse_series):
    for m in sparse_series.values():
        assert m.rigid
        tot = sum(sum(d.values()) for d in m.energies.values())
        assert 2 * tot / W ** 2 == pytest.approx(m.G, rel=1e-6)
        f = m.fractions_of_total()
        assert sum(f.values()) == pytest.approx(1.0)


def test_impurities_stiffen_nonaffine_matrix(sparse_series):
    for s in (0, 1):
        m0, m8, m32 = (sparse_series[(s, N)] for N in (0, 8, 32))
        assert 0.85 < m0.L_over_lambda < 1.2  # measured 1.00, 0.99
        assert m0.G_over_G_affine < 1e-4  # measured 1.9e-5, 8e-6
        # G rises by > 100× with n_I L_I² = 8 (measured ×240, ×400) and > 10⁴× with 32
        assert m8.G > 100 * m0.G
        assert m32.G > 3000 * m0.G  # measured ×1.7e4, ×4.6e4
        # bending-dominated matrix moves to stretching: 0.1 % → ~50 % (measured 0.48, 0.49)
        assert m0.matrix_stretch_fraction < 0.01
        assert m32.matrix_stretch_fraction > 0.35
        assert m8.matrix_stretch_fraction > 5 * m0.matrix_stretch_fraction
        # the affine normalisation is the matrix's: identical for every n_I of a seed
        assert m32.G_affine == pytest.approx(m0.G_affine, rel=1e-12)


@pytest.mark.slow
def test_impurities_barely_change_affine_matrix():
    # L/λ = 25 with ℓ_b = 0.05 μm (L/ℓ_c ≈ 28, cheap) and n_I L_I² = 32
    m0 = cp.composite_point(W, 25.0, 0.0, 0, l_b=0.05)
    m32 = cp.composite_point(W, 25.0, 0.32, 0, l_b=0.05)
    assert 22 < m0.L_over_lambda < 28
    assert m0.G_over_G_affine > 0.6
    assert 1.0 < m32.G / m0.G < 1.5  # measured 1.28 (ℓ_b = 0.001 μm in the benchmark: 1.10)
    assert m0.matrix_stretch_fraction > 0.85
    assert m32.matrix_stretch_fraction == pytest.approx(m0.matrix_stretch_fraction, abs=0.05)


def test_energy_per_filament_metrics_sum_to_the_linear_response_energy():
    """The `linear` task's energy_per_filament.<term>.<species> (the inset of Fig. 4.3) times the
    number of network filaments of that species, summed, is the energy of the relaxed field
    per unit strain², ½ A G (no crosslink springs here)."""
    from semiflex.config import spec_from_dict
    from semiflex.generate import build_from_spec
    from semiflex.study_tasks import TASKS

    doc = {"seed": 2, "box": {"W": 8.0}, "crosslinks": {"forbidden": [["mt", "mt"]]},
           "species": [{"name": "actin", "mu": 1.0, "l_b": 0.012, "lengths": {"kind": "mono", "L": 2.0},
                        "density": {"L_over_lambda": 6.0}},
                       {"name": "mt", "mu": 1.0, "kappa": 0.036, "lengths": {"kind": "mono", "L": 6.0},
                        "density": {"count": 6}}]}
    spec = spec_from_dict(doc)
    net, rep = build_from_spec(spec)
    task = TASKS["linear"]
    m = task.run(net, rep, spec, task.parse_options({}))
    total = 0.0
    for i, sp in enumerate(net.species):
        n = np.unique(net.filament_source[net.filament_species == i]).size
        assert n > 0
        total += n * (m[f"energy_per_filament.stretch.{sp.name}"] + m[f"energy_per_filament.bend.{sp.name}"])
    assert total == pytest.approx(0.5 * net.box.area * m["G"], rel=1e-9)
    assert m["energy_per_filament.stretch.mt"] > m["energy_per_filament.stretch.actin"] > 0
