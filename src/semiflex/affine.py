"""Bridges from a built network to the closed-form predictions of :mod:`semiflex.theory`.

Which formula applies depends on the network and on the chapter being reproduced.
``formula="auto"`` (the default): monodisperse isotropic → (4.2) with the measured ℓ_c of all
crossings (before the minimum-spacing rule drops any); polydisperse isotropic → (A.18);
nematic → (5.7)/(B.9). A figure of the dissertation uses one normalisation for all its
series, so a study names it explicitly (:data:`AFFINE_FORMULAS`): Chapter 3 divides every
series, monodisperse included, by (3.5) = (A.18) from the number density; Chapter 4 by (4.2)
of the matrix; Chapter 5 by (5.7). For several species the prediction is that of the matrix
(species 0) alone, as in Chapter 4. Every function returns the value and the name of the
formula used, so reports can say what they compared against. A measured ℓ_c (from a build
report, possibly read from an untrusted file) must be a positive length with every species'
ℓ_b/ℓ_c in its stated range (:mod:`semiflex.limits`), else InputError.
"""

from __future__ import annotations

import numpy as np

from semiflex import limits, theory


#: meta["source"] of the diluted lattices (:mod:`semiflex.generate.lattice`, ``lattice3d``)
LATTICE_SOURCES = ("triangular", "fcc", "sc")


def network_kind(net) -> str:
    """Which closed forms describe ``net``: "mikado" (a generated planar network, Chapters
    3–5), "rods3d" (generated 3D rods, docs/theory_3d.md), "lattice" (a diluted lattice: no
    closed form, its Born modulus is the affine reference) or "user" (imported filaments)."""
    src = (net.meta or {}).get("source")
    if src in LATTICE_SOURCES:
        return "lattice"
    if src == "user":
        return "user"
    if net.box.dim == 3:
        return "rods3d" if src == "rods3d" else "user"
    return "mikado"


def measured_L_over_lc(net, l_c: float) -> float:
    """⟨L⟩/ℓ_c with the measured ℓ_c (μm) of a build report: the matrix species' mean length, or
    for a lattice the mean length of its filaments (lines of bonds; its species' length is the
    bond)."""
    L = float(np.mean(net.filament_lengths)) if network_kind(net) == "lattice" else float(net.species[0].lengths.mean())
    return L / float(l_c)


def _rods3d_lb_density(net) -> float:
    """Load-bearing length density of the matrix rods (species 0): the crosslinked spans, μm⁻²."""
    lengths = np.asarray(net.filament_lengths, float)
    return float(lengths[np.asarray(net.filament_species) == 0].sum() / net.box.measure)


def _matrix(net):
    sp = net.species[0]
    n0 = int(net.meta.get("counts_placed", [np.sum(net.source.species == 0)])[0])
    rho = n0 / net.box.area
    return sp, rho


def _check_lc(net, l_c: float) -> float:
    limits.check_lb_over_lc(net.species, l_c, "measured l_c")
    return float(l_c)


#: names accepted by :func:`affine_modulus` (``"3.5"`` is the same formula as ``"A.18"``)
AFFINE_FORMULAS = ("auto", "A.18", "3.5", "4.2", "5.7")


def affine_modulus(net, l_c: float, phi: float = 0.0, formula: str = "auto") -> tuple[float, str]:
    """Analytic affine shear modulus G_affine (pN/μm) and the equation used.

    ``formula``: one of :data:`AFFINE_FORMULAS`. "A.18"/"3.5": μρΛ_c/8 from the number
    density of the matrix species (any isotropic length distribution); "4.2": πμ/(16L)
    (L/ℓ_c + 2ℓ_c/L − 3) with the measured ``l_c`` (monodisperse only); "5.7": the nematic
    G_affine(φ) (monodisperse only; φ is the shear angle of Sec. 5.2, see ``box.rotated_shear``).
    """
    from semiflex.errors import InputError

    if formula not in AFFINE_FORMULAS:
        raise InputError(f"affine formula must be one of {AFFINE_FORMULAS}, got {formula!r}")
    kind = network_kind(net)
    if kind == "rods3d":
        if formula != "auto":
            raise InputError(f"the affine formula ({formula}) is planar; 3D rods use (3D.3)/(3D.6) (formula 'auto')")
        if phi != 0.0:
            raise InputError("a 3D network is sheared along x with gradient along y (phi = 0)")
        sp = net.species[0]
        rho = _rods3d_lb_density(net)
        S = float((net.meta or {}).get("S", 0.0))
        if S == 0.0:
            return float(theory.g_affine_rods_3d(sp.mu, rho)), "(3D.3) μρ/15, load-bearing ρ"
        d = (net.meta or {}).get("director", (0.0, 0.0, 1.0))
        return float(theory.g_affine_rods_3d_nematic(sp.mu, rho, S, director=d)), "(3D.6), load-bearing ρ"
    if kind == "lattice" or net.box.dim == 3:
        raise InputError(f"no closed-form affine modulus for a {kind} network: use its Born modulus")
    sp, rho = _matrix(net)
    S = sp.orientation.order_parameter
    dist = sp.lengths
    mono = hasattr(dist, "L")
    if formula == "auto":
        if S > 0 and not mono:  # (5.7) is monodisperse, (A.18) and (4.2) isotropic
            return float("nan"), "none (no closed form for a nematic network with a length distribution)"
        formula = "5.7" if (S > 0 and mono) else ("4.2" if mono else "A.18")
    if formula in ("4.2", "5.7") and not mono:
        raise InputError(f"the affine formula ({formula}) is for monodisperse filaments; "
                         f"use (A.18) for a length distribution")
    if formula == "5.7":
        return float(theory.g_affine_nematic(sp.mu, rho, dist.L, S, phi)), "(5.7)"
    if S > 0:
        raise InputError(f"the affine formula ({formula}) is for isotropic networks; this one has "
                         f"S = {S:g}: use (5.7)" + ("" if mono else " (for monodisperse filaments; a length "
                                                   "distribution has no nematic closed form)"))
    if formula == "4.2":
        return float(theory.g_affine_monodisperse(sp.mu, dist.L, _check_lc(net, l_c))), "(4.2) with measured l_c"
    if mono:
        return float(theory.g_affine_monodisperse_rho(sp.mu, rho, dist.L)), "(3.5)=(A.18)"
    return float(theory.g_affine_polydisperse(sp.mu, rho, dist)), "(3.5)=(A.18)"


def l_c_closed_form(rho: float, lengths, S: float = 0.0) -> tuple[float, str]:
    """Closed-form mean crosslink spacing ℓ_c (μm) of a planar random network of one species at
    number density ``rho`` (μm⁻²) with length distribution ``lengths`` and nematic order ``S``,
    and the equation used: (A.16) monodisperse, (A.15) a length distribution, (5.2) nematic
    monodisperse. A nematic network with a length distribution has no closed form in the
    dissertation: NaN and "none" (the isotropic (A.15) is about half the measured spacing at
    S = 0.9)."""
    if S > 0:
        if hasattr(lengths, "L"):
            return float(theory.lc_nematic(rho, lengths.L, S)), "(5.2)"
        return float("nan"), "none"
    if hasattr(lengths, "L"):
        return float(theory.lc_monodisperse(rho, lengths.L)), "(A.16)"
    return float(theory.lc_polydisperse(rho, lengths)), "(A.15)"


def l_c_theory(net) -> tuple[float, str]:
    """Analytic mean crosslink spacing ℓ_c (μm) of the matrix species and the equation used
    (NaN and "none" where no closed form applies: polydisperse 3D rods or nematic planar
    networks, rods built outside a configuration, imported 3D filaments)."""
    kind = network_kind(net)
    meta = net.meta or {}
    if kind == "lattice":
        a = float(meta.get("a", np.nan))  # the undiluted pinned lattice's ℓ_c: the bond (diluted or phantom: longer)
        return (a / np.sqrt(2.0) if meta.get("source") == "fcc" else a), "bond length"
    if net.box.dim == 3:
        sp = net.species[0]
        if kind != "rods3d" or "counts_placed" not in meta or not hasattr(sp.lengths, "L"):
            return float("nan"), "none"
        L = float(sp.lengths.L)
        rho = int(meta["counts_placed"][0]) * L / net.box.measure
        return float(L / theory.L_over_lc_rods_3d(rho, L, float(meta["capture"]), float(meta.get("S", 0.0)))), "(3D.5)"
    sp, rho = _matrix(net)
    return l_c_closed_form(rho, sp.lengths, sp.orientation.order_parameter)


def matrix_l_c(net, report) -> float:
    """The measured ℓ_c (μm) that describes the matrix (species 0) in a build report: with
    several species its own, from matrix–matrix crosslinks only (``l_c_matrix``: Chapter 4's
    "density of matrix crosslinks", the ℓ_c of its L/λ and G_affine), else that of all
    crossings (``l_c``, before the minimum-spacing rule drops any)."""
    if len(net.species) > 1:
        v = report.get("l_c_matrix", float("nan"))
        if v is not None and np.isfinite(v):
            return float(v)
    return float(report["l_c"])


#: the exponent z of λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1) unless a network's density said otherwise
DEFAULT_LAMBDA_Z = 1.0 / 3.0


def L_over_lambda(net, l_c: float, z: float | None = None) -> float:
    """⟨L⟩/λ of the matrix species with λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1); ``l_c`` in μm; ``z`` by
    default the one the network's density was solved with (``meta["lambda_z"]``, written by
    :func:`semiflex.generate.build_network`), else 1/3. NaN for 3D networks and lattices, where
    (4.1) is not the crossover length."""
    if net.box.dim != 2 or network_kind(net) == "lattice":
        return float("nan")
    if z is None:  # the meta of a stored network is untrusted: z in its stated range
        z = limits.check("z", (net.meta or {}).get("lambda_z", DEFAULT_LAMBDA_Z), "network meta lambda_z")
    l_c = _check_lc(net, l_c)
    sp, _ = _matrix(net)
    return float(sp.lengths.mean() / theory.nonaffinity_length(l_c, sp.l_b, z))
