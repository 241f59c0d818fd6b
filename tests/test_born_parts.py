"""The Born (affine) modulus split by energy term (semiflex.energy.model.second_derivatives_by_term,
LinearResponse.C_born_bend / G_born_stretch, ShearSummary.G_born_stretch).

An affine map keeps a straight filament straight, so the bending part of the Born modulus is
zero for straight references. At a kink — the midpoint pins of 3D rods, a vertex of a user
polyline — the affine change of the kink angle is bent over the two elements beside it, so the
discrete bending part κΔθ²/ℓ grows as the mesh is refined (docs/results_3d.md). The Born
modulus of stretching and crosslinks alone does not depend on the mesh: the normaliser a
3D-rod G/G_Born must use."""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex import io as sio
from semiflex.box import simple_shear
from semiflex.energy.model import EnergyModel
from semiflex.generate import Density, NetworkSpec, build_network
from semiflex.generate.rods3d import build_rod_network
from semiflex.protocols.measure import measure_shear
from semiflex.solve.response import linear_response

pytestmark = pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")  # long filaments

ROD = Species.from_bending_length("rod", 1.0, 0.05, Monodisperse(1.5))


def _rods(**mesh):
    """Pinned 3D rods (kinked at every pin), the same rods at every mesh."""
    return build_rod_network(Box(2.0, 2.0, 2.0), (ROD,), (250,), 0.06, seed=3, **mesh)[0]


def _kinked_user_network():
    """A 3×3 μm user network of six filaments that wrap the box and two diagonals; H2 is a
    polyline with a 0.33 rad kink at (1.0, 2.3)."""
    doc = {"format": "semiflex-filaments", "version": 1, "box": {"Lx": 3.0, "Ly": 3.0},
           "species": [{"name": "a", "mu": 1.0, "l_b": 0.2}],
           "filaments": [{"species": "a", "points": p} for p in (
               [[0.2, 0.5], [3.6, 0.6]], [[0.2, 1.5], [3.6, 1.4]], [[0.2, 2.5], [1.0, 2.3], [3.6, 2.6]],
               [[0.5, 0.2], [0.6, 3.6]], [[1.5, 0.2], [1.4, 3.6]], [[2.5, 0.2], [2.6, 3.6]],
               [[0.1, 0.2], [2.9, 2.8]], [[0.1, 2.8], [2.9, 0.2]])]}
    return sio.read_filaments_json(doc).build()


def _fd_born(model, name: str, h: float = 1e-4) -> float:
    """∂²E_name/∂γ² / A of the affine simple shear F = I + γ e_x e_yᵀ (x = 0), by central
    differences of the term's energy (pN/μm; pN/μm² in 3D)."""
    D = model.dim
    E = [float(model.term_energies(model.zeros(), simple_shear(g, D))[name].sum()) for g in (-h, 0.0, h)]
    return (E[0] - 2 * E[1] + E[2]) / (h * h) / model.area


@pytest.mark.parametrize("which", ["rods3d", "user2d"])
def test_born_parts_sum_to_E_FF_and_match_finite_differences(which):
    net = _rods() if which == "rods3d" else _kinked_user_network()[0]
    m = EnergyModel(net)
    H, HuF, parts = m.second_derivatives_by_term(m.zeros(), np.eye(m.dim))
    H0, HuF0, HFF0 = m.second_derivatives(m.zeros(), np.eye(m.dim))
    assert set(parts) == {"stretch", "bend"}
    np.testing.assert_array_equal(HuF, HuF0)
    np.testing.assert_allclose(sum(parts.values()), HFF0, rtol=0, atol=1e-12 * np.abs(HFF0).max())
    for name, part in parts.items():
        want = _fd_born(m, name)
        assert part[1, 1] / m.area == pytest.approx(want, rel=1e-5), name
    # the kinks are there: bending has a part (≤ 1e-12 of the stretching one for straight filaments)
    assert parts["bend"][1, 1] > 1e-5 * parts["stretch"][1, 1]


def test_born_stretch_is_mesh_independent_where_the_full_born_modulus_is_not():
    """Refining the rods' mesh 4× leaves the stretching Born modulus unchanged to round-off
    (straight elements between pins, subdivided), while the bending part grows (measured:
    G_born +28 % here; docs/results_3d.md has 4.42 → 8.96 pN/μm² over four meshes)."""
    coarse, fine = _rods(), _rods(max_segment_lb=0.25, min_elements_lb=8, max_elements_lb=48)
    assert EnergyModel(fine).n_free > 2 * EnergyModel(coarse).n_free
    lc = linear_response(EnergyModel(coarse))
    mf = EnergyModel(fine)
    _, _, pf = mf.second_derivatives_by_term(mf.zeros(), np.eye(3))
    stretch_f = pf["stretch"][1, 1] / mf.area
    assert lc.G_born_stretch == pytest.approx(stretch_f, rel=1e-10)
    assert lc.G_born_stretch == pytest.approx(lc.along(np.eye(3)[0], np.eye(3)[1], born="stretch"), rel=1e-14)
    born_f = stretch_f + pf["bend"][1, 1] / mf.area
    assert born_f > 1.1 * lc.G_born  # the full Born modulus is a property of the mesh
    assert 0 < lc.G < lc.G_born_stretch < lc.G_born


def test_straight_filaments_have_no_bending_in_their_born_modulus():
    sp = Species.from_bending_length("a", 1.0, 0.02, Monodisperse(1.0))
    net, rep = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lc=8.0),), seed=1))
    s = measure_shear(net, rep.to_dict(), method="linear")
    lr = linear_response(EnergyModel(net))
    assert np.abs(lr.C_born_bend).max() <= 1e-12 * np.abs(lr.C_born).max()
    assert s.G_born_stretch == pytest.approx(s.G_born, rel=1e-12)
    assert s.to_dict()["G_over_G_born_stretch"] == pytest.approx(s.G / s.G_born, rel=1e-12)


def test_a_kinked_user_network_is_normalised_by_its_stretching_born_modulus():
    """An imported network's G_affine is its exact affine modulus of stretching and crosslinks,
    not the Born modulus with the kink's bending (which depends on the mesh at the kink)."""
    net, rep = _kinked_user_network()
    s = measure_shear(net, rep.to_dict(), method="linear")
    assert s.G_born - s.G_born_stretch > 1e-4 * s.G_born_stretch > 0  # the kink; straight: ≤ 1e-12
    assert s.G_affine == s.G_born_stretch and "stretching" in s.G_affine_formula
    with pytest.raises(Exception, match="born must be"):
        linear_response(EnergyModel(net)).along(np.eye(2)[0], np.eye(2)[1], born="bend")


def test_the_stiffening_sweeps_stretching_scale_is_the_stretching_born_modulus():
    """critical_strain's stretching scale G0_born (strain and stress control) is G_born_stretch,
    which on a kinked network is below the full Born modulus (that one depends on the mesh)."""
    from semiflex.protocols.stiffen import prestress_sweep, strain_stiffening

    net, _ = _kinked_user_network()
    m = EnergyModel(net)
    lr = linear_response(m)
    for c in (strain_stiffening(m, [1e-3, 2e-3]), prestress_sweep(m, [1e-5])):
        assert c.G0_born == pytest.approx(lr.G_born_stretch, rel=1e-12) and c.G0_born < lr.G_born


def test_rheology_reports_the_stretching_born_modulus_beside_the_kinked_one():
    """The rheology summary's G_born is G′(ω → ∞) of the discretised network, which on a kinked
    reference grows with the mesh: it now carries G_born_stretch and a note there, and neither
    for straight filaments."""
    from semiflex.protocols.rheology import static_moduli

    net, _ = _kinked_user_network()
    m = EnergyModel(net)
    lr = linear_response(m)
    out = static_moduli(m)
    assert out["G_born"] == lr.G_born and out["G_born_stretch"] == lr.G_born_stretch < lr.G_born
    assert "kinked" in out["born_note"] and out["G_static"] == lr.G
    sp = Species.from_bending_length("a", 1.0, 0.02, Monodisperse(1.0))
    straight, _ = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lc=8.0),), seed=1))
    out = static_moduli(EnergyModel(straight))
    assert "born_note" not in out and out["G_born_stretch"] == pytest.approx(out["G_born"], rel=1e-12)
