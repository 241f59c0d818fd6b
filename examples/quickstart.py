"""Quick start with the Python API: build a random F-actin-like network, shear it, read its
shear modulus G and where the energy goes (stretching vs bending), and draw the partition.

    python examples/quickstart.py [-o quickstart.png] [--box 6] [--L-over-lambda 8] [--seed 1]

Units: μm, pN; 2D moduli in pN/μm. The figure shows the network sheared by the exact linear
response (non-affine relaxation included), each segment coloured by the stretching share of
its energy, as in `semiflex demo` (which draws a finite-strain Newton equilibrium instead).
"""

import argparse

import numpy as np

from semiflex import Box, Monodisperse, Species
from semiflex.box import simple_shear
from semiflex.generate import Density, NetworkSpec, build_network
from semiflex.energy.model import EnergyModel
from semiflex.viz.figures import plot_energy_map, save_figure
from semiflex.protocols.measure import measure_shear
from semiflex.solve.response import linear_response


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="quickstart.png", help="figure file (png, svg, pdf, …)")
    ap.add_argument("--box", type=float, default=6.0, help="side of the square box, μm (filaments are 2 μm)")
    ap.add_argument("--L-over-lambda", dest="L_over_lambda", type=float, default=8.0,
                    help="filament length over the non-affinity length λ (the crossover is near 8)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)

    # 1. build: one species (stretching modulus μ = 1 pN, bending length ℓ_b = √(κ/μ) = 12 nm,
    #    filaments of 2 μm), as many as give L/λ, crosslinked rigidly where they cross
    actin = Species.from_bending_length("actin", mu=1.0, l_b=0.012, lengths=Monodisperse(2.0))
    spec = NetworkSpec(Box.square(a.box), (actin,), (Density(L_over_lambda=a.L_over_lambda),), seed=a.seed)
    net, report = build_network(spec)

    # 2. shear: G by exact linear response (one sparse factorisation), with its explanation
    s = measure_shear(net, report.to_dict())
    print(f"{net.n_filaments} filaments, {net.n_crosslinks} crosslinks, {s.n_dof} DOF, L/λ = {s.L_over_lambda:.2f}")
    print(f"G = {s.G:.4g} pN/μm = {s.G_over_G_affine:.3f} × G_affine ({s.G_affine:.4g} pN/μm, {s.G_affine_formula})")
    print(f"energy: {s.stretch_fraction:.1%} stretching, {s.bend_fraction:.1%} bending, "
          f"{s.crosslink_fraction:.1%} crosslinks; by species (pN·μm per unit strain²): {s.partition}")

    # 3. plot: the non-affine field at γ = 0.05 with the harmonic energy of every element
    model = EnergyModel(net)
    v = model.flatten(linear_response(model).nonaffine_per_strain)  # δu/δγ, μm per unit strain
    gamma = 0.05
    dF = simple_shear(1.0) - np.eye(2)  # δF/δγ
    per_element = model.quadratic_energies(model.zeros(), np.eye(2), v, dF)
    fig = plot_energy_map(net, model, gamma * v, simple_shear(gamma), per_element,
                          title=f"linear response drawn at γ = {gamma:g}: G/G_affine = {s.G_over_G_affine:.2f}, "
                                f"{s.stretch_fraction:.0%} of the energy in stretching")
    save_figure(fig, a.output)
    print(f"figure: {a.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
