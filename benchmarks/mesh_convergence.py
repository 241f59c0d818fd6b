"""Mesh convergence of the linear shear modulus G (issue #14, item 1).

For each target L/λ, box and seed, one random monodisperse network of the dissertation's
Chapter 3 case (L = 2 μm, ℓ_b = 0.012 μm, μ = 1 pN, pinned crosslinks, min_spacing 0.003 μm)
is placed and its crossings found ONCE; only the discretisation changes between rows
(paired comparison: same filaments, same crosslinks, same pruning). G is the exact linear
response (``measure_shear(method="linear")``).

A crosslink-to-crosslink span of length d gets max(ceil(d / max_segment) − 1, interior_nodes)
interior nodes (``generate/discretize.py``). The meshes compared:

  k<n>        interior_nodes = n, no max_segment (n + 1 equal elements per span)
  h<c>         interior_nodes = 0, max_segment = c μm (elements ≤ c; "h0.035" is the issue's
              reference mesh, the dissertation's target element length)
  k<n>+b<c>   interior_nodes = n and max_segment = c·ℓ_b
  c<m>        max_segment = ℓ_c / m (ℓ_c: mean spacing of all crossings of that network)
  b<c>n<N>m<m>  clip(ceil(d / (c·ℓ_b)), m + 1, N) elements per span (the rule of the default:
              b1n12m0 = elements ≤ ℓ_b, at most 12 per span, no minimum)
  t<N>a<a>m<m>  N elements in spans longer than a·ℓ_b, m + 1 in shorter ones
  default     NetworkSpec's default discretisation (all other meshes turn its ℓ_b rule off)
The last two replace discretize._interior_counts for the one build (this script only).

The mesh-converged reference G_ref of each network is the Richardson extrapolation of the
two finest uniform meshes, 8 and 16 elements per span (k7, k15), with the error ∝ n⁻²
measured below: G_ref = G_k15 + (G_k15 − G_k7)/3. ``k31`` rows (32 elements) check it.

    python benchmarks/mesh_convergence.py run [--targets 2.5 5 10 30] [--seeds 1 2 3 4 5]
        [--box 10 8 6 5] [--l-b 0.012] [--meshes ...] [--out docs/data/mesh_convergence.csv]
    python benchmarks/mesh_convergence.py summary [--csv docs/data/mesh_convergence.csv]
        [--out docs/data/mesh_summary.csv]
    python benchmarks/mesh_convergence.py report       # the tables of docs/results_mesh.md
    python benchmarks/mesh_convergence.py minspacing   # G_ref vs crosslinks.min_spacing
    python benchmarks/mesh_convergence.py cost [--box 12] # DOF and time: old mesh vs default

``run`` appends one CSV row per (target, box, seed, mesh) as soon as it is measured and
skips rows already in the file, so it can be run in chunks. ``summary`` prints the table of
docs/results_mesh.md (relative error of G against G_ref: mean, sample standard deviation,
min, max over seeds; DOF and measurement time relative to the old default k1).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import importlib
import math
import os
import sys
import time
from collections import defaultdict

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex import Box, Monodisperse, Species  # noqa: E402
from semiflex.generate import (CrosslinkSpec, Density, NetworkSpec, build_network,  # noqa: E402
                            find_crossings, network_from_filaments)
from semiflex.generate.filaments import place_random  # noqa: E402
from semiflex.generate.prune import mean_crosslink_spacing  # noqa: E402
from semiflex.energy.model import EnergyModel  # noqa: E402
from semiflex.errors import NotRigidError  # noqa: E402
from semiflex.protocols.measure import measure_shear  # noqa: E402

_disc = importlib.import_module("semiflex.generate.discretize")  # the module (semiflex.generate.discretize is also a function)
ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
L_FIL = 2.0    # μm
L_B = 0.012    # μm
MU = 1.0       # pN
DEFAULT_BOX = {2.5: 10.0, 3.5: 10.0, 5.0: 8.0, 10.0: 6.0, 20.0: 5.0, 30.0: 5.0}
DEFAULT_MESHES = ("k0", "k1", "k2", "k3", "k4", "k5", "k7", "k15",
                  "h0.07", "h0.035",
                  "k1+b2", "k1+b4", "k1+b8", "k2+b4", "k2+b8", "k3+b8")
COLUMNS = ("target", "box", "seed", "mesh", "interior_nodes", "max_segment", "l_b", "min_spacing", "n_dof",
           "n_crosslinks", "L_over_lambda", "l_c", "G", "G_affine", "bend_fraction", "model_s",
           "measure_s", "status")


def parse_mesh(name: str, l_b: float = L_B, l_c: float = float("nan")) -> tuple[int, float | None]:
    """'k3' → (3, None); 'h0.035' → (0, 0.035); 'k1+b4' → (1, 4 ℓ_b); 'c8' → (0, ℓ_c/8), μm."""
    k, ms = 0, None
    for part in name.split("+"):
        if part.startswith("k"):
            k = int(part[1:])
        elif part.startswith("h"):
            ms = float(part[1:])
        elif part.startswith("b"):
            ms = float(part[1:]) * l_b
        elif part.startswith("c"):
            ms = l_c / float(part[1:])
        else:
            raise ValueError(f"unknown mesh {name!r}")
    return k, ms


def span_rule(name: str, l_b: float):
    """Per-span element counts for the rule meshes (None for the plain k/h/b/c meshes):

    't<N>a<a>m<m>'  N elements in spans longer than a·ℓ_b, m + 1 elements in shorter ones
    'b<c>n<N>m<m>'  clip(ceil(d / (c·ℓ_b)), m + 1, N) elements
    Returns a function d (μm) → interior nodes per span.
    """
    import re

    t = re.fullmatch(r"t(\d+)a([\d.]+)m(\d+)", name)
    if t:
        N, a, m = int(t[1]), float(t[2]), int(t[3])
        return lambda d: np.where(d > a * l_b, N - 1, m).astype(np.int64)
    b = re.fullmatch(r"b([\d.]+)n(\d+)m(\d+)", name)
    if b:
        c, N, m = float(b[1]), int(b[2]), int(b[3])
        return lambda d: np.clip(np.ceil(d / (c * l_b)).astype(np.int64) - 1, m, N - 1)
    return None


def species(l_b: float = L_B) -> Species:
    return Species.from_bending_length("actin", MU, l_b, Monodisperse(L_FIL))


def _done(path: str) -> set:
    if not os.path.exists(path):
        return set()
    with open(path, newline="") as fh:
        return {(float(r["target"]), float(r["box"]), int(r["seed"]), r["mesh"], float(r["l_b"]),
                 float(r["min_spacing"])) for r in csv.DictReader(fh)}


def run(args) -> None:
    done = _done(args.out)
    new = not os.path.exists(args.out)
    sp = species(args.l_b)
    boxes = args.box or [DEFAULT_BOX.get(t, 8.0) for t in args.targets]
    if len(boxes) == 1:
        boxes = boxes * len(args.targets)
    if len(boxes) != len(args.targets):
        raise SystemExit("--box: give one box per target (or one for all)")
    with open(args.out, "a", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        if new:
            w.writeheader()
        for target, W in zip(args.targets, boxes):
            for seed in args.seeds:
                todo = [m for m in args.meshes if (target, W, seed, m, args.l_b, args.min_spacing) not in done]
                if not todo:
                    continue
                spec = NetworkSpec(Box(W, W), (sp,), (Density(L_over_lambda=target),), seed=seed,
                                   crosslinks=CrosslinkSpec(min_spacing=args.min_spacing))
                fs = place_random(spec.box, spec.species, spec.counts(), np.random.default_rng(seed))
                c = find_crossings(fs)
                l_c, _ = mean_crosslink_spacing(c, fs.n_filaments)  # all crossings (one species)
                for mesh in todo:
                    rule = span_rule(mesh, args.l_b)
                    if mesh == "default":  # what NetworkSpec() builds (the ℓ_b rule of the release)
                        disc = {}
                        k, ms = "", None
                    else:  # the mesh alone: the ℓ_b rule of NetworkSpec off
                        k, ms = (0, None) if rule else parse_mesh(mesh, args.l_b, l_c)
                        disc = dict(max_segment=ms, interior_nodes=k, max_segment_lb=0)
                    row = dict(target=target, box=W, seed=seed, mesh=mesh, interior_nodes=k,
                               max_segment="" if ms is None else ms, l_b=args.l_b,
                               min_spacing=args.min_spacing)
                    try:
                        if rule:  # this benchmark only: replace the per-span count of discretize.py
                            saved = _disc._interior_counts
                            _disc._interior_counts = lambda d, *_: rule(d)
                        try:
                            net, rep = network_from_filaments(fs, spec.species, crosslinks=spec.crosslinks,
                                                              explicit=c, **disc)
                        finally:
                            if rule:
                                _disc._interior_counts = saved
                    except NotRigidError:
                        row["status"] = "not_rigid"
                        w.writerow(row)
                        fh.flush()
                        break
                    t0 = time.perf_counter()
                    model = EnergyModel(net)
                    t1 = time.perf_counter()
                    s = measure_shear(net, rep.to_dict(), method="linear", model=model)
                    t2 = time.perf_counter()
                    row.update(n_dof=s.n_dof, n_crosslinks=s.n_crosslinks, L_over_lambda=s.L_over_lambda,
                               l_c=s.l_c, G=repr(s.G), G_affine=s.G_affine, bend_fraction=s.bend_fraction,
                               model_s=round(t1 - t0, 4), measure_s=round(t2 - t1, 4), status="ok")
                    w.writerow(row)
                    fh.flush()
                    print(f"L/λ={target:g} W={W:g} seed={seed} {mesh:8s} dof={s.n_dof:8d} "
                          f"G={s.G:.6g} t={t2 - t0:.2f}s", flush=True)


def _load(path: str):
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"] == "ok"]
    nets = defaultdict(dict)
    for r in rows:
        nets[(float(r["target"]), float(r["box"]), int(r["seed"]), float(r["l_b"]),
              float(r["min_spacing"]))][r["mesh"]] = r
    return nets


def reference(meshes: dict) -> float | None:
    """Richardson extrapolation of k7 and k15 (8 and 16 elements per span, error ∝ n⁻²)."""
    if "k7" not in meshes or "k15" not in meshes:
        return None
    g8, g16 = float(meshes["k7"]["G"]), float(meshes["k15"]["G"])
    return g16 + (g16 - g8) / 3.0


def summary(args) -> None:
    nets = _load(args.csv)
    groups = defaultdict(lambda: defaultdict(list))  # (target, box, l_b, min_spacing) → mesh → [...]
    for (target, W, seed, l_b, msp), meshes in nets.items():
        G_ref = reference(meshes)
        if G_ref is None or "k1" not in meshes:
            continue
        base = meshes["k1"]
        for m, r in meshes.items():
            groups[(target, W, l_b, msp)][m].append((
                float(r["G"]) / G_ref - 1.0, int(r["n_dof"]) / int(base["n_dof"]),
                (float(r["model_s"]) + float(r["measure_s"])) / (float(base["model_s"]) + float(base["measure_s"])),
                int(r["n_dof"]), float(r["L_over_lambda"]), float(r["bend_fraction"])))
    out = []
    order = {m: i for i, m in enumerate(("k0", "k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k15", "k31",
                                          "h0.07", "h0.035", "c4", "c8", "c16"))}
    for key in sorted(groups):
        target, W, l_b, msp = key
        print(f"\n### L/λ = {target:g} (box {W:g} μm, ℓ_b {l_b:g} μm, min_spacing {msp:g} μm)\n")
        print("| mesh | seeds | DOF | DOF / k1 | time / k1 | bend frac | G error mean | sd | min | max |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for m in sorted(groups[key], key=lambda m: (order.get(m, 99), m)):
            v = np.array(groups[key][m])
            e = v[:, 0]
            sd = float(e.std(ddof=1)) if e.size > 1 else float("nan")
            rec = dict(target=target, box=W, l_b=l_b, min_spacing=msp, mesh=m, seeds=e.size,
                       L_over_lambda=float(v[:, 4].mean()), n_dof=float(v[:, 3].mean()),
                       dof_ratio=float(v[:, 1].mean()), time_ratio=float(v[:, 2].mean()),
                       bend_fraction=float(v[:, 5].mean()), err_mean=float(e.mean()), err_sd=sd,
                       err_min=float(e.min()), err_max=float(e.max()))
            out.append(rec)
            print(f"| {m} | {e.size} | {rec['n_dof']:.3g} | {rec['dof_ratio']:.2f} | {rec['time_ratio']:.2f} | "
                  f"{rec['bend_fraction']:.2f} | {100 * rec['err_mean']:+.2f} % | {100 * sd:.2f} % | "
                  f"{100 * rec['err_min']:+.2f} % | {100 * rec['err_max']:+.2f} % |")
    if args.out:
        with open(args.out, "w", newline="") as fh:
            w = csv.DictWriter(fh, list(out[0]))
            w.writeheader()
            w.writerows(out)


def _groups(path: str):
    """(target, box, l_b, min_spacing) → mesh → dict of arrays over seeds (err vs G_ref, DOF,
    DOF/k1, time/k1), from the raw CSV (networks without k7/k15/k1 rows are skipped)."""
    out = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for (target, W, seed, l_b, msp), meshes in _load(path).items():
        G_ref = reference(meshes)
        if G_ref is None or "k1" not in meshes:
            continue
        b = meshes["k1"]
        tb = float(b["model_s"]) + float(b["measure_s"])
        for m, r in meshes.items():
            g = out[(target, W, l_b, msp)][m]
            g["err"].append(float(r["G"]) / G_ref - 1.0)
            g["dof"].append(int(r["n_dof"]))
            g["dof_ratio"].append(int(r["n_dof"]) / int(b["n_dof"]))
            g["time_ratio"].append((float(r["model_s"]) + float(r["measure_s"])) / tb)
            g["bend"].append(float(r["bend_fraction"]))
    return out


def _row(key, m, g) -> str:
    e = np.array(g["err"])
    worst = e[np.argmax(np.abs(e))]
    sd = f"{100 * e.std(ddof=1):.2f}" if e.size > 1 else "–"
    return (f"| {key[0]:g} | {key[1]:g} | {key[2]:g} | {m} | {e.size} | {np.mean(g['dof']):.3g} | "
            f"{np.mean(g['dof_ratio']):.2f} | {100 * e.mean():+.2f} ± {sd} % | {100 * worst:+.2f} % |")


def report(args) -> None:
    """The tables of docs/results_mesh.md."""
    groups = _groups(args.csv)
    head = ("| L/λ | box μm | ℓ_b μm | mesh | seeds | DOF | DOF / k1 | G error mean ± sd | worst seed |\n"
            "|---|---|---|---|---|---|---|---|---|")
    print("Table 1 — the dissertation's ℓ_b = 0.012 μm (L = 2 μm), main boxes\n")
    print(head)
    for key in sorted(groups):
        if key[2] == L_B and key[3] == 0.003 and DEFAULT_BOX.get(key[0]) == key[1]:
            for m in ("k1", "k3", "k7", "h0.035", "k0+b2", "b1n12m0"):
                if m in groups[key]:
                    print(_row(key, m, groups[key][m]))
    print("\nTable 2 — other bending lengths\n")
    print(head)
    for key in sorted(groups, key=lambda k: (k[2], k[0])):
        if key[2] != L_B and key[3] == 0.003:
            for m in ("k1", "k7", "k0+b2", "b2n12m1", "b1.5n12m0", "b1n12m0"):
                if m in groups[key]:
                    print(_row(key, m, groups[key][m]))
    print("\nTable 3 — box size (ℓ_b = 0.012 μm)\n")
    print(head)
    for key in sorted(groups):
        if key[2] == L_B and key[3] == 0.003 and sum(k[0] == key[0] and k[2] == L_B for k in groups) > 1:
            for m in ("k1", "k0+b2", "b1n12m0"):
                if m in groups[key]:
                    print(_row(key, m, groups[key][m]))
    print("\nTable 4 — order of convergence: n elements per span, mean error × n² (ℓ_b = 0.012 μm)\n")
    print("| L/λ | box μm | " + " | ".join(f"k{k} (n = {k + 1})" for k in (1, 3, 7, 15, 31)) + " |")
    print("|---|---|" + "---|" * 5)
    for key in sorted(groups):
        if key[2] == L_B and key[3] == 0.003 and "k31" in groups[key]:
            cells = []
            for k in (1, 3, 7, 15, 31):
                e = np.mean(groups[key][f"k{k}"]["err"])
                cells.append(f"{100 * e:+.3f} % ({e * (k + 1) ** 2:+.3f})")
            print(f"| {key[0]:g} | {key[1]:g} | " + " | ".join(cells) + " |")


def minspacing(args) -> None:
    """G_ref at each min_spacing relative to min_spacing 0.003 μm (same filaments; the
    crosslinks kept differ), mean ± sd over seeds."""
    nets = _load(args.csv)
    base = {(t, W, s, lb): reference(m) for (t, W, s, lb, msp), m in nets.items() if msp == 0.003}
    rows = defaultdict(list)
    for (t, W, s, lb, msp), m in nets.items():
        g, b = reference(m), base.get((t, W, s, lb))
        if msp != 0.003 and g is not None and b is not None:
            rows[(t, W, lb, msp)].append(g / b - 1.0)
    print("| L/λ | box μm | ℓ_b μm | min_spacing μm | seeds | G_ref / G_ref(0.003) − 1 |\n|---|---|---|---|---|---|")
    for k in sorted(rows):
        e = np.array(rows[k])
        sd = f"{100 * e.std(ddof=1):.2f}" if e.size > 1 else "–"
        print(f"| {k[0]:g} | {k[1]:g} | {k[2]:g} | {k[3]:g} | {e.size} | {100 * e.mean():+.2f} ± {sd} % |")


def cost(args) -> None:
    """DOF and wall time of measure_shear (EnergyModel + linear response + partition; best of
    ``--repeat``) for the old mesh (two elements per span) and the default, one network per
    L/λ in a ``--box`` μm box; appends to ``--out``."""
    sp = species()
    new = not os.path.exists(args.out)
    with open(args.out, "a", newline="") as fh:
        w = csv.DictWriter(fh, ("target", "box", "seed", "mesh", "n_dof", "G", "measure_s", "threads"))
        if new:
            w.writeheader()
        for target in args.targets:
            spec = NetworkSpec(Box(args.box, args.box), (sp,), (Density(L_over_lambda=target),), seed=args.seed)
            for mesh, disc in (("k1", dict(max_segment_lb=0, interior_nodes=1)), ("default", {})):
                net, rep = build_network(dataclasses.replace(spec, **disc))
                best = math.inf
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    s = measure_shear(net, rep.to_dict(), method="linear")
                    best = min(best, time.perf_counter() - t0)
                w.writerow(dict(target=target, box=args.box, seed=args.seed, mesh=mesh, n_dof=s.n_dof,
                                G=repr(s.G), measure_s=round(best, 3), threads=os.environ.get("OMP_NUM_THREADS", "")))
                fh.flush()
                print(f"L/λ={target:g} W={args.box:g} {mesh:8s} dof={s.n_dof:8d} G={s.G:.6g} t={best:.2f}s", flush=True)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--targets", type=float, nargs="+", default=[2.5, 5.0, 10.0, 30.0])
    r.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    r.add_argument("--box", type=float, nargs="+", default=None, help="box side per target, μm")
    r.add_argument("--meshes", nargs="+", default=list(DEFAULT_MESHES))
    r.add_argument("--min-spacing", type=float, default=0.003)
    r.add_argument("--l-b", type=float, default=L_B, help="bending length ℓ_b, μm")
    r.add_argument("--out", default=os.path.join(ROOT, "docs", "data", "mesh_convergence.csv"))
    r.set_defaults(func=run)
    s = sub.add_parser("summary")
    s.add_argument("--csv", default=os.path.join(ROOT, "docs", "data", "mesh_convergence.csv"))
    s.add_argument("--out", default=os.path.join(ROOT, "docs", "data", "mesh_summary.csv"))
    s.set_defaults(func=summary)
    c = sub.add_parser("cost")
    c.add_argument("--targets", type=float, nargs="+", default=[2.5, 5.0, 10.0, 30.0])
    c.add_argument("--box", type=float, default=12.0)
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--repeat", type=int, default=2)
    c.add_argument("--out", default=os.path.join(ROOT, "docs", "data", "mesh_cost.csv"))
    c.set_defaults(func=cost)
    for name, fn in (("report", report), ("minspacing", minspacing)):
        q = sub.add_parser(name)
        q.add_argument("--csv", default=os.path.join(ROOT, "docs", "data", "mesh_convergence.csv"))
        q.set_defaults(func=fn)
    args = p.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
