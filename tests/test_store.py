"""Tests of semiflex.store: exact HDF5 round trips, validation of untrusted files, atomic writes."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
from scipy import stats

from semiflex import Box, InputError, Monodisperse, Species, TruncatedExponential, UserLengths
from semiflex import atomic, store
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network
from semiflex.network import Network

ARRAYS = ("positions", "filament_ptr", "filament_nodes", "filament_arc", "filament_species",
          "filament_source", "xl_filaments", "xl_arc", "xl_shift", "xl_node", "xl_segments",
          "xl_frac", "xl_k", "xl_r0")

ACTIN = Species.from_bending_length("actin", 1.0, 0.012, TruncatedExponential(2.0, 0.5))
MT = Species.from_bending_length("mt", 5.0, 0.05, Monodisperse(3.0))


# the exponential length tail of ACTIN passes the box side (a 9.5 μm filament in the pin
# network): the ModelWarning it raises is tested in tests/test_build.py
pytestmark = pytest.mark.filterwarnings("ignore::semiflex.errors.ModelWarning")


def _build(mode: str):
    if mode == "pin":
        spec = NetworkSpec(Box(8.0, 7.0), (ACTIN, MT), (Density(count=110), Density(count=40)),
                           crosslinks=CrosslinkSpec(min_spacing=0.02), seed=0)
    elif mode == "spring":
        spec = NetworkSpec(Box.square(8.0), (ACTIN, MT), (Density(count=120), Density(count=40)),
                           crosslinks=CrosslinkSpec(mode="spring", k=100.0, forbidden=(("mt", "mt"),)),
                           max_segment=0.1, seed=3)
    else:  # one species, pins, finer discretisation
        sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
        spec = NetworkSpec(Box.square(8.0), (sp,), (Density(count=250),), max_segment=0.2, seed=1)
    return build_network(spec)


@pytest.fixture(scope="module", params=["pin", "spring", "single"])
def built(request):
    return _build(request.param)


@pytest.fixture(scope="module")
def pin_net():
    return _build("pin")


def assert_same_network(a: Network, b: Network) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y), name
    assert a.box == b.box
    assert a.species == b.species
    assert a.crosslink_mode == b.crosslink_mode
    assert a.source.box == b.source.box
    for name in ("vertex_ptr", "vertices", "species"):
        assert np.array_equal(getattr(a.source, name), getattr(b.source, name)), name
    for x, y in zip(a.segments, b.segments):
        assert np.array_equal(x, y)
    for x, y in zip(a.bends, b.bends):
        assert np.array_equal(x, y)


# ----------------------------------------------------------------------------- round trips
def test_round_trip_exact(built, tmp_path):
    net, report = built
    path = tmp_path / "net.h5"
    store.save_network(path, net, report, extra_attrs={"seed": np.int64(7), "note": "x",
                                                       "grid": np.arange(3)})
    back = store.load_network(path)
    assert_same_network(net, back)
    assert back.meta == json.loads(json.dumps(net.meta))
    assert store.load_report(path) == json.loads(json.dumps(report.to_dict()))
    assert store.load_extra_attrs(path) == {"seed": 7, "note": "x", "grid": [0, 1, 2]}
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "semiflex-network"
        assert f.attrs["format_version"] == 1
        assert bool(f.attrs["complete"]) is True
        from semiflex import __version__
        assert f.attrs["semiflex_version"] == __version__
    back.validate()


def test_two_species_present(pin_net):
    net, _ = pin_net
    assert set(np.unique(net.filament_species)) == {0, 1}
    assert net.n_filaments < net.source.n_filaments  # some filaments were pruned


def test_no_report_and_no_extra(pin_net, tmp_path):
    net, _ = pin_net
    p = store.save_network(tmp_path / "n.h5", net)
    assert p == os.fspath(tmp_path / "n.h5")
    assert store.load_report(p) is None
    assert store.load_extra_attrs(p) == {}


def test_overwrite_replaces(pin_net, tmp_path):
    net, report = pin_net
    p = tmp_path / "n.h5"
    p.write_bytes(b"old")
    store.save_network(p, net, report)
    assert_same_network(net, store.load_network(p))
    assert os.listdir(tmp_path) == ["n.h5"]


def test_user_lengths_species_rejected(tmp_path):
    sp = Species.from_bending_length("u", 1.0, 0.012, UserLengths(stats.uniform(1.5, 1.0)))
    net, _ = build_network(NetworkSpec(Box.square(6.0), (sp,), (Density(count=200),), seed=2))
    with pytest.raises(InputError, match=r"species\[0\].*cannot be saved"):
        store.save_network(tmp_path / "u.h5", net)
    assert os.listdir(tmp_path) == []


def test_meta_not_serialisable(pin_net, tmp_path):
    net, _ = pin_net
    import dataclasses
    bad = dataclasses.replace(net, meta={"f": object()})
    with pytest.raises(InputError, match="meta"):
        store.save_network(tmp_path / "m.h5", bad)
    assert os.listdir(tmp_path) == []


# ----------------------------------------------------------------------------- untrusted files
def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        store.load_network(tmp_path / "nope.h5")


def test_garbage_file(tmp_path):
    p = tmp_path / "bad.h5"
    p.write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(300))
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        store.load_network(p)
    p.write_bytes(b"")
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        store.load_network(p)


def test_truncated_file(pin_net, tmp_path):
    net, _ = pin_net
    p = tmp_path / "n.h5"
    store.save_network(p, net)
    data = p.read_bytes()
    for cut in (len(data) // 2, len(data) - 100):
        q = tmp_path / f"t{cut}.h5"
        q.write_bytes(data[:cut])
        with pytest.raises(InputError):
            store.load_network(q)


def test_corrupted_data_bytes_detected(pin_net, tmp_path):
    """A flipped byte inside a dataset's data is caught by its checksum, not read as a number."""
    net, _ = pin_net
    p = tmp_path / "n.h5"
    store.save_network(p, net)
    with h5py.File(p, "r") as f:
        off = f["positions"].id.get_chunk_info(0).byte_offset
    data = bytearray(p.read_bytes())
    data[off + 20] ^= 0x5A
    q = tmp_path / "c.h5"
    q.write_bytes(bytes(data))
    with pytest.raises(InputError, match="'positions': cannot be read"):
        store.load_network(q)


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_random_corruption_never_goes_unnoticed(pin_net, tmp_path):
    """Random 1–3-byte corruptions anywhere in the file: each is rejected with InputError,
    or (bytes nothing depends on) loads the identical network — never a wrong one."""
    import random

    net, _ = pin_net
    p = tmp_path / "n.h5"
    store.save_network(p, net)
    data = p.read_bytes()
    rng = random.Random(2)
    q = tmp_path / "q.h5"
    rejected = 0
    for _ in range(150):
        b = bytearray(data)
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        q.write_bytes(bytes(b))
        try:
            back = store.load_network(q)
        except InputError:
            rejected += 1
            continue
        assert_same_network(net, back)
    assert rejected > 50


def _copy_and_edit(net, tmp_path, edit, name="e.h5"):
    p = tmp_path / name
    store.save_network(p, net)
    with h5py.File(p, "r+") as f:
        edit(f)
    return p


@pytest.mark.parametrize("dataset", ["positions", "filament_nodes", "xl_k", "xl_r0",
                                     "source/vertices"])
def test_missing_dataset(pin_net, tmp_path, dataset):
    net, _ = pin_net
    p = _copy_and_edit(net, tmp_path, lambda f: f.__delitem__(dataset))
    name = dataset.split("/")[-1]
    with pytest.raises(InputError, match=rf"dataset '{name}': missing"):
        store.load_network(p)


def _replace(name, data):
    def edit(f):
        del f[name]
        f.create_dataset(name, data=data, fletcher32=True)  # as semiflex writes: the content checks
    return edit


@pytest.mark.parametrize("name, make, msg", [
    ("positions", lambda net: net.positions.astype(np.int64), "floating-point"),
    ("positions", lambda net: net.positions[:, :1], "2 columns"),
    ("positions", lambda net: net.positions.ravel(), "2-D"),
    ("filament_nodes", lambda net: net.filament_nodes.astype(float), "integers"),
    ("filament_nodes", lambda net: np.where(np.arange(net.filament_nodes.size) == 3, net.n_nodes,
                                            net.filament_nodes), r"values must lie in \[0, "),
    ("filament_nodes", lambda net: net.filament_nodes[:-1], "rows"),
    ("filament_arc", lambda net: np.where(np.arange(net.filament_arc.size) == 1, np.nan,
                                          net.filament_arc), "non-finite"),
    ("xl_arc", lambda net: net.xl_arc[:-2], "rows"),
    ("xl_filaments", lambda net: net.xl_filaments + net.n_filaments, "values must lie"),
    ("filament_ptr", lambda net: net.filament_ptr[::-1].copy(), "filament_ptr"),
    ("filament_species", lambda net: net.filament_species + 5, "filament_species"),
    ("source/species", lambda net: net.source.species + 2, "species"),
    ("source/vertices", lambda net: np.full_like(net.source.vertices, np.inf), "non-finite"),
])
def test_bad_dataset(pin_net, tmp_path, name, make, msg):
    net, _ = pin_net
    p = _copy_and_edit(net, tmp_path, _replace(name, make(net)))
    with pytest.raises(InputError, match=msg) as exc:
        store.load_network(p)
    assert name.split("/")[-1] in str(exc.value)


def test_dataset_is_group(pin_net, tmp_path):
    net, _ = pin_net

    def edit(f):
        del f["xl_k"]
        f.create_group("xl_k")
    with pytest.raises(InputError, match="'xl_k': is not a dataset"):
        store.load_network(_copy_and_edit(net, tmp_path, edit))


@pytest.mark.parametrize("attr, value, msg", [
    ("format", "something-else", "not a semiflex network file"),
    ("format_version", 99, "version"),
    ("complete", False, r"incomplete semiflex network file \(interrupted write"),
    ("species", "[{\"name\": \"x\"", "'species'.*not valid JSON"),
    ("species", json.dumps([{"name": "x", "mu": -1.0, "kappa": 1.0,
                             "lengths": {"kind": "mono", "L": 1.0}}]), "species"),
    ("box", json.dumps({"Lx": -1.0, "Ly": 2.0}), "box"),
    ("crosslink_mode", "glue", "crosslink_mode"),
    ("meta", "[1, 2]", "meta"),
])
def test_bad_attribute(pin_net, tmp_path, attr, value, msg):
    net, _ = pin_net
    p = _copy_and_edit(net, tmp_path, lambda f: f.attrs.__setitem__(attr, value))
    with pytest.raises(InputError, match=msg):
        store.load_network(p)


@pytest.mark.parametrize("attr", ["format", "complete", "species", "crosslink_mode"])
def test_missing_attribute(pin_net, tmp_path, attr):
    net, _ = pin_net
    p = _copy_and_edit(net, tmp_path, lambda f: f.attrs.__delitem__(attr))
    with pytest.raises(InputError, match=attr):
        store.load_network(p)


def test_missing_source_group(pin_net, tmp_path):
    net, _ = pin_net
    p = _copy_and_edit(net, tmp_path, lambda f: f.__delitem__("source"))
    with pytest.raises(InputError, match="'source': missing"):
        store.load_network(p)


def test_a_dataset_without_checksum_is_refused(pin_net, tmp_path):
    """Every non-scalar dataset semiflex writes carries a Fletcher-32 checksum, which HDF5 checks
    on each read: a dataset without one (a file edited or made by another tool) could hold any
    flipped bytes unnoticed, so the shared header check (semiflex.h5safe.check_header) refuses
    it, with the same values that load when checksummed."""
    net, _ = pin_net
    p = _copy_and_edit(net, tmp_path, lambda f: (f.__delitem__("positions"),
                                                 f.create_dataset("positions", data=net.positions)))
    with pytest.raises(InputError, match="dataset 'positions': has no Fletcher-32 checksum"):
        store.load_network(p)
    ok = _copy_and_edit(net, tmp_path, _replace("positions", net.positions), name="ok.h5")
    np.testing.assert_array_equal(store.load_network(ok).positions, net.positions)


def test_plain_hdf5_not_network(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("x", data=np.arange(3))
    with pytest.raises(InputError, match="attribute 'format': missing"):
        store.load_network(p)


# ----------------------------------------------------------------------------- atomic writes
def test_crash_mid_write_leaves_nothing(pin_net, tmp_path, monkeypatch):
    net, report = pin_net
    calls = []

    def broken_source(group, fs):
        group.create_group("source").create_dataset("vertex_ptr", data=fs.vertex_ptr)
        calls.append(1)
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(store, "_write_source", broken_source)
    with pytest.raises(RuntimeError, match="disk on fire"):
        store.save_network(tmp_path / "net.h5", net, report)
    assert calls == [1]
    assert os.listdir(tmp_path) == []


def test_crash_keeps_previous_file(pin_net, tmp_path, monkeypatch):
    net, report = pin_net
    p = tmp_path / "net.h5"
    store.save_network(p, net, report)
    before = p.read_bytes()

    def broken_arrays(group, net_):
        group.create_dataset("positions", data=net_.positions)
        raise KeyboardInterrupt

    monkeypatch.setattr(store, "_write_arrays", broken_arrays)
    with pytest.raises(KeyboardInterrupt):
        store.save_network(p, net, report)
    assert p.read_bytes() == before
    assert os.listdir(tmp_path) == ["net.h5"]
    assert_same_network(net, store.load_network(p))


def test_atomic_write_generic(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("atomic")
    p = tmp_path / "out.txt"
    atomic.atomic_write_text(p, "hello\n")
    assert p.read_text() == "hello\n"
    plain = tmp_path_factory.mktemp("plain") / "plain.txt"
    with open(plain, "w") as fh:  # what an ordinary open() gives under this umask
        fh.write("x")
    assert os.stat(p).st_mode & 0o777 == os.stat(plain).st_mode & 0o777  # not mkstemp's 0o600

    def half(tmp):
        assert tmp.endswith(".txt") and os.path.dirname(tmp) == str(tmp_path)
        with open(tmp, "w") as fh:
            fh.write("partial")
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        atomic.atomic_write(p, half)
    assert p.read_text() == "hello\n"
    assert os.listdir(tmp_path) == ["out.txt"]

    with pytest.raises(OSError):
        with atomic.atomic_path(tmp_path / "x.bin") as tmp:
            with open(tmp, "wb") as fh:
                fh.write(b"1")
            raise OSError("full")
    assert os.listdir(tmp_path) == ["out.txt"]

    atomic.atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"


def test_atomic_write_keeps_mode_of_existing(tmp_path):
    p = tmp_path / "r.json"
    p.write_text("{}")
    os.chmod(p, 0o640)
    atomic.atomic_write_text(p, "[]")
    assert os.stat(p).st_mode & 0o777 == 0o640
    assert p.read_text() == "[]"
