"""The command line as a newcomer meets it: checks before work, no silent defaults for a
missing table, study paths from any folder, status commands that create nothing, piped output
that keeps every digit, one JSON document per --json command."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from semiflex.cli import main

ROOT = Path(__file__).resolve().parents[1]
SMALL = """seed = 1
[box]
W = 4.0
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 1.0 }
density = { L_over_lc = 9.0 }
"""


@pytest.fixture
def no_work(monkeypatch):
    """Any network build or linear response fails the test: the command must stop before."""
    import semiflex.generate as build
    import semiflex.solve.response as response

    def boom(*a, **k):
        raise AssertionError("work started before the arguments were checked")

    monkeypatch.setattr(build, "build_network", boom)
    monkeypatch.setattr(response, "linear_response", boom)


@pytest.mark.parametrize("argv, match", [
    (["demo", "-o", "{tmp}/missing/demo.png"], "does not exist"),
    (["demo", "-o", "{tmp}/demo.txt"], "image extension"),
    (["show", "{cfg}", "-o", "{tmp}/nofolder/net.png"], "does not exist"),
    (["analyze", "{cfg}", "--what", "map", "-o", "{tmp}"], "is a folder"),
    (["generate", "{cfg}", "-o", "{cfg}"], "input file itself"),
    (["shear", "{tmp}/nonexistent.toml"], "no such file"),
    (["rheology", "{cfg}", "--plot", "{tmp}/x/r.png"], "does not exist"),
    (["reproduce", "all", "-o", "{tmp}/nowhere"], "no such folder"),
])
def test_paths_are_checked_before_any_work(argv, match, tmp_path, capsys, no_work):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL)
    argv = [a.format(tmp=tmp_path, cfg=cfg) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("semiflex: error: ") and match in err[0], err


def test_rheology_without_its_table_says_so(tmp_path, capsys, no_work):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL)
    assert main(["rheology", str(cfg), "--json"]) == 2
    err = capsys.readouterr().err
    assert "no [rheology] table" in err and "examples/rheology.toml" in err


def test_study_path_from_another_folder_and_status_creates_nothing(tmp_path, capsys, monkeypatch):
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.chdir(scratch)
    rel = os.path.relpath(ROOT / "src" / "semiflex" / "studies" / "fig3_4.toml", scratch)
    assert main(["study", "status", rel, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["study"] == "fig3_4" and d["done"] == 0 and d["pending"] == d["total"] > 0
    assert main(["study", "status", "fig3_4", "--preset", "full", "--json"]) == 0  # a bare name
    assert json.loads(capsys.readouterr().out)["preset"] == "full"
    assert list(scratch.iterdir()) == []  # no results folder, no catalogue
    assert main(["study", "status", "studies/nope.toml"]) == 2
    assert "no such study file" in capsys.readouterr().err


def test_piped_output_keeps_full_precision_and_json_is_one_document(tmp_path, capsys):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL)
    assert main(["shear", str(cfg), "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1  # one JSON document
    G = json.loads(out[0])["G"]
    assert main(["shear", str(cfg)]) == 0  # stdout is not a terminal under capsys
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if ln.startswith("G: "))
    assert line == f"G: {G!r}"  # every digit, no '…'
    assert "…" not in text
    for argv in (["generate", str(cfg), "--json"], ["converge", str(cfg), "--max-levels", "1", "--json"]):
        assert main(argv) == 0
        lines = capsys.readouterr().out.strip().splitlines()
        assert len(lines) == 1 and isinstance(json.loads(lines[0]), dict)


def test_analyze_map_writes_its_data_beside_the_figure(tmp_path, capsys):
    import csv

    import numpy as np

    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL)
    png = tmp_path / "map.png"
    assert main(["analyze", str(cfg), "--what", "map", "--grid", "4", "-o", str(png), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    with open(d["data"]) as fh:
        rows = list(csv.DictReader(fh))
    assert Path(d["data"]) == png.with_suffix(".csv") and len(rows) == 16
    xs = sorted({float(r["x_um"]) for r in rows})
    np.testing.assert_allclose(xs, [0.5, 1.5, 2.5, 3.5])
    assert any(r["Gamma"] for r in rows)


@pytest.mark.parametrize("method", ["lbfgsb", "newton"])
def test_max_time_gives_no_modulus_and_slow_methods_warn_first(method, tmp_path, capsys, monkeypatch):
    import semiflex.cli as cli

    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL)
    monkeypatch.setattr(cli, "LBFGSB_WARN_DOF", 10)
    assert main(["shear", str(cfg), "--method", method, "--max-time", "1e-9", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing that could be read as a result
    err = captured.err.strip().splitlines()
    assert err[-1].startswith("semiflex: error: stopped at --max-time") and "no modulus" in err[-1]
    assert (method == "lbfgsb") == any(ln.startswith("semiflex: warning: L-BFGS-B") for ln in err)
    if method == "newton":  # without the limit the same run converges and reports G
        assert main(["shear", str(cfg), "--method", method, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["converged"] is True


def test_imported_network_is_normalised_by_its_own_born_modulus(tmp_path, capsys):
    """The closed forms describe random Mikado networks; a user's network is compared with its
    own exact affine (Born) modulus, and the output says so."""
    from fuzz_inputs import _base_json

    p = tmp_path / "mine.json"
    p.write_text(json.dumps(_base_json()))
    assert main(["shear", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["G_affine_formula"].startswith("Born") and d["G_affine"] == d["G_born"]
    assert d["G_over_G_affine"] == pytest.approx(d["G"] / d["G_born"], rel=1e-15)
    assert "partition_per_strain2" in d
