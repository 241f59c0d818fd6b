"""Candidate default meshes against a reference mesh, on the same networks (docs/results_mesh.md,
"Stiff filaments").

Every case is placed and its crossings found once (3D rods: rebuilt from the same seed, which
places the same rods); only the discretisation changes. For each rule it prints G/G_ref − 1 and
the DOF relative to the default before stop 37 (no minimum per span), with G the exact linear response (pN/μm in 2D, pN/μm²
in 3D) and the reference mesh elements ≤ ℓ_b/8, ≤ 96 per span, ≥ 8 per span where none is
shorter than ℓ_b/64. The cases are the
stiff-filament regime where the default before stop 37 (no minimum per span) was 1.1–2.2 % low,
the dissertation's ℓ_b = 0.012 μm for the cost, and a soft and a near-threshold network.

    python benchmarks/mesh_rules.py [--only stiff|diss|3d|other] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings

import numpy as np

from semiflex.config import spec_from_dict
from semiflex.errors import ConvergenceError
from semiflex.generate import build_network, network_from_filaments
from semiflex.generate.crossings import find_crossings
from semiflex.generate.filaments import place_random
from semiflex.protocols.measure import measure_shear

RULES = {
    "m0 (default before stop 37)": dict(max_segment_lb=1.0, max_elements_lb=12, min_elements_lb=1, interior_nodes=0),
    "m2: ≥ 3/span": dict(max_segment_lb=1.0, max_elements_lb=12, min_elements_lb=1, interior_nodes=2),
    "m3: ≥ 4/span": dict(max_segment_lb=1.0, max_elements_lb=12, min_elements_lb=1, interior_nodes=3),
    "default: ≥ 4/span, none < ℓ_b/8 or min_spacing": dict(max_segment_lb=1.0, max_elements_lb=12, min_elements_lb=4,
                                             interior_nodes=0),
    "≤ 0.5 ℓ_b, ≥ 2/span": dict(max_segment_lb=0.5, max_elements_lb=12, min_elements_lb=1, interior_nodes=1),
}
BASE = "m0 (default before stop 37)"
# ≥ 8 elements per span where none is shorter than ℓ_b/64 (1e-3 μm): forcing 8 on every span (the
# first version of this script, interior_nodes = 7) put 0.4 nm elements on 3 nm spans, and at
# ℓ_b = 0.1 μm, seed 1, E_uu could not be solved (ConvergenceError)
REFERENCE = dict(max_segment_lb=0.125, max_elements_lb=96, min_elements_lb=8, interior_nodes=0)
OLD_REFERENCE = dict(max_segment_lb=0.125, max_elements_lb=96, min_elements_lb=1, interior_nodes=7)


def planar(l_b, density, W, seed):
    return {"seed": seed, "box": {"W": W}, "crosslinks": {"mode": "pin"},
            "species": [{"name": "f", "mu": 1.0, "l_b": l_b, "lengths": {"kind": "mono", "L": 2.0},
                         "density": density}]}


def rods(l_b, seed=1):
    """examples/mono3d.toml in a 2 μm cube with ℓ_b varied."""
    return {"seed": seed, "dim": 3, "box": {"W": 2.0}, "rods": {"capture": 0.05, "S": 0.0},
            "crosslinks": {"mode": "pin", "min_spacing": 0.003},
            "species": [{"name": "fibre", "mu": 1.0, "l_b": l_b, "lengths": {"kind": "mono", "L": 1.5},
                         "density": {"L_over_lc": 9.0}}]}


CASES = {
    "stiff": [(f"ℓ_b = {lb} μm, L/λ = {la}, W = {W}, seed {s}", planar(lb, {"L_over_lambda": la}, W, s))
              for lb, la, W, s in ((0.1, 5, 8, 1), (0.1, 5, 8, 3), (0.2, 5, 8, 3), (0.2, 10, 8, 1), (0.2, 10, 8, 3),
                                   (0.4, 10, 8, 1), (0.4, 10, 12, 1), (0.048, 5, 8, 1), (0.1, 10, 8, 1))],
    "3d": [(f"3D rods, ℓ_b = {lb} μm (L = 1.5 μm, L/ℓ_c = 9, W = 2), seed 1", rods(lb)) for lb in (0.02, 0.05, 0.1, 0.2)],
    "diss": [(f"ℓ_b = 0.012 μm, L/λ = {la}, W = 5, seed 1", planar(0.012, {"L_over_lambda": la}, 5.0, 1))
             for la in (2.5, 10, 30)],
    "other": [("ℓ_b = 0.003 μm, L/λ = 2.5, W = 6, seed 1", planar(0.003, {"L_over_lambda": 2.5}, 6.0, 1)),
              ("ℓ_b = 0.012 μm, L/ℓ_c = 6.5 (threshold), W = 10, seed 1", planar(0.012, {"L_over_lc": 6.5}, 10.0, 1)),
              ("ℓ_b = 0.048 μm, L/ℓ_c = 6.5 (threshold), W = 10, seed 1", planar(0.048, {"L_over_lc": 6.5}, 10.0, 1))],
}


def run_case(doc) -> dict:
    spec = spec_from_dict(doc)
    flat = spec.box.dim == 2
    if flat:
        fs = place_random(spec.box, spec.species, spec.counts(), np.random.default_rng(spec.seed))
        cr = find_crossings(fs)
    out = {}
    for name, r in {**RULES, "old reference: ≥ 8 on every span": OLD_REFERENCE, "reference": REFERENCE}.items():
        d = dict(max_segment=spec.max_segment, **r)
        if flat:
            net, rep = network_from_filaments(fs, spec.species, crosslinks=spec.crosslinks, explicit=cr, **d)
        else:
            net, rep = build_network(dataclasses.replace(spec, **d))
        try:
            s = measure_shear(net, rep.to_dict(), method="linear")
        except ConvergenceError as exc:  # a mesh too fine to solve (0.1 nm elements on 3 nm spans)
            if name == "reference":
                raise
            out[name] = {"G": float("nan"), "n_dof": int(net.n_dof), "error": str(exc)[:120]}
            continue
        out[name] = {"G": float(s.G), "n_dof": int(s.n_dof)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=sorted(CASES), default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # the long-rod and spacing warnings of the builds
    rows = []
    for group, cases in CASES.items():
        if args.only and group != args.only:
            continue
        for label, doc in cases:
            t0 = time.perf_counter()
            r = run_case(doc)
            ref, n0 = r["reference"]["G"], r[BASE]["n_dof"]
            row = {"group": group, "case": label, "G_ref": ref, "wall_s": time.perf_counter() - t0,
                   "rules": {k: {"error": v["G"] / ref - 1, "dof_vs_m0": v["n_dof"] / n0}
                             for k, v in r.items() if k != "reference"}}
            rows.append(row)
            if not args.json:
                print(f"{label}: G_ref = {ref:.6g}; " + "; ".join(
                    f"{k} {100 * v['error']:+.2f} % ({v['dof_vs_m0']:.2f}×)" for k, v in row["rules"].items()),
                    flush=True)
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
