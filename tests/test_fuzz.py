"""Runs the fuzz cases of tests/fuzz_inputs.py in a child pytest whose address space is capped,
and checks that no case crashed and that the child's peak resident memory stayed bounded.

The bound is the one docs/formats.md states for a small input: at most FUZZ_AS_CAP of address
space (a case that tries to allocate more gets a MemoryError, which the cases treat as a
failure) and at most FUZZ_RSS_BOUND resident.
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import pytest

FUZZ_AS_CAP = 3 << 30  # bytes of address space for the whole child (imports included)
FUZZ_RSS_BOUND_MIB = 1500


def _cap():  # runs in the child before exec
    resource.setrlimit(resource.RLIMIT_AS, (FUZZ_AS_CAP, FUZZ_AS_CAP))


@pytest.mark.slow
def test_fuzz_inputs_under_a_memory_cap(tmp_path):
    pytest.importorskip("hypothesis")
    pytest.importorskip("tomli_w")
    here = Path(__file__).parent
    report = tmp_path / "rss.txt"
    code = ("import resource, sys, pytest\n"
            f"rc = pytest.main([{str(here / 'fuzz_inputs.py')!r}, '-q', '-n', '0', '-p', 'no:cacheprovider', "
            f"'-W', 'ignore::DeprecationWarning', '--basetemp', {str(tmp_path / 'base')!r}])\n"
            # VmHWM: the peak of this program's own memory map. ru_maxrss would also count the
            # pages of the forked parent before exec (a pytest worker that has run other files).
            "peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "try:\n"
            "    peak = next(int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM:'))\n"
            "except (OSError, StopIteration):\n"
            "    pass\n"
            f"open({str(report)!r}, 'w').write(str(peak))\n"
            "sys.exit(int(rc))\n")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900,
                       preexec_fn=_cap, env=env, cwd=str(here.parent))
    assert r.returncode == 0, (r.stdout[-6000:] + r.stderr[-3000:])
    assert re.search(r"\d+ passed", r.stdout), r.stdout[-2000:]
    rss_mib = int(report.read_text()) / 1024
    assert rss_mib < FUZZ_RSS_BOUND_MIB, f"peak resident memory {rss_mib:.0f} MiB"
