"""Test-session set-up.

The default run is parallel (pytest-xdist, ``-n auto`` in pyproject.toml): one worker process
per core. Each worker's BLAS (numpy's OpenBLAS, and the system OpenBLAS under CHOLMOD) is held
to one thread, set here before any test module imports numpy, so that two workers on two cores
do not run four busy-waiting BLAS threads. A serial run (``-n 0``) keeps the machine's default.
"""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
