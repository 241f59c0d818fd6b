"""Elastic energy partition by term, species and filament (Figs. 3.6, 4.3, 5.5b, 5.7b), and
the "impurity stretching modulus set to zero" variant at the end of Sec. 4.3.

Energies are those of :class:`~semiflex.energy.model.EnergyModel`: per-element stretching
(one per chain segment, in ``net.segments`` order), bending (one per consecutive segment
pair, ``net.bends`` order) and, for spring networks, crosslink springs; pN·μm. Two entry
points:

* :func:`energy_partition` — a finite state (u, F): element energies E_e(u, F).
* :func:`energy_partition_linear` — linear response: the exact harmonic energy per unit
  strain² of the per-unit-strain field δu/δγ, ½ δdᵀ K δd per element with δd = δF d0 +
  W δu (``EnergyModel.quadratic_energies``), so E_e(γ) = γ² e_e + O(γ³). The Fig. 4.3 inset
  plots exactly these per-filament energies "normalized by γ²".

A zero-stretch variant (Sec. 4.3, last paragraph): :func:`terms_without_stretching` rebuilds
:func:`~semiflex.energy.terms.network_terms` with μ of one species multiplied by
``factor`` (0 by default) and bending kept, to pass as ``EnergyModel(net, terms=...)``.
With pinned crosslinks and interior nodes, μ = 0 exactly leaves the interior nodes of that
species free to slide along their (straight) filament at no energy cost — a zero mode of
E_uu at first order, so linear response reports the network as not rigid. Use a tiny
positive factor (:func:`zero_stretch_model` uses 1e-8 × the largest μ of the other
species) for linear response; the matrix energies are then insensitive to its value (tested).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from semiflex.analysis.nonaffinity import check_field, shear_rate, species_index, strain_of
from semiflex.energy.model import EnergyModel
from semiflex.energy.terms import HookeanStretch, network_terms
from semiflex.errors import InputError


@dataclass(frozen=True)
class EnergyPartition:
    """Energy by term and species, and per filament.

    by_term : {"stretch": {species: E}, "bend": {species: E}, ["crosslink": E]} (pN·μm, or
        pN·μm per unit strain² for ``linear``), from ``EnergyModel.group_totals``.
    stretch_per_filament, bend_per_filament : (n_filaments,) energy of every chain.
    filament_species : (n_filaments,) species index; species : names.
    total : sum of all terms. linear : per-unit-strain² harmonic energies.
    strain : γ of the state (None for linear); F : the deformation (identity for linear).
    """

    by_term: dict
    stretch_per_filament: np.ndarray
    bend_per_filament: np.ndarray
    filament_species: np.ndarray
    species: tuple[str, ...]
    total: float
    linear: bool
    strain: float | None = None
    meta: dict = field(default_factory=dict, compare=False)

    def species_total(self, species: str) -> float:
        """Stretching + bending energy of one species."""
        return self.by_term["stretch"].get(species, 0.0) + self.by_term.get("bend", {}).get(species, 0.0)

    def stretch_fraction(self, species: str | None = None) -> float:
        """E_stretch/E_total of one species (E^M_stretch/E^M_total of Fig. 4.3), or of the
        whole network (Fig. 3.6) when ``species`` is None."""
        if species is None:
            s = sum(self.by_term["stretch"].values())
            return s / self.total if self.total > 0 else float("nan")
        t = self.species_total(species)
        return self.by_term["stretch"].get(species, 0.0) / t if t > 0 else float("nan")

    def fractions(self) -> dict:
        """{(term, species): E / E_total} for the Fig. 4.3 inset bars (crosslinks as (term, None))."""
        out = {}
        for term, v in self.by_term.items():
            if isinstance(v, dict):
                for s, e in v.items():
                    out[(term, s)] = e / self.total if self.total > 0 else float("nan")
            else:
                out[(term, None)] = v / self.total if self.total > 0 else float("nan")
        return out

    def per_filament_mean(self) -> dict:
        """{species: (mean stretching, mean bending) energy per filament} (Fig. 4.3 inset)."""
        out = {}
        for i, s in enumerate(self.species):
            m = self.filament_species == i
            if m.any():
                out[s] = (float(self.stretch_per_filament[m].mean()), float(self.bend_per_filament[m].mean()))
        return out


def _per_filament(net, model, per_term) -> tuple[np.ndarray, np.ndarray]:
    _, _, sfil = net.segments
    _, _, bfil = net.bends
    st = np.zeros(net.n_filaments)
    bd = np.zeros(net.n_filaments)
    for t in model.terms:
        e = per_term[t.name]
        if t.name == "stretch" and e.size == sfil.size:
            st = np.bincount(sfil, weights=e, minlength=net.n_filaments)
        elif t.name == "bend" and e.size == bfil.size:
            bd = np.bincount(bfil, weights=e, minlength=net.n_filaments)
    return st, bd


def _result(net, model, per_term, linear, strain, F) -> EnergyPartition:
    by = model.group_totals(per_term)
    st, bd = _per_filament(net, model, per_term)
    total = float(sum(e.sum() for e in per_term.values()))
    return EnergyPartition(by, st, bd, np.asarray(net.filament_species), tuple(s.name for s in net.species),
                           total, linear, strain, {"F": np.asarray(F).tolist()})


def _model(net, model, terms):
    if model is not None:
        return model
    return EnergyModel(net, terms=terms)


def energy_partition(net, u, F, *, model: EnergyModel | None = None, terms=None) -> EnergyPartition:
    """Energy by term × species and per filament of the state (u (n_nodes, D) μm, F (D, D)).

    ``model`` (or ``terms``) selects the energy terms (default the network's own)."""
    u = check_field(net, u, planar=False)
    model = _model(net, model, terms)
    x = model.flatten(u - u[model.pinned])  # energies depend only on differences of u
    per = model.term_energies(x, F)
    return _result(net, model, per, False, strain_of(F), F)


def energy_partition_linear(net, du, *, dF=None, model: EnergyModel | None = None, terms=None,
                            x0=None, F0=None) -> EnergyPartition:
    """Harmonic energy per unit strain² of the per-unit-strain field du (n_nodes, D) μm about
    the state (x0, F0) (default the reference), for the strain direction dF (default simple
    shear along x, gradient y). Multiply by γ² for the energy at small γ; Σ = ½·G·A (½·G·V in
    3D) for simple shear, the harmonic energy E = ½ G A γ²."""
    du = check_field(net, du, "du", planar=False)
    model = _model(net, model, terms)
    D = net.box.dim
    if dF is None:
        dF = shear_rate(D)
    dF = np.asarray(dF, float)
    F0 = np.eye(D) if F0 is None else np.asarray(F0, float)
    x0 = model.zeros() if x0 is None else np.asarray(x0, float)
    dx = model.flatten(du - du[model.pinned])
    per = model.quadratic_energies(x0, F0, dx, dF)
    return _result(net, model, per, True, None, F0)


def terms_without_stretching(net, species, factor: float = 0.0, *, mu: float | None = None) -> list:
    """The network's energy terms with the stretching modulus μ of ``species`` (name or
    index) multiplied by ``factor`` (0: "impurity stretching modulus set to zero",
    Sec. 4.3), or set to the absolute value ``mu`` (pN) if given; bending and all other
    species unchanged. For linear response use :func:`zero_stretch_model`."""
    si = species_index(net, species)
    out = []
    for t in network_terms(net):
        if isinstance(t, HookeanStretch):
            m = np.array(t.mu, dtype=float)
            sel = t.group == si
            m[sel] = float(mu) if mu is not None else m[sel] * float(factor)
            t = replace(t, mu=m)
        out.append(t)
    return out


def zero_stretch_model(net, species, rel: float = 1e-8, **kw) -> EnergyModel:
    """EnergyModel for linear response with ``species``' stretching modulus replaced by
    μ_eff = rel × max μ of the other species (pN), bending unchanged.

    Why not exactly 0: see the module docstring (axial sliding of interior nodes is a zero
    mode). rel = 1e-8 keeps those modes' stiffness ~1e-8 of the stiffest spring, above the
    roundoff floor of the Cholesky factorisation (1e-10 failed in our tests) while the
    energy they carry is negligible: on a 6 μm, L/ℓ_c = 25, ℓ_b = 1.4e-4 μm actin matrix
    with 6 impurities (μ = 100 pN) G changed by 7e-5 (relative) between rel = 1e-8 and
    1e-9 and the impurities' stretching energy was < 1e-4 of the total. Check the same
    for other parameters by comparing two values of ``rel``."""
    si = species_index(net, species)
    others = [s.mu for i, s in enumerate(net.species) if i != si]
    if not others:  # rel × its own μ only rescales the network: G ∝ rel, no stretch-free modulus
        raise InputError(f"zero stretch of {net.species[si].name!r}: the network has no other species, so "
                         f"without its stretching nothing is rigid (G = 0 for straight pinned filaments); "
                         f"the variant of Sec. 4.3 zeroes the stretching of an impurity species in a matrix")
    scale = max(others)
    return EnergyModel(net, terms=terms_without_stretching(net, species, mu=rel * scale), **kw)
