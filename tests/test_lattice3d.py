"""Diluted FCC filament networks (issue 18 item 1; semiflex.generate.lattice3d): the undiluted
lattice gives the nearest-neighbour spring moduli exactly, dilution removes bonds with the
stated probability, the central-force network loses rigidity where bending keeps it, and the
phantom variant joins exactly two filaments per crosslink."""

from __future__ import annotations

import numpy as np
import pytest

from semiflex import Monodisperse, Species
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import network_terms
from semiflex.errors import InputError, NotRigidError
from semiflex.generate.lattice3d import diluted_fcc
from semiflex.solve.response import linear_response

SP = Species("f", 1.0, 1e-3, Monodisperse(1.0))


def _central(net):
    return EnergyModel(net, terms=[t for t in network_terms(net) if t.name != "bend"])


@pytest.mark.parametrize("a", [1.0, 0.37])
def test_undiluted_fcc_gives_the_spring_lattice_moduli(a):
    """p = 1: bonds of length a/√2 with μ per bond are springs k = μ√2/a, and the FCC
    nearest-neighbour lattice has C11 = 2k/a, C12 = C44 = k/a (to 1e-10); straight filaments
    are not bent by an affine deformation, so bending changes nothing."""
    net, rep = diluted_fcc(3, a, 1.0, (SP,), seed=0)
    assert rep["bonds"] == rep["bonds_present"] == 6 * 4 * 27
    assert net.n_nodes == 4 * 27 and net.box.dim == 3
    k = SP.mu * np.sqrt(2.0) / a
    for model in (_central(net), EnergyModel(net)):
        C = linear_response(model).C
        np.testing.assert_allclose([C[0, 0, 0, 0], C[1, 1, 1, 1], C[2, 2, 2, 2]], 2 * k / a, rtol=1e-10)
        np.testing.assert_allclose([C[0, 0, 1, 1], C[0, 0, 2, 2], C[1, 1, 2, 2]], k / a, rtol=1e-10)
        np.testing.assert_allclose([C[0, 1, 0, 1], C[0, 2, 0, 2], C[1, 2, 1, 2]], k / a, rtol=1e-10)


def test_dilution_and_the_two_regimes():
    """Bonds are kept with probability p (binomial count); below the central-force threshold
    (near p ≈ 0.5–0.6) the network without bending has no spanning rigid cluster or G at
    round-off, while bending keeps it rigid; with bending G is never below the central one."""
    net, rep = diluted_fcc(5, 1.0, 0.6, (SP,), seed=3)
    nb = rep["bonds"]
    assert abs(rep["bonds_present"] - 0.6 * nb) < 4 * np.sqrt(nb * 0.6 * 0.4)
    net.validate()
    g_bend = linear_response(EnergyModel(net)).G
    g_cf = linear_response(_central(net)).G
    assert g_bend >= g_cf > 0
    net, _ = diluted_fcc(5, 1.0, 0.45, (SP,), seed=3)
    g_bend = linear_response(EnergyModel(net)).G
    assert g_bend > 0
    try:
        g_cf = linear_response(_central(net)).G
    except NotRigidError:
        g_cf = 0.0
    assert g_cf < 1e-9 * g_bend + 1e-12


def test_phantom_crosslinks_join_two_filaments():
    """At every site a phantom crosslink joins two lines; a line with every bond present is one
    filament closed through the box, whose first and last nodes are that site's node (three chain
    entries there: its two ends and its partner)."""
    net, _ = diluted_fcc(4, 1.0, 0.8, (SP,), seed=2, phantom=True)
    use = np.bincount(net.filament_nodes, minlength=net.n_nodes)
    fn, ptr = np.asarray(net.filament_nodes), np.asarray(net.filament_ptr)
    first, last = fn[ptr[:-1]], fn[ptr[1:] - 1]
    closed = first[first == last]
    assert closed.size > 0  # p = 0.8, 4 cells: some lines are full
    assert use.max() == 3 and set(np.flatnonzero(use == 3)) <= set(closed.tolist())
    assert np.all(use[net.xl_node] >= 2)
    full, _ = diluted_fcc(4, 1.0, 0.8, (SP,), seed=2)
    assert np.bincount(full.filament_nodes).max() > 2


def test_refusals():
    with pytest.raises(InputError, match="probability"):
        diluted_fcc(3, 1.0, 0.0, (SP,))
    with pytest.raises(InputError, match="2 cells"):
        diluted_fcc(1, 1.0, 1.0, (SP,))
    with pytest.raises(NotRigidError):
        diluted_fcc(3, 1.0, 0.05, (SP,), seed=0)


@pytest.mark.slow
def test_many_zero_modes_give_the_pseudo_inverse_modulus_and_rigidity_is_monotone():
    """A diluted FCC network without bending has dozens of exact zero modes (dangling bonds,
    hinged pieces) that shear does not drive. Its G must be the pseudo-inverse one (dense
    eigen-decomposition): CG settled in two iterations here, then, past its round-off floor,
    stepped along the zero modes until C was 190 pN/μm² off, and the residual test called the
    network floppy. The same seed keeps every bond of p = 0.5 at p = 0.55 (one random number
    per bond), so a network rigid at 0.5 must be rigid at 0.55."""
    Gs = []
    for p in (0.5, 0.55):
        net, _ = diluted_fcc(6, 1.0, p, (SP,), seed=1)
        m = _central(net)
        H, HuF, HFF = m.second_derivatives(m.zeros(), np.eye(3))
        w, V = np.linalg.eigh(H.toarray())
        keep = w > 1e-12 * w.max()
        assert (~keep).sum() >= 20  # many zero modes
        Y = V[:, keep] @ ((V[:, keep].T @ HuF) / w[keep, None])
        G_dense = ((HFF - HuF.T @ Y) / m.area)[1, 1]
        lr = linear_response(m)
        assert lr.zero_modes and lr.G == pytest.approx(G_dense, rel=1e-9)
        Gs.append(lr.G)
    assert 0 < Gs[0] <= Gs[1]


def test_voigt_matrix_of_the_fcc_lattice():
    """LinearResponse.voigt: the 6×6 of the undiluted FCC lattice is cubic, C11 = 2k/a on the
    diagonal's first three entries, C12 = k/a off them, C44 = k/a on the shear diagonal, zeros
    elsewhere; symmetric; and the 2D version is 3×3."""
    net, _ = diluted_fcc(3, 1.0, 1.0, (SP,), seed=0)
    V = linear_response(_central(net)).voigt()
    k = np.sqrt(2.0)
    want = np.zeros((6, 6))
    want[:3, :3] = k
    want[np.arange(3), np.arange(3)] = 2 * k
    want[np.arange(3, 6), np.arange(3, 6)] = k
    np.testing.assert_allclose(V, want, rtol=0, atol=1e-10)
    from semiflex import Box, Monodisperse, Species
    from semiflex.generate import Density, NetworkSpec, build_network

    sp = Species.from_bending_length("a", 1.0, 0.012, Monodisperse(2.0))
    net2, _ = build_network(NetworkSpec(Box.square(4.0), (sp,), (Density(L_over_lambda=8.0),), seed=1))
    lr = linear_response(EnergyModel(net2))
    V2 = lr.voigt()
    assert V2.shape == (3, 3) and V2[2, 2] == pytest.approx(lr.G, rel=1e-12)
    np.testing.assert_allclose(V2, V2.T, atol=1e-12 * np.abs(V2).max())


def test_the_crosslink_spacing_of_a_lattice():
    """ℓ_c from the network (the r/ℓ_c of Γ(r) and of the maps, and the build report's l_c) counts
    each lattice site once per filament, although six FCC lines (three triangular ones) meet there
    as several pairwise crosslinks: the undiluted pinned lattice's ℓ_c is its bond, a/√2 (FCC) and
    a (triangular). A phantom lattice pairs the lines at a site, so a line passes some sites
    without a crosslink, and a diluted triangular one has sites that a line passes alone: there
    ℓ_c is longer than the bond, and the report says so (it stated the bond before)."""
    from semiflex.analysis.nonaffinity import crosslink_spacing
    from semiflex.generate.lattice import LatticeSpec, diluted_triangular

    net, _ = diluted_fcc(3, 1.0, 1.0, (SP,), seed=1)
    assert crosslink_spacing(net) == pytest.approx(1.0 / np.sqrt(2.0), rel=1e-12)
    tri, _ = diluted_triangular(6, 0.5, 1.0, (SP,), seed=0)
    assert crosslink_spacing(tri) == pytest.approx(0.5, rel=1e-12)
    for kind, p, phantom, bond in (("triangular", 1.0, True, 1.0), ("triangular", 0.6, False, 1.0)):
        n = 4 if kind == "fcc" else 12
        spec = LatticeSpec(kind=kind, n=n, a=1.0, p=p, species=SP, seed=1, phantom=phantom)
        lat, rep = spec.build()
        assert rep["l_c"] == rep["l_c_network"] == crosslink_spacing(lat) > 1.01 * bond
        assert rep["bond"] == pytest.approx(bond, rel=1e-15)
    # the six lines of an FCC site pair into three crosslinks, and a full line is one closed
    # filament that passes its first site once: at p = 1 every line is pinned at every site (a
    # longer ℓ_c came from pairing a closed line's two ends separately, which cut it open)
    lat, rep = LatticeSpec(kind="fcc", n=4, a=1.0, p=1.0, species=SP, seed=1, phantom=True).build()
    assert rep["l_c"] == pytest.approx(1 / np.sqrt(2), rel=1e-12)


def test_a_central_force_species_is_the_lattice_without_bending(tmp_path, capsys):
    """κ = 0 (``l_b = 0`` or ``kappa = 0``): a central-force species. Its network has no bending
    term, so its model is the stretching-only one (the same G to 1e-12 as dropping the bending
    term of the same lattice); from a [lattice] configuration it is floppy below the
    central-force threshold (G = 0, exit 0, ``rigid`` false) and rigid above; random and
    imported networks and the entropic law refuse it."""
    import json
    import tomllib

    from semiflex.cli import main
    from semiflex.config import spec_from_dict
    from semiflex.energy.entropic import entropic_terms
    from semiflex.generate import Density, NetworkSpec

    c0 = Species("c", 1.0, 0.0, Monodisperse(1.0))
    assert c0.central and c0.l_b == 0.0 and not SP.central
    assert Species.from_bending_length("c", 1.0, 0.0, Monodisperse(1.0)) == c0
    assert Species.from_dict({"name": "c", "mu": 1.0, "l_b": 0, "lengths": {"kind": "mono", "L": 1.0}}) == c0
    with pytest.raises(InputError, match="Lp"):
        Species.from_dict({"name": "c", "mu": 1.0, "Lp": 0.0, "lengths": {"kind": "mono", "L": 1.0}})
    for p in (1.0, 0.6):
        a, _ = diluted_fcc(4, 1.0, p, (c0,), seed=3)
        b, _ = diluted_fcc(4, 1.0, p, (Species("c", 1.0, 1e-3, Monodisperse(1.0)),), seed=3)
        m = EnergyModel(a)
        assert [t.name for t in m.terms] == ["stretch"]
        assert linear_response(m).G == pytest.approx(linear_response(_central(b)).G, rel=1e-12)
    with pytest.raises(InputError, match="floppy"):
        from semiflex import Box

        NetworkSpec(Box.square(5.0), (c0,), (Density(L_over_lc=10.0),))
    with pytest.raises(InputError, match="bending stiffness"):
        entropic_terms(a)
    text = '[lattice]\nkind = "fcc"\nn = 5\na = 1.0\np = {p}\n[[species]]\nname = "c"\nmu = 1.0\nl_b = 0.0\n'
    out = {}
    for p in (0.45, 0.7):
        f = tmp_path / f"c{p}.toml"
        f.write_text(text.format(p=p), encoding="utf-8")
        capsys.readouterr()
        assert main(["shear", str(f), "--json"]) == 0
        out[p] = json.loads(capsys.readouterr().out)
        spec = spec_from_dict(tomllib.loads(text.format(p=p)))
        assert spec.species.central
    # floppy: no deformation energy, hence no fractions of it; rigid: all of it is stretching
    assert out[0.45]["G"] == 0.0 and out[0.45]["rigid"] is False and out[0.45]["bend_fraction"] is None
    assert out[0.7]["G"] > 0.1 and out[0.7]["rigid"] is True
    assert out[0.7]["bend_fraction"] == 0.0 and out[0.7]["stretch_fraction"] == pytest.approx(1.0, abs=1e-12)


def test_simple_cubic_lattice_is_floppy_in_shear_and_stiff_along_its_axes(tmp_path, capsys):
    """The diluted SC builder (``[lattice] kind = "sc"``): n³ nodes, 3n³ bonds of length a; with
    freely rotating pins the undiluted lattice has a zero-energy shear mode, reported as G = 0
    (floppy, not a round-off modulus), while C_xxxx = C_yyyy = C_zzzz = μ/a² (a bond k = μ/a per
    a² of cross-section) exactly; `shear` from a configuration says the same."""
    import json

    from semiflex.cli import main
    from semiflex.generate.lattice3d import diluted_sc

    for a in (1.0, 0.4):
        net, rep = diluted_sc(3, a, 1.0, (SP,), seed=0)
        assert net.n_nodes == 27 and rep["bonds"] == rep["bonds_present"] == 81 and net.box.Lz == 3 * a
        lr = linear_response(EnergyModel(net))
        # the affine shear stretches no bond to first order: E_γγ is round-off (−7e-19 at a = 0.4)
        assert abs(lr.G) < 1e-15 * SP.mu / a**2 and abs(lr.G_born) < 1e-15 * SP.mu / a**2
        C = lr.C
        np.testing.assert_allclose([C[0, 0, 0, 0], C[1, 1, 1, 1], C[2, 2, 2, 2]], SP.mu / a**2, rtol=1e-10)
    for a in (1.0, 0.4):  # the command line reports exact zeros, not the round-off, and no ratio 0/0
        f = tmp_path / "sc.toml"
        f.write_text(f'[lattice]\nkind = "sc"\nn = 4\na = {a}\np = 1.0\n[[species]]\nname = "f"\nmu = 2.0\n'
                     'l_b = 0.05\n', encoding="utf-8")
        assert main(["shear", str(f), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["G"] == 0.0 and out["G_born"] == 0.0 and out["G_over_G_affine"] is None
        assert out["rigid"] is False and out["floppy"] is True and out["dim"] == 3 and out["kind"] == "lattice"
        assert out["stretch_fraction"] is None and out["partition_per_strain2"] == {}  # no energy to split


@pytest.mark.parametrize("kappa", [0.0, 1e-3])
def test_a_full_phantom_lattice_is_the_full_lattice_in_shear(kappa):
    """At p = 1 every FCC line is a closed filament stretched affinely by the shear, phantom or
    not: G = √2 μ/a² (the (1, ±1, 0) lines, k/(4n²a) each). The phantom build paired a closed
    line's two ends separately and cut it open (G = 0.187 = 19 of 144 lines at n = 6); and with
    κ = 0 the linear response read E_uF's round-off as a driven zero mode and called the network
    floppy."""
    from semiflex.generate.lattice import LatticeSpec
    from semiflex.protocols.measure import measure_shear

    sp = Species("f", 1.0, kappa, Monodisperse(1.0)) if kappa else Species("f", 1.0, 0.0, Monodisperse(1.0))
    G = {}
    for phantom in (False, True):
        net, rep = LatticeSpec(kind="fcc", n=3, a=1.0, p=1.0, species=sp, seed=1, phantom=phantom).build()
        G[phantom] = measure_shear(net, rep).G
    assert G[False] == pytest.approx(np.sqrt(2.0), rel=1e-10)
    assert G[True] == pytest.approx(G[False], rel=1e-10)


def test_a_lattice_through_json_keeps_its_crosslink_spacing(tmp_path):
    """Exported as filament JSON, every lattice site becomes pairwise crosslinks (six lines: 15
    pairs) and ℓ_c counted each pair's arc once per filament: 0.12 μm instead of the bond a/√2.
    A shared node is now one crosslink point of each filament through it."""
    import warnings

    from semiflex.generate.lattice import LatticeSpec
    from semiflex.io import network_to_json, read_filaments_json

    net, rep = LatticeSpec(kind="fcc", n=3, a=1.0, p=0.7, species=SP, seed=1).build()
    path = tmp_path / "fcc.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # lattice lines are longer than the box: warned, meant
        network_to_json(net, path)
        imported = read_filaments_json(path)
        net2, rep2 = imported.build()
    assert rep["l_c"] == pytest.approx(1 / np.sqrt(2), rel=1e-12)
    assert rep2.l_c == pytest.approx(rep["l_c"], rel=1e-12)


def test_a_full_lattice_line_bends_at_every_site_it_passes():
    """Every site of a full lattice is the same: each of the lines through it bends there. A line
    with all its bonds present is one chain closed through the box, and its closing site had no
    bending element (540 of 648 on FCC with n = 3), a free hinge that made G of sparse diluted
    lattices up to 18 % low (n = 2, p = 0.45)."""
    from semiflex.generate.lattice import LatticeSpec, diluted_triangular

    net, _ = LatticeSpec(kind="fcc", n=3, a=1.0, p=1.0, species=SP, seed=1).build()
    assert len(net.bends[0]) == 6 * 4 * 3**3  # six lines through each of the 4n³ sites
    tri, _ = diluted_triangular(6, 0.5, 1.0, (SP,), seed=0)
    assert len(tri.bends[0]) == 3 * 6 * 6  # three lines through each of the n² sites
    from semiflex.energy.model import EnergyModel

    assert EnergyModel(tri).term("bend").nodes.shape[0] == 3 * 36  # and the energy model has them
