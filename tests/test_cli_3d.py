"""3D networks from configuration files and the command line (issue 18, item 8).

The configuration's 3D rods and lattices against the Python builders they stand for (same
network, same G), the exact moduli of undiluted lattices through the CLI, and the commands that
are planar so far refusing 3D input with a message instead of a number.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from networks import TINY_TOML as PLANAR  # tests/networks.py: a small planar configuration
from semiflex.cli import main
from semiflex.config import ConfigError, spec_from_dict
from semiflex.errors import InputError

RODS = """
seed = 4
dim = 3
[box]
W = 2.0
[rods]
capture = 0.06
[[species]]
name = "rod"
mu = 1.0
l_b = 0.05
lengths = { kind = "mono", L = 1.0 }
density = { L_over_lc = 9.0 }
"""

FCC = """
seed = 2
[lattice]
kind = "fcc"
n = 3
a = 1.0
p = {p}
[[species]]
name = "fibre"
mu = 2.0
l_b = 0.05
"""

TRI = """
seed = 2
[lattice]
kind = "triangular"
n = 6
a = 0.5
p = 1.0
[[species]]
name = "fibre"
mu = 3.0
l_b = 0.02
"""


def _run_json(capsys, *argv) -> dict:
    capsys.readouterr()
    assert main(list(argv) + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.slow
def test_rod_configuration_is_the_python_builder(tmp_path, capsys):
    """`semiflex shear rods.toml` builds the network generate.rods3d builds from the same
    rods, capture distance and seed, and reports its exact linear G, the Born modulus and
    (3D.3) μρ_lb/15 from the load-bearing rods, with dim = 3."""
    import tomllib

    from semiflex import Box, Monodisperse, Species, theory
    from semiflex.energy.model import EnergyModel
    from semiflex.generate import build_network
    from semiflex.generate.rods3d import build_rod_network
    from semiflex.solve.response import linear_response

    cfg = _write(tmp_path, "rods.toml", RODS)
    spec = spec_from_dict(tomllib.loads(RODS))
    assert spec.box.dim == 3 and spec.rods.capture == 0.06
    n = spec.counts()[0]
    # the count solves (3D.5) for the target
    L_lc = theory.L_over_lc_rods_3d(n * 1.0 / 8.0, 1.0, 0.06)
    assert abs(L_lc - 9.0) < 9.0 * 1.5 / n ** 0.5  # rounding to whole rods
    sp = Species.from_bending_length("rod", 1.0, 0.05, Monodisperse(1.0))
    ref, _ = build_rod_network(Box(2.0, 2.0, 2.0), [sp], [n], 0.06, seed=4, interior_nodes=0)
    net, _ = build_network(spec)
    np.testing.assert_array_equal(net.positions, ref.positions)
    np.testing.assert_array_equal(net.filament_nodes, ref.filament_nodes)
    np.testing.assert_array_equal(net.xl_node, ref.xl_node)
    G_ref = linear_response(EnergyModel(ref)).G
    out = _run_json(capsys, "shear", str(cfg))
    assert out["dim"] == 3 and out["kind"] == "rods3d" and out["converged"]
    assert out["G"] == pytest.approx(G_ref, rel=1e-12)
    rho_lb = float(ref.filament_lengths.sum() / 8.0)
    assert out["G_affine"] == pytest.approx(rho_lb / 15.0, rel=1e-12)
    assert 0 < out["G"] < out["G_born"]
    # the pins kink the rods: the mesh-converged Born modulus is that of stretching alone
    assert out["G"] < out["G_born_stretch"] < 0.95 * out["G_born"]
    assert out["G_over_G_born_stretch"] == pytest.approx(out["G"] / out["G_born_stretch"], rel=1e-12)
    assert out["L_over_lambda"] is None  # (4.1) is planar
    capsys.readouterr()
    assert main(["shear", str(cfg)]) == 0
    text = capsys.readouterr().out
    assert "G_born_stretch" in text and "grows as the mesh is refined" in " ".join(text.split())
    # the keys of a planar shear, and dim
    planar = _run_json(capsys, "shear", str(_write(tmp_path, "p.toml", PLANAR)))
    assert set(planar) == set(out) and planar["dim"] == 2
    # generate → HDF5 → shear: the same G
    h5 = tmp_path / "rods.h5"
    gen = _run_json(capsys, "generate", str(cfg), "-o", str(h5))
    assert gen["dim"] == 3 and gen["n_dof"] == out["n_dof"] + 3  # one node held fixed per axis
    assert _run_json(capsys, "shear", str(h5))["G"] == out["G"]




def test_undiluted_lattices_from_the_cli_give_their_exact_moduli(tmp_path, capsys):
    """p = 1 lattices of straight filaments deform affinely (straight lines stay straight, no
    bending): FCC C44 = k/a with k = μ/(a/√2), the triangular lattice G = (√3/4) k with k = μ/a;
    by linear response and by Newton at finite strain, and K(γ → 0) of `stiffen`."""
    fcc = _write(tmp_path, "fcc.toml", FCC.format(p=1.0))
    k = 2.0 / (1.0 / math.sqrt(2.0))
    out = _run_json(capsys, "shear", str(fcc))
    assert out["dim"] == 3 and out["kind"] == "lattice"
    assert out["G"] == pytest.approx(k / 1.0, rel=1e-10)
    assert out["G_born"] == pytest.approx(k, rel=1e-10) and out["bend_fraction"] < 1e-12
    assert "Born" in out["G_affine_formula"]
    newton = _run_json(capsys, "shear", str(fcc), "--method", "newton", "--strain", "1e-4")
    assert newton["G"] == pytest.approx(k, rel=1e-6)
    tri = _run_json(capsys, "shear", str(_write(tmp_path, "tri.toml", TRI)))
    assert tri["dim"] == 2 and tri["G"] == pytest.approx(math.sqrt(3) / 4 * 3.0 / 0.5, rel=1e-10)
    assert tri["L_over_lambda"] is None
    st = _run_json(capsys, "stiffen", str(fcc), "--max-strain", "0.02", "--points", "2")
    assert st["G0"] == pytest.approx(out["G"], rel=1e-12) and st["converged"]
    assert "sigma_zz" in st and len(st["sigma_zz"]) == len(st["gamma"])


def test_diluted_fcc_configuration_is_the_python_builder(tmp_path, capsys):
    from semiflex import Monodisperse, Species
    from semiflex.energy.model import EnergyModel
    from semiflex.generate.lattice3d import diluted_fcc
    from semiflex.solve.response import linear_response

    sp = Species.from_bending_length("fibre", 2.0, 0.05, Monodisperse(1.0))
    ref, _ = diluted_fcc(3, 1.0, 0.8, [sp], seed=2)
    out = _run_json(capsys, "shear", str(_write(tmp_path, "fcc.toml", FCC.format(p=0.8))))
    assert out["G"] == pytest.approx(linear_response(EnergyModel(ref)).G, rel=1e-12)
    assert out["n_dof"] == EnergyModel(ref).n_free


def test_show_draws_a_3d_network(tmp_path, capsys):
    png = tmp_path / "fcc.png"
    out = _run_json(capsys, "show", str(_write(tmp_path, "fcc.toml", FCC.format(p=1.0))), "-o", str(png))
    assert out["output"] == str(png) and png.stat().st_size > 10_000


@pytest.mark.parametrize("argv", [
    ["converge", "{fcc}"],
    ["creep", "{rods}"],
])
def test_planar_only_commands_refuse_3d_and_lattices(tmp_path, capsys, argv):
    """No number from a command whose physics is planar so far: exit status 2 and a message."""
    paths = {"fcc": str(_write(tmp_path, "fcc.toml", FCC.format(p=1.0))),
             "rods": str(_write(tmp_path, "rods.toml", RODS)), "tmp": str(tmp_path)}
    capsys.readouterr()
    rc = main([a.format(**paths) for a in argv])
    captured = capsys.readouterr()
    assert rc == 2 and captured.out == ""
    assert any(w in captured.err for w in ("planar", "[lattice]", "[creep]")), captured.err


@pytest.mark.parametrize("change, match", [
    ({"rods": None}, "needs a \\[rods\\] table"),
    ({"dim": 2, "box": {"W": 2.0}}, "\\[rods\\] is for 3D"),
    ({"rods": {"S": 0.1}}, "\\[rods\\] capture: field required"),
    ({"rods": {"capture": -1.0}}, "positive distance"),
    ({"rods": {"capture": 0.05, "director": [0, 0]}}, "\\[rods\\] director: list should have at least 3 items"),
    ({"rods": {"capture": 0.05, "S": 0.99}}, "\\[-0.45, 0.95\\]"),
    ({"box": {"Lx": 2.0, "Ly": 2.0}}, "dim = 3 needs Lz"),
    ({"dim": 4}, "dim: input should be 2 or 3"),
    ({"species": [{"name": "rod", "mu": 1.0, "l_b": 0.05, "lengths": {"kind": "mono", "L": 1.0},
                   "density": {"L_over_lambda": 5.0}}]}, "planar networks"),
    ({"species": [{"name": "rod", "mu": 1.0, "l_b": 0.05, "lengths": {"kind": "mono", "L": 1.0},
                   "orientation": {"kind": "nematic", "S": 0.5}, "density": {"count": 10}}]},
     "orientation must be isotropic"),
])
def test_3d_configuration_errors(change, match):
    import tomllib

    from semiflex.generate import build_network

    doc = tomllib.loads(RODS)
    for k, v in change.items():
        if v is None:
            doc.pop(k)
        else:
            doc[k] = v
    with pytest.raises((ConfigError, InputError), match=match):
        build_network(spec_from_dict(doc))


@pytest.mark.parametrize("text, match", [
    (FCC.format(p=0.8) + "[box]\nW = 3.0\n", "remove 'box'"),
    (FCC.format(p=1.5), "\\(0, 1\\]"),
    (FCC.format(p=0.8).replace('kind = "fcc"', 'kind = "cubic"'), "\\[lattice\\] kind: input should be 'triangular', 'fcc' or 'sc'"),
    (FCC.format(p=0.8).replace("n = 3", "n = 2.5"), "integer"),
    (FCC.format(p=0.8) + '[[species]]\nname = "b"\nmu = 1.0\nl_b = 0.1\n', "exactly one"),
    (FCC.format(p=0.8).replace("[[species]]", "[[species]]\nlengths = { kind = \"mono\", L = 1.0 }"),
     "unknown key"),
    (TRI.replace("p = 1.0", "p = 1.0\nrows = 3"), "even"),
])
def test_lattice_configuration_errors(text, match):
    import tomllib

    from semiflex.generate import build_from_spec

    with pytest.raises((ConfigError, InputError), match=match):
        build_from_spec(spec_from_dict(tomllib.loads(text)))


def _creep3d_toml() -> str:
    """The 3D rod spring network of tests/networks.py with a short [creep] table."""
    import tomli_w
    from networks import RODS3D_SPRINGS

    return tomli_w.dumps({**RODS3D_SPRINGS, "creep": {
        "force": 0.3, "force_definition": "boundary", "t_release": 1.0, "t_end": 2.0,
        "kinetics": {"p_off": 0.2, "p_on": 0.8, "delta": 0.05}}})


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_creep_of_3d_rods_and_labile_rheology_refuses_a_lattice(tmp_path, capsys):
    """`semiflex creep` runs a 3D rod network with labile central-spring crosslinks (the
    kinetic Monte Carlo is D-generic; a few steps here) and writes its checkpoint; labile
    rheology takes random networks, planar or 3D, and refuses a [lattice] before anything is
    written."""
    import json
    from pathlib import Path

    cfg = _write(tmp_path, "c3.toml", _creep3d_toml())
    capsys.readouterr()
    assert main(["creep", str(cfg), "--json", "--max-steps", "3", "--results", str(tmp_path / "res")]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["events"] >= 3 and Path(out["checkpoint"]).is_file()
    rc = _write(tmp_path, "rheology.toml", FCC.format(p=0.8) + RHEO + "[rheology.kinetics]\nk_off = 1.0\n")
    assert main(["rheology", str(rc), "--json"]) == 2
    err = capsys.readouterr().err
    assert "need a random network" in err and "[lattice]" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c3.toml", "res", "rheology.toml"]


RHEO = """
[rheology]
omega = { lo = 1.0e-2, hi = 1.0e3, n = 3 }
amplitude = 1.0e-4
steps_per_cycle = 32  # time vs frequency domain within 2e-3 (1e-2 asked), G'(0.01) within 7e-8 of G
relaxation = false
[rheology.drag]
eta = 1.0e-3
diameter = 0.007
"""


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_rheology_of_3d_and_lattice_networks_with_permanent_crosslinks(tmp_path, capsys):
    """`semiflex rheology` with permanent crosslinks on a diluted FCC lattice (3D) and a
    triangular one: G′ at the lowest frequency is `shear`'s G (the static limit, 1e-6), the
    time-domain G* agrees with the exact frequency-domain one, G″ grows with ω, and the moduli
    are per volume in 3D (dim 3, the figure labelled pN/μm²)."""
    for name, text in (("fcc.toml", FCC.format(p=0.8)), ("tri.toml", TRI.replace("p = 1.0", "p = 0.8"))):
        cfg = str(_write(tmp_path, name, text + RHEO))
        png = tmp_path / (name + ".png")
        out = _run_json(capsys, "rheology", cfg, "--plot", str(png))
        G = _run_json(capsys, "shear", cfg)["G"]
        pts = out["points"]
        assert pts[0]["G_storage"] == pytest.approx(G, rel=1e-6)
        assert out["G_static"] == pytest.approx(G, rel=1e-12)
        assert out["max_rel_diff_time_vs_frequency"] < 1e-2
        assert pts[0]["G_loss"] < pts[1]["G_loss"] < pts[2]["G_loss"]
        assert out["dim"] == (3 if name == "fcc.toml" else 2) and png.stat().st_size > 10_000


# ----------------------------------------------------------------------------- filament JSON in 3D
def _rigid_rods():
    import tomllib

    from semiflex.generate import build_network

    return build_network(spec_from_dict(tomllib.loads(RODS)))[0]


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_3d_filament_json_round_trip(tmp_path, capsys):
    """A 3D network exported as semiflex-filaments JSON (box with Lz, points [x, y, z], explicit
    crosslinks with three image shifts) rebuilds node for node: the same positions and G, and the
    export of the rebuilt network is the same document; `semiflex shear net.json` reads it."""
    from semiflex.energy.model import EnergyModel
    from semiflex.io import build_from_json, network_to_json
    from semiflex.solve.response import linear_response

    net = _rigid_rods()
    doc = network_to_json(net, tmp_path / "rods.json")
    assert set(doc["box"]) == {"Lx", "Ly", "Lz"} and len(doc["filaments"][0]["points"][0]) == 3
    assert all(len(x["shift"]) == 3 for x in doc["crosslinks"]["explicit"])
    back, _ = build_from_json(tmp_path / "rods.json")
    np.testing.assert_array_equal(back.positions, net.positions)
    np.testing.assert_array_equal(back.filament_nodes, net.filament_nodes)
    G = linear_response(EnergyModel(net)).G
    assert G > 0 and linear_response(EnergyModel(back)).G == G
    assert network_to_json(back) == doc
    out = _run_json(capsys, "shear", str(tmp_path / "rods.json"))
    assert out["dim"] == 3 and out["kind"] == "user" and out["G"] == G
    assert "Born" in out["G_affine_formula"]  # an imported network: its own affine modulus


def test_3d_filament_json_errors(tmp_path):
    from semiflex.io import network_to_json, read_filaments_json

    doc = network_to_json(_rigid_rods())
    import copy

    bad = copy.deepcopy(doc)
    bad["crosslinks"].pop("explicit")
    with pytest.raises(InputError, match="explicit: required for 3D filaments"):
        read_filaments_json(bad)
    bad = copy.deepcopy(doc)
    bad["filaments"][2]["points"][1] = [0.5, 0.5]
    with pytest.raises(InputError, match=r"filaments\[2\].points\[1\]: expected a point \[x, y, z\] of three numbers"):
        read_filaments_json(bad)
    bad = copy.deepcopy(doc)
    bad["crosslinks"]["explicit"][3]["shift"] = [0, 0]
    with pytest.raises(InputError, match=r"explicit\[3\].shift: expected three integers"):
        read_filaments_json(bad)
    bad = copy.deepcopy(doc)
    bad["filaments"][0]["points"][0][2] = 2.5  # z outside [0, Lz)
    with pytest.raises(InputError, match=r"points\[0\]: first point .* must lie in the box"):
        read_filaments_json(bad)
    bad = copy.deepcopy(doc)
    bad["crosslinks"]["explicit"][0]["s_b"] += 0.01
    with pytest.raises(InputError, match="do not coincide"):
        read_filaments_json(bad)
    # a 3D spring network crosslinks rods across their gap: not expressible as coinciding points
    import tomllib

    from semiflex.generate import build_network

    text = RODS.replace("[[species]]", '[crosslinks]\nmode = "spring"\nk = 10.0\n[discretization]\n'
                                       'max_segment = 0.1\n[[species]]', 1)
    springs, _ = build_network(spec_from_dict(tomllib.loads(text)))
    with pytest.raises(InputError, match="non-zero rest length"):
        network_to_json(springs)


def test_analyze_partition_and_nonaffinity_of_a_3d_network(tmp_path, capsys):
    """`analyze --what partition` and `--what nonaffinity` work in 3D (the maps: the next test):
    the partition's fractions are those of `shear`'s partition of the same linear response, and
    Γ(r) of the undiluted lattice (an affine deformation) is zero."""
    fcc = str(_write(tmp_path, "fcc.toml", FCC.format(p=0.8)))
    part = _run_json(capsys, "analyze", fcc, "--what", "partition", "-o", str(tmp_path / "p.png"))
    sh = _run_json(capsys, "shear", fcc)
    fr = {k: v for k, v in part["fractions"].items()}
    assert part["G"] == sh["G"]
    assert fr["('stretch', 'fibre')"] == pytest.approx(sh["stretch_fraction"], rel=1e-12)
    assert fr["('bend', 'fibre')"] == pytest.approx(sh["bend_fraction"], rel=1e-12)
    full = str(_write(tmp_path, "full.toml", FCC.format(p=1.0)))
    na = _run_json(capsys, "analyze", full, "--what", "nonaffinity", "-o", str(tmp_path / "n.png"))
    g = [v for v in na["profile"]["nonaffinity"] if v is not None]
    assert g and max(g) < 1e-20
    na8 = _run_json(capsys, "analyze", fcc, "--what", "nonaffinity", "-o", str(tmp_path / "n8.png"))
    assert max(v for v in na8["profile"]["nonaffinity"] if v is not None) > 1e-3
    # the study task states the ℓ_c its r/ℓ_c is taken over (it printed only the build
    # report's, 6 % from it on 3D rods: audit, stop 36)
    t = _run_json(capsys, "task", "nonaffinity", fcc)
    assert t["l_c_profile"] == na8["profile"]["l_c"]
    assert t["Gamma"] == na8["profile"]["nonaffinity"]  # the same seed: the same profile (JSON null where empty)


def _csv_rows(path) -> list[dict]:
    import csv

    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_analyze_maps_of_a_3d_network(tmp_path, capsys):
    """`analyze --what map|buckling` in 3D: z-slab figures and a CSV with one row per box of the
    n×n×n grid (columns ix, iy, iz, x_um, y_um, z_um); the undiluted lattice deforms affinely, so
    its Γ map is zero wherever a box has pairs, and the diluted one's is not; with
    `--density-species` the correlation is over every box."""

    full = str(_write(tmp_path, "full.toml", FCC.format(p=1.0)))
    dil = str(_write(tmp_path, "dil.toml", FCC.format(p=0.8)))
    a = _run_json(capsys, "analyze", full, "--what", "map", "--grid", "3", "-o", str(tmp_path / "a.png"))
    b = _run_json(capsys, "analyze", dil, "--what", "map", "--grid", "3", "--density-species", "fibre",
                  "-o", str(tmp_path / "b.png"))
    rows_a, rows_b = _csv_rows(a["data"]), _csv_rows(b["data"])
    assert len(rows_a) == len(rows_b) == 27 and list(rows_a[0])[:6] == ["ix", "iy", "iz", "x_um", "y_um", "z_um"]
    ga = [float(r["Gamma"]) for r in rows_a if r["Gamma"]]
    gb = [float(r["Gamma"]) for r in rows_b if r["Gamma"]]
    assert len(ga) == 27 and max(ga) < 1e-20 and min(gb) > 1e-6
    assert b["correlation"]["n_boxes"] == 27 and -1 <= b["correlation"]["pearson"] <= 1
    assert (tmp_path / "b.png").stat().st_size > 10_000
    c = _run_json(capsys, "analyze", dil, "--what", "buckling", "--grid", "3", "-o", str(tmp_path / "c.png"))
    assert 0 < c["B_total"] <= 1 and c["G"] == _run_json(capsys, "shear", dil)["G"]
    assert len(_csv_rows(c["data"])) == 27
    # between two finite strains (the sweep built a 2×2 shear in 3D and failed, audit stop 36):
    # at small strains the measure is the linear one (straight lines: harmonic to O(γ))
    d = _run_json(capsys, "analyze", dil, "--what", "buckling", "--grid", "3", "--strains", "1e-4", "2e-4",
                  "-o", str(tmp_path / "d.png"))
    assert d["B_total"] == pytest.approx(c["B_total"], rel=1e-3)


def test_show_draws_the_displacement_field(tmp_path, capsys):
    """`show --displacement`: the non-affine field per unit strain of the linear response, arrows in
    3D (none for the affine undiluted lattice), Fig. 3.7's map in 2D; G as `shear` reports it."""
    full = str(_write(tmp_path, "full.toml", FCC.format(p=1.0)))
    dil = str(_write(tmp_path, "dil.toml", FCC.format(p=0.8)))
    a = _run_json(capsys, "show", full, "--displacement", "-o", str(tmp_path / "a.png"))
    b = _run_json(capsys, "show", dil, "--displacement", "-o", str(tmp_path / "b.png"))
    assert a["nonaffine_rms"] < 1e-9 < 1e-3 < b["nonaffine_rms"]
    assert b["G"] == _run_json(capsys, "shear", dil)["G"]
    c = _run_json(capsys, "show", str(_write(tmp_path, "p.toml", PLANAR)), "--displacement", "-o", str(tmp_path / "c.png"))
    assert c["nonaffine_rms"] > 0 and (tmp_path / "c.png").stat().st_size > 10_000


def test_task_command_runs_a_registered_task(tmp_path, capsys):
    """`semiflex task NAME CONFIG`: the study registry from the command line. The linear task's G
    is `shear`'s; options are TOML values checked by the task's schema (a misspelt or mistyped
    one is refused, exit 2); the stiffen task returns its curves."""
    cfg = str(_write(tmp_path, "fcc.toml", FCC.format(p=0.8)))
    lin = _run_json(capsys, "task", "linear", cfg)
    assert lin["task"] == "linear" and lin["G"] == _run_json(capsys, "shear", cfg)["G"]
    assert lin["task_options"]["method"] == "linear" and "study_code_sha256" in lin["provenance"]
    st = _run_json(capsys, "task", "stiffen", cfg, "--option", "max_strain=0.05", "--option", "points=2")
    assert len(st["K"]) == 2 and st["K_over_G0"][0] == pytest.approx(st["K"][0] / st["G0"])
    for bad, says in ((["--option", "gamma=0.1"], "unknown key"), (["--option", "gammas=0.1"], "valid list"),
                      (["--option", "gammas"], "KEY=VALUE")):
        capsys.readouterr()
        assert main(["task", "sweep", cfg, *bad]) == 2
        assert says in capsys.readouterr().err
    for where in (cfg, str(tmp_path / "missing.toml")):  # a usage error, checked before the file
        with pytest.raises(SystemExit) as exc:
            main(["task", "bogus", where])
        assert exc.value.code == 2 and "the tasks: linear" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["field", "buckling", "sweep", "delta_G", "elastic"])
def test_planar_tasks_refuse_a_3d_configuration(tmp_path, capsys, name):
    """`task field` on 3D rods failed with a traceback (exit 1), `buckling` after its whole
    Newton sweep, `sweep`/`delta_G` with an internal 'F must be 3×3' (audit, stop 36): a planar
    task now refuses a 3D configuration before building it."""
    cfg = str(_write(tmp_path, "rods.toml", RODS))
    assert main(["task", name, cfg, "--json"]) == 2
    assert f"task {name!r} is planar" in capsys.readouterr().err
    from pathlib import Path

    from semiflex.config import load_config
    from semiflex.errors import InputError
    from semiflex.study_tasks import TASKS

    with pytest.raises(InputError, match="is planar"):  # what a study run checks too
        TASKS[name].check_spec(load_config(Path(cfg))[0])


@pytest.mark.slow
def test_converge_refines_the_mesh_of_3d_rods(tmp_path, capsys):
    """`semiflex converge` on 3D rods: every level is rebuilt from the same seed, with the same
    rods and contacts (checked by the protocol), G in pN/μm² falls into place as the mesh is
    refined, and level 0 is `shear`'s G of the same configuration."""
    cfg = str(_write(tmp_path, "rods.toml", RODS))
    out = _run_json(capsys, "converge", cfg, "--max-levels", "2")
    lv = out["levels"]
    sh = _run_json(capsys, "shear", cfg)
    assert len(lv) >= 2 and lv[1]["n_dof"] > lv[0]["n_dof"]
    assert lv[0]["G"] == pytest.approx(sh["G"], rel=1e-12) and out["n_crosslinks"] == sh["n_crosslinks"]
    assert 0 < lv[1]["rel_change"] < 0.05 and out["L_over_lambda"] is None
    assert abs(out["error_first"]) < 0.05
