"""Start-up cost: what importing the command line and its light paths pull in.

Every ``semiflex`` call imports ``semiflex.cli``; scipy.stats, .integrate and .optimize,
matplotlib, h5py, pandas and dask cost seconds together and are loaded only by the commands
that use them (issue 16, item 3). Each check runs in a fresh interpreter, because this test
process has long imported everything. No timings here: benchmarks/bench_startup.py measures.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from networks import TINY_TOML as SMALL_TOML  # tests/networks.py

HEAVY = ("scipy.stats", "scipy.integrate", "scipy.optimize", "matplotlib", "h5py", "pandas", "dask")


def _loaded_after(code: str, modules=HEAVY) -> list[str]:
    """The members of ``modules`` in sys.modules after running ``code`` in a fresh interpreter."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted(m for m in {list(modules)!r} if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         env=os.environ.copy())
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_cli_loads_no_heavy_module():
    assert _loaded_after("import semiflex.cli") == []


@pytest.mark.parametrize("flag", ["--version", "--help"])
def test_version_and_help_load_no_scipy(flag):
    """--version and --help need argparse only: not numpy, scipy or rich."""
    code = ("import contextlib, io\nfrom semiflex.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    try:\n        main([{flag!r}])\n    except SystemExit:\n        pass")
    assert _loaded_after(code, HEAVY + ("numpy", "scipy", "scipy.sparse", "rich")) == []


def test_shear_path_loads_no_unused_scipy_submodule():
    """The modules of `semiflex shear --method linear` on a stored network: scipy.optimize
    (L-BFGS-B, root finding), scipy.integrate and scipy.special (closed forms that need
    them) are loaded when a computation calls them, not with the modules."""
    code = "import semiflex.cli, semiflex.protocols.measure, semiflex.store, semiflex.config"
    assert _loaded_after(code, HEAVY + ("scipy.special", "scipy.linalg", "scipy.sparse.linalg",
                                        "scipy.sparse.csgraph")) == []


def test_json_shear_of_a_stored_network_loads_no_rich_and_no_dense_linalg(tmp_path):
    """`semiflex shear NET.h5 --method linear --json` with CHOLMOD: no rich (nothing is drawn),
    no scipy.linalg or scipy.sparse.linalg (SuperLU and the dense solvers are loaded by the
    paths that use them); the run itself is checked to have happened."""
    import semiflex.solve.linalg as la

    if la.resolve_backend("auto") == "superlu":
        pytest.skip("the SuperLU fallback loads scipy.sparse.linalg by design")
    from semiflex.cli import main

    net = tmp_path / "net.h5"
    cfg = tmp_path / "n.toml"
    cfg.write_text(SMALL_TOML, encoding="utf-8")
    assert main(["generate", str(cfg), "-o", str(net), "--json"]) == 0
    code = ("import contextlib, io, json\nfrom semiflex.cli import main\nbuf = io.StringIO()\n"
            f"with contextlib.redirect_stdout(buf):\n    rc = main(['shear', {str(net)!r}, '--json'])\n"
            "assert rc == 0 and json.loads(buf.getvalue())['G'] > 0")
    assert _loaded_after(code, ("rich", "scipy.linalg", "scipy.sparse.linalg", "matplotlib")) == []
    # … nor the builders and the configuration reader, which a stored network does not need
    assert _loaded_after(code, ("semiflex.config", "semiflex.generate")) == []


def test_shear_of_a_configuration_loads_no_root_finder_and_no_hdf5(tmp_path):
    """`semiflex shear config.toml --json` of a monodisperse isotropic network builds it from
    its L/λ (the density inversion) without scipy.optimize or scipy.special (0.3 s of import
    together, more than a 15k-DOF linear response) and, writing no file, without h5py; its
    configuration is validated by msgspec, not pydantic (0.2-0.3 s of a 1.3 s process:
    semiflex.schema)."""
    cfg = tmp_path / "n.toml"
    cfg.write_text(SMALL_TOML, encoding="utf-8")
    code = ("import contextlib, io, json\nfrom semiflex.cli import main\nbuf = io.StringIO()\n"
            f"with contextlib.redirect_stdout(buf):\n    rc = main(['shear', {str(cfg)!r}, '--json'])\n"
            "assert rc == 0 and json.loads(buf.getvalue())['G'] > 0")
    assert _loaded_after(code, ("scipy.optimize", "scipy.special", "h5py", "matplotlib", "pydantic")) == []


def test_plot_modules_keep_the_programs_matplotlib_backend():
    """Importing semiflex's figure modules must not switch matplotlib's backend (a notebook's
    inline backend, a GUI): they used to call matplotlib.use("Agg") at import."""
    code = ("import matplotlib\nmatplotlib.use('svg')\nimport semiflex.viz.figures, semiflex.viz.analysis, "
            "semiflex.viz.study\nprint(matplotlib.get_backend())")
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip().splitlines()[-1] == "svg"


def test_lazy_public_names():
    import semiflex
    import semiflex.energy
    from semiflex import Box, Species
    from semiflex.box import Box as Box_
    from semiflex.energy import EntropicStretch
    from semiflex.energy.entropic import EntropicStretch as ES_
    from semiflex.species import Species as Species_

    assert Box is Box_ and Species is Species_ and EntropicStretch is ES_
    for name in semiflex.__all__:
        assert name in dir(semiflex) and getattr(semiflex, name) is not None
    for name in semiflex.energy.__all__:
        assert name in dir(semiflex.energy) and getattr(semiflex.energy, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        semiflex.Nope  # noqa: B018
    with pytest.raises(ImportError):
        from semiflex import Nope  # noqa: F401


def _semiflex_command() -> list[str]:
    exe = shutil.which("semiflex")
    return [exe] if exe else [sys.executable, "-m", "semiflex.cli"]


def test_version_command():
    import semiflex

    out = subprocess.run(_semiflex_command() + ["--version"], capture_output=True, text=True, timeout=120, check=False,
                         env=os.environ.copy())
    assert out.returncode == 0, out.stderr
    assert semiflex.__version__ in out.stdout


def test_console_entry_defers_the_numpy_modules_no_command_uses():
    """The installed command (semiflex.cli.console) makes numpy.f2py, .testing and .ctypeslib
    lazy: scipy.sparse's copy of numpy's namespace binds them without running them (0.17 s),
    and a program that uses one gets the whole module on first access."""
    code = ("import sys\nfrom semiflex._startup import defer_unused_numpy_modules\n"
            "defer_unused_numpy_modules()\nimport numpy, scipy.sparse\n"
            "ran = sorted(m for m in sys.modules if m.startswith(('numpy.f2py.', 'numpy.testing.')))\n"
            "assert ran == [], ran\n"
            "assert type(sys.modules['numpy.f2py']).__name__ == '_LazyModule'\n"
            "numpy.testing.assert_allclose(1.0, 1.0)\n"
            "from numpy.f2py import crackfortran\n"
            "assert callable(numpy.f2py.run_main) and hasattr(crackfortran, 'crackfortran')\n"
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ.copy())
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr


def test_importing_semiflex_changes_no_import_machinery():
    """Only the console entry installs the finder; a program importing semiflex (or calling
    main) keeps sys.meta_path as it was."""
    code = ("import sys\nbefore = list(sys.meta_path)\nimport semiflex.cli, semiflex.protocols.measure\n"
            "import contextlib, io\nwith contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        semiflex.cli.main(['--version'])\n    except SystemExit:\n        pass\n"
            "assert sys.meta_path == before, sys.meta_path\nprint('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ.copy())
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr


def test_console_entry_gives_the_modulus_main_gives(tmp_path):
    """`python -m semiflex.cli` runs the console entry (deferred modules): the same G as main()
    in this process, and the installed script names that entry."""
    import contextlib
    import io
    import tomllib
    from pathlib import Path

    from semiflex.cli import main

    cfg = tmp_path / "n.toml"
    cfg.write_text(SMALL_TOML, encoding="utf-8")
    out = subprocess.run([sys.executable, "-m", "semiflex.cli", "shear", str(cfg), "--json"],
                         capture_output=True, text=True, timeout=300, env=os.environ.copy())
    assert out.returncode == 0, out.stderr
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["shear", str(cfg), "--json"]) == 0
    g_console, g_main = json.loads(out.stdout)["G"], json.loads(buf.getvalue())["G"]
    assert g_main > 0 and g_console == pytest.approx(g_main, rel=1e-12)
    root = Path(__file__).resolve().parent.parent
    scripts = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["project"]["scripts"]
    assert scripts["semiflex"] == "semiflex.cli:console"


def test_console_entry_exempts_its_objects_from_the_exit_collections(tmp_path):
    """The command's last step is gc.freeze() (teardown then skips the cycle collections over the
    imports' objects), on return and on an error exit alike; main() alone leaves the collector as
    it was, atexit handlers still run, and the file the command wrote is complete."""
    cfg, net = tmp_path / "n.toml", tmp_path / "n.h5"
    cfg.write_text(SMALL_TOML, encoding="utf-8")
    code = ("import sys, gc, atexit, io, contextlib\n"
            "atexit.register(lambda: print('atexit ran', flush=True))\n"
            "from semiflex.cli import console, main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['shear', {cfg!r}, '--method', 'linear', '--json']) == 0\n"
            "print('after main', gc.get_freeze_count())\n"
            "sys.argv = ['semiflex'] + sys.argv[1:]\n"
            "try:\n    rc = console()\nexcept SystemExit as e:\n    rc = e.code\n"
            "print('after console', rc, gc.get_freeze_count() > 0)\n")
    code = code.format(cfg=str(cfg))
    ok = subprocess.run([sys.executable, "-c", code, "generate", str(cfg), "-o", str(net)], capture_output=True,
                        text=True, timeout=300, env=os.environ.copy())
    assert ok.returncode == 0, ok.stderr
    lines = ok.stdout.strip().splitlines()
    assert "after main 0" in lines and "after console 0 True" in lines and lines[-1] == "atexit ran", lines
    from semiflex.store import load_network

    assert load_network(net).n_dof > 0
    bad = subprocess.run([sys.executable, "-c", code, "shear", "--no-such-option"], capture_output=True, text=True,
                         timeout=300, env=os.environ.copy())
    lines = bad.stdout.strip().splitlines()
    assert bad.returncode == 0 and "after console 2 True" in lines and lines[-1] == "atexit ran", (lines, bad.stderr)
