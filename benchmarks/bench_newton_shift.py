"""Newton's shift policy under finite shear: factorisations and time, old policy beside the current.

:func:`semiflex.solve.minimize.minimize_newton` factorises E_uu + τI; τ follows the most negative
curvature (the ladder of the shift policy, semiflex.solve.linalg.SHIFT). At finite strain the
affine start buckles filaments and E_uu stays indefinite for many iterations, so the policy
decides how many factorisations fail before one succeeds and how strongly τ damps the step.
This script runs the same strain steps with the earlier ladder (÷100, ×10) and the current one
on the same networks, interleaved (old, new, new, old, ...), and prints iterations,
factorisations (failed ones included), wall time and the energy reached. Both must converge;
where the energies differ beyond 1e-9 (relative) the two reached different local minima, and the
lower one is named.

``--compare gallop`` runs the current ladder twice instead, climbing it one rung at a time and
galloping (rungs 0, 1, 2, 4, … then bisection: the same rung, fewer refusals; what
minimize_newton does where a refusal costs a full factorisation, cholespy and SuperLU), on the
``--backend`` given; ``--compare backends`` runs the current policy on every installed backend
(what a Newton equilibrium costs without scikit-sparse, README).

    python benchmarks/bench_newton_shift.py [--rounds 2] [--quick] [--compare ladder|gallop|backends]
                                            [--backend auto|cholmod|cholespy|superlu]

Networks (F-actin-like, ℓ_b = 0.012 μm, L = 2 μm, pins): the demo's (8 μm box, L/λ = 8, γ = 0.05,
80k DOF), a 6 μm box at L/λ = 8 sheared to γ = 0.1, one at L/λ = 3 (γ = 0.05) and one at
γ = 0.001 (E_uu positive definite: no shift needed). ``--quick`` keeps the 6 μm ones.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import semiflex.solve.minimize as mz
from semiflex import Box, Monodisperse, Species
from semiflex.generate import Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.protocols.shear import strain_sweep
from semiflex.solve.linalg import SHIFT, ShiftPolicy, SymmetricSolver, available_backends

# the earlier ladder: ÷100, ×10 (it also never set τ back to 0; here it does, below the
# policy's negligible level, as the current one does)
OLD = ShiftPolicy(shrink=100.0, grow=10.0)
NEW = SHIFT
CASES = [  # (box W μm, L/λ, seed, γ)
    (8.0, 8.0, 1, 0.05),
    (6.0, 8.0, 3, 0.1),
    (6.0, 3.0, 2, 0.05),
    (6.0, 8.0, 4, 0.001),
]


class _Solver(SymmetricSolver):
    """A SymmetricSolver whose ``failures_are_cheap`` is set (None: the backend's own)."""

    def __init__(self, backend: str, gallop: bool | None):
        super().__init__(backend)
        self._gallop = gallop

    @property
    def failures_are_cheap(self) -> bool:
        return super().failures_are_cheap if self._gallop is None else not self._gallop


def one(model, gamma: float, policy, backend: str = "auto", gallop: bool | None = None) -> dict:
    mz.SHIFT = policy
    solver = _Solver(backend, gallop)
    count = [0]
    factor = solver.factor

    def counted(H, shift=0.0):
        count[0] += 1
        return factor(H, shift=shift)

    solver.factor = counted
    t0 = time.perf_counter()
    s = strain_sweep(model, [gamma], method="newton", solver=solver)
    dt = time.perf_counter() - t0
    mz.SHIFT = NEW
    return {"s": dt, "it": s.steps[-1].iterations, "fac": count[0], "E": float(s.energy[-1]),
            "converged": bool(s.converged), "backend": solver.backend}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds per network (default 2)")
    ap.add_argument("--quick", action="store_true", help="only the 6 μm networks")
    ap.add_argument("--compare", choices=("ladder", "gallop", "backends"), default="ladder",
                    help="ladder: the old ladder vs the current (default); gallop: climbing vs galloping; "
                         "backends: the current policy on every installed backend")
    ap.add_argument("--backend", default="auto", help="sparse Cholesky backend (default auto; not with backends)")
    args = ap.parse_args(argv)
    if args.compare == "ladder":  # name: (policy, backend, gallop)
        variants = {"old": (OLD, args.backend, None), "current": (NEW, args.backend, None)}
        what = f"Newton shift ladder (τ ÷, ×): old {(OLD.shrink, OLD.grow)} vs current {(NEW.shrink, NEW.grow)}"
    elif args.compare == "gallop":
        variants = {"climb": (NEW, args.backend, False), "gallop": (NEW, args.backend, True)}
        what = f"Newton shift ladder {(NEW.shrink, NEW.grow)}, climbed one rung at a time vs galloping"
    else:
        variants = {b: (NEW, b, None) for b in available_backends()}
        what = "Newton with the current shift policy on every installed backend (each gallops or climbs as it does)"
    names = list(variants)
    first = names[0]
    print(f"{what}; load average {'%.2f %.2f %.2f' % os.getloadavg()}")
    sp = Species.from_bending_length("F-actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    for W, Ll, seed, g in CASES:
        if args.quick and W > 6.0:
            continue
        net, _ = build_network(NetworkSpec(Box.square(W), (sp,), (Density(L_over_lambda=Ll),), seed=seed))
        model = EnergyModel(net)
        res = {k: [] for k in names}
        for r in range(args.rounds):  # a rotating order: every variant runs first once in len(names) rounds
            for k in names[r % len(names):] + names[:r % len(names)]:
                res[k].append(one(model, g, *variants[k]))
        print(f"  W {W:g} μm, L/λ {Ll:g}, seed {seed}, γ {g:g}, {model.n_free} DOF:")
        o = res[first][0]
        for k in names:
            x = res[k][0]
            ts = ", ".join(f"{r_['s']:.1f}" for r_ in res[k])
            ratio = statistics.median(y["s"] / z["s"] for y, z in zip(res[k], res[first]))
            dE = (x["E"] - o["E"]) / abs(o["E"])
            where = "" if k == first else (f"; {ratio:.2f}× {first}'s time (median of paired rounds), " +
                                            ("same minimum" if abs(dE) <= 1e-9 else
                                             f"another minimum ({'lower' if dE < 0 else 'higher'}, {dE:.1e})"))
            print(f"    {k:8s} ({x['backend']}) {x['it']:3d} iterations, {x['fac']:3d} factorisations, {ts} s, "
                  f"E {x['E']:.12g} pN·μm, converged {x['converged']}{where}")
        if not all(res[k][0]["converged"] for k in names):
            print("    NOT CONVERGED: the comparison is void")
    print(f"  load average after {'%.2f %.2f %.2f' % os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
