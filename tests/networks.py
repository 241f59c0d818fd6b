"""Networks shared by several test files: configurations as TOML text (parsed by semiflex.config), and builders."""

#: a 4 μm box of 2 μm F-actin-like filaments at L/λ = 4, pins: about a second to build and shear
TINY_TOML = """
seed = 1
[box]
W = 4.0
[[species]]
name = "actin"
mu = 1.0
l_b = 0.012
lengths = { kind = "mono", L = 2.0 }
density = { L_over_lambda = 4.0 }
[crosslinks]
mode = "pin"
"""


#: 3D rods (2 μm box, L/ℓ_c = 6, seed 3) joined across their gaps by central springs with rest
#: lengths: about 1 000 nodes and 200 labile sites, a second to build
RODS3D_SPRINGS = {"seed": 3, "dim": 3, "box": {"W": 2.0}, "rods": {"capture": 0.06},
                  "species": [{"name": "rod", "mu": 1.0, "l_b": 0.05, "lengths": {"kind": "mono", "L": 2.0},
                               "density": {"L_over_lc": 6.0}}],
                  "crosslinks": {"mode": "spring", "k": 50.0}, "discretization": {"max_segment": 0.25}}


def rods3d_spring_network():
    """The network of :data:`RODS3D_SPRINGS`."""
    from semiflex.config import spec_from_dict
    from semiflex.generate import build_from_spec

    return build_from_spec(spec_from_dict(RODS3D_SPRINGS))[0]


def lifted_planar_network(Lz: float):
    """A 2D Mikado network (3 μm box, L/λ = 6, seed 3, one interior node per span) and the same
    network lifted into a 3D box of height Lz (μm) at z = Lz/2: (net2, model2, linear response 2,
    net3, model3). The lifted bond vectors get a zero z component; net3 carries what the energy,
    the response and the maps read (nodes, species, box, positions)."""
    import dataclasses
    from types import SimpleNamespace

    import numpy as np

    from semiflex import Box, Monodisperse, Species
    from semiflex.energy.model import EnergyModel
    from semiflex.generate import Density, NetworkSpec, build_network
    from semiflex.solve.response import linear_response

    sp = Species.from_bending_length("actin", 1.0, 0.05, Monodisperse(2.0))
    net2, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=6.0),), seed=3,
                                        max_segment_lb=0, interior_nodes=1))
    m2 = EnergyModel(net2)
    lift = [dataclasses.replace(t, d0=np.concatenate([t.d0, np.zeros(t.d0.shape[:2] + (1,))], axis=2))
            for t in m2.terms]
    net3 = SimpleNamespace(n_nodes=net2.n_nodes, filament_nodes=net2.filament_nodes, species=net2.species,
                           box=Box(net2.box.Lx, net2.box.Ly, Lz),
                           positions=np.c_[net2.positions, np.full(net2.n_nodes, 0.5 * Lz)])
    return net2, m2, linear_response(m2), net3, EnergyModel(net3, lift, pinned=m2.pinned)


def element_assembly(model, x, F):
    """E, ∂E/∂x, ∂E/∂F and the per-term totals of ``model`` at (x, F), assembled element by
    element from the term tables (einsum gathers of the node displacements, bincount onto the
    nodes): independent of the sparse bond-vector operator of EnergyModel.evaluate."""
    import numpy as np

    u = model.displacements(x)
    D = model.dim
    g = np.zeros(D * model.network.n_nodes)
    gF = np.zeros((D, D))
    parts = {}
    for t in model.terms:
        e, ge, _ = t.law(model.bond_vectors(t, u, F), order=1)
        parts[t.name] = float(e.sum())
        gn = np.einsum("evm,evk->emk", t.weights, ge)
        idx = D * t.nodes[:, :, None] + np.arange(D)
        g += np.bincount(idx.ravel(), weights=gn.ravel(), minlength=g.size)
        gF += np.einsum("eva,evb->ab", ge, t.d0)
    return sum(parts.values()), g[model.dof_map >= 0], gF, parts
