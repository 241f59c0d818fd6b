"""G and G_Born of pinned 3D rods as the mesh is refined (docs/results_3d.md, "Why not the full
Born modulus" in the crossover section).

The midpoint pins kink the rods; under an affine deformation a kink's angle changes at one node,
so its discrete bending energy κΔθ²/ℓ grows as the elements beside it shrink. The relaxed G
converges and G_Born does not; the Born modulus of stretching alone (G_Born,stretch, without
the bending term) does not depend on the mesh. The rods of examples/mono3d.toml in a 2 μm cube (the 3D rows of
benchmarks/mesh_rules.py), the same rods at every mesh; G in pN/μm².

    python benchmarks/born_kinks.py [--l-b 0.05] [--seed 1]
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings

from semiflex.config import spec_from_dict
from semiflex.generate import build_network
from semiflex.protocols.measure import measure_shear

MESHES = {
    "≤ ℓ_b, no minimum (before stop 37)": dict(min_elements_lb=1),
    "≤ ℓ_b, ≥ 4/span (default)": dict(),
    "≤ ℓ_b/2, ≥ 8/span": dict(min_elements_lb=8, max_segment_lb=0.5, max_elements_lb=24),
    "≤ ℓ_b/8, ≥ 8/span": dict(min_elements_lb=8, max_segment_lb=0.125, max_elements_lb=96),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--l-b", type=float, default=0.05, help="bending length, μm")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # the long-rod warning of the build
    doc = {"seed": args.seed, "dim": 3, "box": {"W": 2.0}, "rods": {"capture": 0.05, "S": 0.0},
           "crosslinks": {"mode": "pin", "min_spacing": 0.003},
           "species": [{"name": "fibre", "mu": 1.0, "l_b": args.l_b, "lengths": {"kind": "mono", "L": 1.5},
                        "density": {"L_over_lc": 9.0}}]}
    spec = spec_from_dict(doc)
    for label, kw in MESHES.items():
        net, rep = build_network(dataclasses.replace(spec, **kw))
        s = measure_shear(net, rep.to_dict(), method="linear")
        print(f"{label:36s} {s.n_dof:8d} DOF  G = {s.G:.5g}  G_Born = {s.G_born:.4g}  G/G_Born = {s.G / s.G_born:.4g}"
              f"  G_Born,stretch = {s.G_born_stretch:.6g}  G/G_Born,stretch = {s.G / s.G_born_stretch:.5g}"
              f"  G_aff (3D.3) = {s.G_affine:.5g}")


if __name__ == "__main__":
    main()
