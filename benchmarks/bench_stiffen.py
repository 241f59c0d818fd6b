"""Speed of the nonlinear shear sweep (issue 19 item 6): a 50-point strain sweep to γ = 0.5 by
continuation (semiflex.protocols.stiffen: tangent predictor, Newton corrector, the exact K at
every point) against the dissertation's method on the same sweep, L-BFGS-B from the previous
equilibrium at each strain (K then only from finite differences of σ).

The network is examples/mono.toml (Mikado, L = 2 μm, ℓ_b = 12 nm, L/λ = 10) in a box of side
``--box`` (8 μm: about 1e5 DOF). L-BFGS-B takes minutes per strain at this size, so it runs
only the first ``--lbfgsb-steps`` strains of the sweep (each capped at ``--lbfgsb-cap`` s of wall
time; a capped step is reported as unconverged), and the figure compared is the time per
strain: the projection to the whole sweep is that ratio, stated as a projection. The two are
run one after the other in one process (interleave by running the script twice if the
machine's speed varies).

    python benchmarks/bench_stiffen.py [--box 8] [--points 50] [--max-strain 0.5]
        [--lbfgsb-steps 2] [--lbfgsb-cap 600]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from semiflex.config import load_config  # noqa: E402
from semiflex.energy.model import EnergyModel  # noqa: E402
from semiflex.generate import build_network  # noqa: E402
from semiflex.protocols.stiffen import strain_grid, strain_stiffening  # noqa: E402
from semiflex.solve.minimize import minimize_lbfgsb  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--box", type=float, default=8.0)
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--max-strain", type=float, default=0.5)
    ap.add_argument("--lbfgsb-steps", type=int, default=2)
    ap.add_argument("--lbfgsb-cap", type=float, default=600.0)
    ap.add_argument("--verbose", action="store_true", help="log every refused continuation step")
    a = ap.parse_args()
    if a.verbose:
        import logging

        logging.basicConfig(format="    %(relativeCreated)8.0f ms %(message)s")
        logging.getLogger("semiflex.protocols.stiffen").setLevel(logging.DEBUG)
    up = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; uptime: {up}")
    spec, doc = load_config(os.path.join(ROOT, "examples", "mono.toml"))
    import dataclasses

    from semiflex.box import Box

    spec = dataclasses.replace(spec, box=Box.square(a.box))
    t0 = time.perf_counter()
    net, rep = build_network(spec)
    model = EnergyModel(net)
    print(f"network: box {a.box:g} μm, {net.n_filaments} filaments, {model.n_free} DOF "
          f"(built in {time.perf_counter() - t0:.1f} s)")
    grid = strain_grid(a.max_strain, a.points)

    t0 = time.perf_counter()

    def show(p):
        if p.stage == "stiffen":
            print(f"  point {p.done}/{p.total}: γ = {p.info['gamma']:.3g}, K/G0 = {p.info['K_over_G0']:.4g} "
                  f"({time.perf_counter() - t0:.1f} s)", flush=True)

    c = strain_stiffening(model, grid, progress=show)
    t_cont = time.perf_counter() - t0
    print(f"continuation: {c.gamma.size}/{grid.size} points to γ = {c.gamma[-1]:.3g} in {t_cont:.1f} s "
          f"({t_cont / max(c.gamma.size, 1):.2f} s per point; {c.substeps} substeps, {c.rejected} rejected, "
          f"{c.snaps} snaps, {c.newton_iterations} Newton iterations); converged {c.converged} {c.stop_reason}")
    print(f"  K/G0 at γ = {c.gamma[0]:.3g}, {c.gamma[c.gamma.size // 2]:.3g}, {c.gamma[-1]:.3g}: "
          f"{c.K[0] / c.G0:.4g}, {c.K[c.gamma.size // 2] / c.G0:.4g}, {c.K[-1] / c.G0:.4g}")

    x = model.zeros()
    t_l, n_l, conv = 0.0, 0, []
    for g in grid[: a.lbfgsb_steps]:
        F = np.array([[1.0, g], [0.0, 1.0]])
        t0 = time.perf_counter()
        state = {"t0": t0}

        def cap(p, state=state):
            if p.stage == "minimise" and p.total is None and time.perf_counter() - state["t0"] > a.lbfgsb_cap:
                raise StopIteration

        r = minimize_lbfgsb(model, F, x, progress=cap)
        dt = time.perf_counter() - t0
        t_l += dt
        n_l += 1
        conv.append(r.converged)
        x = r.x
        sig = model.gradient_F(r.x, F)[0, 1] / model.area
        i = int(np.argmin(np.abs(c.gamma - g))) if c.gamma.size else 0
        ref = c.sigma[i] if c.gamma.size else float("nan")
        print(f"L-BFGS-B γ = {g:.3g}: {dt:.1f} s, converged {r.converged} (residual {r.residual:.2g}, "
              f"{r.iterations} iterations); σ = {sig:.6g} vs continuation {ref:.6g}")
    per_l = t_l / max(n_l, 1)
    per_c = t_cont / max(c.gamma.size, 1)
    print(f"time per strain: continuation {per_c:.2f} s (exact K included), L-BFGS-B {per_l:.1f} s "
          f"({'all converged' if all(conv) else 'NOT all converged: a lower bound'}); ratio {per_l / per_c:.1f}×; "
          f"projected L-BFGS-B sweep of {grid.size} strains ≈ {per_l * grid.size / 60:.0f} min "
          f"(measured on {n_l} strains)")
    print(f"uptime after: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")


if __name__ == "__main__":
    main()
