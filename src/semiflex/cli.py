"""The ``semiflex`` command. The only module that prints.

    semiflex generate CONFIG.toml -o net.h5 [--json]
    semiflex show CONFIG.toml|net.json|net.h5 -o net.png
    semiflex shear CONFIG.toml|net.json|net.h5 [--strain γ] [--method linear|newton|lbfgsb] [--json]
    semiflex rheology CONFIG.toml [--omega ω … | lo:hi:n] [--amplitude a] [--control strain|stress] [--plot F] [--json]
    semiflex converge CONFIG.toml [--tol 0.01] [--max-levels 5] [--max-dof 2e6] [--json]
    semiflex demo [-o demo.png] [--json]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import numbers
import os
import re
import sys
import time
import warnings
from pathlib import Path

from semiflex.jsonio import plain
from semiflex.units import modulus_unit
from semiflex.errors import InputError, ModelWarning, NotRigidError, OutputError, SemiflexError


class _LazyConsole:
    """rich console on stdout, made on first use (a ``--json`` run never pays rich's import);
    when stdout is not a terminal nothing is cut to 80 columns."""

    def __init__(self):
        self._c = None

    def real(self):
        """The rich Console itself (for rich objects that take one, e.g. Progress)."""
        if self._c is None:
            from rich.console import Console

            c = Console(stderr=False, highlight=False)
            if not c.is_terminal:
                c = Console(stderr=False, highlight=False, width=10_000, soft_wrap=True)
            self._c = c
        return self._c

    def __getattr__(self, name):
        return getattr(self.real(), name)


def _console():
    """The command's console (:class:`_LazyConsole`)."""
    return _LazyConsole()


#: how a progress bar names each stage of semiflex.progress
STAGE_LABELS = {"build": "building the network", "response": "linear response", "minimise": "minimising",
                "sweep": "strain steps", "stiffen": "stiffening: points", "kinetics": "creep (simulated time)", "rheology": "frequencies",
                "cycles": "cycles", "integrate": "time steps", "converge": "mesh levels", "study": "runs",
                "reproduce": "reproduce: runs"}
_INFO_HIDDEN = ("record", "level", "step", "study", "id", "method")  # not shown as "key value"


def _info_text(info) -> str:
    """A Progress.info for a bar: its ``step`` text, then the scalar fields as ``key value``."""
    parts = [info["step"]] if isinstance(info.get("step"), str) else []
    for k, v in info.items():
        if k in _INFO_HIDDEN:
            continue
        if isinstance(v, (bool, str, numbers.Integral)):
            parts.append(f"{k} {v}")
        elif isinstance(v, numbers.Real):
            parts.append(f"{k} {float(v):.3g}")
    return ", ".join(parts)


def _progress_bars(args):
    """A context manager giving the callback that shows :mod:`semiflex.progress` reports as
    bars (:class:`_ProgressBars`), or None — with ``--json``, or when stdout or stderr is not a
    terminal: piped or redirected output gets no bars and no escape codes."""
    import contextlib

    if getattr(args, "json", False) or not (sys.stdout.isatty() and sys.stderr.isatty()):
        return contextlib.nullcontext(None)
    return _ProgressBars(_console().real())


class _ProgressBars:
    """One rich bar per stage of :mod:`semiflex.progress` reports, with the count, the elapsed
    and remaining time and the report's info, drawn on the terminal above nothing: the bars
    are removed when the command ends (its result is printed after). Updates of one stage are
    drawn at most every MIN_INTERVAL s; a stage whose ``done`` goes back (the next strain,
    frequency or study) restarts its bar."""

    MIN_INTERVAL = 0.1

    def __init__(self, console):
        from rich.progress import BarColumn, Progress, ProgressColumn, TextColumn
        from rich.text import Text

        def hms(s: float) -> str:
            s = int(max(0.0, s))
            return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"

        class Times(ProgressColumn):
            """elapsed, and the remaining time where the total is known and a rate measured"""

            def render(self, task):
                rem = task.time_remaining if task.total is not None else None
                return Text(f"{hms(task.elapsed or 0.0)}" + (f", {hms(rem)} left" if rem is not None else ""),
                            style="progress.elapsed")

        self._bars = Progress(TextColumn("[bold]{task.description}"), BarColumn(bar_width=24),
                              TextColumn("{task.fields[count]}"), Times(), TextColumn("{task.fields[info]}"),
                              console=console, transient=True)
        self._tasks: dict = {}  # (stage, study) → [task id, last done, time of the last drawn update]

    def __enter__(self):
        self._bars.__enter__()
        return self

    def __exit__(self, *exc):
        return self._bars.__exit__(*exc)

    def __call__(self, p) -> None:
        key = (p.stage, p.info.get("study"))
        now = time.monotonic()
        label = f"{p.info['study']}: runs" if p.stage == "study" and p.info.get("study") else \
            STAGE_LABELS.get(p.stage, p.stage)
        if p.total is None:
            count = f"{p.done:.4g}"
        else:
            count = f"{p.done:.4g}/{p.total:.4g}" if isinstance(p.done, float) else f"{p.done}/{p.total}"
        fields = {"count": count, "info": _info_text(p.info)}
        entry = self._tasks.get(key)
        if entry is None:
            tid = self._bars.add_task(label, total=p.total, completed=p.done, visible=p.done != p.total, **fields)
            self._tasks[key] = [tid, p.done, now]
            return
        tid, last, when = entry
        if p.done < last:  # the stage started again
            self._bars.reset(tid, total=p.total, completed=p.done, visible=True, **fields)
        elif now - when < self.MIN_INTERVAL and p.done != p.total:
            entry[1] = p.done
            return
        else:  # a finished stage leaves the display (until it starts again)
            self._bars.update(tid, total=p.total, completed=p.done, visible=p.done != p.total, **fields)
        entry[1], entry[2] = p.done, now


def _tee(*callbacks):
    """One progress callback that calls each of ``callbacks`` that is not None (None if none is)."""
    cbs = [c for c in callbacks if c is not None]
    if not cbs:
        return None

    def cb(p):
        for c in cbs:
            c(p)
    return cb


def _is_float(v) -> bool:
    """A float or numpy float (not an int, numpy int or bool); no numpy import needed."""
    return isinstance(v, numbers.Real) and not isinstance(v, numbers.Integral)


def _num(v, fmt: str, console) -> str:
    """A number for a table: formatted with ``fmt`` on a terminal, full precision (repr) when
    the output is piped or redirected (a table is then data, not a view)."""
    if _is_float(v) and not console.is_terminal:
        return repr(float(v))
    return format(v, fmt) if isinstance(v, numbers.Real) else str(v)


NETWORK_FORMATS = ("a TOML configuration (.toml), a semiflex-filaments JSON (.json) or an HDF5 "
                   "network (.h5, .hdf5)")


def _network_format(p: Path) -> str:
    """"toml", "json" or "hdf5": by the extension, else by the content (HDF5 signature, a JSON
    object); anything else is an InputError naming the file and the formats taken."""
    ext = p.suffix.lower()
    if ext in (".h5", ".hdf5"):
        return "hdf5"
    if ext in (".json", ".toml"):
        return ext[1:]
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror}") from None
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "hdf5"
    if head.lstrip().startswith(b"{"):
        return "json"
    raise InputError(f"{p}: unknown network format (extension {ext or 'none'!r}, content neither HDF5 "
                     f"nor a JSON object); give {NETWORK_FORMATS}")


def _load(path: str, progress=None):
    """Network, build-report dict and TOML document (None for a file that is not a TOML
    configuration) from any of :data:`NETWORK_FORMATS`; ``progress`` sees the build of a TOML one."""
    p = Path(path)
    kind = _network_format(p)
    if kind == "json":
        from semiflex.io import build_from_json

        try:
            net, rep = build_from_json(p)
        except InputError as exc:  # the build's own checks (e.g. ℓ_b/ℓ_c) do not know the file
            raise (exc if str(p) in str(exc) else InputError(f"{p}: {exc}")) from None
        _check_ranges(net, rep.to_dict(), p)
        return net, rep.to_dict(), None
    if kind == "hdf5":
        from semiflex import store  # h5py: only for a stored network

        net = store.load_network(p)
        rep = store.load_report(p)
        if rep is None:
            raise SemiflexError(f"{p} has no build report; regenerate it with `semiflex generate`")
        _check_ranges(net, rep, p)
        return net, rep, None
    from semiflex.config import load_config  # the builders: only for a configuration

    spec, doc = load_config(p)
    net, rep = _build(spec, p, progress)
    return net, rep, doc


def _build(spec, path, progress=None):
    """(network, report dict) of a configuration's spec, an InputError naming the file ``path``."""
    from semiflex.generate import build_from_spec

    try:
        return build_from_spec(spec, progress=progress)
    except InputError as exc:  # checks that need the crossings (ℓ_b/ℓ_c) do not know the file
        raise (exc if str(path) in str(exc) else InputError(f"{path}: {exc}")) from None


def _random_spec(spec, command: str) -> None:
    """InputError unless ``spec`` describes a random network, planar or of 3D rods (creep: a
    [lattice] has no labile crosslinks)."""
    from semiflex.generate import NetworkSpec

    if not isinstance(spec, NetworkSpec):
        raise InputError(f"`semiflex {command}` needs a random network configuration, not a [lattice]")


def _check_ranges(net, rep: dict, p) -> None:
    """A stored (HDF5) or described (JSON) network obeys the physical ranges of a built one
    (semiflex.limits): box sides, and ℓ_b/ℓ_c with the report's ℓ_c (species are checked
    when they are read)."""
    from semiflex import limits

    try:
        limits.check("box_side", net.box.Lx, "box.Lx")
        limits.check("box_side", net.box.Ly, "box.Ly")
        limits.check_lb_over_lc(net.species, rep["l_c"], "report")
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None


def _distinct(inp, out, what: str) -> None:
    """Refuse to write a result over the input it is made from."""
    if out is not None and Path(out).resolve() == Path(inp).resolve():
        raise InputError(f"the {what} {out} is the input file itself; choose another path")


def _task_name(text: str) -> str:
    """argparse type: a task of the study registry (imported only when `semiflex task` is parsed,
    so that the name is checked before the configuration file)."""
    from semiflex.study_tasks import TASKS

    if text not in TASKS:
        raise argparse.ArgumentTypeError(f"unknown task {text!r}; the tasks: {', '.join(TASKS)}")
    return text


def _int_in(lo: int, hi: int):
    """argparse type: an integer in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must lie in [{lo}, {hi}], got {v}")
        return v
    return parse


def _generate_summary(net, rep: dict) -> dict:
    import numpy as np

    from semiflex.affine import L_over_lambda, l_c_theory, matrix_l_c, measured_L_over_lc, network_kind

    sp = net.species[0]
    lct, eq = l_c_theory(net)
    lc_m = matrix_l_c(net, rep)  # the matrix's own ℓ_c where there are several species (Ch. 4)
    kind = network_kind(net)
    if kind == "lattice":
        S_target = float("nan")
    elif net.box.dim == 3:
        S_target = float((net.meta or {}).get("S", 0.0))
    else:
        S_target = sp.orientation.order_parameter
    fil_sp = np.asarray(net.filament_species)
    counts = rep.get("counts_by_species") or {s.name: int(np.sum(fil_sp == i)) for i, s in enumerate(net.species)}
    return {
        "dim": net.box.dim, "kind": kind,
        "n_filaments": net.n_filaments, "n_crosslinks": net.n_crosslinks, "n_nodes": net.n_nodes,
        "n_dof": net.n_dof, "n_placed": rep.get("n_placed", rep.get("filaments")), "l_c": rep["l_c"],
        "l_c_network": rep["l_c_network"], "l_c_theory": lct, "l_c_theory_formula": eq,
        "L_over_l_c": measured_L_over_lc(net, lc_m), "L_over_lambda": L_over_lambda(net, lc_m),
        "S": rep.get("S_measured", float("nan")), "S_target": S_target,
        "crosslinks_per_filament": rep.get("crosslinks_per_filament", 2.0 * net.n_crosslinks / max(1, net.n_filaments)),
        "removed": rep.get("removed", {k: rep[k] for k in ("filaments_lt2_crosslinks", "filaments_nonspanning",
                                                            "clusters_nonspanning") if k in rep}),
        "counts_by_species": counts,
    }


def _print_table(title: str, rows: dict, console) -> None:
    from rich.table import Table

    t = Table(title=title, show_header=False)
    if not console.is_terminal:  # piped: plain "key: value" lines, every digit kept
        console.print(title)
        for k, v in rows.items():
            console.print(f"{k}: {repr(float(v)) if _is_float(v) else v}")
        return
    for k, v in rows.items():
        if isinstance(v, float):
            v = f"{v:.6g}"
        t.add_row(str(k), str(v))
    console.print(t)


def cmd_generate(args) -> int:
    from semiflex import store
    from semiflex.generate import build_from_spec
    from semiflex.config import load_config

    _distinct(args.config, args.output, "output")
    spec, _ = load_config(args.config)
    t0 = time.perf_counter()
    with _progress_bars(args) as bars:
        net, rep = build_from_spec(spec, progress=bars)
    summary = _generate_summary(net, rep)
    summary["wall_s"] = time.perf_counter() - t0
    if args.output:
        store.save_network(args.output, net, report=rep)
        summary["output"] = str(args.output)
    if args.json:
        print(json.dumps(plain(summary)))
    else:
        _print_table(f"network from {args.config}", summary, _console())
    return 0


def cmd_show(args) -> int:
    import numpy as np

    from semiflex.viz.figures import plot_network, save_figure

    out = {"output": str(args.output)}
    with _progress_bars(args) as bars:
        net, rep, _ = _load(args.network, progress=bars)
        if args.displacement:  # the non-affine field per unit strain of the exact linear response
            from semiflex.energy.model import EnergyModel
            from semiflex.solve.response import linear_response

            from semiflex.protocols.measure import require_rigid

            model = EnergyModel(net)
            lr = linear_response(model, progress=bars)
            require_rigid(model, lr, "the non-affine displacement field")
            u = lr.nonaffine_per_strain
            du = u - u.mean(axis=0)  # μm per unit strain, without the rigid translation
            out.update(G=lr.G, nonaffine_rms=float(np.sqrt(np.mean(np.sum(du * du, axis=1)))))
    if args.displacement and net.box.dim == 3:
        from semiflex.viz.figures import plot_displacement_field_3d

        fig = plot_displacement_field_3d(net, u)
    elif args.displacement:
        from semiflex.viz.analysis import plot_displacement_field

        fig = plot_displacement_field(net, u, per_unit_strain=True)
    elif net.box.dim == 3:
        from semiflex.viz.figures import plot_network_3d

        fig = plot_network_3d(net)
    else:
        fig = plot_network(net)
    save_figure(fig, args.output)
    if not args.json:
        _console().print(f"wrote {args.output}")
    else:
        print(json.dumps(plain(out)))
    return 0


def _shear(net, rep, method, strain, bars=None, max_time=None):
    """measure_shear with a wall-clock limit (``max_time`` s: the minimiser is stopped and the
    unconverged run refused, never reported); ``bars``: the progress display (or None)."""
    from semiflex.protocols.measure import measure_shear

    t0 = time.perf_counter()
    state = {"it": 0}

    class _TimeUp(SemiflexError):
        pass

    def limit(p):
        if p.stage != "minimise" or p.total is not None:  # total set: the last report, the run has ended
            return
        state["it"] += 1
        if time.perf_counter() - t0 > max_time:
            # scipy's L-BFGS-B stops on StopIteration (an unconverged result, refused below);
            # the Newton loop is left by an exception
            raise StopIteration if method == "lbfgsb" else _TimeUp("time limit")

    progress = _tee(limit if max_time is not None else None, bars)
    try:
        return measure_shear(net, rep, method=method, strain=strain, progress=progress)
    except SemiflexError as exc:
        if max_time is not None and time.perf_counter() - t0 > max_time:
            raise SemiflexError(f"stopped at --max-time {max_time:g} s after {state['it']} iterations, "
                                f"unconverged, so no modulus is reported ({exc})") from None
        raise


LBFGSB_WARN_DOF = 20_000  # above this, L-BFGS-B takes minutes (not converged in 150 s at 1e5 DOF)


def _warn_slow_method(method: str, n_dof: int) -> None:
    if method == "lbfgsb" and n_dof > LBFGSB_WARN_DOF:
        print(f"semiflex: warning: L-BFGS-B on {n_dof} DOF will likely take more than a minute "
              f"(measured: not converged after 150 s at 1e5 DOF, docs/results.md); --method linear gives "
              f"the exact G in about {max(0.1, n_dof / 1e5):.1g} s; --max-time limits the run",
              file=sys.stderr)


def _not_rigid(exc, as_json: bool, console) -> int:
    """G = 0 with the reason: the answer for a network without rigid spanning cluster."""
    if as_json:
        print(json.dumps({"G": 0.0, "rigid": False, "converged": True, "message": str(exc)}))
    else:
        console.print(f"[yellow]G = 0[/]: {exc}")
    return 0


def cmd_shear(args) -> int:
    console = _console()
    if args.max_time is not None and not args.max_time > 0:
        raise InputError(f"--max-time must be a positive number of seconds, got {args.max_time}")
    with _progress_bars(args) as bars:
        try:
            net, rep, doc = _load(args.network, progress=bars)
        except NotRigidError as exc:  # no spanning cluster
            return _not_rigid(exc, args.json, console)
        shear_cfg = {}
        if doc is not None:  # a configuration (a stored network has no [shear] table)
            from semiflex.config import shear_table

            shear_cfg = shear_table(doc)  # already checked by load_config; the same one rule
        method = args.method or shear_cfg.get("method", "linear")
        strain = args.strain if args.strain is not None else shear_cfg.get("strain", 1e-3)
        _warn_slow_method(method, net.n_dof)
        try:
            s = _shear(net, rep, method, strain, bars, args.max_time)
        except NotRigidError as exc:  # spans the box, but E_uu is singular: floppy modes
            return _not_rigid(exc, args.json, console)
    out = s.to_dict()
    out["rigid"] = not out.get("floppy", False)
    # the mesh the modulus belongs to (a coarsened one moves G by percents: docs/results_mesh.md),
    # as the builder recorded it (configurations, filament JSON, lattices, rods; stored networks keep it)
    mesh = (net.meta or {}).get("discretization")
    if mesh is not None:
        out["discretization"] = mesh
    if not out["rigid"] and not args.json:
        console.print(f"[yellow]G = 0[/]: {out['message']}")
    if args.json:
        print(json.dumps(plain(out)))
    else:
        from semiflex.solve.response import born_has_bending

        kinked = born_has_bending(out.get("G_born"), out.get("G_born_stretch"))
        keys = ["G", "G_affine", "G_over_G_affine", "G_born", *(["G_born_stretch"] if kinked else []),
                "G_affine_formula", "l_c", "l_c_theory",
                "L_over_lambda", "stretch_fraction", "bend_fraction", "crosslink_fraction",
                "n_filaments", "n_crosslinks", "n_dof", "method", "strain", "converged", "residual",
                "backend", "wall_s"]
        unit = modulus_unit(out.get("dim", 2))
        rows = {k: out[k] for k in ["dim"] + keys}
        if mesh is not None:  # max_segment in μm, the ℓ_b rule in units of ℓ_b (docs/formats.md)
            rows["discretization"] = ", ".join(f"{k} = {'none' if v is None else v}" for k, v in mesh.items())
        _print_table(f"shear (moduli in {unit}, lengths in μm)", rows, console)
        if kinked:
            console.print("[yellow]note[/]: the reference is kinked, so G_born includes the affine bending of the "
                          "kinks, which grows as the mesh is refined; G_born_stretch (stretching and crosslinks) "
                          "is the mesh-converged affine modulus")
    return 0


#: exit status of a sweep that ended before its last point (the points reached are written)
EXIT_PARTIAL = 3


def cmd_stiffen(args) -> int:
    """Nonlinear shear: K(γ), σ(γ), normal stresses by continuation (issue 19)."""
    import numpy as np

    from semiflex import limits
    from semiflex.energy.model import EnergyModel
    from semiflex.protocols import stiffen

    console = _console()
    if args.control == "stress" and args.max_stress is None:
        raise InputError("--control stress needs --max-stress (the largest prestress, pN/μm; pN/μm² in 3D)")
    if args.control == "stress" and args.max_strain is not None:  # was ignored: γ went past it
        raise InputError("--max-strain is for strain control; a stress-controlled sweep ends at --max-stress")
    max_strain = 1.0 if args.max_strain is None else args.max_strain
    with _progress_bars(args) as bars:
        try:
            net, rep, _ = _load(args.network, progress=bars)
        except NotRigidError as exc:
            return _not_rigid(exc, args.json, console)
        limits.check_lb_over_lc(net.species, rep["l_c"], "build report")
        model = EnergyModel(net)
        try:
            if args.control == "strain":
                curve = stiffen.strain_stiffening(
                    model, stiffen.strain_grid(max_strain, args.points, args.spacing),
                    max_stress=args.max_stress, keep_states=args.critical, progress=bars)
            else:
                curve = stiffen.prestress_sweep(model, stiffen.grid(args.max_stress, args.points, args.spacing),
                                                progress=bars)
        except NotRigidError as exc:
            return _not_rigid(exc, args.json, console)
        even = None
        if args.symmetric:
            if args.control != "strain":
                raise InputError("--symmetric needs a strain-controlled sweep")
            minus = stiffen.strain_stiffening(model, -curve.gamma, progress=bars)
            even = stiffen.even_normal_stress(curve, minus)
        crit = None
        if args.critical:
            if args.control != "strain":
                raise InputError("--critical needs a strain-controlled sweep")
            crit = stiffen.critical_strain(model, curve)
    out = curve.to_dict()
    out["network"] = str(args.network)
    if crit is not None:
        out["critical_strain"] = crit.to_dict()
    if even is not None:
        out["even"] = {k: v.tolist() for k, v in even.items()}
    csv_path = args.csv or (str(Path(args.output).with_suffix(".csv")) if args.output else None)
    if csv_path:
        from semiflex.atomic import atomic_write_text

        atomic_write_text(csv_path, curve.csv_text())
        out["csv"] = csv_path
    if args.output:
        from semiflex.viz.figures import save_figure
        from semiflex.viz.nonlinear import plot_stiffening

        save_figure(plot_stiffening(curve, title=f"{Path(args.network).name}: {curve.n_dof} DOF", critical=crit,
                                    even=even), args.output)
        out["output"] = str(args.output)
    if args.json:
        print(json.dumps(plain(out)))
    else:
        from rich.table import Table

        unit = modulus_unit(net.box.dim)
        t = Table(title=f"{curve.control}-controlled shear (σ, K in {unit}; G0 = {curve.G0:.5g} {unit})")
        for c in ("γ", "σ", "K", "K/G0", "σ_yy/σ_xy", "stretch share of K"):
            t.add_column(c, justify="right")
        for i in range(curve.gamma.size):
            sxy = curve.sigma[i]
            t.add_row(f"{curve.gamma[i]:.4g}", f"{sxy:.4g}", f"{curve.K[i]:.4g}", f"{curve.K[i] / curve.G0:.4g}",
                      f"{curve.sigma_yy[i] / sxy:.3g}" if sxy else "–",
                      f"{curve.K_parts.get('stretch', np.zeros(curve.gamma.size))[i]:.3f}")
        console.print(t)
        summary = {k: out[k] for k in ("G0", "converged", "n_dof", "substeps", "rejected", "snaps", "wall_s")}
        if crit is not None:
            summary.update(gamma_c=crit.gamma_c, exponent_f=crit.exponent, f_stderr=crit.exponent_stderr)
        for k in ("csv", "output"):
            if k in out:
                summary[k] = out[k]
        _print_table("stiffen", summary, console)
    if not curve.converged:
        print(f"semiflex: warning: the sweep ended at γ = {curve.gamma[-1] if curve.gamma.size else 0:.4g} before its "
              f"last point: {curve.stop_reason}", file=sys.stderr)
        return EXIT_PARTIAL
    return 0


def _task_options(pairs) -> dict:
    """``--option KEY=VALUE`` pairs as a task-options table: each VALUE is read as a TOML value
    (``0.05``, ``true``, ``[0.001, 0.002]``, ``"log"``), and a bare word that is not one
    (``linear``) as that string; the task's schema then checks names, types and bounds."""
    import tomllib

    out: dict = {}
    for item in pairs or ():
        key, sep, val = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"--option needs KEY=VALUE, got {item!r}")
        if key in out:
            raise InputError(f"--option {key} is given twice")
        try:
            out[key] = tomllib.loads(f"v = {val.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = val.strip()
    return out


def cmd_task(args) -> int:
    """One registered study task (semiflex.study_tasks.TASKS) on one configuration, outside a
    study: the metrics a study run of that task would store."""
    from semiflex.config import load_config
    from semiflex.provenance import provenance, study_code_identity
    from semiflex.study_tasks import TASKS

    task = TASKS[args.name]  # the name is checked when the arguments are parsed (_task_name)
    opts = task.parse_options(_task_options(args.option), where="--option")
    spec, _ = load_config(Path(args.config))
    task.check_spec(spec)
    t0 = time.perf_counter()
    net = rep = None
    with _progress_bars(args) as bars:
        if task.builds_network:
            net, rep = _build(spec, args.config, bars)
        metrics = task.check_result(task.run(net, rep, spec, opts))
    out = {"task": task.name, "config": str(args.config), "task_options": opts, **metrics,
           "wall_s": time.perf_counter() - t0, "provenance": provenance(study_code_sha256=study_code_identity())}
    if args.json:
        print(json.dumps(plain(out)))
        return 0
    scalars = {k: v for k, v in out.items() if not isinstance(v, (dict, list, tuple)) and v is not None}
    _print_table(f"semiflex task {task.name}: {args.config} (lists: --json)", scalars, _console())
    return 0


def cmd_converge(args) -> int:
    """Refine the mesh of one network until G changes by less than --tol; print the table."""
    from rich.table import Table

    from semiflex.config import load_config
    from semiflex.protocols.converge import converge_mesh

    if Path(args.config).suffix.lower() != ".toml":
        raise InputError(f"semiflex converge needs a TOML config (it rebuilds the network at every mesh), "
                         f"got {args.config}")
    spec, _ = load_config(args.config)
    from semiflex.generate import NetworkSpec

    if not isinstance(spec, NetworkSpec):
        raise InputError("`semiflex converge` needs a random network configuration, not a [lattice] "
                         "(a lattice has one element per bond: nothing to refine)")
    console = _console()
    unit = modulus_unit(spec.box.dim)

    def level_line(p):
        if p.stage == "converge" and not args.json:
            lv = p.info["level"]
            console.print(f"  level {lv.level}: {lv.describe()}, {lv.n_dof} DOF, G = {lv.G:.6g} {unit} "
                          f"({lv.wall_s:.2f} s)")
    try:
        with _progress_bars(args) as bars:
            res = converge_mesh(spec, tol=args.tol, max_levels=args.max_levels, max_dof=args.max_dof,
                                progress=_tee(level_line, bars))
    except NotRigidError as exc:
        return _not_rigid(exc, args.json, console)
    if args.json:
        print(json.dumps(plain({"config": str(args.config), **res.to_dict()})))
        return 0
    lam = "" if math.isnan(res.L_over_lambda) else f", L/λ = {res.L_over_lambda:.3g}"
    t = Table(title=f"mesh convergence of G, {args.config} ({res.crosslink_mode}{lam})")
    for col in ("level", "mesh", "DOF", f"G ({unit})", "|ΔG|/G", "G/G∞ − 1", "wall (s)"):
        t.add_column(col, justify="left" if col == "mesh" else "right")
    for lv in res.levels:
        t.add_row(str(lv.level), lv.describe(), str(lv.n_dof), f"{lv.G:.6g}",
                  "" if math.isnan(lv.rel_change) else f"{lv.rel_change:.2e}",
                  "" if math.isnan(lv.error_vs_extrapolated) else f"{100 * lv.error_vs_extrapolated:+.2f} %",
                  f"{lv.wall_s:.2f}")
    console.print(t)
    how = "observed" if res.order_observed else "nominal"
    console.print(f"{res.reason}; G∞ ≈ {res.G_extrapolated:.6g} {unit} (Richardson, error ∝ h^{res.order:.2g}, "
                  f"{how} order), the configured mesh is {100 * res.error_first:.2f} % off")
    if res.error_first > res.tol:  # "converged" is the refinement's; the configuration's own G is not
        console.print(f"[bold]the configured mesh is not converged to --tol {res.tol:g}[/]: its G is "
                      f"{100 * res.error_first:.2f} % off G∞; use the mesh of level {_first_within(res)} "
                      "(the table's mesh column; --json gives its \\[discretization] keys)")
    return 0


def _first_within(res) -> str:
    """The first level of a convergence table whose G is within tol of G∞ ('none' if none is)."""
    ok = [lv.level for lv in res.levels if abs(lv.error_vs_extrapolated) <= res.tol]
    return str(ok[0]) if ok else "none"


def cmd_demo(args) -> int:
    """Build a network near the affine/non-affine crossover, shear it, draw the energy map;
    each stage is announced, and its result and wall time printed when it ends (not with --json)."""
    from semiflex import Box, Monodisperse, Species
    from semiflex.box import simple_shear
    from semiflex.generate import Density, NetworkSpec, build_network
    from semiflex.energy.model import EnergyModel
    from semiflex.viz.figures import plot_energy_map, save_figure
    from semiflex.protocols.measure import measure_shear
    from semiflex.protocols.shear import check_strain, strain_sweep

    if check_strain(args.strain) == 0:
        raise InputError("--strain must be non-zero (G from the Newton energy is 2E/(Aγ²))")
    console = _console()
    sp = Species.from_bending_length("F-actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    spec = NetworkSpec(Box.square(args.box), (sp,), (Density(L_over_lambda=args.L_over_lambda),), seed=args.seed)
    gam = args.strain
    t0 = time.perf_counter()
    clock = [t0]

    def stage(k: int, what: str) -> None:
        if not args.json:
            console.print(f"demo [{k}/4] {what}…")
        clock[0] = time.perf_counter()

    def done(result: str) -> None:
        if not args.json:
            console.print(f"        {result} ({time.perf_counter() - clock[0]:.1f} s)")

    with _progress_bars(args) as bars:
        stage(1, f"build: 2 μm F-actin-like filaments in a {args.box:g} μm box at L/λ = {args.L_over_lambda:g}")
        net, rep = build_network(spec, progress=bars)
        done(f"{net.n_filaments} filaments, {net.n_crosslinks} crosslinks, {net.n_nodes} nodes")
        stage(2, "response: exact linear response (one sparse factorisation)")
        model = EnergyModel(net)
        lin = measure_shear(net, rep.to_dict(), method="linear", model=model, progress=bars)
        done(f"G = {lin.G:.4g} pN/μm, G/G_affine = {lin.G_over_G_affine:.2f}, {lin.backend}")
        stage(3, f"shear: Newton equilibrium at γ = {gam:g} (finite strain)")
        sweep = strain_sweep(model, [gam], method="newton", progress=bars)
        sweep.require_converged()
        G_newton = 2 * sweep.energy[-1] / (model.area * gam**2)
        done(f"G from the energy = {G_newton:.4g} pN/μm, {sweep.steps[-1].iterations} iterations")
        stage(4, f"figure: energy partition of the deformed network → {args.output}")
        F = simple_shear(gam)
        per = model.term_energies(sweep.states[-1], F)
        fig = plot_energy_map(net, model, sweep.states[-1], F, per,
                              title=f"L/λ = {lin.L_over_lambda:.1f}, deformed at γ = {gam:g} (Newton)\n"
                                    f"linear response: G/G_affine = {lin.G_over_G_affine:.2f}, "
                                    f"{100 * lin.stretch_fraction:.0f} % of the energy in stretching")
        save_figure(fig, args.output)
        done(f"{len(net.segments[0])} segments drawn")
    out = lin.to_dict()
    out.update({"G_newton": G_newton, "newton_strain": gam, "newton_converged": sweep.converged,
                "figure": str(args.output), "wall_s": time.perf_counter() - t0})
    if args.json:
        print(json.dumps(plain(out)))
    else:
        keys = ["G", "G_newton", "G_affine", "G_over_G_affine", "G_born", "L_over_lambda", "l_c", "l_c_theory",
                "stretch_fraction", "bend_fraction", "n_filaments", "n_crosslinks", "n_dof", "backend", "wall_s"]
        _print_table("semiflex demo: F-actin-like Mikado network (pN/μm, μm)", {k: out[k] for k in keys}, console)
        console.print(f"figure written to [bold]{args.output}[/]")
    return 0


#: the options of `semiflex analyze` that belong to some analyses only (the rest apply to all)
_ANALYZE_OPTIONS = {"zero_stretch": ("partition",), "strains": ("buckling",), "species": ("nonaffinity", "map"),
                    "density_species": ("map",)}


def cmd_analyze(args) -> int:
    """Deformation analyses of a network at linear response (or between two strains)."""
    from semiflex.energy.model import EnergyModel
    from semiflex.viz.figures import save_figure
    from semiflex.solve.response import linear_response

    for opt, whats in _ANALYZE_OPTIONS.items():  # an option of another analysis is refused, not dropped
        if getattr(args, opt) is not None and args.what not in whats:
            raise InputError(f"--{opt.replace('_', '-')} applies to --what {' or '.join(whats)}, not {args.what}")
    net, rep, _ = _load(args.network)
    m = EnergyModel(net)
    out: dict = {"what": args.what, "output": str(args.output)}
    if args.what == "partition" and args.zero_stretch:
        from semiflex.analysis.partition import zero_stretch_model

        m = zero_stretch_model(net, args.zero_stretch)
        out["zero_stretch"] = args.zero_stretch
    lr = linear_response(m)
    from semiflex.protocols.measure import require_rigid

    require_rigid(m, lr, f"the {args.what} analysis")  # a floppy network's field is round-off
    v = lr.nonaffine_per_strain
    out["G"] = lr.G
    if args.what == "nonaffinity":
        from semiflex.analysis.nonaffinity import nonaffinity_linear
        from semiflex.viz.analysis import plot_nonaffinity

        prof = nonaffinity_linear(net, v, seed=args.seed, species=args.species)
        fig = plot_nonaffinity(prof)
        out["profile"] = prof.to_dict() if hasattr(prof, "to_dict") else None
    elif args.what == "map":
        from semiflex.analysis.maps import gamma_map, length_density_map, map_correlation
        from semiflex.viz.analysis import plot_gamma_map

        gm = gamma_map(net, v, linear=True, n_grid=args.grid, species=args.species)
        # 3D: z-slabs, no filament overlay (the correlation below is computed all the same)
        fig = plot_gamma_map(gm, net=net, overlay_species=args.density_species if net.box.dim == 2 else None)
        grids = {"Gamma": gm.values, "n_pairs": gm.n_pairs}
        if args.density_species:
            corr = map_correlation(gm, length_density_map(net, args.density_species, n_grid=args.grid), net.box)
            out["correlation"] = {"pearson": corr.pearson, "ci_low": corr.ci_low, "ci_high": corr.ci_high,
                                  "n_boxes": corr.n}
    elif args.what == "partition":
        from semiflex.analysis.partition import energy_partition_linear
        from semiflex.viz.analysis import plot_partition

        part = energy_partition_linear(net, v, model=m)
        fig = plot_partition(part)
        out["fractions"] = part.fractions() if hasattr(part, "fractions") else None
    else:  # buckling
        from semiflex.analysis.buckling import buckling_map, buckling_map_linear
        from semiflex.box import simple_shear
        from semiflex.viz.analysis import plot_buckling_map

        if args.strains:
            from semiflex.protocols.shear import strain_sweep

            g1, g2 = args.strains
            if not g1 != g2:
                raise InputError(f"--strains needs two different strains (B compares the energy changes "
                                 f"between them), got {g1} and {g2}")
            sw = strain_sweep(m, [g1, g2])
            sw.require_converged()
            D = net.box.dim
            bm = buckling_map(net, m.displacements(sw.states[0]), simple_shear(g1, D),
                              m.displacements(sw.states[1]), simple_shear(g2, D), model=m, n_grid=args.grid)
        else:
            bm = buckling_map_linear(net, v, model=m, n_grid=args.grid)
        fig = plot_buckling_map(bm)
        out["B_total"] = float(bm.B_total)
        grids = {"B": bm.B, "dE_c": bm.dE_c, "dE_tot": bm.dE_tot}
    if args.what in ("map", "buckling"):  # the numbers behind the picture, beside it
        out["data"] = _write_grid_csv(Path(args.output).with_suffix(".csv"), net.box, grids)
    save_figure(fig, args.output)
    if args.json:
        print(json.dumps(plain(out)))
    else:
        _console().print(f"wrote {args.output} (G = {lr.G:.6g} {modulus_unit(net.box.dim)})")
    return 0


def _write_grid_csv(path: Path, box, grids: dict) -> str:
    """Grid maps (map[iy, ix], 3D map[iz, iy, ix], over the reference box) as CSV: one row per
    box with its indices, centre (μm) and every map's value (full precision; empty where NaN)."""
    import csv
    import io
    import itertools

    from semiflex.atomic import atomic_write_text

    first = next(iter(grids.values()))
    shape = first.shape  # (ny, nx) or (nz, ny, nx)
    axes = "xyz"[:len(shape)]
    h = [float(L) / n for L, n in zip(box.lengths, reversed(shape))]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f"i{a}" for a in axes] + [f"{a}_um" for a in axes] + list(grids))
    for idx in itertools.product(*(range(n) for n in shape)):  # C order: x varies fastest
        ijk = idx[::-1]
        vals = [float(g[idx]) for g in grids.values()]
        w.writerow([*ijk, *(repr((i + 0.5) * hk) for i, hk in zip(ijk, h)),
                    *("" if not math.isfinite(v) else repr(v) for v in vals)])
    return atomic_write_text(path, buf.getvalue())


def _creep_checkpoint(args) -> Path:
    """The checkpoint path: --checkpoint, else <--results>/creep/<config stem>.checkpoint.h5
    under the current folder (created), never next to the config (which may be read-only)."""
    if args.checkpoint:
        return Path(args.checkpoint)
    folder = Path(args.results) / "creep"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the checkpoint folder {folder}: {exc.strerror or exc}; "
                          f"choose one with --results or --checkpoint") from None
    return folder / f"{Path(args.config).stem}.checkpoint.h5"


def cmd_creep(args) -> int:
    """Creep and recovery of a network with labile (Bell's-law) crosslinks (Chapter 6)."""
    from semiflex.generate import build_network
    from semiflex.protocols.creep import (creep_config_hash, creep_summary, load_creep_config, resume,
                                          run_creep)

    import dataclasses

    spec, cfg, doc = load_creep_config(args.config)  # validated before anything is written
    _random_spec(spec, "creep")  # planar, or 3D rods joined by central springs
    if args.force is not None:
        cfg = dataclasses.replace(cfg, force=args.force)  # checked like the config's force
    ckpt = _creep_checkpoint(args)
    _distinct(args.config, ckpt, "checkpoint")
    config_hash = creep_config_hash(doc, cfg)
    resuming = bool(args.resume and ckpt.exists())
    t0 = time.perf_counter()
    console = _console()
    if not args.json:
        console.print(f"checkpoint: {ckpt}" + (" (resuming)" if resuming else ""))

    with _progress_bars(args) as bars:
        if resuming:
            res = resume(ckpt, progress=bars, max_steps=args.max_steps, fit_from=cfg.fit_from,
                         tail=cfg.tail, config_hash=config_hash)
        else:
            net, _ = build_network(spec, progress=bars)
            res = run_creep(net, cfg, checkpoint=ckpt, progress=bars, max_steps=args.max_steps,
                            config_hash=config_hash)
    out = creep_summary(res, wall_s=time.perf_counter() - t0)
    out["checkpoint"] = str(ckpt)
    out["resumed"] = resuming
    if args.json:
        print(json.dumps(plain(out)))
    else:
        _print_table("creep (strain dimensionless, force pN, time in units of 1/p_off)",
                     {k: v for k, v in out.items() if not isinstance(v, (dict, list))}, console)
    return 0


def cmd_rheology(args) -> int:
    """Oscillatory rheology G′(ω), G″(ω) with viscous drag (Sec. 7.2), relaxation G(t)."""
    import dataclasses

    from semiflex.generate import build_from_spec
    from semiflex.protocols.rheology import load_rheology_config, run_rheology, validate_omegas

    from semiflex.config import read_toml

    if "rheology" not in read_toml(args.config):
        raise InputError(f"{args.config}: has no [rheology] table, so it does not say what to measure "
                         f"(frequencies, amplitude, drag); copy the table of examples/rheology.toml "
                         f"(a sweep of 7 frequencies takes minutes on 1e4 DOF)")
    spec, cfg = load_rheology_config(args.config)  # any network with permanent crosslinks; labile: planar
    if args.omega:
        cfg = dataclasses.replace(cfg, omegas=validate_omegas(args.omega))
    if args.amplitude is not None:
        if not (math.isfinite(args.amplitude) and args.amplitude != 0):
            raise SemiflexError(f"--amplitude must be a nonzero number, got {args.amplitude}")
        cfg = dataclasses.replace(cfg, amplitude=args.amplitude)
    if args.control is not None:
        cfg = dataclasses.replace(cfg, control=args.control)
    console = _console()
    with _progress_bars(args) as bars:
        net, _ = build_from_spec(spec, progress=bars)
        out = run_rheology(net, cfg, progress=bars)
    pts = out.pop("_points")
    if args.plot:
        from semiflex.viz.dynamics import plot_rheology
        from semiflex.viz.figures import save_figure

        save_figure(plot_rheology({**out, "_points": pts}, title=f"{Path(args.config).name}: {out['n_dof']} DOFs"),
                    args.plot)
        out["plot"] = args.plot
    if args.json:
        print(json.dumps(plain({k: v for k, v in out.items()})))
        return 0
    from rich.table import Table

    t = Table(title=f"oscillatory shear ({cfg.control} control, amplitude {cfg.amplitude:g}); moduli "
                    f"{modulus_unit(net.box.dim)}")
    for c in ("ω rad/s", "G′", "G″", "tan δ", "exact G′", "exact G″", "transient cycles", "wall s"):
        t.add_column(c)
    fd = out.get("frequency_domain")
    for i, p in enumerate(out["points"]):
        ex = (f"{fd['G_storage'][i]:.5g}", f"{fd['G_loss'][i]:.5g}") if fd else ("–", "–")
        t.add_row(f"{p['omega']:.4g}", f"{p['G_storage']:.5g}", f"{p['G_loss']:.5g}", f"{p['tan_delta']:.3g}", *ex,
                  str(p["transient_cycles"]), f"{p['wall_s']:.2f}")
    console.print(t)
    _print_table("rheology", {k: v for k, v in out.items() if not isinstance(v, (dict, list))}, console)
    return 0


STUDIES_DIR = Path(__file__).resolve().parent / "studies"  # package data: works from any install


def _study_path(name: str) -> Path:
    """A path that exists is used as given (relative to the current folder); something that
    looks like a path (a folder part or .toml) must exist; a bare name (``fig3_4``, ``3.4``) is
    looked up among the studies of this installation."""
    p = Path(name).expanduser()
    if p.is_file():
        return p
    if p.exists():
        raise InputError(f"{p}: is not a study file")
    if len(p.parts) > 1 or p.suffix.lower() == ".toml":
        raise InputError(f"{p}: no such study file (from {Path.cwd()})")
    for cand in (STUDIES_DIR / f"{name}.toml", STUDIES_DIR / f"fig{name.replace('.', '_')}.toml"):
        if cand.is_file():
            return cand
    known = ", ".join(sorted(q.stem for q in STUDIES_DIR.glob("fig*.toml")))
    raise InputError(f"no study named {name!r}: give a study file path, or one of {known}")


def cmd_study_run(args) -> int:
    from semiflex.study import load_study, run_study

    study = load_study(_study_path(args.study), args.preset)
    t0 = time.perf_counter()
    with _progress_bars(args) as bars:
        stats = run_study(study, args.results, workers=args.workers, scheduler=args.scheduler, progress=bars)
    out = {"study": study.name, "preset": study.preset, "total": stats.total, "skipped": stats.skipped,
           "done": stats.done, "failed": stats.failed, "wall_s": time.perf_counter() - t0,
           "runs_per_min": 60 * (stats.done + stats.failed) / max(time.perf_counter() - t0, 1e-9)}
    if args.json:
        print(json.dumps(plain(out)))
    else:
        _print_table(f"study {study.name} ({study.preset})", out, _console())
    return 0


def cmd_study_status(args) -> int:
    from semiflex.study import load_study, study_table

    study = load_study(_study_path(args.study), args.preset)
    if (Path(args.results) / study.name / "catalogue.sqlite").is_file():
        df = study_table(study, args.results)
    else:  # nothing has run here yet: report that, and create nothing
        import pandas as pd

        df = pd.DataFrame({"status": [], "id": [], "reason": []})
    n_done = int((df["status"] == "done").sum()) if len(df) else 0
    fails = df[df["status"] == "failed"] if len(df) else df
    out = {"study": study.name, "preset": study.preset, "total": len(study.runs), "done": n_done,
           "failed": len(fails), "pending": len(study.runs) - len(df),
           "failures": [{"id": r["id"], "reason": r["reason"]} for _, r in fails.iterrows()] if len(fails) else []}
    if args.json:
        print(json.dumps(plain(out)))
    else:
        c = _console()
        _print_table(f"study {study.name} ({study.preset})", {k: v for k, v in out.items() if k != "failures"}, c)
        for f in out["failures"]:
            c.print(f"[red]failed[/] {f['id']}: {f['reason']}")
    return 0


def cmd_study_plot(args) -> int:
    from semiflex.study import load_study, study_table
    from semiflex.viz.study import output_paths, plot_study, write_report

    study = load_study(_study_path(args.study), args.preset)
    out_dir = Path(args.output or Path(args.results) / study.name)
    prefix, report = output_paths(study, out_dir)  # inside out_dir, checked before anything is read or written
    df = study_table(study, args.results, any_code=args.any_code)
    paths = plot_study(study, df, prefix)
    rep = write_report(study, df, report)
    if args.csv:
        from semiflex.atomic import atomic_write_text

        atomic_write_text(args.csv, df.to_csv(index=False))
    if args.json:
        print(json.dumps({"figures": paths, "report": rep}))
    else:
        _console().print("wrote " + ", ".join(paths + [rep]))
    return 0


def _reproduce_overall(bars, n_before: int, n_all: int):
    """A study's "study" reports as stage "reproduce": runs finished over all studies."""
    from semiflex.progress import report

    def cb(p):
        if p.stage == "study":
            report(bars, "reproduce", n_before + p.done, n_all)
    return cb


def cmd_reproduce(args) -> int:
    """Run (resumably), plot and test the claims of one figure's study, or of all of them."""
    from semiflex.reproduction import reproduction_markdown
    from semiflex.atomic import atomic_write_text
    from semiflex.study import load_study, run_study, study_table
    from semiflex.viz.study import output_paths, plot_study, write_report

    if args.figure == "all":
        paths = sorted(STUDIES_DIR.glob("fig*.toml"))
    else:
        paths = [_study_path(args.figure)]
    studies = [load_study(p, args.preset) for p in paths]  # every file validated before any run
    out_root = Path(args.output) if args.output else None
    if out_root is not None and not out_root.is_dir():
        raise InputError(f"-o {out_root}: no such folder")
    for a in args.appendix:
        if not Path(a).is_file():
            raise InputError(f"--appendix {a}: no such file")
    if args.any_code and not args.no_run:
        raise InputError("--any-code reports stored runs of other code versions; it needs --no-run "
                         "(a run computes with this code, whose runs the default report shows)")
    report_path = Path(args.report) if args.report else None
    if report_path is not None and not report_path.parent.is_dir():
        raise InputError(f"--report {report_path}: the folder {report_path.parent} does not exist")
    console = _console()
    t0 = time.perf_counter()
    entries, out = [], {"preset": args.preset, "studies": []}
    n_all, n_before = sum(len(s.runs) for s in studies), 0
    with _progress_bars(args) as bars:
        for study in studies:
            st = None
            if not args.no_run:
                # each study's own bar, and one over all of them (stage "reproduce")
                overall = None if bars is None else _reproduce_overall(bars, n_before, n_all)
                st = run_study(study, args.results, workers=args.workers, scheduler=args.scheduler,
                               progress=_tee(bars, overall))
            n_before += len(study.runs)
            out_dir = out_root or Path(args.results) / study.name
            prefix, rep = output_paths(study, out_dir)
            df = study_table(study, args.results, any_code=args.any_code)
            figs = plot_study(study, df, prefix)
            write_report(study, df, rep)
            rel = report_path.parent.resolve() if report_path else Path(out_dir).resolve()
            entries.append((study, df, [str(Path(os.path.relpath(f, rel))) for f in figs if f.endswith(".png")]))
            rec = {"study": study.name, "figure": study.figure, "runs": len(study.runs), "figures": figs,
                   "report": str(rep)}
            if st is not None:
                rec.update({"done": st.done, "failed": st.failed, "skipped": st.skipped})
            out["studies"].append(rec)
            if not args.json:
                console.print(f"{study.name}: wrote {', '.join(figs + [str(rep)])}")
    if report_path is not None or args.figure == "all":
        report_path = report_path or (out_root or Path(args.results)) / f"reproduction_{args.preset}.md"
        from semiflex.reproduction import appendix_from_note

        cmd = f"semiflex reproduce {args.figure} --preset {args.preset}" + (
            " --no-run --any-code" if args.any_code else "") + "".join(
            f" --appendix {a}" for a in args.appendix)
        appendices = [appendix_from_note(a) for a in args.appendix]
        atomic_write_text(report_path, reproduction_markdown(entries, args.preset, cmd, appendices))
        out["reproduction_report"] = str(report_path)
        if not args.json:
            console.print(f"reproduction report: [bold]{report_path}[/]")
    out["wall_s"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(plain(out)))
    return 0


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that reads ``-1e-3``, ``-2.5E+2`` or ``-.5`` as a number, not an option.

    argparse takes an argument that starts with '-' for an option unless it matches its
    negative-number pattern, which (Python ≤ 3.12) knows no exponent: ``--strain -1e-3`` ended
    in "expected one argument". The wider pattern applies to every option of every subcommand
    (argparse builds subparsers with the parser's own class); no semiflex option looks like a
    negative number, so nothing else changes."""

    _NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)  # examples keep their lines
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NEGATIVE_NUMBER


def build_parser() -> argparse.ArgumentParser:
    from semiflex import __version__

    p = _Parser(prog="semiflex", description="Mechanics of 2D semiflexible filament networks "
                                "(units: μm, pN, s).")
    p.add_argument("--version", action="version", version=f"semiflex {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0,
                   help="diagnostics on stderr: -v what each solver did, -vv every step (before the command)")
    sub = p.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="build a random network from a TOML config",
                       epilog=_examples("semiflex generate examples/mono.toml -o net.h5",
                                        "semiflex generate examples/bidisperse.toml --json"))
    g.add_argument("config")
    g.add_argument("-o", "--output", help="write the network to this HDF5 file")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.set_defaults(func=cmd_generate, _inputs=("config",), _outputs={"output": "file"})

    s = sub.add_parser("show", help="draw a network (filaments by species, crosslinks, box)",
                       epilog=_examples("semiflex show net.h5 -o net.png", "semiflex show my_network.json -o mine.pdf",
                                        "semiflex show examples/mono3d.toml --displacement -o field.png"))
    s.add_argument("network", help="CONFIG.toml, net.json or net.h5")
    s.add_argument("-o", "--output", required=True)
    s.add_argument("--displacement", action="store_true",
                   help="draw the non-affine displacement field per unit shear strain of the exact linear "
                        "response (Fig. 3.7 style in 2D, arrows in 3D)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_show, _inputs=("network",), _outputs={"output": "figure"})

    sh = sub.add_parser("shear", help="shear modulus G and its explanation", epilog=_examples(
        "semiflex shear examples/mono.toml", "semiflex shear my_traced_network.json --json",
        "semiflex shear net.h5 --method newton --strain -1e-3") + "\n\n" + METHOD_HELP)
    sh.add_argument("network", help="CONFIG.toml, net.json or net.h5")
    sh.add_argument("--strain", type=float, default=None, help="strain for newton/lbfgsb (default 1e-3)")
    sh.add_argument("--method", choices=["linear", "newton", "lbfgsb"], default=None,
                    help="linear (default: exact, one factorisation), newton (equilibria at ±γ), "
                         "lbfgsb (the dissertation's method; slow) — see below")
    sh.add_argument("--max-time", dest="max_time", type=float, default=None, metavar="S",
                    help="stop newton/lbfgsb after S seconds of wall time: an unconverged run is "
                         "refused (exit 2), never reported as a modulus")
    sh.add_argument("--json", action="store_true")
    sh.set_defaults(func=cmd_shear, _inputs=("network",))

    sf = sub.add_parser("stiffen", help="nonlinear shear: exact K(γ), σ(γ), normal stresses, critical strain",
                        epilog=_examples("semiflex stiffen examples/mono.toml -o stiffen.png",
                                         "semiflex stiffen net.h5 --max-strain 0.5 --points 50 --json",
                                         "semiflex stiffen net.h5 --control stress --max-stress 0.05",
                                         "semiflex stiffen lattice.h5 --critical -o k.png")
                        + "\n\nK = dσ/dγ is exact at every equilibrium (linear response about the deformed state). "
                          "-o also writes the table as CSV beside the figure (same name, .csv). Exit status 3: the "
                          "sweep ended before its last point (the points reached are written, 'converged' false).")
    sf.add_argument("network", help="CONFIG.toml, net.json or net.h5")
    sf.add_argument("--max-strain", dest="max_strain", type=float, default=None,
                    help="strain control: the largest strain (default 1)")
    sf.add_argument("--points", type=_int_in(1, 100_000), default=50, help="equilibria recorded (default 50)")
    sf.add_argument("--spacing", choices=["linear", "log"], default="linear",
                    help="linear (default) or log (from max/1000) spacing of the recorded points")
    sf.add_argument("--control", choices=["strain", "stress"], default="strain",
                    help="strain (default) or stress: prestress σ0 up to --max-stress, then K about it")
    sf.add_argument("--max-stress", dest="max_stress", type=float, default=None, metavar="SIGMA",
                    help="strain control: stop past this shear stress (pN/μm; pN/μm² in 3D); stress control: "
                         "the largest prestress")
    sf.add_argument("--critical", action="store_true",
                    help="find the critical strain γ_c (onset of K between G0 and the affine modulus) and fit "
                         "K ∝ (γ − γ_c)^f")
    sf.add_argument("--symmetric", action="store_true",
                    help="also sweep to −γ and report the normal stress's even part ½[σ_yy(γ) + σ_yy(−γ)] "
                         "(a finite sample's σ_yy has an odd part from its anisotropy)")
    sf.add_argument("-o", "--output", default=None, help="figure (PNG/SVG/PDF); the CSV goes beside it")
    sf.add_argument("--csv", default=None, help="write the table here (default: beside the figure)")
    sf.add_argument("--json", action="store_true")
    sf.set_defaults(func=cmd_stiffen, _inputs=("network",), _outputs={"output": "figure", "csv": "file"})

    an = sub.add_parser("analyze", help="non-affinity, Γ maps, energy partition, buckling (figures)",
                        epilog=_examples("semiflex analyze net.h5 --what nonaffinity -o gamma.png",
                                         "semiflex analyze examples/composite.toml --what map --density-species mt -o map.png",
                                         "semiflex analyze net.h5 --what buckling --strains 0.01 0.02 -o B.png")
                        + "\n\nmap and buckling also write their grid as CSV beside the figure (same name, .csv).")
    an.add_argument("network", help="CONFIG.toml, net.json or net.h5")
    an.add_argument("--what", choices=["nonaffinity", "map", "partition", "buckling"], required=True)
    an.add_argument("-o", "--output", required=True)
    an.add_argument("--grid", type=_int_in(2, 1000), default=18, help="boxes per side for maps (Fig. 4.5: 18)")
    an.add_argument("--species", default=None, help="nonaffinity, map: restrict node pairs to this species")
    an.add_argument("--density-species", default=None, help="map: correlate the Γ map with this species' density")
    an.add_argument("--zero-stretch", default=None, help="partition: set this species' μ to ~0 (Sec. 4.3)")
    an.add_argument("--strains", type=float, nargs=2, default=None,
                    help="buckling: between two equilibria at these strains (default: linear response)")
    an.add_argument("--seed", type=_int_in(0, 2**63 - 1), default=0)
    an.add_argument("--json", action="store_true")
    an.set_defaults(func=cmd_analyze, _inputs=("network",), _outputs={"output": "figure"})

    cr = sub.add_parser("creep", help="creep/recovery with labile crosslinks (Chapter 6)",
                        epilog=_examples("semiflex creep examples/creep.toml", "semiflex creep examples/creep.toml --force 50 --json",
                                         "semiflex creep examples/creep.toml --resume"))
    cr.add_argument("config", help="CONFIG.toml with a [creep] table (examples/creep.toml)")
    cr.add_argument("--force", type=float, default=None,
                    help="the load, pN, in the sense of [creep] force_definition (\"boundary\": the shear force "
                         "on the top boundary; \"strain_conjugate\": F conjugate to γ, a boundary force F/L_y)")
    cr.add_argument("--checkpoint", default=None,
                    help="checkpoint file (default RESULTS/creep/<config stem>.checkpoint.h5)")
    cr.add_argument("--results", default="semiflex-results",
                    help="results folder for the default checkpoint (default semiflex-results)")
    again = cr.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue from the checkpoint if it exists (refused if it was made from "
                            "another configuration or --force)")
    again.add_argument("--restart", action="store_true",
                       help="start over from the configuration, replacing any existing checkpoint")
    cr.add_argument("--max-steps", type=int, default=None,
                    help="stop after this many steps (the checkpoint can be resumed); the summary then says "
                         "complete: false, and what needs the release is null")
    cr.add_argument("--json", action="store_true")
    cr.set_defaults(func=cmd_creep, _inputs=("config",), _outputs={"checkpoint": "file"})

    rh = sub.add_parser("rheology", help="G′(ω), G″(ω) with viscous drag; LAOS; relaxation G(t)",
                        epilog=_examples("semiflex rheology examples/rheology.toml --plot rheology.png",
                                         "semiflex rheology examples/rheology.toml --omega 0.1:100:7 --json"))
    rh.add_argument("config", help="CONFIG.toml with a [rheology] table (examples/rheology.toml)")
    rh.add_argument("--omega", nargs="+", default=None, help="angular frequencies rad/s, or lo:hi:n (log-spaced)")
    rh.add_argument("--amplitude", type=float, default=None, help="strain γ0 (or stress σ0 pN/μm with --control stress)")
    rh.add_argument("--control", choices=["strain", "stress"], default=None)
    rh.add_argument("--plot", default=None, help="write the figure (PNG/SVG) here")
    rh.add_argument("--json", action="store_true")
    rh.set_defaults(func=cmd_rheology, _inputs=("config",), _outputs={"plot": "figure"})

    st = sub.add_parser("study", help="parameter studies (one per dissertation figure)")
    ss = st.add_subparsers(dest="study_command", required=True)

    def common(q, out=False):
        q.add_argument("study", help="STUDY.toml or the name of a shipped study (src/semiflex/studies/, e.g. fig3_4 or 3.4)")
        q.add_argument("--preset", default="quick", help=PRESET_HELP)
        q.add_argument("--results", default="semiflex-results", help="results directory")
        q.add_argument("--json", action="store_true")

    r = ss.add_parser("run", help="run the unfinished runs of a study")
    common(r)
    r.add_argument("--workers", type=int, default=None, help="local processes (default: CPUs; 1 = serial)")
    r.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    r.set_defaults(func=cmd_study_run)
    q = ss.add_parser("status", help="progress and failures")
    common(q)
    q.set_defaults(func=cmd_study_status)
    pl = ss.add_parser("plot", help="figure (PNG + SVG) and markdown report")
    common(pl)
    pl.add_argument("-o", "--output", help="directory for figure and report")
    pl.add_argument("--csv", help="also export the runs table to this CSV file")
    pl.add_argument("--any-code", action="store_true",
                    help="also use runs computed by earlier code versions (matched by configuration; the "
                         "report names the code identities)")
    pl.set_defaults(func=cmd_study_plot, _outputs={"output": "folder", "csv": "file"})

    rp = sub.add_parser("reproduce", help="run, plot and test the claims of a dissertation figure (or all)",
                        epilog=_examples("semiflex reproduce 3.4", "semiflex reproduce all --preset full --workers 2",
                                         "semiflex reproduce all --preset full --no-run -o docs/figures --report docs/reproduction.md"))
    rp.add_argument("figure", help="e.g. 3.4, or 'all' (every study; writes the reproduction report)")
    rp.add_argument("--preset", default="quick", help=PRESET_HELP)
    rp.add_argument("--results", default="semiflex-results")
    rp.add_argument("--workers", type=int, default=None)
    rp.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    rp.add_argument("-o", "--output", default=None, help="folder for figures and study reports "
                    "(default: RESULTS/<study>)")
    rp.add_argument("--report", default=None, help="write the reproduction report here "
                    "(default with 'all': OUTPUT/reproduction_<preset>.md)")
    rp.add_argument("--no-run", action="store_true", help="only plot and test what is already computed")
    rp.add_argument("--any-code", action="store_true",
                    help="with --no-run: also show runs computed by earlier code versions (matched by "
                         "configuration; the report names each figure's code identities)")
    rp.add_argument("--appendix", action="append", default=[], metavar="NOTE.md",
                    help="add the verdict paragraph and verdict tables of a results note (e.g. "
                         "docs/results_ch6_reading.md) to the report; repeatable")
    rp.add_argument("--json", action="store_true", help="print one JSON object")
    rp.set_defaults(func=cmd_reproduce, _outputs={"output": "folder", "report": "file"})

    cv = sub.add_parser("converge", help="refine the mesh of one network until G changes by < --tol",
                        epilog=_examples("semiflex converge examples/mono.toml", "semiflex converge examples/creep.toml --json"))
    cv.add_argument("config", help="CONFIG.toml (the same network at every mesh)")
    cv.add_argument("--tol", type=float, default=0.01, help="relative change of G that stops (default 0.01)")
    cv.add_argument("--max-levels", dest="max_levels", type=_int_in(1, 12), default=5,
                    help="at most this many refinements (each doubles the elements per span)")
    cv.add_argument("--max-dof", dest="max_dof", type=_int_in(100, 10**9), default=2_000_000,
                    help="no mesh above this many DOF (≈ 2.3 kB each for the linear response)")
    cv.add_argument("--json", action="store_true", help="print one JSON object")
    cv.set_defaults(func=cmd_converge, _inputs=("config",))

    tk = sub.add_parser("task", help="one study task (linear, sweep, stiffen, …) on one configuration",
                        description="Run one task of the study registry on a TOML configuration and print "
                                    "the metrics a study run would store (lists with --json).",
                        epilog=_examples("semiflex task linear examples/mono.toml",
                                         "semiflex task stiffen examples/fcc_diluted.toml --option max_strain=0.2 "
                                         "--option critical=true --json",
                                         "semiflex task nonaffinity examples/composite.toml --option "
                                         "density_species=mt --option grid=12"))
    tk.add_argument("name", type=_task_name, help="the task (semiflex.study_tasks.TASKS; its options: docs/formats.md)")
    tk.add_argument("config", help="network configuration (TOML)")
    tk.add_argument("--option", action="append", metavar="KEY=VALUE",
                    help="a task option (repeatable); VALUE is read as TOML, a bare word as a string")
    tk.add_argument("--json", action="store_true", help="print one JSON object")
    tk.set_defaults(func=cmd_task, _inputs=("config",))

    d = sub.add_parser("demo", help="build a network near the crossover, shear it, write a figure",
                       epilog=_examples("semiflex demo -o demo.png", "semiflex demo --L-over-lambda 3 --box 10 -o sparse.png"))
    d.add_argument("-o", "--output", default="semiflex-demo.png")
    d.add_argument("--L-over-lambda", dest="L_over_lambda", type=float, default=8.0)
    d.add_argument("--box", type=float, default=8.0, help="box side, μm (filaments are 2 μm)")
    d.add_argument("--strain", type=float, default=0.05)
    d.add_argument("--seed", type=_int_in(0, 2**63 - 1), default=1)
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=cmd_demo, _outputs={"output": "figure"})
    return p


METHOD_HELP = """methods (one network, 1e5 DOF on 2 cores: about 1 s for linear, a few s for newton):
  linear  exact linear response G = (E_γγ − E_γu E_uu⁻¹ E_uγ)/A from one sparse factorisation; no strain.
  newton  damped Newton equilibria at ±γ (--strain), G from their energies: finite-strain check.
  lbfgsb  the dissertation's L-BFGS-B minimiser at ±γ: the baseline, 100× or more slower than linear
          (minutes to hours above 1e4 DOF); use it to compare with the dissertation's procedure."""

PRESET_HELP = ("which preset of the study file: 'quick' (a smoke test: smaller boxes, one seed, no "
               "verdicts) or 'full' (the dissertation's parameters, ≥ 5 seeds; hours on 2 cores)")


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {ln}" for ln in lines)


MAX_MESSAGE = 600  # characters of an error line; messages may quote user input of any size


def _one_line(msg: str) -> str:
    """An error message as one line of at most MAX_MESSAGE characters: a value echoed from an
    untrusted file (a 100 MB key, a 300-deep table) is cut in the middle, saying how much."""
    msg = " ".join(str(msg).split())
    if len(msg) <= MAX_MESSAGE:
        return msg
    head, tail = MAX_MESSAGE * 2 // 3, MAX_MESSAGE // 5
    return f"{msg[:head]} …[{len(msg) - head - tail} characters cut]… {msg[-tail:]}"


def _model_warning_printer(orig):
    """showwarning: ModelWarning as one line on stderr, other warnings passed to ``orig``."""
    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ModelWarning):
            print(f"semiflex: warning: {_one_line(message)}", file=sys.stderr)
        else:
            orig(message, category, filename, lineno, file, line)
    return show


def console() -> int:
    """The installed ``semiflex`` command: :func:`main` in a process of its own, whose unused
    numpy submodules are loaded on first use, and whose exit does not run the cycle collector
    over the objects its imports made (:mod:`semiflex._startup`)."""
    from semiflex._startup import defer_unused_numpy_modules, skip_collection_at_exit

    defer_unused_numpy_modules()
    try:
        return main()
    finally:
        skip_collection_at_exit()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if "matplotlib" not in sys.modules:  # the command draws files, never windows; a program that
        os.environ.setdefault("MPLBACKEND", "Agg")  # runs main() after loading matplotlib keeps its own
    with warnings.catch_warnings():  # restored on return (main may run inside another program)
        warnings.simplefilter("default", ModelWarning)  # shown once per message, never an error
        warnings.showwarning = _model_warning_printer(warnings.showwarning)
        with _logging(args.verbose):
            return _run(args)


class _StderrHandler(logging.Handler):
    """One line per record on the *current* sys.stderr (a progress display that redirects
    stderr then keeps its bars below the line)."""

    def emit(self, record):
        try:
            print(self.format(record), file=sys.stderr)
        except Exception:  # pragma: no cover - logging must never end the command
            self.handleError(record)


class _logging:
    """While the command runs, the library's diagnostics (loggers ``semiflex.*``, :mod:`logging`)
    on stderr: warnings always, INFO with -v, DEBUG with -vv; undone on exit (main may run
    inside another program)."""

    def __init__(self, verbose: int):
        self.level = logging.WARNING if verbose <= 0 else logging.INFO if verbose == 1 else logging.DEBUG

    def __enter__(self):
        self.log = logging.getLogger("semiflex")
        self.handler = _StderrHandler()
        self.handler.setFormatter(logging.Formatter("semiflex: %(levelname)s: %(name)s: %(message)s"))
        self.saved = self.log.level, self.log.propagate
        self.log.addHandler(self.handler)
        self.log.setLevel(self.level)
        self.log.propagate = False
        return self

    def __exit__(self, *exc):
        self.log.removeHandler(self.handler)
        self.log.setLevel(self.saved[0])
        self.log.propagate = self.saved[1]


IMAGE_FORMATS = ("eps", "jpeg", "jpg", "pdf", "pgf", "png", "ps", "raw", "rgba", "svg", "svgz", "tif", "tiff", "webp")


def _preflight(args) -> None:
    """Check every input file and output path of the command before any work starts (a
    missing output folder must not cost the whole computation). ``args._inputs``: names of
    the attributes that are input files; ``args._outputs``: {attribute: "figure" | "file" |
    "folder"}."""
    inputs = [Path(getattr(args, a)) for a in getattr(args, "_inputs", ()) if getattr(args, a, None)]
    for p in inputs:
        if not p.exists():
            raise InputError(f"{p}: no such file")
        if not p.is_file():
            raise InputError(f"{p}: is not a file")
    for attr, kind in getattr(args, "_outputs", {}).items():
        v = getattr(args, attr, None)
        if not v:
            continue
        p = Path(v)
        opt = "--" + attr.replace("_", "-") if attr != "output" else "-o"
        if kind == "folder":
            if not p.is_dir():
                raise InputError(f"{opt} {p}: no such folder")
            continue
        if p.is_dir():
            raise InputError(f"{opt} {p}: is a folder; give a file name")
        if not p.resolve().parent.is_dir():
            raise InputError(f"{opt} {p}: the folder {p.resolve().parent} does not exist")
        if any(p.resolve() == q.resolve() for q in inputs):
            raise InputError(f"{opt} {p} is the input file itself; choose another path")
        if kind == "figure" and p.suffix.lower().lstrip(".") not in IMAGE_FORMATS:
            raise InputError(f"{opt} {p}: a figure needs an image extension, one of {', '.join(IMAGE_FORMATS)}")


def _with_input(args, exc: SemiflexError) -> str:
    """The message, naming the command's input file where the error is not about a file (a
    network that cannot be solved, a run that did not converge): in a batch of runs the line
    must say which input it was. Input and output errors name their file already."""
    msg = str(exc)
    if isinstance(exc, (InputError, OutputError)):
        return msg
    names = [Path(getattr(args, a)).name for a in getattr(args, "_inputs", ()) if getattr(args, a, None)]
    if len(names) == 1 and names[0] not in msg:
        return f"{msg} (input: {names[0]})"
    return msg


def _run(args) -> int:
    try:
        _preflight(args)
        return int(args.func(args) or 0)
    except SemiflexError as exc:
        print(f"semiflex: error: {_one_line(_with_input(args, exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path that cannot be read or written (missing folder, a directory, …)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"semiflex: error: {_one_line(f'{where}{exc.strerror or exc}')}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("semiflex: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console())
