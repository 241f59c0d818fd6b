"""What a user waits for: whole-process times of `semiflex` commands beside their baselines, in one run.

Issue 16, items 3 and 4 (targets in brackets):

* ``python -c "import numpy"`` vs ``semiflex --version`` vs ``semiflex --help``  [≤ 1.3× numpy]
* ``semiflex shear <15k-DOF network> --method linear --json`` whole process vs the run's own
  ``wall_s`` + numpy's import (same round)  [≤ 2×]; for the TOML configuration (built on the fly:
  placement, crossings and the density solved from L/λ are outside ``wall_s``) and for the same
  network stored by ``semiflex generate`` (HDF5: what start-up alone costs)
* the import floor: ``import numpy, scipy.sparse, h5py`` and the installed CHOLMOD wrapper, which
  any linear response of a stored network loads (numpy's unused submodules left lazy, as the
  command leaves them: semiflex._startup); the shear is also given against wall_s + floor
* ``import numpy, msgspec`` beside numpy's import: what the schema layer's library adds to
  every TOML configuration (its struct classes cost microseconds each on top of that)
* the first shear through ``semiflex.cli.main`` without the console entry, i.e. with numpy.f2py,
  .testing and .ctypeslib run at scipy.sparse's import and the exit's cycle collections over
  every object: what the console entry saves, paired
* ``semiflex demo`` whole process  [≤ 20 s]; ``--skip-demo`` leaves it out

The networks are examples/mono.toml with W = 3 μm (15 594 DOF on the default mesh) and
W = 6 μm (61 712 DOF; the box the issue names). Every measurement is a fresh process; the commands of one round run back
to back in a rotating order and the ratios are taken per round (paired), so that a machine
whose load changes affects numerator and denominator alike. Medians over rounds are printed
with the load average before and after. The children run with bytecode caching on (a user's
install compiles semiflex once; ``PYTHONDONTWRITEBYTECODE`` is removed from their environment
after a warm-up that writes the cache) unless ``--no-pyc-cache``. ``--with-cholesky`` also runs
benchmarks/bench_cholesky.py (item 1's factor+solve figures) if that script is present.

    python benchmarks/bench_startup.py [--rounds 7] [--box 3 6] [--skip-demo] [--no-pyc-cache]
                                       [--with-cholesky] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def semiflex_command() -> list[str]:
    """The console script installed beside this interpreter (not a version-manager shim, which
    would add its own start-up to one side of the comparison only); else the one on PATH; else
    ``python -m semiflex.cli``."""
    here = Path(sys.executable).parent / "semiflex"
    if here.exists():
        return [str(here)]
    found = shutil.which("semiflex")
    return [found] if found else [sys.executable, "-m", "semiflex.cli"]


#: the environment of every measured process (set in main)
CHILD_ENV: dict | None = None


def timed(cmd: list[str], cwd: str | None = None) -> tuple[float, str]:
    """Whole-process wall time (s) of ``cmd`` and its stdout; a failure stops the benchmark."""
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=CHILD_ENV)
    dt = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return dt, out.stdout


def load() -> str:
    try:
        return "load average %.2f %.2f %.2f" % os.getloadavg()
    except OSError:
        return "load average unknown"


def shear_config(dest: Path, W: float) -> Path:
    """examples/mono.toml with the box side W (μm)."""
    text = (ROOT / "examples" / "mono.toml").read_text(encoding="utf-8")
    new, n = re.subn(r"(?m)^W = [0-9.eE+-]+", f"W = {W!r}", text)
    if n != 1:
        raise SystemExit("examples/mono.toml: no single 'W = …' line to change")
    p = dest / f"mono_W{W:g}.toml"
    p.write_text(new, encoding="utf-8")
    return p


#: the libraries a linear response of a stored network needs (numpy, scipy.sparse, h5py and the
#: sparse Cholesky that is installed), with the numpy submodules no command uses left lazy as the
#: command leaves them: the part of the start-up below which semiflex cannot go
FLOOR = ("from semiflex._startup import defer_unused_numpy_modules\n"
         "defer_unused_numpy_modules()  # as the command does (semiflex.cli.console)\n"
         "import numpy, scipy.sparse, h5py\n"
         "try:\n    import sksparse.cholmod\nexcept ImportError:\n"
         "    try:\n        import cholespy\n    except ImportError:\n        pass")


def med(xs) -> float:
    return float(statistics.median(xs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7)")
    ap.add_argument("--box", type=float, nargs="+", default=[3.0, 6.0],
                    help="box sides W of the shear networks, μm (default 3 6: 16k and 62k DOF)")
    ap.add_argument("--shear-config", help="a network file or TOML configuration instead of mono.toml with --box")
    ap.add_argument("--skip-demo", action="store_true", help="leave out `semiflex demo`")
    ap.add_argument("--demo-rounds", type=int, default=1, help="demo runs, median (default 1)")
    ap.add_argument("--with-cholesky", action="store_true",
                    help="also run benchmarks/bench_cholesky.py (item 1) if present")
    ap.add_argument("--no-pyc-cache", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE as set (every start compiles semiflex)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = ap.parse_args(argv)
    global CHILD_ENV
    CHILD_ENV = dict(os.environ)
    if not args.no_pyc_cache:
        CHILD_ENV.pop("PYTHONDONTWRITEBYTECODE", None)

    sf = semiflex_command()
    py = sys.executable
    res: dict = {"python": py, "semiflex": " ".join(sf), "load_before": load(), "rounds": args.rounds}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cfgs = ({"file": Path(args.shear_config)} if args.shear_config else
                {f"W{W:g}": shear_config(tmp, W) for W in args.box})
        variants = {}
        for tag, cfg in cfgs.items():
            variants[f"toml {tag}"] = str(cfg)
            if cfg.suffix == ".toml":  # the same network stored: start-up without the build
                h5 = tmp / f"net_{tag}.h5"
                timed(sf + ["generate", str(cfg), "-o", str(h5), "--json"])
                variants[f"h5 {tag}"] = str(h5)
        # warm the file cache once (the first import after an install compiles .pyc files)
        # (and, with the cache on, writes them: one shear of each network loads every module)
        for cmd in ([py, "-c", "import numpy"], sf + ["--version"],
                    *[sf + ["shear", v, "--method", "linear", "--json"] for v in variants.values()]):
            timed(cmd)
        jobs = {
            "numpy": [py, "-c", "import numpy"],
            # what any sparse solve of a stored network must load: not semiflex's to remove
            "floor": [py, "-c", FLOOR],
            # the schema layer's library, which every TOML configuration loads (structs not defined)
            "schema_library": [py, "-c", "import numpy, msgspec"],
            "version": sf + ["--version"],
            "help": sf + ["--help"],
            **{f"shear_{k}": sf + ["shear", v, "--method", "linear", "--json"] for k, v in variants.items()},
            # the first network through main() without the console entry (numpy.f2py, .testing and
            # .ctypeslib run at scipy.sparse's import, and the exit collects every cycle, as before
            # semiflex._startup): its baseline
            "plain_main": [py, "-c", "import sys; from semiflex.cli import main; sys.exit(main(sys.argv[1:]))",
                           "shear", next(iter(variants.values())), "--method", "linear", "--json"],
        }
        t = {k: [] for k in jobs}
        wall = {k: [] for k in variants}
        n_dof = {}
        names = list(jobs)
        for r in range(args.rounds):
            order = names[r % len(names):] + names[:r % len(names)]  # rotate: no fixed position
            for k in order:
                dt, out = timed(jobs[k])
                t[k].append(dt)
                if k.startswith("shear_"):
                    d = json.loads(out)
                    wall[k[6:]].append(float(d["wall_s"]))
                    n_dof[k[6:]] = d["n_dof"]
        npy = t["numpy"]
        res["n_dof"] = n_dof
        res["median_s"] = {k: med(v) for k, v in t.items()}
        res["ratio_to_numpy"] = {k: med([a / b for a, b in zip(t[k], npy)]) for k in ("version", "help")}
        res["shear"] = {k: {"n_dof": n_dof[k], "process_s": med(t[f"shear_{k}"]), "wall_s": med(wall[k]),
                            "ratio_to_wall_plus_numpy": med([p / (w + n) for p, w, n in
                                                             zip(t[f"shear_{k}"], wall[k], npy)]),
                            "ratio_to_wall_plus_floor": med([p / (w + f) for p, w, f in
                                                             zip(t[f"shear_{k}"], wall[k], t["floor"])])}
                        for k in variants}
        res["schema_library_beyond_numpy_s"] = med([a - b for a, b in zip(t["schema_library"], npy)])
        first = next(iter(variants))
        res["deferral"] = {"network": first, "main_s": med(t["plain_main"]),
                           "saved_s": med([a - b for a, b in zip(t["plain_main"], t[f"shear_{first}"])])}
        if not args.skip_demo:
            demo = [timed(sf + ["demo", "-o", str(tmp / "demo.png"), "--json"]) for _ in range(args.demo_rounds)]
            res["demo_s"] = med([d for d, _ in demo])
            res["demo_backend"] = json.loads(demo[-1][1])["backend"]
    res["load_after"] = load()

    chol = ROOT / "benchmarks" / "bench_cholesky.py"
    if args.with_cholesky:
        if chol.exists():
            res["cholesky"] = subprocess.run([py, str(chol)], capture_output=True, text=True).stdout
        else:
            res["cholesky"] = "benchmarks/bench_cholesky.py not present"

    if args.json:
        print(json.dumps(res))
        return 0
    m = res["median_s"]
    print(f"semiflex start-up ({res['semiflex']}; {args.rounds} interleaved rounds, medians; paired ratios)")
    print(f"  {res['load_before']} before, {res['load_after']} after")
    if (CHILD_ENV or {}).get("PYTHONDONTWRITEBYTECODE"):
        print("  PYTHONDONTWRITEBYTECODE is set: semiflex's modules are compiled at every start (a user's "
              "install caches them); unset it for the figures a user sees")
    print(f"  python -c 'import numpy'   {m['numpy']:7.3f} s")
    print(f"  import floor               {m['floor']:7.3f} s   (numpy, scipy.sparse, h5py, CHOLMOD wrapper)")
    for k in ("version", "help"):
        ok = "ok" if res["ratio_to_numpy"][k] <= 1.3 else "OVER"
        print(f"  semiflex --{k:<8s}        {m[k]:7.3f} s   {res['ratio_to_numpy'][k]:5.2f}× numpy  "
              f"(target ≤ 1.3×: {ok})")
    for k, s in res["shear"].items():
        ok = "ok" if s["ratio_to_wall_plus_numpy"] <= 2.0 else "OVER"
        print(f"  semiflex shear ({k}, {s['n_dof']} DOF) {s['process_s']:7.3f} s, wall_s {s['wall_s']:.3f} s   "
              f"{s['ratio_to_wall_plus_numpy']:5.2f}× (wall_s + numpy)  (target ≤ 2×: {ok}); "
              f"{s['ratio_to_wall_plus_floor']:5.2f}× (wall_s + import floor)")
    print(f"  msgspec's import (the schema layer of every TOML input) adds {res['schema_library_beyond_numpy_s']:.3f} s "
          f"to numpy's (paired median)")
    d = res["deferral"]
    print(f"  the same shear ({d['network']}) through main() (numpy's unused submodules run, the exit collects "
          f"every cycle): {d['main_s']:.3f} s; the console entry saves {d['saved_s']:.3f} s (paired median)")
    if "demo_s" in res:
        print(f"  semiflex demo              {res['demo_s']:7.3f} s   (target ≤ 20 s: "
              f"{'ok' if res['demo_s'] <= 20 else 'OVER'}; {res['demo_backend']} backend: the README's demo "
              f"command installs the pardiso extra, `pip install -e .` alone runs cholespy)")
    if "cholesky" in res:
        print("\n" + res["cholesky"].rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
