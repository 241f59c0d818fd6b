"""Study throughput: runs/minute of a 100-network study on the local process pool vs one process.

Each run builds a small monodisperse network (box 5 μm, L/λ from 4 to 12) and computes its
exact linear response. Both passes use fresh result directories, so nothing is skipped.

    python benchmarks/bench_study.py [--runs 100] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import textwrap
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--box", type=float, default=5.0)
    a = ap.parse_args()
    from semiflex.study import load_study, run_study

    n_seeds = max(1, a.runs // 5)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "bench.toml"
        p.write_text(textwrap.dedent(f"""
            name = "bench"
            task = "linear"
            [base]
            seed = 1
            [base.box]
            W = {a.box}
            [[base.species]]
            name = "actin"
            mu = 1.0
            l_b = 0.012
            lengths = {{ kind = "mono", L = 2.0 }}
            density = {{ L_over_lambda = 6.0 }}
            [grid]
            "species.0.density.L_over_lambda" = [4.0, 6.0, 8.0, 10.0, 12.0]
            seed = {list(range(1, n_seeds + 1))}
            """))
        st = load_study(p)
        rates = {}
        for workers in (1, a.workers):
            t0 = time.perf_counter()
            s = run_study(st, Path(tmp) / f"res{workers}", workers=workers)
            dt = time.perf_counter() - t0
            rates[workers] = 60 * (s.done + s.failed) / dt
            print(f"workers={workers}: {s.done + s.failed} runs in {dt:.1f} s = {rates[workers]:.1f} runs/min "
                  f"({s.failed} failed)")
        print(f"speed-up pool/serial = {rates[a.workers] / rates[1]:.2f}x  (target ≥ 1.8x on 2 cores)")


if __name__ == "__main__":
    main()
