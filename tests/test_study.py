"""Studies: validation before running, resume without duplicates, failures recorded,
kill -9 and resume, and the same catalogue through a real Dask cluster on loopback."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from semiflex.errors import ConfigError
from semiflex.study import load_study, run_study, study_table

STUDY = """
name = "tiny"
figure = "test"
title = "tiny study"
task = "linear"
[base]
seed = 1
[base.box]
W = {W}
[[base.species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = {{ kind = "mono", L = 2.0 }}
density = {{ L_over_lambda = 6.0 }}
[grid]
"species.0.density.L_over_lambda" = {targets}
seed = {seeds}
[plot]
x = "L_over_lambda"
y = "G_over_G_affine"
"""


def write_study(tmp_path, W=4.0, targets="[5.0, 8.0]", seeds="[1, 2]", name="tiny"):
    p = tmp_path / f"{name}.toml"
    p.write_text(STUDY.format(W=W, targets=targets, seeds=seeds).replace('name = "tiny"', f'name = "{name}"'))
    return p


def rows(results, name="tiny"):
    con = sqlite3.connect(str(Path(results) / name / "catalogue.sqlite"))
    out = con.execute("SELECT id, status, metrics FROM runs ORDER BY id").fetchall()
    con.close()
    return out


def test_bad_study_fails_before_running(tmp_path):
    p = write_study(tmp_path)
    text = p.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('"species.0.density.L_over_lambda"', '"species.0.densty.L_over_lambda"'))
    with pytest.raises(ConfigError, match="densty"):
        load_study(bad)
    bad.write_text(text + "\nbogus = 1\n")
    with pytest.raises(ConfigError, match="bogus"):
        load_study(bad)
    bad.write_text(text.replace('"species.0.density.L_over_lambda" = [5.0, 8.0]',
                                '"species.0.density.L_over_lambda" = [5.0, -8.0]'))
    with pytest.raises(ConfigError, match="L_over_lambda"):
        load_study(bad)
    assert not (tmp_path / "results").exists()


def test_run_resume_no_duplicates_and_failures(tmp_path):
    p = write_study(tmp_path, targets="[1.2, 6.0]", seeds="[1, 2]")  # L/λ = 1.2: below percolation
    st = load_study(p)
    res = tmp_path / "results"
    s1 = run_study(st, res, workers=1)
    assert s1.total == 4 and s1.done + s1.failed == 4 and s1.failed == 2
    assert all("not rigid" in reason for _, reason in s1.failures)
    s2 = run_study(st, res, workers=1)
    assert s2.skipped == 4 and s2.done == 0
    r = rows(res)
    assert len(r) == 4 and len({x[0] for x in r}) == 4
    df = study_table(st, res)
    assert set(df["status"]) <= {"done", "failed"}
    done = df[df["status"] == "done"]
    assert (done["G"] > 0).all() and (done["G_over_G_affine"] < 1).all()
    from semiflex.provenance import study_code_identity

    assert set(df["code"]) == {study_code_identity()}  # failed runs name their code too
    # a deleted result file means the run is not done any more
    files = sorted((res / "tiny" / "runs").glob("*.h5"))
    files[0].unlink()
    s3 = run_study(st, res, workers=1)
    assert s3.done == 1 and len(rows(res)) == 4


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_process_pool_matches_serial(tmp_path):
    """Two runs on two worker processes give the moduli of the same runs in this process."""
    p = write_study(tmp_path, seeds="[1]")
    st = load_study(p)
    run_study(st, tmp_path / "a", workers=1)
    run_study(st, tmp_path / "b", workers=2)
    ra = {i: json.loads(m)["G"] for i, s, m in rows(tmp_path / "a")}
    rb = {i: json.loads(m)["G"] for i, s, m in rows(tmp_path / "b")}
    assert len(ra) == 2 and ra == rb


def _cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "semiflex.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, **kw)


@pytest.mark.slow
def test_kill9_and_resume(tmp_path):
    p = write_study(tmp_path, W=6.0, targets="[6.0, 8.0, 10.0]", seeds="[1, 2]")
    res = tmp_path / "results"
    proc = _cli("study", "run", str(p), "--results", str(res), "--workers", "1", "--json")
    cat = res / "tiny" / "catalogue.sqlite"
    t0 = time.time()
    while time.time() - t0 < 120:
        if cat.exists():
            try:
                if len(rows(res)) >= 2:
                    break
            except sqlite3.OperationalError:
                pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_before = len(rows(res))
    assert 1 <= n_before < 6
    # Leftovers of the crash stay in place: temporary files of atomic writes, and (as a
    # non-atomic writer would leave) a truncated HDF5 file under the final name of a run
    # that is not in the catalogue. Neither may count as done or break the resume.
    runs_dir = res / "tiny" / "runs"
    done_before = {x[0] for x in rows(res)}
    todo = [r.id for r in load_study(p).runs if r.id not in done_before]
    (runs_dir / f".{todo[0]}.h5.tmp-crash.h5").write_bytes(b"\x89HDF\r\n\x1a\n")
    (runs_dir / f"{todo[0]}.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(64))
    out = subprocess.run([sys.executable, "-m", "semiflex.cli", "study", "run", str(p), "--results", str(res),
                          "--workers", "1", "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout.strip().splitlines()[-1])
    assert d["skipped"] == n_before and d["done"] + d["failed"] == 6 - n_before
    r = rows(res)
    assert len(r) == 6 and len({x[0] for x in r}) == 6
    import h5py

    for rid in {x[0] for x in r}:  # every result file is whole, the planted one rewritten
        with h5py.File(runs_dir / f"{rid}.h5", "r") as f:
            assert f.attrs["complete"]


@pytest.fixture
def dask_cluster(tmp_path):
    pytest.importorskip("distributed")
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    procs = [sched]
    t0 = time.time()
    while not sched_file.exists() and time.time() - t0 < 60:
        time.sleep(0.1)
    addr = json.loads(sched_file.read_text())["address"]
    assert addr.startswith("tcp://127.0.0.1:")
    workers = []
    for _ in range(2):
        w = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
                              "--nworkers", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        workers.append(w)
        procs.append(w)
    from distributed import Client

    with Client(addr, timeout="60s") as c:
        c.wait_for_workers(2, timeout=60)
    yield addr, workers
    for pr in procs:
        if pr.poll() is None:
            pr.kill()
        pr.wait()


@pytest.mark.slow
def test_dask_same_catalogue_and_worker_kill(tmp_path, dask_cluster):
    addr, workers = dask_cluster
    p = write_study(tmp_path, W=5.0, targets="[5.0, 7.0, 9.0]", seeds="[1, 2]")
    st = load_study(p)
    run_study(st, tmp_path / "local", workers=1)
    seen = []

    def progress(p):
        seen.append(p.info["id"])
        if len(seen) == 1:  # kill one worker while the others are still running
            workers[0].send_signal(signal.SIGKILL)

    s = run_study(st, tmp_path / "dask", scheduler=addr, progress=progress)
    assert s.done + s.failed == 6
    assert sorted(seen) == sorted({r.id for r in st.runs})  # every run ended exactly once
    loc = {i: (stt, json.loads(m).get("G")) for i, stt, m in rows(tmp_path / "local")}
    das = {i: (stt, json.loads(m).get("G")) for i, stt, m in rows(tmp_path / "dask")}
    assert loc == das


@pytest.mark.parametrize("patch, match", [
    ('name = "../../escaped"', "plain folder name"),
    ('name = "/tmp/abs"', "plain folder name"),
    ('name = 5', "plain folder name"),
    ('task_options = { strain = "x" }', "strain: input should be a valid number"),
    ('task_options = { strain = 2.0 }', "strain: input should be less than or equal to 1"),
    ('task_options = { phi = 100.0 }', "phi: input should be less than or equal to 6.28"),
    ('task_options = { method = "fast" }', "method: input should be 'linear', 'newton' or 'lbfgsb'"),
    ('task_options = { seed = -1 }', r"task 'linear': \[task_options\]: unknown key\(s\) \['seed'\]"),
    ('task_options = [1]', "task_options: input should be a table"),
    ('typo = 1', r"\[study\]: unknown key\(s\) \['typo'\]"),
    ('title = 5', r"\[study\] title: input should be a valid string"),
    ('claims = "x"', "claims"),
])
def test_study_structure_is_validated(tmp_path, patch, match):
    """Untrusted study files: the name cannot leave the results folder, tables must be
    tables, task options are typed and bounded — all before anything runs."""
    p = write_study(tmp_path)
    lines = p.read_text().splitlines()
    key = patch.split(" =")[0]
    lines = [ln for ln in lines if not ln.startswith(key + " =")]
    top = next(i for i, ln in enumerate(lines) if ln.startswith("["))  # before the first table
    lines.insert(top, patch)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match=match):
        load_study(p)


def test_study_grid_size_is_capped(tmp_path):
    p = write_study(tmp_path, targets="[" + ", ".join(str(5.0 + i) for i in range(400)) + "]",
                    seeds="[" + ", ".join(str(i) for i in range(400)) + "]")
    with pytest.raises(ConfigError, match="at most 100000"):
        load_study(p)


def test_cli_run_status_plot_report(tmp_path, capsys):
    """study run → status → plot through the CLI: figure files, a CSV of the runs, and a
    report whose table and claim lines hold the seed means of that CSV."""
    import csv

    from semiflex.cli import main

    p = write_study(tmp_path)
    p.write_text(p.read_text() + '\n[[claims]]\nid = "t1"\ntext = "stiff at L/λ = 8"\ntest = "greater"\n'
                 'metric = "G_over_G_affine"\nseries = ["tiny"]\nx = 8.0\nexpect = { value = 0.0 }\n')
    res = tmp_path / "results"
    assert main(["study", "run", str(p), "--results", str(res), "--workers", "1", "--json"]) == 0
    capsys.readouterr()
    assert main(["study", "status", str(p), "--results", str(res), "--json"]) == 0
    st = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (st["total"], st["done"], st["failed"], st["pending"]) == (4, 4, 0, 0)
    out_csv = tmp_path / "runs.csv"
    assert main(["study", "plot", str(p), "--results", str(res), "--csv", str(out_csv), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {Path(f).suffix for f in d["figures"]} == {".png", ".svg"} and all(Path(f).stat().st_size for f in d["figures"])
    with open(out_csv) as fh:
        rows = list(csv.DictReader(fh))
    by_target = {}
    for r in rows:
        by_target.setdefault(float(r["point.species.0.density.L_over_lambda"]), []).append(float(r["G_over_G_affine"]))
    report = Path(d["report"]).read_text()
    assert "4 runs, 4 done, 0 failed" in report
    for target, ys in by_target.items():
        assert len(ys) == 2
        assert f"| {np.mean(ys):.3g} ± " in report
    m8 = np.mean(by_target[8.0])
    row = next(line for line in report.splitlines() if line.startswith("| t1 |"))
    # two seeds: the claim's numbers are shown, but the rule gives no verdict below 5 seeds
    assert f"tiny: {m8:.3g} ± " in row and "**insufficient data**" in row and "seeds 1,2" in row


def test_identical_runs_of_another_study_are_adopted_not_recomputed(tmp_path):
    """Figs. 3.5/3.6 and 4.2/4.3 share their networks: the second study reuses the first's runs."""
    a = load_study(write_study(tmp_path, name="first", seeds="[1]"))
    b_path = write_study(tmp_path, name="second", seeds="[1, 2]")
    b = load_study(b_path)
    res = tmp_path / "results"
    sa = run_study(a, res, workers=1)
    assert sa.done == 2
    shared = {r.id for r in a.runs} & {r.id for r in b.runs}
    assert len(shared) == 2  # same config, task and options → same ids
    sb = run_study(b, res, workers=1)
    assert (sb.skipped, sb.done) == (2, 2)
    tb = study_table(b, res)
    ta = study_table(a, res)
    assert len(tb) == 4
    for rid in shared:
        ra = ta[ta["id"] == rid].iloc[0]
        rb = tb[tb["id"] == rid].iloc[0]
        assert ra["G"] == rb["G"]


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_every_registered_task_runs_and_unread_options_are_refused(tmp_path):
    """The task registry (semiflex.study_tasks.TASKS) is the only dispatch: every task in it
    runs on a tiny network and returns its metrics; an option the task does not read (a
    misspelling such as 'gamma' for 'gammas') is a ConfigError before anything runs."""
    from semiflex.study_tasks import TASKS

    expect = {"linear": "G_over_G_affine", "sweep": "G_tangent", "delta_G": "delta_G_over_G_affine",
              "nonaffinity": "Gamma", "theory": "l_c_theory", "field": "nonaffine_ratio", "buckling": "B_total",
              "stiffen": "K_over_G0", "elastic": "C1212_over_affine"}
    assert set(TASKS) == set(expect)  # a new task needs a line here (and so a test)
    small = {"sweep": "gammas = [0.001, 0.002]", "delta_G": "gammas = [0.001, 0.002]",
             "buckling": "gammas = [0.002, 0.004]\ngrid = 4", "stiffen": "max_strain = 0.02\npoints = 2"}
    for name, key in expect.items():
        p = write_study(tmp_path, targets="[6.0]", seeds="[1]", name=f"t_{name}")
        text = p.read_text().replace('task = "linear"', f'task = "{name}"')
        if name in small:
            text = text.replace("[base]", "[task_options]\n" + small[name] + "\n[base]", 1)
        p.write_text(text)
        st = load_study(p)
        s = run_study(st, tmp_path / "res", workers=1)
        assert s.done == 1, (name, s.failures)
        df = study_table(st, tmp_path / "res")
        m = df.iloc[0]
        assert key in m.index or key in m["_arrays"], (name, list(m.index))
        # typed results: the run's stored metrics passed the task's result schema, which declares key
        assert key in TASKS[name].metrics and len(TASKS[name].metrics) >= 4
        bad = tmp_path / f"bad_{name}.toml"
        bad.write_text(p.read_text().replace("[base]", "[task_options]\ngamma = [0.001]\n[base]", 1)
                       if name not in small else p.read_text().replace("gammas =", "gamma =").replace("grid = 4", "gird = 4").replace("points =", "pionts ="))
        with pytest.raises(ConfigError, match=r"\[task_options\]: unknown key\(s\)"):
            load_study(bad)
    # the typed options: defaults filled in, values checked
    assert TASKS["sweep"].parse_options({}) == {"gammas": [1e-3, 2e-3, 5e-3, 1e-2], "phi": 0.0, "affine": "auto"}
    assert TASKS["nonaffinity"].parse_options({"seed": 3})["seed"] == 3
    assert TASKS["theory"].options == ()
    with pytest.raises(ConfigError, match="grid: input should be greater than or equal to 2"):
        TASKS["buckling"].parse_options({"grid": 1})


def test_task_results_are_typed_and_a_broken_contract_is_a_failed_run(tmp_path, monkeypatch):
    """Every task declares the metrics each run returns (TASKS[name].Result). A run whose task
    returns a declared metric missing or of another type (a str where a number is declared) is a
    failed run naming the metric, not a stored result; undeclared extra metrics are allowed."""
    import dataclasses

    from semiflex import study as study_mod
    from semiflex.errors import SemiflexError
    from semiflex.study_tasks import TASKS, Metrics

    assert all(t.Result is not Metrics for t in TASKS.values())  # every task is typed
    lin = TASKS["linear"]
    good = {k: 1.0 for k in lin.metrics} | {"n_dof": 10, "n_crosslinks": 3, "method": "linear",
                                             "backend": "cholmod", "converged": True, "partition": {},
                                             "stretch_fraction.a": 0.5}
    assert lin.check_result(good) is good
    with pytest.raises(SemiflexError, match="G_over_G_affine: field required"):
        lin.check_result({k: v for k, v in good.items() if k != "G_over_G_affine"})
    with pytest.raises(SemiflexError, match="G: input should be a valid number"):
        lin.check_result({**good, "G": "0.5"})
    # in a study: the broken task's run fails with the reason, nothing is stored as done
    broken = dataclasses.replace(lin, run=lambda net, rep, spec, opts: {k: v for k, v in
                                                                        lin.run(net, rep, spec, opts).items()
                                                                        if k != "G"})
    monkeypatch.setitem(TASKS, "linear", broken)
    p = write_study(tmp_path, targets="[6.0]", seeds="[1]", name="t_broken")
    s = run_study(load_study(p), tmp_path / "res", workers=1)
    assert s.done == 0 and s.failed == 1
    assert "G: field required" in json.dumps(s.failures)
    assert study_mod.TASKS["linear"] is broken


def test_run_files_of_both_kinds_are_checked_files(tmp_path):
    """A study run file is a network file with the run in its ``extra`` attribute, or, for a
    task that builds no network (``theory``), a ``semiflex-study-run`` file with format,
    version and the complete flag (it was a bare file of attributes). read_run_file gives
    the metrics the catalogue holds and refuses an incomplete or foreign file."""
    import h5py

    from semiflex.errors import InputError
    from semiflex.study import RUN_FORMAT, read_run_file

    for name in ("theory", "linear"):
        p = write_study(tmp_path, targets="[6.0]", seeds="[1]", name=f"rf_{name}")
        p.write_text(p.read_text().replace('task = "linear"', f'task = "{name}"'))
        st = load_study(p)
        assert run_study(st, tmp_path / "res", workers=1).done == 1
        df = study_table(st, tmp_path / "res")
        files = sorted((tmp_path / "res").rglob(f"{df.iloc[0]['id']}.h5"))
        assert len(files) == 1
        rf = read_run_file(files[0])
        assert rf["run"]["id"] == df.iloc[0]["id"] and rf["run"]["task"] == name
        key = "l_c_theory" if name == "theory" else "G"
        assert rf["metrics"][key] == df.iloc[0][key]
        with h5py.File(files[0], "r") as f:
            assert (f.attrs["format"] == RUN_FORMAT) == (name == "theory")
            if name == "theory":
                assert f.attrs["format_version"] == 1 and f.attrs["complete"]
        if name == "theory":
            with h5py.File(files[0], "r+") as f:
                f.attrs["complete"] = False
            with pytest.raises(InputError, match="incomplete study run file"):
                read_run_file(files[0])
    bare = tmp_path / "bare.h5"
    with h5py.File(bare, "w") as f:
        f.attrs["metrics"] = "{}"
    with pytest.raises(InputError):
        read_run_file(bare)


def test_lattice_and_3d_studies_run_on_the_study_system(tmp_path):
    """A study's base may be a [lattice] or a 3D rod configuration (issue 18): the runs build it,
    the `linear` task measures it (G_affine = the Born modulus of a lattice; (3D.3) for rods) and
    the grid walks lattice.p; an undiluted FCC lattice gives C44 = k/a exactly."""
    import math

    text = '''name = "t_fcc"
title = "fcc"
task = "linear"
[base]
seed = 1
[base.lattice]
kind = "fcc"
n = 3
a = 1.0
p = 1.0
[[base.species]]
name = "fibre"
mu = 1.0
l_b = 0.01
[[series]]
label = "fcc"
[grid]
"lattice.p" = [0.8, 1.0]
seed = [1]
[plot]
x = "p"
y = "G"
'''
    p = tmp_path / "fcc.toml"
    p.write_text(text, encoding="utf-8")
    st = load_study(p)
    s = run_study(st, tmp_path / "res", workers=1)
    assert s.done == 2, s.failures
    df = study_table(st, tmp_path / "res").sort_values("p")
    assert list(df["p"]) == [0.8, 1.0] and set(df["dim"]) == {3}
    assert df.iloc[1]["G"] == pytest.approx(math.sqrt(2.0), rel=1e-10)
    assert 0 < df.iloc[0]["G"] < df.iloc[1]["G"]
    assert "Born" in df.iloc[0]["G_affine_formula"]
    rods = text.replace('name = "t_fcc"', 'name = "t_rods"').split("[base]")[0] + '''[base]
seed = 2
dim = 3
[base.box]
W = 2.0
[base.rods]
capture = 0.06
[[base.species]]
name = "rod"
mu = 1.0
l_b = 0.05
lengths = { kind = "mono", L = 1.0 }
density = { L_over_lc = 9.0 }
[[series]]
label = "rods"
[grid]
"species.0.density.L_over_lc" = [9.0]
seed = [2]
[plot]
x = "L_over_lc"
y = "G_over_G_affine"
'''
    p2 = tmp_path / "rods.toml"
    p2.write_text(rods, encoding="utf-8")
    st2 = load_study(p2)
    assert run_study(st2, tmp_path / "res", workers=1).done == 1
    row = study_table(st2, tmp_path / "res").iloc[0]
    assert row["dim"] == 3 and row["kind"] == "rods3d" and "(3D.3)" in row["G_affine_formula"]
    assert 0 < row["G_over_G_affine"] < 1
