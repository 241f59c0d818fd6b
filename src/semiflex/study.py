"""Parameter studies: TOML study files, expansion into runs, local or Dask execution, resume.

A study file declares a base network configuration, one or more *series* (overrides with a
label), a *grid* of parameter lists (cartesian product; dotted paths into the config, e.g.
``"species.0.density.L_over_lambda"``, plus ``seed``), the task to run for every point, presets
(``quick``/``full``) that override the base and the grid, and what to plot::

    name = "fig3_4"
    figure = "3.4"
    title = "G/G_affine vs L/λ, monodisperse"
    task = "linear"                       # linear | sweep
    [base] ...                            # as examples/*.toml
    [[series]]
    label = "monodisperse"
    set = { }                             # dotted-path overrides
    [grid]
    "species.0.density.L_over_lambda" = [2.5, 5, 10, 20]
    seed = [1, 2, 3]
    [presets.quick]
    set = { "box.W" = 8.0 }
    grid = { seed = [1, 2] }
    [plot]
    kind = "line"                         # line | contour
    x = "L_over_lambda"
    y = "G_over_G_affine"

Every run is identified by the SHA-256 of its canonical parameters (resolved network
config, task, options, code identity, linear-algebra backend); its network and metrics go to ``runs/<id>.h5``
(atomic), then one catalogue row. Re-running skips finished ids; results do not depend on
where a run executed (local pool, in-process, or Dask workers).
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from typing import Annotated, Any, Literal, Optional

import msgspec


from semiflex.errors import ConfigError, SemiflexError
from semiflex.jsonio import digest, record
from semiflex.progress import ProgressCallback, report
from semiflex.schema import Meta, Table, describe, parse
from semiflex.provenance import code_version
from semiflex.study_tasks import TASKS, composition_metrics



@dataclass(frozen=True)
class RunSpec:
    """One run: resolved network config + task. ``point`` is what varies (for tables/plots)."""

    id: str
    study: str
    series: str
    point: dict
    config: dict
    task: str
    task_options: dict


@dataclass(frozen=True)
class Study:
    name: str
    figure: str
    title: str
    task: str
    task_options: dict
    runs: tuple[RunSpec, ...]
    plot: dict
    claims: tuple  # of semiflex.reproduction.Claim
    preset: str
    source: str = ""


def _set_path(doc: dict, path: str, value, where: str) -> None:
    keys = path.split(".")
    cur = doc
    for i, k in enumerate(keys[:-1]):
        if isinstance(cur, list):
            try:
                cur = cur[int(k)]
            except (ValueError, IndexError):
                raise ConfigError(f"{where}: '{path}': no list element {k!r}") from None
        elif isinstance(cur, dict):
            if k not in cur:
                raise ConfigError(f"{where}: '{path}': no key {k!r} in the base configuration")
            cur = cur[k]
        else:
            raise ConfigError(f"{where}: '{path}': {'.'.join(keys[:i])} is not a table or list")
    last = keys[-1]
    if isinstance(cur, list):
        try:
            cur[int(last)] = value
        except (ValueError, IndexError):
            raise ConfigError(f"{where}: '{path}': no list element {last!r}") from None
    elif isinstance(cur, dict):
        cur[last] = value
    else:
        raise ConfigError(f"{where}: '{path}' does not name a field")


def _study_identity() -> str:
    from semiflex.provenance import study_code_identity

    return study_code_identity()


def run_id(config: dict, task: str, options: dict) -> str:
    """Cache key of a run (20 hex digits): SHA-256 of its canonical parameters, the code
    (:func:`semiflex.provenance.code_version`) and the linear-algebra backend this machine resolves "auto" to
    (CHOLMOD or SuperLU: different algorithms, so different results)."""
    from semiflex.solve.linalg import resolve_backend

    return digest({"config": config, "task": task, "options": options, "version": code_version(),
                   "linear_solver": resolve_backend("auto")})[:20]


_NAME = re.compile(r"[A-Za-z0-9_.-]{1,100}")
_MAX_RUNS = 100_000


def _plain_name(v, what: str):
    """``v`` if it is a plain name (it becomes part of output paths), else ValueError saying
    ``what`` (e.g. "name must be a plain folder name") must be one."""
    if not (isinstance(v, str) and _NAME.fullmatch(v) and v not in (".", "..")):
        raise ValueError(f"{what} (letters, digits, '_', '-', '.'; at most 100 characters)")
    return v


_Grid = dict[str, Annotated[list[Any], Meta(min_length=1)]]


class _SeriesTable(Table):
    """A ``[[series]]`` entry: a label, network settings, task options and grid lists of its own."""

    label: str = ""
    set: describe(dict[str, Any], 'dotted network-config keys → values') = msgspec.field(default_factory=dict)
    options: describe(dict[str, Any], 'task options of this series') = msgspec.field(default_factory=dict)
    grid: describe(_Grid, "grid lists replacing the study's") = msgspec.field(default_factory=dict)


class _PresetTable(Table):
    """A ``[presets.NAME]`` table: settings, grid lists and task options of the preset."""

    set: dict[str, Any] = msgspec.field(default_factory=dict)
    grid: _Grid = msgspec.field(default_factory=dict)
    task_options: dict[str, Any] = msgspec.field(default_factory=dict)


class _PlotTable(Table):
    """``[plot]``: what the study's figure draws."""

    kind: Literal["line", "contour", "curves", "field"] = "line"
    x: Optional[str] = None
    y: Optional[str] = None
    z: Optional[str] = None
    logx: Optional[bool] = None
    logy: Optional[bool] = None
    show_failed: Optional[bool] = None


class StudyTable(Table, kw_only=True):
    """The top level of a study file (the structure; every run's network configuration is
    validated by :func:`semiflex.config.spec_from_dict`, the task options by the task's own
    schema, the claims by :func:`semiflex.reproduction.parse_claims`)."""

    name: describe(Any, "plain folder name of the study's results")
    figure: str = ""
    title: str = ""
    description: str = ""
    task: describe(str, 'a registered task (semiflex.study_tasks.TASKS)')
    task_options: dict[str, Any] = msgspec.field(default_factory=dict)
    base: describe(dict[str, Any], 'the network configuration every run starts from')
    series: list[_SeriesTable] = msgspec.field(default_factory=list)
    grid: describe(_Grid, 'grid lists: one run per combination')
    presets: dict[str, _PresetTable] = msgspec.field(default_factory=dict)
    plot: _PlotTable = _PlotTable()
    claims: list[dict[str, Any]] = msgspec.field(default_factory=list)

    def __post_init__(self):
        _plain_name(self.name, "name: must be a plain folder name")
        for k in self.presets:
            _plain_name(k, "presets: preset names must be plain names")
        if self.task not in TASKS:
            raise ValueError(f"task: must be one of {tuple(TASKS)}")


def load_study(path: str | Path, preset: str = "quick") -> Study:
    """Parse and validate a study file; every run's configuration is validated here, so a bad
    study fails with one clear error before anything runs."""
    from semiflex.config import read_toml, spec_from_dict

    p = Path(path)
    doc = read_toml(p, "study")
    where = str(p)
    try:
        parse(StudyTable, doc, "study")
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    task = doc["task"]
    presets = doc.get("presets", {})
    # preset names become parts of output file names (study plot): plain names only (the
    # file's preset names are checked by the schema, the one asked for here)
    try:
        _plain_name(preset, "preset names must be plain names")
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}, got {preset!r}") from None
    if preset not in presets and preset not in ("quick", "full"):
        raise ConfigError(f"{where}: unknown preset {preset!r}; defined: {sorted(presets)}")
    pre = presets.get(preset, {})
    base = copy.deepcopy(doc["base"])
    for k, v in pre.get("set", {}).items():
        _set_path(base, k, v, f"{where}: presets.{preset}.set")
    grid = dict(doc["grid"])
    grid.update(pre.get("grid", {}))
    options = dict(doc.get("task_options", {}))
    options.update(pre.get("task_options", {}))
    series = doc.get("series") or [{"label": doc["name"]}]
    runs = []
    study_grid = grid
    for s in series:
        label = str(s.get("label", ""))
        # a series may replace some grid lists (e.g. a costly series on fewer densities)
        grid = {**study_grid, **s.get("grid", {})}
        for k, v in s.get("grid", {}).items():
            if k not in study_grid:
                raise ConfigError(f"{where}: series {label!r}: grid key {k!r} is not in the study's [grid]")
        keys = list(grid)
        s_opts = {**options, **s.get("options", {})}
        try:  # types, bounds, and no option the task does not read (a misspelt one would run the default)
            TASKS[task].parse_options(s_opts)
        except ConfigError as exc:
            raise ConfigError(f"{where}: series {label!r}, task {task!r}: {exc}") from None
        sbase = copy.deepcopy(base)
        for k, v in s.get("set", {}).items():
            _set_path(sbase, k, v, f"{where}: series {label!r}")
        n_points = len(runs) + math.prod(len(grid[k]) for k in keys) * (len(series) - len({r.series for r in runs}))
        if n_points > _MAX_RUNS:
            raise ConfigError(f"{where}: the grid and series make {n_points} runs; at most {_MAX_RUNS} "
                              f"are allowed in one study")
        for combo in itertools.product(*(grid[k] for k in keys)):
            cfg = copy.deepcopy(sbase)
            point = {"series": label}
            for k, v in zip(keys, combo):
                _set_path(cfg, k, v, f"{where}: grid")
                point[k] = v
            try:
                spec_from_dict(cfg)
            except ConfigError as exc:
                raise ConfigError(f"{where}: series {label!r}, point {point}: {exc}") from None
            rid = run_id(cfg, task, s_opts)
            runs.append(RunSpec(rid, doc["name"], label, point, cfg, task, s_opts))
    plot = dict(doc.get("plot", {}))
    from semiflex.reproduction import parse_claims

    claims = parse_claims(doc.get("claims", []), where, [str(s.get("label", "")) for s in series])
    return Study(doc["name"], str(doc.get("figure", "")), str(doc.get("title", doc["name"])), task, options,
                 tuple(runs), plot, claims, preset, str(p))


# ----------------------------------------------------------------------------- the task
def run_task(run: dict, out_dir: str) -> dict:
    """Execute one run (any process); returns the catalogue record. Never raises for a
    physics failure: non-percolating or unconverged runs come back as status 'failed'.

    BLAS runs single-threaded inside a run, whichever way it is executed: a study is
    parallel across runs, and a fixed thread count makes the floating-point summation
    order, hence every stored number, the same in-process, on a pool or on Dask. threadpoolctl
    limits only the libraries already loaded, so every library with a BLAS that a run calls
    (SciPy's LAPACK, sparse solvers and L-BFGS-B, the CHOLMOD backends) is loaded first: SciPy's
    submodules load lazily, and one loaded inside the block would run with all threads."""
    import scipy.linalg
    import scipy.optimize
    import scipy.sparse.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    from semiflex.solve.linalg import load_libraries

    load_libraries()  # scikit-sparse and cholespy load with the module; PARDISO's MKL on demand
    with threadpool_limits(limits=1):
        return _run_task(run, out_dir)


#: the file of a study run whose task builds no network (``theory``): root attributes
#: ``format``, ``format_version``, ``semiflex_version``, ``metrics`` and ``run`` (JSON) and
#: ``complete`` = True, written last; a run that builds a network stores a network file
#: (semiflex.store) with ``metrics`` and ``run`` in its ``extra`` attribute
RUN_FORMAT = "semiflex-study-run"
RUN_FORMAT_VERSION = 1


def read_run_file(path) -> dict:
    """{"metrics", "run"} of a study run file of either kind, checked like every HDF5 input
    (:func:`semiflex.h5safe.open_h5_readonly`; format, version and the ``complete`` flag);
    InputError otherwise."""
    import os

    from semiflex import store
    from semiflex.errors import InputError
    from semiflex.h5safe import check_header, open_h5_readonly

    p = os.fspath(path)
    out = None
    with open_h5_readonly(p, "study run file") as f:
        a = f.attrs
        if a.get("format") == RUN_FORMAT:
            check_header(f, p, fmt=RUN_FORMAT, versions=(RUN_FORMAT_VERSION,), what="study run file")
            try:
                out = {"metrics": json.loads(a["metrics"]), "run": json.loads(a["run"])}
            except (KeyError, ValueError, TypeError) as exc:
                raise InputError(f"{p}: corrupt study run file: {type(exc).__name__}: {exc}") from None
    if out is None:  # a network file (semiflex.store checks it) with the run in its extra attribute
        out = store.load_extra_attrs(p)
        if not {"metrics", "run"} <= set(out):
            raise InputError(f"{p}: not a study run file (a network file without metrics and run)")
        out = {"metrics": out["metrics"], "run": out["run"]}
    if not all(isinstance(v, dict) for v in out.values()):
        raise InputError(f"{p}: study run file attributes metrics and run must be JSON objects")
    return out


def _run_task(run: dict, out_dir: str) -> dict:
    import numpy as np

    from semiflex import store
    from semiflex.generate import build_from_spec
    from semiflex.config import spec_from_dict
    from semiflex.errors import ConvergenceError, NotRigidError, OutputError
    from semiflex.provenance import provenance

    t0 = time.perf_counter()
    rid = run["id"]
    h5 = str(Path(out_dir) / f"{rid}.h5")
    try:
        spec = spec_from_dict(run["config"])
        task = TASKS[run["task"]]
        opts = task.parse_options(run["task_options"])
        task.check_spec(spec)
        if not task.builds_network:  # "theory": closed forms at the configured density
            metrics = task.check_result(task.run(None, None, spec, opts))
            metrics["wall_s"] = time.perf_counter() - t0
            metrics["provenance"] = provenance(study_code_sha256=_study_identity())  # code identity and linear solver of this result

            from semiflex import __version__
            from semiflex.h5safe import write_h5

            def fill(f):  # a run without a network (docs/formats.md, "Study run files")
                f.attrs["format"] = RUN_FORMAT
                f.attrs["format_version"] = RUN_FORMAT_VERSION
                f.attrs["semiflex_version"] = str(__version__)
                f.attrs["metrics"] = record(metrics, "run metrics")
                f.attrs["run"] = record(run, "run parameters")
                f.attrs["complete"] = True

            # a full disk: OutputError, not a crash; HDF5 ≥ 1.10 layout: checksummed metadata
            write_h5(h5, fill, libver=("v110", "latest"))
            return {"id": rid, "status": "done", "reason": None, "metrics": metrics,
                    "wall_s": metrics["wall_s"], "h5": h5}
        net, rep = build_from_spec(spec)
        metrics = task.check_result(task.run(net, rep, spec, opts))
        metrics.update(composition_metrics(spec, metrics.get("L_over_lambda")))
        metrics["wall_s"] = time.perf_counter() - t0
        metrics["provenance"] = provenance(study_code_sha256=_study_identity())  # code identity and linear solver of this result
        store.save_network(h5, net, report=rep, extra_attrs={"metrics": metrics, "run": run})
        return {"id": rid, "status": "done", "reason": None, "metrics": metrics,
                "wall_s": metrics["wall_s"], "h5": h5}
    except OutputError:
        # the run did not fail, its file could not be stored (disk full, …): recording it as
        # failed would skip it forever; the study stops with the error instead
        raise
    except NotRigidError as exc:  # failed runs name their code too (a report of mixed code says which)
        return {"id": rid, "status": "failed", "reason": f"not rigid (G = 0): {exc}",
                "metrics": {"G": 0.0, "rigid": False, "provenance": provenance(study_code_sha256=_study_identity())},
                "wall_s": time.perf_counter() - t0, "h5": None}
    except (ConvergenceError, SemiflexError, np.linalg.LinAlgError) as exc:
        return {"id": rid, "status": "failed", "reason": f"{type(exc).__name__}: {exc}",
                "metrics": {"provenance": provenance(study_code_sha256=_study_identity())},
                "wall_s": time.perf_counter() - t0, "h5": None}


def _as_dict(r: RunSpec) -> dict:
    return {"id": r.id, "study": r.study, "series": r.series, "point": r.point, "config": r.config,
            "task": r.task, "task_options": r.task_options}


@dataclass
class RunStats:
    total: int
    skipped: int
    done: int = 0
    failed: int = 0
    wall_s: float = 0.0
    failures: list = field(default_factory=list)


def _adopt_from_other_studies(study: Study, results_dir: Path, cat, done: set) -> set:
    """Ids of this study's runs that another study in ``results_dir`` already finished.

    A run id hashes the resolved configuration, task, options and code identity, so the
    same id is the same computation: its catalogue row is copied (pointing at the other
    study's HDF5 file) instead of computing it again (Figs. 3.5 and 3.6 share every network,
    Figs. 4.2 and 4.3 too). Unreadable catalogues are skipped, never modified."""
    from semiflex.catalogue import Catalogue
    from semiflex.errors import InputError

    want = {r.id: r for r in study.runs if r.id not in done}
    adopted: set = set()
    if not want:
        return adopted
    for other in sorted(results_dir.glob("*/catalogue.sqlite")):
        if other.parent.name == study.name:
            continue
        try:
            with Catalogue(other) as oc:
                rows = [r for r in oc.rows() if r["id"] in want and r["id"] not in adopted]
        except InputError:
            continue
        for row in rows:
            if row["status"] != "done" or not row["h5"] or not Path(row["h5"]).exists():
                continue
            r = want[row["id"]]
            cat.record(row["id"], study.name, r.point, {"config": r.config, "task": r.task,
                                                        "options": r.task_options},
                       "done", metrics=row["metrics"], wall_s=row["wall_s"], h5=row["h5"])
            adopted.add(row["id"])
    return adopted


def run_study(study: Study, results_dir: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, progress: ProgressCallback | None = None) -> RunStats:
    """Run every unfinished run of ``study``; record each in the catalogue as it completes.

    ``progress`` (:mod:`semiflex.progress`) gets stage ``"study"`` as each run ends: done = runs
    finished (the skipped ones included) of ``len(study.runs)``, info ``study``, ``id``,
    ``status`` ("done" | "failed") and ``record`` (the run's record dict).

    ``scheduler`` = "tcp://host:port" sends the runs to an existing Dask distributed cluster
    (retried elsewhere if a worker dies); otherwise a local process pool of ``workers``
    (default: number of CPUs; 1 = in this process).
    """
    from semiflex.catalogue import Catalogue

    root = Path(results_dir) / study.name
    runs_dir = root / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    cat = Catalogue(root / "catalogue.sqlite")
    t0 = time.perf_counter()
    try:
        done = cat.finished_ids(study.name)
        done |= _adopt_from_other_studies(study, Path(results_dir), cat, done)
        todo = [r for r in study.runs if r.id not in done]
        stats = RunStats(total=len(study.runs), skipped=len(study.runs) - len(todo))
        by_id = {r.id: r for r in todo}

        def finish(rec: dict) -> None:
            r = by_id[rec["id"]]
            cat.record(rec["id"], study.name, r.point, {"config": r.config, "task": r.task,
                                                        "options": r.task_options},
                       rec["status"], reason=rec["reason"], metrics=rec["metrics"], wall_s=rec["wall_s"],
                       h5=rec["h5"])
            if rec["status"] == "done":
                stats.done += 1
            else:
                stats.failed += 1
                stats.failures.append((r.point, rec["reason"]))
            report(progress, "study", stats.skipped + stats.done + stats.failed, stats.total,
                   study=study.name, id=rec["id"], status=rec["status"], record=rec)

        payloads = [_as_dict(r) for r in todo]
        if not payloads:
            return stats
        if scheduler:
            from distributed import Client, as_completed

            with Client(scheduler, timeout="30s") as client:
                futs = client.map(run_task, payloads, out_dir=str(runs_dir), pure=False, retries=3,
                                  key=[f"semiflex-run-{p['id']}" for p in payloads])
                for fut in as_completed(futs):
                    finish(fut.result())
        elif (workers or os.cpu_count() or 1) <= 1:
            for p in payloads:
                finish(run_task(p, str(runs_dir)))
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers or os.cpu_count(), mp_context=ctx,
                                     initializer=_pool_worker_init, initargs=(os.getpid(),)) as ex:
                futs = [ex.submit(run_task, p, str(runs_dir)) for p in payloads]
                try:
                    for fut in cf_completed(futs):
                        finish(fut.result())
                except BaseException:
                    # an error (disk full, catalogue locked, …) or Ctrl-C: the runs not yet
                    # started are dropped rather than all run to completion first
                    ex.shutdown(wait=True, cancel_futures=True)
                    raise
        return stats
    finally:
        stats_wall = time.perf_counter() - t0
        cat.close()
        if "stats" in locals():
            stats.wall_s = stats_wall


def _pool_worker_init(parent_pid: int) -> None:
    """Initializer of the local pool's worker processes: they exit when the study's driver
    process dies (also by SIGKILL), so a killed study leaves no workers computing for nobody
    (and the multiprocessing resource tracker, whose pipe the workers hold, exits with them).

    On Linux the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``; the
    pool's processes are started from the thread that runs :func:`run_study`, which lives as
    long as the pool). Everywhere a daemon thread also polls ``os.getppid()`` every 0.5 s —
    the parent's death reparents the worker — for platforms without prctl."""
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="semiflex-parent-watch", daemon=True).start()


def _params_key(config: dict, task: str, options: dict) -> str:
    return json.dumps({"config": config, "task": task, "options": options}, sort_keys=True, default=str)


def study_table(study: Study, results_dir: str | Path, *, any_code: bool = False):
    """DataFrame of this study's runs (only runs of this preset; columns as
    :meth:`semiflex.catalogue.Catalogue.dataframe`).

    Default: the runs of the current code (their ids hash the code identity). ``any_code``:
    every run of this preset's configurations whatever code computed it, matched by
    configuration, task and options; where several code versions computed the same run, the
    one finished last. Its ``code`` column says which code each row is from (a report of such a
    table must name them: :func:`semiflex.reproduction.reproduction_markdown` does)."""
    from semiflex.catalogue import Catalogue

    with Catalogue(Path(results_dir) / study.name / "catalogue.sqlite") as cat:
        df = cat.dataframe(study.name)
        rows = cat.rows(study.name) if any_code else []
    if not len(df):
        return df
    if not any_code:
        return df[df["id"].isin({r.id for r in study.runs})]
    want = {_params_key(r.config, r.task, r.task_options) for r in study.runs}
    best: dict = {}
    for row in rows:
        p = row["params"]
        key = _params_key(p.get("config"), p.get("task"), p.get("options"))
        if key in want and (key not in best or (row["finished"] or 0) > (best[key]["finished"] or 0)):
            best[key] = row
    return df[df["id"].isin({r["id"] for r in best.values()})]
