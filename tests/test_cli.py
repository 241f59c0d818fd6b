"""The command line: JSON outputs carry the documented keys and agree with the library."""

import json
import re

import pytest

from semiflex.cli import main

CONFIG = """
seed = 2
[box]
W = 6.0
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 2.0 }
density = { L_over_lambda = 8.0 }
"""

SPARSE = CONFIG.replace("L_over_lambda = 8.0", "L_over_lc = 3.5")


@pytest.fixture
def cfg(tmp_path):
    p = tmp_path / "net.toml"
    p.write_text(CONFIG)
    return p


def _json(capsys):
    out = capsys.readouterr().out.strip().splitlines()[-1]
    return json.loads(out)


def test_generate_json_and_h5(cfg, tmp_path, capsys):
    h5 = tmp_path / "net.h5"
    assert main(["generate", str(cfg), "-o", str(h5), "--json"]) == 0
    d = _json(capsys)
    for k in ("n_filaments", "n_crosslinks", "n_nodes", "l_c", "l_c_network", "l_c_theory", "L_over_l_c",
              "L_over_lambda", "S", "S_target", "removed"):
        assert k in d
    assert h5.exists()
    assert abs(d["l_c"] / d["l_c_theory"] - 1) < 0.1
    assert d["L_over_l_c"] == pytest.approx(2.0 / d["l_c"])


def test_shear_json_linear_vs_newton(cfg, capsys):
    assert main(["shear", str(cfg), "--json"]) == 0
    lin = _json(capsys)
    for k in ("G", "G_affine", "G_over_G_affine", "l_c", "l_c_theory", "L_over_lambda", "stretch_fraction",
              "bend_fraction", "n_filaments", "n_crosslinks", "n_dof", "method", "converged", "residual", "wall_s"):
        assert k in lin
    assert lin["method"] == "linear" and lin["converged"]
    assert 0 < lin["G"] <= lin["G_born"]
    assert main(["shear", str(cfg), "--json", "--method", "newton", "--strain", "1e-4"]) == 0
    nt = _json(capsys)
    assert nt["converged"] and abs(nt["G"] / lin["G"] - 1) < 1e-3


def test_shear_from_h5(cfg, tmp_path, capsys):
    h5 = tmp_path / "n.h5"
    main(["generate", str(cfg), "-o", str(h5), "--json"])
    capsys.readouterr()
    main(["shear", str(cfg), "--json"])
    a = _json(capsys)
    main(["shear", str(h5), "--json"])
    b = _json(capsys)
    assert a["G"] == pytest.approx(b["G"], rel=1e-12)
    # both name the mesh G belongs to: the default one (docs/formats.md, [discretization])
    assert a["discretization"] == b["discretization"]
    assert a["discretization"]["max_segment_lb"] == 1.0 and a["discretization"]["max_elements_lb"] == 12


def test_shear_names_a_coarsened_mesh(tmp_path, capsys):
    """A mesh the user coarsened moves G (here two elements per span: about 3 % on this network),
    so the result names the mesh it belongs to, in the JSON and in the table."""
    p = tmp_path / "coarse.toml"
    p.write_text(CONFIG.replace("W = 6.0", "W = 3.0") + "[discretization]\nmax_segment_lb = 0\ninterior_nodes = 1\n")
    assert main(["shear", str(p), "--json"]) == 0
    d = _json(capsys)
    assert d["discretization"]["max_segment_lb"] == 0.0 and d["discretization"]["interior_nodes"] == 1
    assert main(["shear", str(p)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^discretization: max_segment = none, interior_nodes = 1, max_segment_lb = 0.0", out, re.M)


def test_non_percolating_gives_zero(tmp_path, capsys):
    p = tmp_path / "sparse.toml"
    p.write_text(SPARSE)
    assert main(["shear", str(p), "--json"]) == 0
    d = _json(capsys)
    assert d["G"] == 0.0 and d["rigid"] is False and "percolation" in d["message"]


FLOPPY = CONFIG.replace("seed = 2", "seed = 1").replace("W = 6.0", "W = 12.0").replace(
    "L_over_lambda = 8.0", "L_over_lambda = 1.8")


def test_floppy_spanning_network_gives_zero(tmp_path, capsys):
    """Just below the rigidity threshold this realisation spans the box but is floppy: E_uu
    factorises, and E_γγ − E_γu E_uu⁻¹ E_uγ cancels to −9e-12 pN/μm (5e-11 of the Born term)
    while the relaxed harmonic energy, a sum of non-negative terms, is zero. G = 0 with a
    message, not a negative modulus from a 'rigid' network."""
    p = tmp_path / "floppy.toml"
    p.write_text(FLOPPY)
    assert main(["shear", str(p), "--json"]) == 0
    d = _json(capsys)
    assert d["G"] == 0.0 and d["rigid"] is False and "floppy" in d["message"]
    assert abs(d["G_raw"]) < 1e-9 * d["G_born"] and d["G_energy_raw"] < 1e-10 * d["G_born"]
    assert main(["shear", str(p)]) == 0
    assert "G = 0" in capsys.readouterr().out


def test_solver_refusal_gives_zero(cfg, capsys, monkeypatch):
    """When the factorisation itself refuses E_uu (a zero pivot: floppy modes), the CLI also
    reports G = 0 with the message instead of exiting with an error."""
    import semiflex.protocols.measure as measure
    from semiflex.errors import NotRigidError

    def refuse(*a, **k):
        raise NotRigidError("the stiffness matrix E_uu is not positive definite (test)")

    monkeypatch.setattr(measure, "measure_shear", refuse)
    assert main(["shear", str(cfg), "--json"]) == 0
    d = _json(capsys)
    assert d == {"G": 0.0, "rigid": False, "converged": True,
                 "message": "the stiffness matrix E_uu is not positive definite (test)"}


def test_just_rigid_network_is_not_floppy(tmp_path, capsys):
    """The rigid neighbour (seed 0, same density): G/G_Born ≈ 6e-5, reported as measured."""
    p = tmp_path / "rigid.toml"
    p.write_text(FLOPPY.replace("seed = 1", "seed = 0"))
    assert main(["shear", str(p), "--json"]) == 0
    d = _json(capsys)
    assert d["rigid"] is True and "floppy" not in d
    assert 1e-6 < d["G"] / d["G_born"] < 1e-3


def test_bad_strain_is_clear_error(cfg, capsys):
    assert main(["shear", str(cfg), "--method", "newton", "--strain", "nan"]) == 2
    assert "strain" in capsys.readouterr().err


def test_show_writes_png(cfg, tmp_path, capsys):
    png = tmp_path / "net.png"
    assert main(["show", str(cfg), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_demo_small(tmp_path, capsys):
    png = tmp_path / "demo.png"
    assert main(["demo", "-o", str(png), "--box", "5", "--json"]) == 0
    d = _json(capsys)
    assert png.exists() and d["newton_converged"]
    assert 0 < d["G_over_G_affine"] < 1
    assert abs(d["stretch_fraction"] + d["bend_fraction"] - 1) < 1e-9


@pytest.mark.parametrize("what", ["nonaffinity", "map", "partition", "buckling"])
def test_analyze_writes_figure(cfg, tmp_path, capsys, what):
    png = tmp_path / f"{what}.png"
    assert main(["analyze", str(cfg), "--what", what, "-o", str(png), "--grid", "6", "--json"]) == 0
    d = _json(capsys)
    assert png.read_bytes()[:4] == b"\x89PNG" and d["G"] > 0


@pytest.mark.parametrize("what, extra", [("map", ["--strains", "0.01", "0.3"]),
                                         ("nonaffinity", ["--strains", "0.01", "0.3"]),
                                         ("buckling", ["--zero-stretch", "actin"]),
                                         ("buckling", ["--species", "actin"]),
                                         ("partition", ["--density-species", "actin"])])
def test_analyze_refuses_an_option_of_another_analysis(cfg, tmp_path, capsys, what, extra):
    """--strains with map/nonaffinity returned the linear Γ, --zero-stretch and --species with
    buckling the unmodified network, with nothing in the output to say so (audit, stop 36)."""
    png = tmp_path / "x.png"
    assert main(["analyze", str(cfg), "--what", what, "-o", str(png), "--json"] + extra) == 2
    assert f"{extra[0]} applies to --what" in capsys.readouterr().err
    assert not png.exists()


def test_creep_json_and_resume(tmp_path, capsys, monkeypatch):
    from pathlib import Path

    monkeypatch.chdir(tmp_path)  # the default checkpoint goes to ./semiflex-results/creep/

    src = Path(__file__).parent.parent / "examples" / "unloaded.toml"
    cfg = tmp_path / "unloaded.toml"
    cfg.write_text(src.read_text())
    ck = tmp_path / "ck.h5"
    assert main(["creep", str(cfg), "--json", "--max-steps", "4", "--checkpoint", str(ck)]) == 0
    a = _json(capsys)
    for k in ("events", "sim_time", "strain_final", "bonded_fraction_final", "bonded_fraction_mean", "p_on",
              "p_off", "creep_rate", "wall_s", "events_per_s"):
        assert k in a
    assert main(["creep", str(cfg), "--json", "--max-steps", "4", "--checkpoint", str(ck), "--resume"]) == 0
    b = _json(capsys)
    # the resumed run continued (a restart would repeat the same 4 steps: same seed) …
    assert b["steps"] == a["steps"] + 4 and b["sim_time"] > a["sim_time"] and b["events"] > a["events"]
    # … and 4 + 4 steps equal one uninterrupted run of 8
    assert main(["creep", str(cfg), "--json", "--max-steps", "8"]) == 0
    c = _json(capsys)
    for k in ("steps", "events", "n_breaks", "n_binds", "sim_time", "strain_final", "bonded_fraction_final"):
        assert b[k] == c[k], k


RHEO = CONFIG.replace("W = 6.0", "W = 3.5") + """
[discretization]   # two elements per span: this checks the command, not the mesh (4× faster)
max_segment_lb = 0
interior_nodes = 1
[rheology]
omega = { lo = 10.0, hi = 1.0e4, n = 2 }   # each frequency costs about 1.4 s
amplitude = 1.0e-4
steps_per_cycle = 32
[rheology.drag]
eta = 1.0e-3
diameter = 0.007
"""


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_rheology_json_and_plot(tmp_path, capsys):
    p = tmp_path / "rheo.toml"
    p.write_text(RHEO)
    png = tmp_path / "rheo.png"
    assert main(["rheology", str(p), "--json", "--plot", str(png)]) == 0
    d = _json(capsys)
    for k in ("omega", "G_storage", "G_loss", "frequency_domain", "G_static", "G_born", "relaxation", "n_dof",
              "max_rel_diff_time_vs_frequency", "wall_s"):
        assert k in d
    assert d["omega"] == pytest.approx([10.0, 1.0e4]) and d["max_rel_diff_time_vs_frequency"] < 0.02
    assert d["G_static"] < d["G_storage"][0] < d["G_storage"][-1] < d["G_born"]
    assert png.exists() and png.stat().st_size > 1000
    p0 = d["points"][0]
    assert len(p0["lissajous"]["strain"]) == len(p0["lissajous"]["stress"]) == 33  # last cycle, LAOS output
    assert len(p0["intensity_ratios"]) == len(p0["harmonics"]["sin"]) == 7
    # I_1/I_1: np.abs (vectorised) and abs (libm hypot) may differ by an ulp (numpy ≥ 2.4)
    assert p0["intensity_ratios"][0] == pytest.approx(1.0, rel=1e-12)
    # --omega on the command line overrides the file (one frequency, no G(t): each costs seconds) …
    p.write_text(RHEO.replace("steps_per_cycle = 32", "steps_per_cycle = 32\nrelaxation = false"))
    assert main(["rheology", str(p), "--json", "--omega", "1000"]) == 0
    d = _json(capsys)
    assert d["omega"] == pytest.approx([1000.0]) and "relaxation" not in d
    # … and its lo:hi:n form is log-spaced
    from semiflex.protocols.rheology import validate_omegas

    assert validate_omegas(["100:10000:3"]) == pytest.approx((100.0, 1000.0, 10000.0))


@pytest.mark.parametrize("bad,msg", [("amplitude = 0.0", "amplitude"), ("control = 'torque'", "control"),
                                     ("omega = [-1.0]", "omega"), ("typo = 1", "unknown")])
def test_rheology_bad_config(tmp_path, capsys, bad, msg):
    p = tmp_path / "rheo.toml"
    p.write_text(CONFIG + f"\n[rheology]\n{bad}\n")
    assert main(["rheology", str(p), "--json"]) == 2
    assert msg in capsys.readouterr().err


def _bad_inputs(tmp_path, cfg):
    """(argv, expected message fragment) for untrusted inputs that must end in a clean error."""
    import h5py

    good = tmp_path / "good.h5"
    assert main(["generate", str(cfg), "-o", str(good), "--json"]) == 0
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    shear_tab = tmp_path / "shear.toml"
    shear_tab.write_text(CONFIG + '\n[shear]\nstrain = "a"\n')
    rheo = tmp_path / "rheo.toml"
    rheo.write_text(RHEO.replace("n = 2 ", "n = 1000000000 "))
    cases = [
        (["generate", str(binary)], "not a UTF-8"),
        (["generate", str(cfg), "-o", str(tmp_path / "nodir" / "x.h5")], "does not exist"),
        (["generate", str(cfg), "-o", str(tmp_path)], "is a folder"),
        (["generate", str(cfg), "-o", str(cfg)], "input file itself"),
        (["show", str(cfg), "-o", str(tmp_path / "x.xyz")], "image extension"),
        (["shear", str(shear_tab)], "[shear] strain: input should be a valid number"),
        (["rheology", str(rheo), "--json"], "n: input should be less than or equal to 200"),
        (["demo", "--strain", "0"], "non-zero"),
    ]
    for name, edit, msg in (
            ("huge.h5", lambda f: (f.__delitem__("positions"),
                                   f.create_dataset("positions", shape=(3_000_000_000, 2), dtype="f8",
                                                    chunks=(1024, 2), fletcher32=True)), "at most"),
            ("nolc.h5", lambda f: f.attrs.__setitem__("report", '{"n_placed": 3}'), "'l_c'"),
            ("arc.h5", lambda f: f["filament_arc"].__setitem__(slice(None), -f["filament_arc"][()]),
             "non-decreasing"),
            ("frac.h5", lambda f: f["xl_frac"].__setitem__(slice(None), 2.0), "[0, 1]"),
            ("box.h5", lambda f: f.attrs.__setitem__("box", f.attrs["box"].replace("6.0", "60.0")
                                                     if isinstance(f.attrs["box"], str) else 10 * f.attrs["box"]),
             "differs from the box")):
        p = tmp_path / name
        p.write_bytes(good.read_bytes())
        with h5py.File(p, "r+") as f:
            edit(f)
        cases.append((["shear", str(p), "--json"], msg))
    return cases


def test_untrusted_inputs_fail_cleanly(cfg, tmp_path, capsys):
    """Each bad input gives `semiflex: error: …` (exit 2) naming the problem, no traceback,
    and allocates nothing large (a 3e9-element dataset declared in a small HDF5 file)."""
    for argv, msg in _bad_inputs(tmp_path, cfg):
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "semiflex: error:" in err and msg in err, (argv, err)


def test_bad_catalogue_is_a_clean_error(tmp_path):
    from semiflex.catalogue import Catalogue
    from semiflex.errors import InputError

    p = tmp_path / "catalogue.sqlite"
    p.write_bytes(b"not a database at all" * 100)
    with pytest.raises(InputError, match="not a usable semiflex results catalogue"):
        Catalogue(p)
