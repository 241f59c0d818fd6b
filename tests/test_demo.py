"""`semiflex demo`: the figure is drawn from the visible periodic copies only (the same
pixels as all nine copies), and the command says what it is doing, stage by stage."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.generate import Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.protocols.shear import strain_sweep

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def sheared():
    sp = Species.from_bending_length("F-actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=5.0),), seed=1))
    m = EnergyModel(net)
    sw = strain_sweep(m, [0.05])
    sw.require_converged()
    F = simple_shear(0.05)
    return net, m, sw.states[-1], F, m.term_energies(sw.states[-1], F)


def _all_nine_copies(ax, segs, colors, lw, box, F, view):
    """The reference: every periodic copy drawn, clipped by the axes."""
    from matplotlib.collections import LineCollection

    a1, a2 = F @ np.array([box.Lx, 0.0]), F @ np.array([0.0, box.Ly])
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            ax.add_collection(LineCollection(segs + i * a1 + j * a2, colors=colors, linewidths=lw))


@pytest.mark.parametrize("kind", ["energy", "zoom", "network"])
def test_figures_are_pixel_identical_to_drawing_every_copy(sheared, kind, tmp_path, monkeypatch):
    import matplotlib.image as mpimg

    from semiflex.viz import figures as plot

    net, m, x, F, per = sheared

    def draw(path):
        if kind == "network":
            fig = plot.plot_network(net)
        else:
            fig = plot.plot_energy_map(net, m, x, F, per, title="a\nb",
                                       zoom=(1.5, 1.5, 0.6) if kind == "zoom" else None)
        plot.save_figure(fig, path)
        return mpimg.imread(path)

    fast = draw(tmp_path / "fast.png")
    monkeypatch.setattr(plot, "_draw_images", _all_nine_copies)
    ref = draw(tmp_path / "ref.png")
    assert fast.shape == ref.shape and np.array_equal(fast, ref)
    assert (ref[..., :3] < 0.9).any()  # something was drawn


def test_demo_says_what_it_does_and_json_is_the_result(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "semiflex.cli", "demo", "--box", "3", "--L-over-lambda", "5"]
    r = subprocess.run(cmd + ["-o", str(tmp_path / "d.png")], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    for k, stage in enumerate(("build", "response", "shear", "figure"), start=1):
        assert re.search(rf"^demo \[{k}/4\] {stage}: ", r.stdout, re.M), r.stdout
    assert len(re.findall(r"\(\d+\.\d s\)$", r.stdout, re.M)) == 4  # each stage's wall time
    assert (tmp_path / "d.png").stat().st_size > 0
    j = subprocess.run(cmd + ["-o", str(tmp_path / "j.png"), "--json"], env=env, capture_output=True, text=True,
                       timeout=600)
    assert j.returncode == 0 and j.stderr == ""
    out = json.loads(j.stdout)  # the whole stdout is the one JSON object
    assert {"G", "G_newton", "newton_converged", "figure", "wall_s", "stretch_fraction"} <= set(out)
    assert out["newton_converged"] is True and "demo [" not in j.stdout
