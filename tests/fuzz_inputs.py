"""Fuzz cases over the untrusted inputs (TOML configs, JSON networks, CSV polylines, HDF5 network
files). Not collected by the default run: ``tests/test_fuzz.py`` runs this file in a child
pytest under an address-space cap and checks its peak memory.

Every case must end in one of two ways: success with a validated network, or one
``semiflex: error: …`` line (exit status 2) that names the file — never a traceback, a
MemoryError, a hang or a crash. Hypothesis is derandomised (the same cases in every run) and
bounded in examples; each input is a small valid file with one to three random mutations.
"""

from __future__ import annotations

import io
import json
import math
import os
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiflex.cli import main
from semiflex.errors import InputError

SETTINGS = settings(max_examples=int(os.environ.get("SEMIFLEX_FUZZ_EXAMPLES", "30")), deadline=None,
                    derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])

# values that have broken parsers before: extremes, wrong types, deep nesting, long strings
NUMBERS = [0, -1, 1, 2, 3, 2.0, 0.5, 1e-300, 1e-200, 1e300, 1e200, -1e-9, 2**63, 10**9, 1e7,
           float("inf"), float("-inf"), float("nan"), 1.3e304, 3.0000000001]
ODD = ["2.0", "", "x" * 10_000, "3_8", True, False, [], [1, 2], {}, {"kind": "mono"},
       {"a": {"b": {"c": 1}}}]


def _deep(n: int):
    d: dict = {}
    cur = d
    for _ in range(n):
        cur["t"] = {}
        cur = cur["t"]
    return d


VALUES = st.one_of(st.sampled_from(NUMBERS), st.sampled_from(ODD),
                   st.integers(-10, 10**6), st.floats(allow_nan=False, allow_infinity=False, width=64),
                   st.just(_deep(300)))


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(args)
    return rc, out.getvalue(), err.getvalue()


def check_outcome(rc: int, err: str, path: str) -> None:
    """Success, or exactly one error line naming the file."""
    assert rc in (0, 2), f"exit status {rc}: {err[-2000:]}"
    if rc == 2:  # warnings (semiflex: warning: …) may precede the one error line
        lines = [ln for ln in err.strip().splitlines() if not ln.startswith("semiflex: warning: ")]
        assert len(lines) == 1, f"not one line: {err[-2000:]}"
        assert lines[0].startswith("semiflex: error: "), lines[0][:500]
        assert len(lines[0]) <= 700, f"a {len(lines[0])}-character message echoes the input"
        assert Path(path).name in lines[0] or "[" in lines[0] or "species" in lines[0], lines[0][:500]


# ----------------------------------------------------------------------------- TOML
BASE_TOML = {
    "seed": 1,
    "box": {"W": 3.0},
    "species": [{"name": "actin", "mu": 1.0, "l_b": 0.02, "lengths": {"kind": "mono", "L": 1.0},
                 "density": {"count": 60}}],
    "crosslinks": {"mode": "pin", "min_spacing": 0.003},
    "discretization": {"interior_nodes": 1},
    "shear": {"method": "linear", "strain": 1e-3},
}
TOML_PATHS = [("seed",), ("box", "W"), ("box", "Lx"), ("species", 0, "mu"), ("species", 0, "l_b"),
              ("species", 0, "kappa"), ("species", 0, "Lp"), ("species", 0, "name"),
              ("species", 0, "lengths"), ("species", 0, "lengths", "L"), ("species", 0, "lengths", "kind"),
              ("species", 0, "orientation"), ("species", 0, "density"), ("species", 0, "density", "count"),
              ("species", 0, "density", "number_density"), ("species", 0, "density", "L_over_lambda"),
              ("crosslinks", "mode"), ("crosslinks", "k"), ("crosslinks", "min_spacing"),
              ("crosslinks", "forbidden"), ("discretization", "max_segment"),
              ("discretization", "interior_nodes"), ("shear", "strain"), ("shear", "method"), ("bogus",),
              ("species",), ("box",)]


def _set(doc, path, value):
    cur = doc
    for k in path[:-1]:
        if isinstance(cur, list):
            cur = cur[k]
        else:
            cur = cur.setdefault(k, {}) if isinstance(cur.get(k, {}), dict) else cur[k]
        if not isinstance(cur, (dict, list)):
            return
    if isinstance(cur, dict):
        cur[path[-1]] = value
    elif isinstance(cur, list) and isinstance(path[-1], int) and path[-1] < len(cur):
        cur[path[-1]] = value


def _clean_for_toml(v):
    """TOML has no null and no heterogeneous-nesting limits we need to avoid; drop None."""
    return v


@SETTINGS
@given(muts=st.lists(st.tuples(st.sampled_from(TOML_PATHS), VALUES), min_size=1, max_size=3),
       drop=st.sampled_from([None, ("box",), ("species",), ("species", 0, "density"), ("box", "W")]))
def test_toml_configs(muts, drop, tmp_path_factory):
    doc = json.loads(json.dumps(BASE_TOML))
    for path, v in muts:
        _set(doc, path, v)
    if drop is not None:
        cur = doc
        for k in drop[:-1]:
            cur = cur[k] if isinstance(cur, (dict, list)) else {}
        if isinstance(cur, dict):
            cur.pop(drop[-1], None)
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError, RecursionError):
        return  # not expressible in TOML
    d = tmp_path_factory.mktemp("toml")
    p = d / "cfg.toml"
    p.write_text(text, encoding="utf-8")
    rc, out, err = run_cli(["shear", str(p), "--json"])
    check_outcome(rc, err, str(p))
    if rc == 0:
        res = json.loads(out.strip().splitlines()[-1])
        assert res.get("rigid") is False or (res["converged"] and math.isfinite(res["G"]) and res["G"] >= 0)


# ----------------------------------------------------------------------------- JSON
def _base_json() -> dict:
    # filaments along three directions (≈ 0°, 60°, 120°: a grid of two directions is floppy in
    # shear), each longer than the 3 μm box so that the crosslinked cluster wraps it both ways
    import math as _m

    pts = []
    for k, ang in enumerate((0.03, _m.pi / 3, 2 * _m.pi / 3)):
        for j, off in enumerate((0.35, 1.35, 2.35)):
            x0, y0 = ((0.1 + 0.2 * k, off) if k == 0 else (off, 0.1 + 0.2 * j))
            L = 3.5 if k == 0 else 3.5 / abs(_m.sin(ang))
            pts.append([[x0, y0], [x0 + L * _m.cos(ang), y0 + L * _m.sin(ang)]])
    return {"format": "semiflex-filaments", "version": 1, "box": {"Lx": 3.0, "Ly": 3.0},
            "species": [{"name": "actin", "mu": 1.0, "l_b": 0.05}],
            "filaments": [{"species": "actin", "points": p} for p in pts],
            "crosslinks": {"mode": "pin", "min_spacing": 0.0},
            "discretization": {"max_segment": None, "interior_nodes": 1}}


JSON_MUTATIONS = st.sampled_from([
    "winding", "many_points", "explicit_dup", "explicit_bad_arc", "explicit_shift", "spring", "nan_string",
    "vertex_at_crossing", "huge_coord", "species_extreme", "disc_extreme", "empty_filaments", "repeat_point",
])


def _mutate_json(doc: dict, kind: str, value) -> None:
    f = doc["filaments"]
    if len(f) < 9 and kind != "empty_filaments":  # emptied by an earlier mutation
        return
    if kind == "winding":  # one filament winding many times round the box
        f[0]["points"] = [[0.1, 0.3], [0.1 + 2900.0, 0.3 + 1.0]]
    elif kind == "many_points":
        n = 20_000
        xs = np.linspace(0.1, 2.9, n)
        f[1]["points"] = [[float(x), 2.5 + 1e-3 * math.sin(40 * x)] for x in xs]
    elif kind == "explicit_dup":
        e = {"a": 0, "s_a": 0.43, "b": 2, "s_b": 0.2, "shift": [0, 0]}
        doc["crosslinks"]["explicit"] = [e, dict(e)]
    elif kind == "explicit_bad_arc":
        doc["crosslinks"]["explicit"] = [{"a": 0, "s_a": value, "b": 2, "s_b": 0.2, "shift": [0, 0]}]
    elif kind == "explicit_shift":
        doc["crosslinks"]["explicit"] = [{"a": 0, "s_a": 0.43, "b": 2, "s_b": 0.2, "shift": [value, 0]}]
    elif kind == "spring":
        doc["crosslinks"] = {"mode": "spring", "k": value}
        doc["discretization"] = {"max_segment": 0.2, "interior_nodes": 1}
    elif kind == "nan_string":
        f[2]["points"][1] = ["NaN", 1.0]
    elif kind == "vertex_at_crossing":  # a vertex exactly where another filament crosses
        f[0]["points"] = [[0.1, 0.3], [0.5 + 0.1 * (0.3 - 0.3), 0.3 + (0.4 - 0.3) * (0.4 / 2.8)], [2.9, 0.4]]
    elif kind == "huge_coord":
        f[3]["points"][1] = [value, 1.0]
    elif kind == "species_extreme":
        doc["species"][0]["l_b"] = value
    elif kind == "disc_extreme":
        doc["discretization"] = {"max_segment": value, "interior_nodes": 1}
    elif kind == "empty_filaments":
        doc["filaments"] = []
    elif kind == "repeat_point":
        f[4]["points"] = [[1.4, 0.2], [1.4, 0.2], [1.5, 2.8]]


def test_unmutated_inputs_succeed(tmp_path):
    """The fuzz cases start from inputs that work: otherwise every case would be an error."""
    p = tmp_path / "net.json"
    p.write_text(json.dumps(_base_json()), encoding="utf-8")
    rc, out, err = run_cli(["shear", str(p), "--json"])
    assert rc == 0 and json.loads(out.strip().splitlines()[-1])["G"] > 0, err
    c = tmp_path / "cfg.toml"
    c.write_text(tomli_w.dumps(BASE_TOML), encoding="utf-8")
    rc, out, err = run_cli(["shear", str(c), "--json"])
    assert rc == 0 and json.loads(out.strip().splitlines()[-1])["G"] > 0, err


@SETTINGS
@given(muts=st.lists(st.tuples(JSON_MUTATIONS, st.sampled_from(NUMBERS + [0.43, 1e-17])), min_size=1, max_size=2))
def test_json_networks(muts, tmp_path_factory):
    doc = _base_json()
    for kind, v in muts:
        _mutate_json(doc, kind, v)
    try:
        text = json.dumps(doc, allow_nan=False)
    except ValueError:
        return  # JSON has no NaN/inf numbers
    p = tmp_path_factory.mktemp("json") / "net.json"
    p.write_text(text, encoding="utf-8")
    rc, out, err = run_cli(["shear", str(p), "--json"])
    check_outcome(rc, err, str(p))


# ----------------------------------------------------------------------------- CSV
CSV_TOKENS = ["3_8", "1e400", "nan", "inf", "-0", "", "0x10", "１２", " 5 ", "1,5", "2.5e", "--1", "0.5", "2.9"]


@SETTINGS
@given(cells=st.lists(st.tuples(st.integers(0, 11), st.integers(0, 3), st.sampled_from(CSV_TOKENS)),
                      min_size=1, max_size=3),
       extra=st.sampled_from([None, "header", "columns", "interleave", "many_rows"]))
def test_csv_polylines(cells, extra, tmp_path_factory):
    from semiflex.box import Box
    from semiflex.io import read_filaments_csv

    rows = [["filament", "species", "x", "y"]]
    for fil, (a, b) in enumerate([((0.1, 0.3), (2.9, 0.4)), ((0.5, 0.1), (0.6, 2.9)), ((0.1, 1.5), (2.9, 1.6)),
                                  ((2.2, 0.05), (2.3, 2.95)), ((1.4, 0.2), (1.5, 2.8)), ((0.2, 2.5), (2.8, 2.4))]):
        rows.append([str(fil), "actin", repr(a[0]), repr(a[1])])
        rows.append([str(fil), "actin", repr(b[0]), repr(b[1])])
    for r, c, tok in cells:
        rows[1 + r][c] = tok
    if extra == "header":
        rows[0][2] = "X"
    elif extra == "columns":
        rows[3].append("7")
    elif extra == "interleave":
        rows.append(["0", "actin", "2.95", "0.5"])
    elif extra == "many_rows":
        rows += [["99", "actin", f"{0.1 + 2.8 * i / 50000:.9f}", "1.0"] for i in range(50_000)]
    p = tmp_path_factory.mktemp("csv") / "fil.csv"
    p.write_text("\n".join(",".join(r) for r in rows) + "\n", encoding="utf-8")
    try:
        fs = read_filaments_csv(p, Box(3.0, 3.0), ["actin"])
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg and len(msg) <= 2000 and p.name in msg, msg[:500]
        return
    assert np.all(np.isfinite(fs.vertices))
    v = {r[2] for r in rows[1:]} | {r[3] for r in rows[1:]}
    assert "3_8" not in v and "１２" not in v and "0x10" not in v, "a malformed number was accepted"


# ----------------------------------------------------------------------------- HDF5
@pytest.fixture(scope="module")
def base_h5(tmp_path_factory):
    d = tmp_path_factory.mktemp("h5base")
    cfg = d / "cfg.toml"
    cfg.write_text(tomli_w.dumps(BASE_TOML), encoding="utf-8")
    out = d / "net.h5"
    rc, _, err = run_cli(["generate", str(cfg), "-o", str(out), "--json"])
    assert rc == 0, err
    rc, res, err = run_cli(["shear", str(out), "--json"])
    assert rc == 0, err
    return str(out), json.loads(res.strip().splitlines()[-1])["G"]


H5_DATASETS = ["positions", "filament_ptr", "filament_nodes", "filament_arc", "filament_species",
               "filament_source", "xl_filaments", "xl_arc", "xl_shift", "xl_node", "xl_segments",
               "xl_frac", "xl_k", "xl_r0", "source/vertex_ptr", "source/vertices", "source/species"]
H5_OPS = ["permute", "noise", "randint", "huge", "dtype", "delete", "scalar", "negate"]
H5_ATTRS = ["box", "species", "meta", "report", "crosslink_mode", "format_version"]
# by name, so that a failing example's repr stays short
ATTR_VALUES = {"open brace": lambda: "{", "empty list": lambda: "[]", "empty object": lambda: "{}",
               "tiny box": lambda: '{"Lx": 1e-300, "Ly": 3}',
               "huge species": lambda: '[{"name": "a", "mu": 1e308, "l_b": 1e200}]',
               "tiny l_c": lambda: '{"l_c": 1e-300, "l_c_network": 1e-300}', "100 kB": lambda: "x" * 100_000,
               "deep JSON": lambda: "[" * 5000 + "]" * 5000, "spring": lambda: "spring", "pin": lambda: "pin"}


@SETTINGS
@given(ops=st.lists(st.tuples(st.sampled_from(H5_DATASETS), st.sampled_from(H5_OPS), st.integers(0, 2**31)),
                    min_size=0, max_size=2),
       attr=st.one_of(st.none(), st.tuples(st.sampled_from(H5_ATTRS), st.sampled_from(sorted(ATTR_VALUES)))))
def test_hdf5_networks(ops, attr, base_h5, tmp_path_factory):
    if not ops and attr is None:
        ops = [("positions", "permute", 0)]
    base, G0 = base_h5
    p = tmp_path_factory.mktemp("h5") / "net.h5"
    p.write_bytes(Path(base).read_bytes())
    with h5py.File(p, "r+") as f:
        for name, op, seed in ops:
            rng = np.random.default_rng(seed)
            if name not in f or f[name].size > 10**7:  # absent, or made huge by an earlier op
                continue
            a = f[name][()]
            del f[name]
            if op == "permute" and a.ndim and a.shape[0] > 1:
                a = a[rng.permutation(a.shape[0])]
            elif op == "noise" and a.dtype.kind == "f":
                a = a + rng.normal(0, 1e-3, a.shape)
            elif op == "randint" and a.dtype.kind in "iu" and a.size:
                a = rng.integers(-1, max(2, int(a.max()) + 1), a.shape)
            elif op == "negate":
                a = -a
            elif op == "dtype":
                a = a.astype("S8") if a.dtype.kind != "S" else a
            elif op == "scalar":
                a = np.float64(1.0)
            if op == "huge":  # declared, never written: a small file that claims 1e10 elements
                f.create_dataset(name, shape=(10**10,) + a.shape[1:], dtype=a.dtype, chunks=True)
            elif op != "delete":
                f.create_dataset(name, data=a)
        if attr is not None:
            f.attrs[attr[0]] = ATTR_VALUES[attr[1]]()
    rc, out, err = run_cli(["shear", str(p), "--json"])
    check_outcome(rc, err, str(p))
    if rc == 0:  # accepted: then the change must not have changed the physics
        G = json.loads(out.strip().splitlines()[-1])["G"]
        assert G == pytest.approx(G0, rel=1e-9), f"a changed file gave G = {G} instead of {G0} with exit 0"
