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
    sp, rho = _matrix(net)
    S = sp.orientation.order_parameter
    dist = sp.lengths
    mono = hasattr(dist, "L")
    if formula == "auto":
        formula = "5.7" if (S > 0 and mono) else ("4.2" if mono else "A.18")
    if formula in ("4.2", "5.7") and not mono:
        raise InputError(f"the affine formula ({formula}) is for monodisperse filaments; "
                         f"use (A.18) for a length distribution")
    if formula == "5.7":
        return float(theory.g_affine_nematic(sp.mu, rho, dist.L, S, phi)), "(5.7)"
    if S > 0:
        raise InputError(f"the affine formula ({formula}) is for isotropic networks; this one has "
                         f"S = {S:g}: use (5.7)")
    if formula == "4.2":
        return float(theory.g_affine_monodisperse(sp.mu, dist.L, _check_lc(net, l_c))), "(4.2) with measured l_c"
    if mono:
        return float(theory.g_affine_monodisperse_rho(sp.mu, rho, dist.L)), "(3.5)=(A.18)"
    return float(theory.g_affine_polydisperse(sp.mu, rho, dist)), "(3.5)=(A.18)"


def l_c_theory(net) -> tuple[float, str]:
    """Analytic mean crosslink spacing ℓ_c (μm) of the matrix species and the equation used."""
    sp, rho = _matrix(net)
    S = sp.orientation.order_parameter
    dist = sp.lengths
    if S > 0 and hasattr(dist, "L"):
        return float(theory.lc_nematic(rho, dist.L, S)), "(5.2)"
    if hasattr(dist, "L"):
        return float(theory.lc_monodisperse(rho, dist.L)), "(A.16)"
    return float(theory.lc_polydisperse(rho, dist)), "(A.15)"


def L_over_lambda(net, l_c: float, z: float = 1.0 / 3.0) -> float:
    """⟨L⟩/λ of the matrix species with λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1); ``l_c`` in μm."""
    l_c = _check_lc(net, l_c)
    sp, _ = _matrix(net)
    return float(sp.lengths.mean() / theory.nonaffinity_length(l_c, sp.l_b, z))
