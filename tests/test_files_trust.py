"""Files and processes semiflex must not trust (issue #15): a full disk ends in one clean
error line with the previous file intact, creep --resume refuses a changed configuration,
HDF5 inputs may not reach outside themselves (external links, external raw storage,
virtual datasets, FIFOs/devices), preset names cannot escape --results, pool workers die
with their parent, and [shear] is checked in one place."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import pytest

from semiflex import atomic, store
from semiflex.generate import build_network
from semiflex.catalogue import Catalogue
from semiflex.cli import main
from semiflex.config import spec_from_dict
from semiflex.errors import ConfigError, InputError, OutputError

ROOT = Path(__file__).resolve().parent.parent

NET_TOML = """
seed = 2
[box]
W = {W}
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = {{ kind = "mono", L = 2.0 }}
density = {{ L_over_lambda = 8.0 }}
"""

CREEP_TOML = """
seed = 2
[box]
W = 6.0
[[species]]
name = "mt"
mu = 13120.0
Lp = 2000.0
lengths = { kind = "mono", L = 3.0 }
density = { count = 96 }
[crosslinks]
mode = "spring"
k = 1.0e5
[discretization]
max_segment = 0.3
[creep]
force = 0.5
t_end = 50.0
[creep.kinetics]
scheme = "gillespie"
p_off = 0.2
p_on = 0.8
delta = 0.05
"""

STUDY_TOML = """
name = "{name}"
task = "{task}"
{options}
[base]
seed = 1
[base.box]
W = {W}
[[base.species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = {{ kind = "mono", L = 2.0 }}
density = {{ L_over_lambda = 8.0 }}
[grid]
seed = {seeds}
[plot]
x = "L_over_lambda"
y = "G_over_G_affine"
"""


def _study(tmp_path, name="tiny", task="linear", W=4.0, seeds="[1]", options=""):
    p = tmp_path / f"{name}.toml"
    p.write_text(STUDY_TOML.format(name=name, task=task, W=W, seeds=seeds, options=options))
    return p


def _cli(*args, cwd=None, timeout=600):
    """Run the CLI in a subprocess (a segfault shows as a negative return code)."""
    return subprocess.run([sys.executable, "-m", "semiflex.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})


def _one_error_line(proc) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("semiflex: error: "), proc.stderr[-2000:]
    return lines[0]


def _temp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if ".tmp-" in p.name)


@pytest.fixture
def small_fs(tmp_path):
    """A 2 MiB tmpfs (skipped where mounting is not allowed); unmounted afterwards."""
    if not sys.platform.startswith("linux") or shutil.which("mount") is None:
        pytest.skip("needs Linux mount")
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True,
                       text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        if subprocess.run(["umount", str(mnt)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(mnt: Path, leave: int = 0) -> None:
    """Fill the file system of ``mnt`` (unbuffered writes until ENOSPC), then free ``leave`` bytes."""
    filler = mnt / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    block = b"\0" * 65536
    try:
        while True:
            try:
                os.write(fd, block)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
                if len(block) == 1:
                    break
                block = block[: len(block) // 2]
    finally:
        os.close(fd)
    if leave:
        os.truncate(filler, max(0, filler.stat().st_size - leave))
    st = os.statvfs(mnt)
    assert st.f_bavail * st.f_frsize <= leave + st.f_frsize


# ============================================================================ full disk
def test_generate_on_full_disk_one_line_previous_kept(small_fs, tmp_path):
    small, big = tmp_path / "small.toml", tmp_path / "big.toml"
    small.write_text(NET_TOML.format(W=4.0))
    big.write_text(NET_TOML.format(W=9.0))
    out = small_fs / "net.h5"
    assert _cli("generate", small, "-o", out, "--json").returncode == 0
    before = out.read_bytes()
    _fill(small_fs)
    proc = _cli("generate", big, "-o", out, "--json")  # segfaulted (rc -11) in h5py before
    line = _one_error_line(proc)
    assert str(out) in line and "No space left" in line
    assert out.read_bytes() == before and _temp_files(small_fs) == []
    net = store.load_network(out)  # still the complete small network
    assert net.n_filaments == build_network(spec_from_dict(tomllib.loads(small.read_text())))[0].n_filaments


def test_library_writers_on_full_disk(small_fs, good_files):
    """save_network, kinetic results, checkpoints' writer and atomic text writes: OutputError
    (an OSError too), no temporary file, the previous file unchanged."""
    from semiflex.kinetics.results import load_result, save_result

    net, rep = store.load_network(good_files / "net.h5"), store.load_report(good_files / "net.h5")
    record = load_result(good_files / "res.h5")
    txt = small_fs / "a.txt"
    atomic.atomic_write_text(txt, "old\n")
    _fill(small_fs)
    with pytest.raises(OutputError, match="disk is full"):
        store.save_network(small_fs / "n.h5", net, rep)
    with pytest.raises(OutputError, match="disk is full"):
        save_result(small_fs / "r.h5", record)
    with pytest.raises(OSError):  # OutputError is an OSError: old handlers still apply
        atomic.atomic_write_text(txt, "x" * 1_000_000)
    assert txt.read_text() == "old\n"
    assert sorted(os.listdir(small_fs)) == ["a.txt", "filler"]


@pytest.mark.slow
def test_creep_checkpoint_on_full_disk(small_fs, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CREEP_TOML)
    ck = small_fs / "ck.h5"
    assert _cli("creep", cfg, "--checkpoint", ck, "--max-steps", "4", "--json", cwd=tmp_path).returncode == 0
    before = ck.read_bytes()
    _fill(small_fs)
    proc = _cli("creep", cfg, "--checkpoint", ck, "--max-steps", "4", "--resume", "--json", cwd=tmp_path)
    line = _one_error_line(proc)
    assert str(ck) in line and "No space left" in line
    assert ck.read_bytes() == before and _temp_files(small_fs) == []
    from semiflex.kinetics.engine import load_checkpoint

    assert load_checkpoint(ck).step == 4


def test_study_run_on_full_disk(small_fs, tmp_path):
    """The run's file does not fit: one error line, no temporary file, and no catalogue row
    (a 'failed' row would make the next `study run` skip the run forever)."""
    p = _study(tmp_path, W=8.0)
    res = small_fs / "res"
    Catalogue(res / "tiny" / "catalogue.sqlite").close()
    (res / "tiny" / "runs").mkdir(parents=True)
    _fill(small_fs, leave=128 * 1024)  # room for the catalogue's WAL/shm, not for the ≈ 0.4 MB run file
    proc = _cli("study", "run", p, "--results", res, "--workers", "1", "--json")
    line = _one_error_line(proc)
    assert "runs/" in line and "No space left" in line
    assert _temp_files(res) == []
    with Catalogue(res / "tiny" / "catalogue.sqlite") as cat:
        assert cat.rows() == []


def test_catalogue_full_disk_is_output_error(small_fs):
    path = small_fs / "cat.sqlite"
    cat = Catalogue(path)
    cat.record("a", "s", {"x": 1}, {}, "done", metrics={"G": 1.0})
    _fill(small_fs)
    with pytest.raises(OutputError, match="disk is full"):
        cat.record("b", "s", {"x": 2}, {}, "done", metrics={"blob": "y" * 3_000_000})
    assert [r["id"] for r in cat.rows()] == ["a"]
    cat.close()


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_figure_on_full_disk(small_fs, tmp_path):
    cfg = tmp_path / "n.toml"
    cfg.write_text(NET_TOML.format(W=4.0))
    png = small_fs / "net.png"
    assert _cli("show", cfg, "-o", png).returncode == 0
    before = png.read_bytes()
    _fill(small_fs)
    line = _one_error_line(_cli("show", cfg, "-o", png))
    assert str(png) in line
    assert png.read_bytes() == before and _temp_files(small_fs) == []


# ============================================================================ catalogue errors
def test_catalogue_locked_and_corrupt(tmp_path):
    import sqlite3

    path = tmp_path / "cat.sqlite"
    cat = Catalogue(path, timeout=0.05)
    other = sqlite3.connect(str(path), timeout=0)
    other.execute("BEGIN EXCLUSIVE")  # another process writing
    try:
        with pytest.raises(InputError, match="locked by another process"):
            cat.record("a", "s", {}, {}, "done")
    finally:
        other.rollback()
        other.close()
    cat.record("a", "s", {}, {}, "done")  # once the lock is gone
    assert [r["id"] for r in cat.rows()] == ["a"]
    cat.close()
    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(InputError, match="not a usable semiflex results catalogue"):
        Catalogue(bad)


# ============================================================================ creep resume
def _creep_files(tmp_path, force=0.5):
    cfg = tmp_path / "creep.toml"
    cfg.write_text(CREEP_TOML.replace("force = 0.5", f"force = {force}"))
    return cfg


def test_creep_resume_refuses_changed_config(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = _creep_files(tmp_path)
    ck = tmp_path / "ck.h5"
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--json"]) == 0
    capsys.readouterr()
    cfg.write_text(CREEP_TOML.replace("force = 0.5", "force = 2.0"))  # the config changed
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--json"]) == 2
    err = capsys.readouterr().err
    assert "different configuration" in err and "--restart" in err
    # so does an override on the command line of the unchanged config …
    cfg.write_text(CREEP_TOML)
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--force", "3",
                 "--json"]) == 2
    assert "different configuration" in capsys.readouterr().err
    # … while the same config and options resume (4 + 4 steps, the stored force)
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["resumed"] and d["steps"] == 8 and d["force"] == 0.5
    # --restart starts over from the (new) config
    cfg.write_text(CREEP_TOML.replace("force = 0.5", "force = 2.0"))
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--restart", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert not d["resumed"] and d["steps"] == 4 and d["force"] == 2.0
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["resumed"] and d["steps"] == 8 and d["force"] == 2.0


def test_creep_resume_refuses_checkpoint_without_hash(tmp_path, capsys):
    from semiflex.protocols.creep import load_creep_config, run_creep

    cfg = _creep_files(tmp_path)
    spec, cc, _ = load_creep_config(cfg)
    ck = tmp_path / "ck.h5"
    run_creep(build_network(spec)[0], cc, checkpoint=ck, max_steps=4)  # library run: no hash stored
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--json"]) == 2
    assert "records no configuration hash" in capsys.readouterr().err


def test_creep_config_hash_is_canonical(tmp_path):
    import dataclasses

    from semiflex.protocols.creep import creep_config_from_dict, creep_config_hash

    doc = tomllib.loads(CREEP_TOML)
    cfg = creep_config_from_dict(doc["creep"], default_seed=2)
    h = creep_config_hash(doc, cfg)
    doc2 = tomllib.loads(CREEP_TOML.replace("W = 6.0", "W = 6").replace("force = 0.5", "force = 0.50"))
    assert creep_config_hash(doc2, creep_config_from_dict(doc2["creep"], default_seed=2)) == h
    # analysis-only fields do not change the run …
    assert creep_config_hash(doc, dataclasses.replace(cfg, fit_from=0.25, tail=0.3)) == h
    # … everything that changes the trajectory does
    for change in ({"force": 0.6}, {"t_end": 40.0}, {"bonded_fraction": 0.7}, {"seed": 3},
                   {"kinetics": dataclasses.replace(cfg.kinetics, p_off=0.3)},
                   {"options": dataclasses.replace(cfg.options, tol=1e-9)}):
        assert creep_config_hash(doc, dataclasses.replace(cfg, **change)) != h, change
    doc3 = tomllib.loads(CREEP_TOML.replace("count = 96", "count = 97"))
    assert creep_config_hash(doc3, cfg) != h
    assert creep_config_hash(doc, cfg, force=3.0) != h


def test_creep_default_checkpoint_under_cwd(tmp_path, monkeypatch, capsys):
    conf_dir = tmp_path / "configs"
    conf_dir.mkdir()
    cfg = _creep_files(conf_dir)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["creep", str(cfg), "--max-steps", "2", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    want = work / "semiflex-results" / "creep" / "creep.checkpoint.h5"
    assert Path(d["checkpoint"]).resolve() == want and want.is_file()
    assert sorted(os.listdir(conf_dir)) == ["creep.toml"]  # nothing written next to the config
    assert main(["creep", str(cfg), "--max-steps", "2"]) == 0  # the human output says where
    assert "checkpoint: semiflex-results/creep/creep.checkpoint.h5" in capsys.readouterr().out


# ============================================================================ HDF5 escapes
@pytest.fixture(scope="module")
def good_files(tmp_path_factory):
    """One good file of each kind semiflex reads: network, checkpoint, kinetic result."""
    from semiflex.kinetics.results import save_result
    from semiflex.protocols.creep import load_creep_config, run_creep

    d = tmp_path_factory.mktemp("good")
    cfg = d / "c.toml"
    cfg.write_text(CREEP_TOML)
    spec, cc, _ = load_creep_config(cfg)
    net, rep = build_network(spec)
    store.save_network(d / "net.h5", net, rep.to_dict())
    res = run_creep(net, cc, checkpoint=d / "ck.h5", max_steps=6)
    save_result(d / "res.h5", res.record)
    return d


def _loaders():
    from semiflex.kinetics.engine import load_checkpoint
    from semiflex.kinetics.results import load_result

    # (file, loader, a dataset whose numbers the loader reads)
    return {"net.h5": (store.load_network, "positions"), "ck.h5": (load_checkpoint, "x"),
            "res.h5": (load_result, "observables/gamma/value")}


def _tampered(good: Path, tmp: Path, kind: str, other: Path) -> Path:
    name = good.name
    bad = tmp / f"{kind}-{name}"
    shutil.copy(good, bad)
    target = _loaders()[name][1]
    with h5py.File(bad, "r+") as f:
        data = f[target][()]
        if kind == "external_link":
            # the checkpoint's network group, or the data the loader reads, replaced by a link out
            key = "network" if name == "ck.h5" else target
            del f[key]
            f[key] = h5py.ExternalLink(str(other), "/network" if name == "ck.h5" else f"/{target}")
        elif kind == "soft_link":
            del f[target]
            f.create_dataset(target + "_real", data=data)
            f[target] = h5py.SoftLink("/" + target + "_real")
        elif kind in ("external_zero", "external_fifo"):
            del f[target]
            src = "/dev/zero" if kind == "external_zero" else str(other)
            f.create_dataset(target, shape=data.shape, dtype=data.dtype,
                             external=[(src, 0, h5py.h5f.UNLIMITED)])
        elif kind == "virtual":
            del f[target]
            layout = h5py.VirtualLayout(shape=data.shape, dtype=data.dtype)
            layout[...] = h5py.VirtualSource(str(other), target, shape=data.shape)
            f.create_virtual_dataset(target, layout)
    return bad


@pytest.mark.parametrize("name", ["net.h5", "ck.h5", "res.h5"])
@pytest.mark.parametrize("kind,match", [("external_link", "external link"), ("soft_link", "soft link"),
                                        ("external_zero", "external file"), ("virtual", "virtual dataset")])
def test_loaders_refuse_files_reaching_outside(good_files, tmp_path, name, kind, match):
    good = good_files / name
    other = tmp_path / f"other-{name}"
    shutil.copy(good, other)  # a perfectly good file for the link / virtual source to point at
    bad = _tampered(good, tmp_path, kind, other)
    loader = _loaders()[name][0]
    loader(good)  # the untampered file loads
    with pytest.raises(InputError, match=match) as ei:
        loader(bad)
    assert str(bad) in str(ei.value) and "self-contained" in str(ei.value)


_FIFO_CHILD = r"""
import sys
from semiflex.errors import InputError
from semiflex import store
from semiflex.kinetics.engine import load_checkpoint
from semiflex.kinetics.results import load_result
loader = {"net": store.load_network, "ck": load_checkpoint, "res": load_result}[sys.argv[1]]
try:
    loader(sys.argv[2])
except InputError as exc:
    print("REFUSED", exc)
else:
    print("LOADED")
"""


def _load_in_child(kind: str, path: Path) -> str:
    """Load in a subprocess with a timeout: reading a FIFO would hang this test forever."""
    try:
        r = subprocess.run([sys.executable, "-c", _FIFO_CHILD, kind, str(path)], capture_output=True,
                           text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "HUNG"
    return r.stdout.strip() or r.stderr[-500:]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.slow
def test_fifo_and_device_paths_and_fifo_storage_are_refused(good_files, tmp_path):
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    for kind in ("net", "ck", "res"):
        out = _load_in_child(kind, fifo)
        assert out.startswith("REFUSED") and "FIFO" in out, out
        out = _load_in_child(kind, Path("/dev/zero"))
        assert out.startswith("REFUSED") and "device" in out, out
    # a dataset whose raw data live in a FIFO: HDF5 would block reading it
    for name, kind in (("net.h5", "net"), ("ck.h5", "ck"), ("res.h5", "res")):
        bad = _tampered(good_files / name, tmp_path, "external_fifo", fifo)
        out = _load_in_child(kind, bad)
        assert out.startswith("REFUSED") and "external file" in out, out


def test_one_rule_is_used_by_every_loader():
    """No module opens an HDF5 file for reading except through semiflex.h5safe."""
    import re

    offenders = []
    for p in (ROOT / "src" / "semiflex").rglob("*.py"):
        if p.name == "h5safe.py":
            continue
        for m in re.finditer(r"h5py\.File\(([^)]*)\)", p.read_text()):
            offenders.append(f"{p.relative_to(ROOT)}: h5py.File({m.group(1)})")
    assert offenders == []


# ============================================================================ preset escapes
def test_preset_names_are_plain(tmp_path):
    from semiflex.study import load_study

    p = _study(tmp_path)
    for bad in ("/../../../x", "../x", "a/b", "..", ""):
        with pytest.raises(ConfigError, match="preset names must be plain"):
            load_study(p, bad)
    q = tmp_path / "q.toml"
    q.write_text(p.read_text() + '\n[presets."../../evil"]\nset = { }\n')
    with pytest.raises(ConfigError, match="preset names must be plain"):
        load_study(q, "quick")


def test_study_plot_stays_inside_results(tmp_path):
    p = _study(tmp_path, name="a.b")
    res = tmp_path / "results"
    assert main(["study", "run", str(p), "--results", str(res), "--workers", "1", "--json"]) == 0
    before = set(tmp_path.rglob("*"))
    assert main(["study", "plot", str(p), "--results", str(res), "--preset", "/../../../x", "--json"]) == 2
    assert set(tmp_path.rglob("*")) == before
    assert main(["study", "plot", str(p), "--results", str(res), "--json"]) == 0
    names = sorted(x.name for x in (res / "a.b").iterdir() if x.is_file())
    # '.' in the study name: a.b_quick.png, not a.png (Path.with_suffix would cut the name)
    assert names == ["a.b_quick.md", "a.b_quick.png", "a.b_quick.svg", "catalogue.sqlite"]

    from types import SimpleNamespace

    from semiflex.viz.study import output_paths

    for name, preset in (("../up", "quick"), ("ok", "../../x"), ("ok", "a/b")):
        with pytest.raises(InputError, match="outside"):
            output_paths(SimpleNamespace(name=name, preset=preset), res)


# ============================================================================ pool workers
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _cpu_s(pid: int) -> float:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.slow
def test_killed_study_leaves_no_workers(tmp_path):
    """SIGKILL the driver of a 2-worker study while both workers compute long runs: the
    workers and the resource tracker are gone within seconds (they used to finish their runs)."""
    gammas = "[0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2]"
    p = _study(tmp_path, name="slow", task="sweep", W=12.0, seeds="[1, 2, 3, 4]",
               options=f"task_options = {{ gammas = {gammas} }}")
    proc = subprocess.Popen([sys.executable, "-m", "semiflex.cli", "study", "run", str(p), "--results",
                             str(tmp_path / "res"), "--workers", "2", "--json"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: list[int] = []
    try:
        t0 = time.time()
        while time.time() - t0 < 180:  # both workers computing (≥ 3 s of CPU each: past the imports)
            kids = _children(proc.pid)
            busy = [k for k in kids if _cpu_s(k) >= 3.0]
            if len(busy) >= 2:
                break
            assert proc.poll() is None
            time.sleep(0.2)
        else:
            pytest.fail(f"the workers did not start computing: {kids}")
        assert len(kids) >= 3  # two workers and the resource tracker
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t0 = time.time()
        while time.time() - t0 < 8 and any(_alive(k) for k in kids):
            time.sleep(0.1)
        assert [k for k in kids if _alive(k)] == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for k in kids:  # only the processes this test started
            if _alive(k):
                os.kill(k, signal.SIGKILL)


# ============================================================================ [shear]
@pytest.mark.parametrize("table,msg", [('method = "bogus"', "[shear] method: input should be 'linear', 'newton' or"),
                                       ('strain = "a"', "[shear] strain: input should be a valid number"),
                                       ("strain = 0.0", "[shear] strain: must be a number in"),
                                       ("strain = 2.5", "[shear] strain: must be a number in"),
                                       ("steps = 3", "[shear]: unknown key(s) ['steps']")])
def test_shear_table_checked_by_generate_and_shear(tmp_path, capsys, table, msg):
    cfg = tmp_path / "n.toml"
    cfg.write_text(NET_TOML.format(W=4.0) + f"\n[shear]\n{table}\n")
    for cmd in ("generate", "shear"):
        assert main([cmd, str(cfg), "--json"]) == 2, cmd
        err = capsys.readouterr().err
        assert msg in err and str(cfg) in err, (cmd, err)
    good = tmp_path / "g.toml"
    good.write_text(NET_TOML.format(W=4.0) + '\n[shear]\nmethod = "newton"\nstrain = 2e-3\n')
    assert main(["generate", str(good), "--json"]) == 0


def test_creep_records_provenance_and_resume_refuses_other_code(tmp_path, capsys, monkeypatch):
    """Checkpoints and results record what computed them (code identity, linear solver,
    re-equilibration method); a resume under other code is refused instead of mixing two
    algorithms in one trajectory."""
    import semiflex.provenance as pv

    monkeypatch.chdir(tmp_path)
    cfg = _creep_files(tmp_path)
    ck = tmp_path / "ck.h5"
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    prov = d["provenance"]
    assert prov["code_sha256"] == pv.code_identity() and prov["equilibration"] in ("update", "lowrank", "pcg",
                                                                                   "refactor")
    assert prov["linear_solver"]["backend"] in ("cholmod", "pardiso", "cholespy", "superlu")
    # the same code resumes …
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--json"]) == 0
    capsys.readouterr()
    # … other code does not
    monkeypatch.setattr(pv, "code_identity", lambda: "f" * 64)
    assert main(["creep", str(cfg), "--checkpoint", str(ck), "--max-steps", "4", "--resume", "--json"]) == 2
    err = capsys.readouterr().err
    assert "computed with a different semiflex code" in err and "--restart" in err


@pytest.mark.parametrize("tamper, match", [
    ("unknown_meta_key", "attribute meta: keys"),
    ("meta_wrong_type", "meta.n_sites must be int"),
    ("missing_column", "group observables: columns"),
    ("shifted_steps", "step and time differ"),
    ("no_h5md", "no /h5md group"),
    ("ragged_column", "one length"),
    ("text_column", "must be numeric"),
    ("future_version", "format_version 99"),
    ("flipped_byte", "cannot read kinetic result"),
])
def test_kinetic_result_file_is_validated(good_files, tmp_path, tamper, match):
    """Kinetic result files are untrusted input like the others: a version, Fletcher-32
    checksums, exactly the expected attributes and columns. A crafted attribute was passed to
    the KineticResult constructor as a keyword (TypeError traceback), a missing column loaded
    and failed later, and a flipped data byte loaded silently."""
    import json

    import numpy as np

    from semiflex.kinetics.results import RESULT_VERSION, load_result

    good = good_files / "res.h5"
    with h5py.File(good, "r") as f:
        assert f.attrs["format_version"] == RESULT_VERSION and f["observables/gamma/value"].fletcher32
    bad = tmp_path / "bad.h5"
    shutil.copy(good, bad)
    if tamper == "flipped_byte":
        with h5py.File(bad, "r") as f:
            off = f["observables/gamma/value"].id.get_chunk_info(0).byte_offset
        with open(bad, "r+b") as fh:
            fh.seek(off + 3)
            b = fh.read(1)
            fh.seek(off + 3)
            fh.write(bytes([b[0] ^ 0xFF]))
    else:
        with h5py.File(bad, "r+") as f:
            meta = json.loads(f.attrs["meta"])
            if tamper == "unknown_meta_key":
                f.attrs["meta"] = json.dumps({**meta, "__class__": "x"})
            elif tamper == "meta_wrong_type":
                f.attrs["meta"] = json.dumps({**meta, "n_sites": "many"})
            elif tamper == "missing_column":
                del f["observables/gamma"]
            elif tamper == "ragged_column":
                g = f["observables/gamma/value"][()]
                del f["observables/gamma/value"]
                f["observables/gamma"].create_dataset("value", data=g[:-1], fletcher32=True)
            elif tamper == "text_column":
                n = f["observables/gamma/value"].shape[0]
                del f["observables/gamma/value"]
                f["observables/gamma"].create_dataset("value", data=np.array(["x"] * n, dtype="S1"), fletcher32=True)
            elif tamper == "shifted_steps":  # one observable on other steps than the rest
                st = f["observables/work/step"][()]
                del f["observables/work/step"]
                f["observables/work"].create_dataset("step", data=st + 1, fletcher32=True)
            elif tamper == "no_h5md":
                del f["h5md"]
            elif tamper == "future_version":
                f.attrs["format_version"] = 99
    load_result(good)
    with pytest.raises(InputError, match=match):
        load_result(bad)


def test_kinetic_result_series_are_h5md_observables_and_older_files_still_load(good_files, tmp_path):
    """Version 2 stores the time series with H5MD 1.1 conventions (/h5md with its version,
    /observables/<name>/{step,time,value}, one shared step and time, a unit per dataset), so
    that H5MD tools read them; a version-1 file (the series in /series) loads to the same record."""
    import numpy as np

    from semiflex.kinetics.results import EVENT_FIELDS, SERIES_FIELDS, SERIES_UNITS, load_result

    good = good_files / "res.h5"
    res = load_result(good)
    with h5py.File(good, "r") as f:
        assert tuple(f["h5md"].attrs["version"]) == (1, 1)
        assert f["h5md/author"].attrs["name"] and f["h5md/creator"].attrs["version"]
        obs = f["observables"]
        assert set(obs) == set(SERIES_FIELDS) - {"t", "step"}
        for k in obs:
            g = obs[k]
            assert g["value"].attrs["unit"] == SERIES_UNITS[k] and g["time"].attrs["unit"] == "1/p_off"
            assert g["step"].id == obs["gamma/step"].id  # hard links: one dataset
            np.testing.assert_array_equal(g["value"][()], res.series[k])
        np.testing.assert_array_equal(obs["gamma/time"][()], res.series["t"])
        assert all("unit" in f["events"][k].attrs for k in EVENT_FIELDS)
    old = tmp_path / "v1.h5"
    shutil.copy(good, old)
    with h5py.File(old, "r+") as f:  # the version-1 layout, written by hand
        s = f.create_group("series")
        for k in SERIES_FIELDS:
            s.create_dataset(k, data=res.series[k], fletcher32=True)
        del f["observables"], f["h5md"]
        f.attrs["format_version"] = 1
    back = load_result(old)
    for k in SERIES_FIELDS:
        np.testing.assert_array_equal(back.series[k], res.series[k])
    for k in EVENT_FIELDS:
        np.testing.assert_array_equal(back.events[k], res.events[k])
