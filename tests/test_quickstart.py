"""The README's Python quick start and examples/quickstart.py run as written (on a smaller box)
and print a modulus and an energy partition that add up."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
                MPLBACKEND="Agg")


def _fractions(text):
    m = re.search(r"G = ([0-9.eE+-]+) pN/μm = ([0-9.]+) × ", text)
    assert m, text
    G, ratio = float(m.group(1)), float(m.group(2))
    stretch = float(re.search(r"([0-9.]+)% stretching", text).group(1))
    bend = float(re.search(r"([0-9.]+)% bending", text).group(1))
    return G, ratio, stretch, bend


def test_examples_quickstart_runs_and_writes_its_figure(tmp_path):
    fig = tmp_path / "q.png"
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py"), "-o", str(fig), "--box", "3",
                        "--L-over-lambda", "5"], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    G, ratio, stretch, bend = _fractions(r.stdout)
    assert G > 0 and 0 < ratio < 1  # a random network is softer than affine
    assert abs(stretch + bend - 100.0) < 0.2 and f"figure: {fig}" in r.stdout  # pins: no crosslink energy
    assert fig.stat().st_size > 10_000 and fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_readme_quick_start_runs(tmp_path):
    """The code block of the README's 'Quick start in Python', with a 3 μm box instead of 6."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Quick start in Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert "Box.square(6.0)" in code
    code = code.replace("Box.square(6.0)", "Box.square(3.0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    G, ratio, stretch, bend = _fractions(r.stdout)
    assert G > 0 and 0 < ratio < 1 and abs(stretch + bend - 100) <= 1  # whole percent, rounded
    assert (tmp_path / "network.png").stat().st_size > 10_000
