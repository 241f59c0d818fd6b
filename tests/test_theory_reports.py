"""What the reports say about a network's density and order: the closed form chosen for ℓ_c,
the matrix's own ℓ_c for several species, the exponent z of λ, the matrix's order parameter,
and the minimum-spacing rule's share of the crossings. Each test fails on the code before the
fix it names (a number printed with exit status 0 that described another network)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from semiflex import theory
from semiflex.cli import main
from semiflex.errors import InputError, ModelWarning

SPECIES = """
[[species]]
name = "actin"
mu = 1.0
l_b = {lb}
lengths = {lengths}
orientation = {orientation}
density = {density}
"""


def _config(tmp_path, name: str, W: float = 6.0, seed: int = 2, extra: str = "", **species) -> str:
    sp = {"lb": 0.012, "lengths": '{ kind = "mono", L = 1.0 }', "orientation": '{ kind = "isotropic" }',
          "density": "{ L_over_lc = 10.0 }"}
    sp.update(species)
    p = tmp_path / f"{name}.toml"
    p.write_text(f"seed = {seed}\n[box]\nW = {W}\n" + SPECIES.format(**sp) + extra, encoding="utf-8")
    return str(p)


def _run(capsys, *argv) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_a_nematic_network_with_a_length_distribution_has_no_closed_form_l_c(tmp_path, capsys):
    """Was the isotropic (A.15), half the measured spacing at S = 0.9; and `shear` refused the
    network, naming (5.7), which is monodisperse. Now ℓ_c and G_affine are NaN ("none") and G is
    measured; a monodisperse nematic network still gets (5.2)."""
    cfg = _config(tmp_path, "binem", lengths='{ kind = "bidisperse", L_short = 0.5, ratio = 4.0, '
                  'long_length_fraction = 0.5 }', orientation='{ kind = "nematic", S = 0.9 }',
                  density="{ count = 1200 }", lb=0.006)
    g = _run(capsys, "generate", cfg, "--json")
    assert g["l_c_theory"] is None and g["l_c_theory_formula"] == "none"
    s = _run(capsys, "shear", cfg, "--json")
    assert s["G"] > 0 and s["G_affine"] is None and s["G_affine_formula"].startswith("none")
    mono = _config(tmp_path, "nem", orientation='{ kind = "nematic", S = 0.7 }', density="{ L_over_lc = 15.0 }")
    g = _run(capsys, "generate", mono, "--json")
    assert g["l_c_theory_formula"] == "(5.2)"


def test_the_theory_task_reads_the_order_and_the_z_of_the_density(tmp_path, capsys):
    """`semiflex task theory` used the isotropic (A.16) for a nematic network and z = 1/3 for
    every λ; it now gives what `generate` gives: (5.2), and L/λ with the density's z."""
    nem = _config(tmp_path, "nem", orientation='{ kind = "nematic", S = 0.7 }', density="{ L_over_lc = 15.0 }")
    t = _run(capsys, "task", "theory", nem, "--json")
    g = _run(capsys, "generate", nem, "--json")
    assert t["l_c_theory"] == pytest.approx(g["l_c_theory"], rel=1e-12)
    assert 1.0 / t["l_c_theory"] == pytest.approx(15.0, rel=1e-3)  # solved from L/ℓ_c = 15, count rounded
    z = _config(tmp_path, "z", density="{ L_over_lambda = 10.0, z = 0.2 }")
    t = _run(capsys, "task", "theory", z, "--json")
    assert t["L_over_lambda"] == pytest.approx(10.0, rel=2e-3)  # the count is rounded to an integer


def test_reported_L_over_lambda_uses_the_z_the_density_was_solved_with(tmp_path, capsys):
    """Asked for L/λ = 10 with z = 0.2, generate and shear reported 7.8 (z = 1/3)."""
    z = _config(tmp_path, "z", density="{ L_over_lambda = 10.0, z = 0.2 }", seed=1)
    g = _run(capsys, "generate", z, "--json")
    lam = theory.nonaffinity_length(g["l_c"], 0.012, 0.2)
    assert g["L_over_lambda"] == pytest.approx(1.0 / lam, rel=1e-12)
    assert abs(g["L_over_lambda"] - 10.0) < 0.6  # one sample: ℓ_c scatters by a few %
    s = _run(capsys, "shear", z, "--json")
    assert s["L_over_lambda"] == pytest.approx(g["L_over_lambda"], rel=1e-12)


def test_a_stored_network_meta_z_is_checked():
    from semiflex.affine import L_over_lambda
    from semiflex.config import load_config
    from semiflex.generate import build_from_spec

    spec, _ = load_config("examples/mono.toml")
    net, rep = build_from_spec(spec)
    assert net.meta["lambda_z"] == pytest.approx(1.0 / 3.0)
    net.meta["lambda_z"] = 7.0  # as an edited HDF5 file could say
    with pytest.raises(InputError, match="lambda_z"):
        L_over_lambda(net, rep["l_c"])


def test_several_species_report_the_matrix_l_c_everywhere(tmp_path, capsys):
    """A composite: `generate` put every crosslink (matrix–rod ones too) into L/λ and L/ℓ_c while
    `shear` used the matrix's own ℓ_c, and `shear`'s l_c_over_theory divided the all-crosslink ℓ_c
    by the matrix-only closed form. Now both use the matrix's ℓ_c (Chapter 4)."""
    extra = ('\n[[species]]\nname = "mt"\nmu = 1.0\nkappa = 0.036\nlengths = { kind = "mono", L = 3.0 }\n'
             'density = { number_density = 1.0 }\n[crosslinks]\nmode = "pin"\nforbidden = [["mt", "mt"]]\n')
    cfg = _config(tmp_path, "comp", density="{ L_over_lambda = 5.0 }", seed=4, extra=extra)
    g = _run(capsys, "generate", cfg, "--json")
    s = _run(capsys, "shear", cfg, "--json")
    assert g["L_over_lambda"] == pytest.approx(s["L_over_lambda"], rel=1e-12)
    assert s["l_c_matrix"] > 1.05 * s["l_c"]  # matrix–rod crosslinks shorten the all-crosslink ℓ_c
    assert s["l_c_over_theory"] == pytest.approx(s["l_c_matrix"] / s["l_c_theory"], rel=1e-12)
    assert abs(s["l_c_over_theory"] - 1.0) < 0.05  # measured vs (A.16), one sample
    assert abs(g["L_over_lambda"] - 5.0) < 0.4


def test_the_measured_order_is_the_matrix_s(tmp_path, capsys):
    """With an isotropic second species the printed S averaged over both (0.51 beside a target
    of 0.9); it is now the matrix's."""
    extra = ('\n[[species]]\nname = "iso"\nmu = 1.0\nl_b = 0.012\nlengths = { kind = "mono", L = 1.0 }\n'
             'density = { count = 900 }\n')
    cfg = _config(tmp_path, "nemcomp", orientation='{ kind = "nematic", S = 0.9 }', seed=4, extra=extra)
    g = _run(capsys, "generate", cfg, "--json")
    assert g["S_target"] == 0.9 and abs(g["S"] - 0.9) < 0.03


def test_min_spacing_that_drops_most_crossings_is_refused_and_a_large_share_warned(tmp_path):
    """The default rule is absolute (0.003 μm): the same network scaled down 20× lost 55 % of
    its crossings and reported G/G_affine 3× low with exit 0. Now > 50 % is refused and > 20 %
    warned; examples/mono.toml (4 %) passes silently, and so does a value set explicitly."""
    from semiflex.config import load_config
    from semiflex.generate import build_from_spec

    def build(path):
        spec, _ = load_config(path)
        return build_from_spec(spec)

    small = _config(tmp_path, "small", W=0.3, lengths='{ kind = "mono", L = 0.05 }', lb=6e-4,
                    density="{ L_over_lc = 15.0 }", seed=3)
    with pytest.raises(InputError, match="default crosslinks.min_spacing = 0.003 μm dropped .* crossings"):
        build(small)
    mid = _config(tmp_path, "mid", W=1.2, lengths='{ kind = "mono", L = 0.2 }', lb=0.0024,
                  density="{ L_over_lc = 15.0 }", seed=3)
    with pytest.warns(ModelWarning, match="min_spacing"):
        _, rep = build(mid)
    n = rep["n_crossings"] - rep["removed"]["crosslinks_forbidden_pair"]
    assert 0.2 < rep["removed"]["crosslinks_min_spacing"] / n <= 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        _, rep = build("examples/mono.toml")
        assert np.isfinite(rep["l_c"])
        chosen = _config(tmp_path, "chosen", W=1.2, lengths='{ kind = "mono", L = 0.2 }', lb=0.0024,
                         density="{ L_over_lc = 15.0 }", seed=3, extra="[crosslinks]\nmin_spacing = 0.004\n")
        _, rep = build(chosen)  # an explicit value: taken as meant, more dropped, no warning
        n = rep["n_crossings"] - rep["removed"]["crosslinks_forbidden_pair"]
        assert rep["removed"]["crosslinks_min_spacing"] / n > 0.2
