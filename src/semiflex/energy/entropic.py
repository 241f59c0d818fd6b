"""Entropic (MacKintosh) stretching of thermally fluctuating segments, solved exactly.

The law and its dimension
-------------------------
A segment of contour length L_arc and persistence length L_p = κ/k_BT held at end-to-end
distance L under tension τ stores the thermal slack of its transverse undulations. With
hinged ends the undulation modes are sin(q_n s), q_n = nπ/L; equipartition gives each mode
and each transverse polarisation k_BT/(κq_n² + τ)·½ of stored length, so with ``m``
polarisations (derivation in docs/results_entropic.md)

    L_arc − L = m (k_BT/2) Σ_{n≥1} 1/(κ q_n² + τ) = (m k_BT/(4τ)) [ a coth a − 1 ],   a = sqrt(τ/κ) L.

A planar (2D) filament has **one** transverse polarisation, ``transverse_modes = 1`` — the
default, since the networks here are two-dimensional. The dissertation prints (2.16) with the
prefactor k_BT/(2τ), which is MacKintosh's three-dimensional result, ``transverse_modes = 2``;
it stays selectable. The m-mode law is (2.16) with k_BT → m k_BT/2 in the slack relation
(L_p → 2L_p/m there; τ and κ unchanged), so one exact solver serves both.

Which segment carries the slack
-------------------------------
The fluctuating unit is the **crosslink-to-crosslink span**: its slack is that of its whole
rest length L0,span, not the sum of per-element slacks (which would scale as 1/(elements per
span) and make the stiffening onset depend on the mesh). A span discretised into elements
e with rest lengths f_e L0,span (Σ f_e = 1) is modelled as its elements in series, each
carrying the span's law on its own share: τ_e(ℓ) = τ_span(ℓ/f_e), E_e(ℓ) = f_e E_span(ℓ/f_e).
At a common tension the elements' lengths add to the span's L(τ) and their energies to
E_span, so the force–extension of a span does not depend on how it is meshed (every element
keeps a positive stiffness k_span/f_e: no zero modes of the interior nodes). Because all
lengths are scaled by f_e, the element law is (2.16) itself with L_arc → f L_arc,
L0 → f L0, κ → f² κ and k_BT → f k_BT. :func:`crosslink_spans` finds the spans of a pinned
network; :func:`entropic_terms` assigns the slack per span.

Formulation
-----------
Below k_BT means the slack temperature m k_BT/2 (times f for a span element) and L_p = κ/k_BT
correspondingly; with m = 2, f = 1 these are the printed (2.16)–(2.17). With s = a² = τL²/κ
(signed; s < 0 in compression) the bracket is s·g(s) with the universal function

    g(s) = (√s coth √s − 1)/s = Σ_{k≥1} 2/(s + k²π²)      (Mittag-Leffler; the mode sum)

analytic for s > −π², decreasing from +∞ (s → −π²) through g(0) = 1/3 to 0 (s → ∞).
In the dimensionless variables of (2.17), x = L/L_p, φ = τL_p²/κ = s/x², (2.16) reads

    G(x) ≡ 2 (x_arc − x)/x² = g(s),

so L enters only through the *explicit* geometric quantity G, and τ(L) needs one
inversion of the single universal function g — done per element by a bracketed,
safeguarded Newton iteration to full double precision (three branches for accuracy:
the power series of g for |s| ≤ 1, a = √s for tension, c = π − √(−s) for compression).
Then

    τ = κ s/L²,   dτ/dL = κ [ (ds/dL)/L² − 2s/L³ ],   ds/dL = (dG/dL)/g'(s),
    dG/dL = −(2/L)(L_p/L + G).

Energy E(L) = ∫_{L0}^{L} τ dL' = k_BT ∫ φ dx. Integrating by parts with φ = s/x² and
x(s) = 2x_arc/(1 + h(s)), h = √(1 + 2x_arc g(s)), gives the parametric form

    E/k_BT = −½ ∫_0^s s' g'(s') / h(s') ds'

with a smooth integrand; it is evaluated by Gauss–Legendre quadrature on the branch
variables (s for |s| ≤ 1; a ∈ [1, 20] for tension, plus the closed-form integral of the
a > 20 tail where coth a = 1 to 1e-17; a sinh-mapped r = √(s + π²) for compression,
with the 1/x² Euler part π²(1/x − 1/x₁) integrated in closed form).

Limits (physical k_BT and L_p = κ/k_BT again; m transverse polarisations; checked in
tests/test_entropic.py)
------------------------------------------------------------------------------------
* Rest length (τ → 0, g → 1/3): L_arc − L0 = m L0²/(12 L_p) *exactly* (2D: L0²/(12L_p);
  printed 3D: L0²/(6L_p)), i.e. L0 = 2L_arc/(1 + √(1 + m L_arc/(3L_p))).
* Small-force stiffness: dτ/dL at L0 = 180 κ²/(m k_BT L0⁴) · (1 + m L0/(6L_p))
  → 180 κ²/(k_BT L_arc⁴) in 2D, 90 κ²/(k_BT L_arc⁴) in 3D, for L_arc ≪ L_p.
* Full extension (a → ∞): τ = C/(L_arc − L)² + O(1/(L_arc − L)), C = m² k_BT² L_arc²/(16 κ)
  (the worm-like-chain divergence; 2D k_BT² L_arc²/(16κ), 3D k_BT² L_arc²/(4κ)).
* Compression: b = √(−s) runs over (0, π) as L runs from L0 down to 0; the Euler
  divergence b → π is reached only at L → 0, where
  τ = −κπ²/L² + (m k_BT/2)/(L_arc − L) + O(L²), E ≈ κπ²/L — the Euler load of a rod of the
  current end-to-end length L (not of L_arc). So (2.16) gives a finite tension for
  every 0 < L < L_arc; the physical range of the law is exactly 0 < L < L_arc. (For
  L ≪ L0 the small-undulation derivation of (2.16) is of course no longer physical; the
  law is simply continued.)

This module does not use the Padé fits (2.18)–(2.22) of the text: everything is exact to
rounding (≲1e-13 relative), with no tables.

Out of range
------------
For ℓ = |d| ≤ 0, ℓ ≥ L_arc or non-finite ℓ the law returns energy = +inf and NaN
gradient/Hessian for that element (no exception), so that a line search that treats a
non-finite trial energy as a failed Armijo test backs off. ``EntropicStretch.check``
raises :class:`~semiflex.errors.NumericalError` with the offending elements named.
Energies pN·μm, forces pN, lengths μm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import zeta

from semiflex.energy.terms import HookeanStretch, Term, _ro, network_terms
from semiflex.errors import InputError, NumericalError

from semiflex.units import KBT  # pN·μm, defined once
PI = np.pi
PI2 = PI * PI

# g(s) = Σ_{n≥1} c_n s^{n−1},  c_n = 2(−1)^{n−1} ζ(2n)/π^{2n}  (radius of convergence π²)
_NSER = 18                         # series used for |s| ≤ 1 (truncation < 2π^-38 ≈ 2e-19)
_C = np.array([2.0 * (-1.0) ** (n - 1) * zeta(2 * n) / PI ** (2 * n) for n in range(1, _NSER + 1)])
G_TENSION = 1.0 / np.tanh(1.0) - 1.0   # g(+1): G below this → tension branch (a > 1)
G_COMPRESSION = 1.0 - 1.0 / np.tan(1.0)  # g(−1): G above this → compression branch (b > 1)
_A_TAIL = 20.0                     # for a ≥ 20, coth a = 1 to 1e-17: closed forms
_EPS = np.finfo(float).eps


def _gl(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


_GL0 = _gl(6)     # |s| ≤ 1 segment (nearest singularity at s = −π²)
_GLT = _gl(16)    # per tension panel (2 panels on a ∈ [1, min(a, 20)])
_GLC = _gl(12)    # per compression panel (2 panels in the sinh-mapped r)


# ----------------------------------------------------------------------------- g on the branches
def _series_terms(smax):
    """Number of series terms for |s| ≤ smax: truncation below 1e-18 of g ≈ 1/3."""
    if not smax > 0:
        return 2
    if smax >= 1.0:
        return _NSER
    n = 1.0 + (np.log(3e-19) - np.log(2.0 / PI2)) / np.log(smax / PI2)
    return int(min(max(np.ceil(n) + 1, 2), _NSER))


def _g_series(s):
    """g(s), g'(s) for |s| ≤ 1, and g(s) − 1/3 without cancellation (Horner, in place)."""
    s = np.asarray(s, float)
    nt = _series_terms(float(np.abs(s).max(initial=0.0)))
    dm = np.zeros_like(s)   # Σ_{n≥2} c_n s^{n−1}
    dp = np.zeros_like(s)   # Σ_{n≥2} (n−1) c_n s^{n−2} = g'(s)
    for n in range(nt, 1, -1):
        np.multiply(dp, s, out=dp)
        dp += (n - 1) * _C[n - 1]
        np.multiply(dm, s, out=dm)
        dm += _C[n - 1]
    np.multiply(dm, s, out=dm)
    return _C[0] + dm, dp, dm


def _g_tension(a):
    """γ(a) = g(a²) and g'(a²) for a ≥ 1 (coth written with e^{−2a}: no overflow)."""
    e = np.exp(-2.0 * a)
    coth = (1.0 + e) / (1.0 - e)
    csch2 = 4.0 * e / (1.0 - e) ** 2
    gam = coth / a - 1.0 / (a * a)
    dgam = -csch2 / a - coth / (a * a) + 2.0 / (a * a * a)
    return gam, dgam / (2.0 * a), dgam


def _g_compression(c):
    """g(s) and g'(s) at s = −b², b = π − c, for 0 < c ≤ π − 1 (accurate as c → 0)."""
    b = PI - c
    t = np.tan(c)          # cot b = −1/tan c,  sin b = sin c
    sn = np.sin(c)
    g = (1.0 + b / t) / (b * b)
    dgdb = -2.0 / (b * b * b) + 1.0 / (b * sn * sn) - 1.0 / (b * b * t)
    return g, -dgdb / (2.0 * b), dgdb


# ----------------------------------------------------------------------------- inversion of g
def _newton(fun, lo, hi, x, maxiter=100):
    """Vectorised safeguarded Newton for increasing ``fun(x, idx) → (F, F')`` (idx: the
    elements' positions in the input arrays) on brackets [lo, hi]: a Newton step that leaves
    the bracket is replaced by bisection. Converges to rounding; the working set is
    compacted once a quarter of it has converged."""
    out = np.array(x, float)
    idx = np.arange(out.size)
    lo, hi, x = np.array(lo, float), np.array(hi, float), out.copy()
    for _ in range(maxiter):
        F, dF = fun(x, idx)
        pos = F > 0
        hi = np.where(pos, x, hi)
        lo = np.where(pos, lo, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - F / dF
        bad = ~np.isfinite(xn) | (xn <= lo) | (xn >= hi)
        xn = np.where(bad, 0.5 * (lo + hi), xn)
        zero = F == 0
        xn = np.where(zero, x, xn)
        tol = 4 * _EPS * np.abs(x)
        done = zero | (np.abs(xn - x) <= tol) | (hi - lo <= tol)
        nd = int(np.count_nonzero(done))
        if nd == done.size:
            out[idx] = xn
            return out
        if nd > done.size // 4:
            out[idx[done]] = xn[done]
            keep = ~done
            idx, x, lo, hi = idx[keep], xn[keep], lo[keep], hi[keep]
        else:
            x = xn
    raise NumericalError(  # pragma: no cover - the brackets guarantee convergence
        f"entropic law: inversion of g did not converge for {idx.size} elements")


@dataclass(frozen=True)
class _Solution:
    """Per-element solution of g(s) = G: branch masks, branch variables, s and g'(s)."""

    r0: np.ndarray   # |s| ≤ 1
    rt: np.ndarray   # tension, a > 1
    rc: np.ndarray   # compression, b > 1
    s: np.ndarray
    dg: np.ndarray   # g'(s)
    a: np.ndarray    # √s on rt (nan elsewhere)
    c: np.ndarray    # π − √(−s) on rc (nan elsewhere)


def _solve(G, dG):
    """s with g(s) = G (G > 0), dG = G − 1/3 computed without cancellation."""
    n = G.size
    s = np.full(n, np.nan)
    dg = np.full(n, np.nan)
    a = np.full(n, np.nan)
    c = np.full(n, np.nan)
    rt = G < G_TENSION
    rc = G > G_COMPRESSION
    r0 = ~(rt | rc)
    # |s| ≤ 1: solve (g − 1/3)(s) = dG, decreasing in s → use −(…)
    i0 = np.flatnonzero(r0)
    if i0.size:
        t = dG[i0]

        def f0(x, idx):
            _, dp, dm = _g_series(x)
            return -(dm - t[idx]), -dp

        y = -45.0 * t                      # s ≈ y + (2·45/945) y² (series reversion)
        x0 = np.clip(y + (90.0 / 945.0) * y * y, -1.0, 1.0)
        s0 = _newton(f0, np.full(i0.size, -1.0 - 1e-12), np.full(i0.size, 1.0 + 1e-12), x0)
        s[i0] = s0
        dg[i0] = _g_series(s0)[1]
    # tension: F(a) = 1/γ(a) − 1/G, increasing and convex; root in (1, 1/G)
    it = np.flatnonzero(rt)
    if it.size:
        Gt = G[it]
        with np.errstate(invalid="ignore"):
            a_as = (1.0 + np.sqrt(1.0 - 4.0 * Gt)) / (2.0 * Gt)   # γ = 1/a − 1/a² (a ≥ 20 exact)
        big = a_as >= _A_TAIL
        at = np.where(big, a_as, np.nan)
        sm = np.flatnonzero(~big)
        if sm.size:
            Gs = Gt[sm]

            def ft(x, idx):
                gam, _, dgam = _g_tension(x)
                return 1.0 / gam - 1.0 / Gs[idx], -dgam / (gam * gam)

            x0 = np.clip(np.sqrt(np.maximum((1.0 / Gs - 1.0) ** 2 - 4.0, 1.0)), 1.0, 1.0 / Gs)
            at[sm] = _newton(ft, np.full(sm.size, 1.0), 1.0 / Gs, x0)
        a[it] = at
        s[it] = at * at
        dg[it] = _g_tension(at)[1]
    # compression: F(c) = 1/g(c) − 1/G increasing in c, concave; root in (1/(πG), π − 1)
    ic = np.flatnonzero(rc)
    if ic.size:
        Gc = G[ic]

        def fc(x, idx):
            g, _, dgdb = _g_compression(x)
            return 1.0 / g - 1.0 / Gc[idx], dgdb / (g * g)

        lo = np.minimum(1.0 / (PI * Gc), PI - 1.0) * (1 - 1e-12)
        # g ≤ 2/(c(2π − c)) + 3/(2π²)  ⇒  initial guess from the leading pole
        q = np.maximum(Gc - 0.5 * 3.0 / (2.0 * PI2), 1.0 / (PI * PI))
        x0 = np.clip(2.0 / (q * (PI + np.sqrt(np.maximum(PI2 - 2.0 / q, 0.0)))), lo, PI - 1.0)
        cc = _newton(fc, lo, np.full(ic.size, PI - 1.0 + 1e-12), x0)
        c[ic] = cc
        b = PI - cc
        s[ic] = -b * b
        dg[ic] = _g_compression(cc)[1]
    return _Solution(r0, rt, rc, s, dg, a, c)


# ----------------------------------------------------------------------------- energy quadrature
def _eps_series(s, xa):
    """E/k_BT from s' = 0 to s (|s| ≤ 1) for contour x_arc = xa: −½∫ s' g'/h ds'."""
    z, w = _GL0
    sp = 0.5 * s[:, None] * (1.0 + z[None, :])
    g, dp, _ = _g_series(sp)
    h = np.sqrt(1.0 + 2.0 * xa[:, None] * g)
    return -0.5 * (0.5 * s) * ((w[None, :] * sp * dp / h).sum(axis=1))


def _eps_tension(a, xa):
    """E/k_BT from a' = 1 to a (> 1): 2 GL panels up to min(a, 20) + closed-form tail."""
    z, w = _GLT
    am = np.minimum(a, _A_TAIL)
    mid = np.sqrt(am)                       # geometric split of [1, am]
    out = np.zeros_like(a)
    for lo, hi in ((np.ones_like(am), mid), (mid, am)):
        half = 0.5 * (hi - lo)
        ap = lo[:, None] + half[:, None] * (1.0 + z[None, :])
        gam, _, dgam = _g_tension(ap)
        h = np.sqrt(1.0 + 2.0 * xa[:, None] * gam)
        out += half * (w[None, :] * (-0.5) * ap * ap * dgam / h).sum(axis=1)
    tail = a > _A_TAIL
    if tail.any():
        x = xa[tail]

        def P(t):
            q = np.sqrt(t * t + 2.0 * x * t - 2.0 * x)
            return q - (x + 2.0) * np.log(t + x + q)

        out[tail] += 0.5 * (P(a[tail]) - P(np.full(x.size, _A_TAIL)))
    return out


def _x_of(g, xa):
    """x(s) = 2 x_arc/(1 + √(1 + 2 x_arc g))."""
    return 2.0 * xa / (1.0 + np.sqrt(1.0 + 2.0 * xa * g))


def _eps_compression(c, x, xa):
    """E/k_BT from b' = 1 to b = π − c (> 1) at end-to-end x:
    π²(1/x − 1/x₁) − ∫_{r}^{r₁} (r'/x)² dx/dr' dr', r = √(s + π²), r' = ρ sinh v."""
    z, w = _GLC
    b = PI - c
    r = np.sqrt(c * (PI + b))               # √(π² − b²) = √(c (π + b))
    r1 = np.sqrt(PI2 - 1.0)
    rho = np.minimum(2.0 * np.sqrt(xa), PI)
    v0 = np.arcsinh(r / rho)
    v1 = np.arcsinh(r1 / rho)
    vm = 0.5 * (v0 + v1)
    integral = np.zeros_like(c)
    for lo, hi in ((v0, vm), (vm, v1)):
        half = 0.5 * (hi - lo)
        v = lo[:, None] + half[:, None] * (1.0 + z[None, :])
        rp = rho[:, None] * np.sinh(v)
        drdv = rho[:, None] * np.cosh(v)
        cp = rp * rp / (PI + np.sqrt(PI2 - rp * rp))   # c' = π − b'
        g, dg, _ = _g_compression(cp)
        xp = _x_of(g, xa[:, None])
        f = -rp ** 3 * dg / (1.0 + xp * g)
        integral += half * (w[None, :] * f * drdv).sum(axis=1)
    g1 = _g_series(np.full(c.size, -1.0))[0]
    x1 = _x_of(g1, xa)
    return PI2 * (1.0 / x - 1.0 / x1) - integral


# ----------------------------------------------------------------------------- public scalar law
TRANSVERSE_MODES_2D = 1   # a planar filament: one transverse polarisation (default)
TRANSVERSE_MODES_3D = 2   # MacKintosh's 3D law, (2.16) as printed


def check_transverse_modes(m) -> int:
    """``transverse_modes`` must be 1 (2D, default) or 2 (3D, (2.16) as printed)."""
    if isinstance(m, bool) or m not in (1, 2):
        raise InputError(f"transverse_modes must be 1 (planar filament, 2D) or 2 (the printed 3D law "
                         f"(2.16)), got {m!r}")
    return int(m)


def _slack_kbt(kBT, m):
    """k_BT of the slack relation: m k_BT/2 (the printed (2.16) has m = 2)."""
    return 0.5 * check_transverse_modes(m) * np.asarray(kBT, float)


def rest_length(L_arc, Lp, transverse_modes=TRANSVERSE_MODES_2D):
    """Zero-tension end-to-end length L0 (μm) of contour L_arc (μm), persistence length L_p
    (μm): L_arc − L0 = m L0²/(12 L_p) (exact τ → 0 limit; 2D L0²/(12L_p), 3D L0²/(6L_p))."""
    m = check_transverse_modes(transverse_modes)
    L_arc = np.asarray(L_arc, float)
    return 2.0 * L_arc / (1.0 + np.sqrt(1.0 + m * L_arc / (3.0 * np.asarray(Lp, float))))


def contour_length(L0, Lp, transverse_modes=TRANSVERSE_MODES_2D):
    """Contour length (μm) whose zero-tension end-to-end length is L0: L0 + m L0²/(12 L_p)."""
    m = check_transverse_modes(transverse_modes)
    L0 = np.asarray(L0, float)
    return L0 + m * L0 * L0 / (12.0 * np.asarray(Lp, float))


def small_force_stiffness(L_arc, kappa, kBT=KBT, transverse_modes=TRANSVERSE_MODES_2D):
    """dτ/dL at L0 (pN/μm): 180 κ²/(m k_BT L0⁴)·(1 + m L0/(6L_p)) (→ 180κ²/(k_BT L_arc⁴) in 2D,
    90κ²/(k_BT L_arc⁴) in 3D, for L_arc ≪ L_p)."""
    m = check_transverse_modes(transverse_modes)
    kappa = np.asarray(kappa, float)
    Lp = kappa / np.asarray(kBT, float)
    L0 = rest_length(L_arc, Lp, m)
    return 180.0 * kappa * Lp * (1.0 + m * L0 / (6.0 * Lp)) / (m * L0 ** 4)


def extension_coefficient(L_arc, kappa, kBT=KBT, transverse_modes=TRANSVERSE_MODES_2D):
    """C in τ ≈ C/(L_arc − L)² as L → L_arc: C = m² k_BT² L_arc²/(16 κ) (pN·μm²)."""
    kt = _slack_kbt(kBT, transverse_modes)
    return kt * kt * np.asarray(L_arc, float) ** 2 / (4.0 * np.asarray(kappa, float))


def entropic_law(L, L_arc, kappa, kBT=KBT, order=2, L0=None, transverse_modes=TRANSVERSE_MODES_2D):
    """Exact m-mode law (module notes; m = ``transverse_modes``, 2 is (2.16) as printed) per
    segment of end-to-end length L (μm), contour L_arc (μm), bending modulus κ (pN·μm²):
    returns (E (pN·μm), τ (pN), dτ/dL (pN/μm)); with ``order`` < 2 the later entries are None.
    Arrays broadcast to a common shape (n,). ``L0`` optionally gives the rest length (must
    equal :func:`rest_length` to rounding; τ is then exactly 0 at L = L0). Elements outside
    0 < L < L_arc give E = +inf and τ, dτ/dL = NaN."""
    kBT = _slack_kbt(kBT, transverse_modes)   # the printed law at the slack temperature
    if L0 is None:
        L0 = rest_length(L_arc, np.asarray(kappa, float) / kBT, TRANSVERSE_MODES_3D)
    L, L_arc, kappa, kBT, L0 = np.broadcast_arrays(*(np.asarray(v, float) for v in (L, L_arc, kappa, kBT, L0)))
    shape = L.shape
    L, L_arc, kappa, kBT, L0 = (np.ravel(v).copy() for v in (L, L_arc, kappa, kBT, L0))
    n = L.size
    E = np.full(n, np.inf)
    tau = np.full(n, np.nan) if order >= 1 else None
    k = np.full(n, np.nan) if order >= 2 else None
    ok = np.isfinite(L) & (L > 0) & (L < L_arc)
    if ok.any():
        Lp = kappa[ok] / kBT[ok]
        ell = L[ok]
        la = L_arc[ok]
        xa = la / Lp
        x = ell / Lp
        l0 = L0[ok]
        x0 = l0 / Lp
        G = 2.0 * Lp * (la - ell) / (ell * ell)     # = 2(x_arc − x)/x², subtracting first
        # G − 1/3 = (x0 − x)(2 + (x0 + x)/3)/x², using x_arc = x0 + x0²/6: no cancellation at rest
        dG = ((l0 - ell) / Lp) * (2.0 + (x0 + x) / 3.0) / (x * x)
        sol = _solve(G, dG)
        eps = np.zeros(ell.size)
        i0 = np.flatnonzero(sol.r0)
        if i0.size:
            eps[i0] = _eps_series(sol.s[i0], xa[i0])
        it = np.flatnonzero(sol.rt)
        if it.size:
            eps[it] = _eps_series(np.ones(it.size), xa[it]) + _eps_tension(sol.a[it], xa[it])
        ic = np.flatnonzero(sol.rc)
        if ic.size:
            eps[ic] = _eps_series(-np.ones(ic.size), xa[ic]) + _eps_compression(sol.c[ic], x[ic], xa[ic])
        kap = kappa[ok]
        E[ok] = kBT[ok] * eps
        if order >= 1:
            tau[ok] = kap * sol.s / (ell * ell)
        if order >= 2:
            dGdL = -(2.0 / ell) * (Lp / ell + G)
            dsdL = dGdL / sol.dg
            k[ok] = kap * (dsdL / (ell * ell) - 2.0 * sol.s / ell ** 3)
    E = E.reshape(shape)
    tau = None if tau is None else tau.reshape(shape)
    k = None if k is None else k.reshape(shape)
    return E, tau, k


# ----------------------------------------------------------------------------- the term
@dataclass(frozen=True, eq=False)
class EntropicStretch(Term):
    """Entropic stretching of each segment (element), exact m-mode law (module notes), ℓ = |d|
    the element's end-to-end length.

    Each element is the share f = ``span_fraction`` of one crosslink-to-crosslink span (f = 1:
    the element is its own span) and carries the span's law on that share, τ_e(ℓ) =
    τ_span(ℓ/f), E_e(ℓ) = f E_span(ℓ/f) (module notes: the elements of a span in series).
    Parameters, all (n,) unless stated: ``L_arc`` the element's share f·L_arc,span of its
    span's contour length (μm); ``L0`` its zero-tension length f·L0,span (μm; default from
    L_arc); ``kappa`` bending modulus (pN·μm², L_p = κ/k_BT); ``kBT`` scalar or (n,) (pN·μm);
    ``span_fraction`` f in (0, 1], summing to 1 over each span; ``span`` (n,) int span index
    (default: one span per element); ``transverse_modes`` 1 (2D, default) or 2 (the printed
    3D (2.16)).

    law(d): E(ℓ), dE/dd = τ n̂, d²E/dd² = (dτ/dℓ) n̂n̂ᵀ + (τ/ℓ)(I − n̂n̂ᵀ).
    Elements with ℓ ≤ 0 or ℓ ≥ L_arc get E = +inf and NaN derivatives (see the module
    notes); :meth:`check` raises NumericalError for them instead.
    """

    L_arc: np.ndarray = None
    kappa: np.ndarray = None
    kBT: np.ndarray | float = KBT
    L0: np.ndarray | None = None
    span_fraction: np.ndarray | float = 1.0
    span: np.ndarray | None = None
    transverse_modes: int = TRANSVERSE_MODES_2D

    name = "stretch"

    def __post_init__(self) -> None:
        super().__post_init__()
        n = self.n_elements
        if self.d0.shape[1] != 1:
            raise InputError(f"{self.name}: one bond vector per element expected, got V={self.d0.shape[1]}")
        object.__setattr__(self, "transverse_modes", check_transverse_modes(self.transverse_modes))
        for field_ in ("L_arc", "kappa", "kBT", "span_fraction"):
            v = getattr(self, field_)
            if v is None:
                raise InputError(f"EntropicStretch: parameter {field_} is required")
            v = np.broadcast_to(np.asarray(v, float), (n,))
            if not (np.all(np.isfinite(v)) and np.all(v > 0)):
                raise InputError(f"EntropicStretch: {field_} must be positive and finite")
            object.__setattr__(self, field_, _ro(v))
        f = self.span_fraction
        if np.any(f > 1.0):
            raise InputError("EntropicStretch: span_fraction must lie in (0, 1]")
        span = np.arange(n) if self.span is None else np.asarray(self.span)
        if span.shape != (n,) or not np.issubdtype(span.dtype, np.integer) or (n and span.min() < 0):
            raise InputError(f"EntropicStretch: span must be ({n},) non-negative integer span indices")
        if n and not np.allclose(np.bincount(span, weights=f)[np.unique(span)], 1.0, rtol=1e-12, atol=0.0):
            raise InputError("EntropicStretch: the span fractions of each span must add up to 1")
        object.__setattr__(self, "span", _ro(span, np.int64))
        # the element law is the span law with every length scaled by f: κ → f²κ, k_BT → f k_BT
        object.__setattr__(self, "_kappa_law", _ro(f * f * self.kappa))
        object.__setattr__(self, "_kbt_law", _ro(f * self.kBT))
        exact = rest_length(self.L_arc, self._kappa_law / self._kbt_law, self.transverse_modes)
        if self.L0 is None:
            object.__setattr__(self, "L0", _ro(exact))
        else:
            L0 = np.broadcast_to(np.asarray(self.L0, float), (n,))
            if not np.allclose(L0, exact, rtol=1e-12, atol=0.0):
                raise InputError("EntropicStretch: L0 must be the zero-tension length of L_arc, "
                                 "L_arc = L0 + m L0²/(12 f L_p) (m transverse modes, f the span fraction)")
            object.__setattr__(self, "L0", _ro(L0))

    @property
    def persistence_length(self) -> np.ndarray:
        """L_p = κ/k_BT per element, μm."""
        return self.kappa / self.kBT

    @property
    def rest_length(self) -> np.ndarray:
        """Zero-tension end-to-end length of each element, f·L0,span (μm)."""
        return self.L0

    @property
    def n_spans(self) -> int:
        return int(np.unique(self.span).size)

    @property
    def span_rest_length(self) -> np.ndarray:
        """Zero-tension end-to-end length L0,span of each element's span (n,), μm."""
        return self.L0 / self.span_fraction

    @property
    def span_contour_length(self) -> np.ndarray:
        """Contour length L_arc,span of each element's span (n,), μm."""
        return self.L_arc / self.span_fraction

    @property
    def linear_stiffness(self) -> np.ndarray:
        """dτ/dℓ of each element at its rest length, pN/μm (the span's small-force spring
        constant k0 divided by f)."""
        return small_force_stiffness(self.L_arc, self._kappa_law, self._kbt_law, self.transverse_modes)

    @property
    def linear_modulus(self) -> np.ndarray:
        """Equivalent Hookean μ = k0_el·ℓ0_el = k0_span·L0,span (pN): HookeanStretch with this μ
        has the same linear response about L0."""
        return self.linear_stiffness * self.rest_length

    def tension(self, ell, order=1):
        """(τ (pN), dτ/dℓ (pN/μm) or None) at element end-to-end lengths ell (n,)."""
        _, t, k = entropic_law(ell, self.L_arc, self._kappa_law, self._kbt_law, order=max(order, 1),
                               L0=self.L0, transverse_modes=self.transverse_modes)
        return t, k

    def out_of_range(self, d) -> np.ndarray:
        v = d[:, 0, :]
        ell = np.hypot.reduce(v, axis=1)  # any D (hypot of x, y alone read 3D wrong)
        return ~(np.isfinite(ell) & (ell > 0) & (ell < self.L_arc))

    def check(self, d) -> None:
        """Raise NumericalError if any segment is outside 0 < ℓ < L_arc."""
        bad = np.flatnonzero(self.out_of_range(d))
        if bad.size:
            v = d[bad, 0, :]
            ell = np.hypot.reduce(v, axis=1)  # any D (hypot of x, y alone read 3D wrong)
            raise NumericalError(
                f"entropic stretch: {bad.size} segment(s) outside the physical range 0 < ℓ < L_arc "
                f"(first: element {bad[0]}, ℓ = {ell[0]:.6g} μm, L_arc = {self.L_arc[bad[0]]:.6g} μm); "
                f"the tension diverges at full extension ℓ → L_arc")

    def law(self, d, order=2):
        v = d[:, 0, :]
        ell = np.hypot.reduce(v, axis=1)  # any D (hypot of x, y alone read 3D wrong)
        e, tau, k = entropic_law(ell, self.L_arc, self._kappa_law, self._kbt_law, order=order, L0=self.L0,
                                 transverse_modes=self.transverse_modes)
        if order == 0:
            return e, None, None
        with np.errstate(invalid="ignore", divide="ignore"):
            nhat = v / ell[:, None]
        g = (tau[:, None] * nhat)[:, None, :]
        if order == 1:
            return e, g, None
        with np.errstate(invalid="ignore", divide="ignore"):
            t_over_l = tau / ell
        K = (k - t_over_l)[:, None, None] * nhat[:, :, None] * nhat[:, None, :]
        K += t_over_l[:, None, None] * np.eye(v.shape[1])  # τ/ℓ (I − n̂n̂ᵀ) + k n̂n̂ᵀ, D × D
        return e, g, K[:, None, :, None, :]


# ----------------------------------------------------------------------------- network helpers
def _stretch_index(terms) -> int:
    idx = [i for i, t in enumerate(terms) if isinstance(t, HookeanStretch)]
    if len(idx) != 1:
        raise InputError(f"expected exactly one HookeanStretch among the network terms, got {len(idx)}")
    return idx[0]


def crosslink_spans(net) -> np.ndarray:
    """Span index (n_seg,) of every stretching element (``net.segments``, chain order): a new
    span starts at the first segment of each chain and at every crosslink node, so a span is
    the chain between two consecutive crosslinks, with its interior (bending or polyline)
    nodes. Needs pinned crosslinks (InputError for spring networks, whose crosslinks sit
    inside segments)."""
    if net.crosslink_mode != "pin":
        raise InputError("entropic stretching assigns the thermal slack per crosslink-to-crosslink span, which "
                         "needs pinned crosslinks (crosslinks.mode = 'pin'); in a spring network the "
                         "crosslinks sit inside segments")
    snodes, _, sfil = net.segments
    if snodes.shape[0] == 0:
        return np.zeros(0, np.int64)
    is_xl = np.zeros(net.n_nodes, bool)
    is_xl[net.xl_node[net.xl_node >= 0]] = True
    start = is_xl[snodes[:, 0]]
    start[0] = True
    start[1:] |= sfil[1:] != sfil[:-1]
    return np.cumsum(start) - 1


def entropic_stretch(hookean: HookeanStretch, kappa, kBT=KBT, span=None,
                     transverse_modes=TRANSVERSE_MODES_2D) -> EntropicStretch:
    """EntropicStretch on the elements of ``hookean``, stress free at the reference lengths
    ℓ0 = |d0|. ``span`` (n,) groups the elements into crosslink-to-crosslink spans
    (:func:`crosslink_spans`; default: every element its own span): each span gets the slack of
    its rest length L0,span = Σ ℓ0 (L_arc,span = L0,span + m L0,span²/(12 L_p)) and each element
    the share f = ℓ0/L0,span of it."""
    n = hookean.n_elements
    kappa = np.broadcast_to(np.asarray(kappa, float), (n,))
    L0 = hookean.rest_length
    span = np.arange(n) if span is None else np.asarray(span, np.int64)
    if span.shape != (n,):
        raise InputError(f"span must have one index per element ({n}), got shape {span.shape}")
    L0_span = np.bincount(span, weights=L0)[span]
    f = np.minimum(L0 / L0_span, 1.0)   # (rounding can give 1 + ε for a one-element span)
    Lp = kappa / np.asarray(kBT, float)
    return EntropicStretch(nodes=hookean.nodes, weights=hookean.weights, d0=hookean.d0,
                           group=hookean.group, L_arc=f * contour_length(L0_span, Lp, transverse_modes),
                           kappa=kappa, kBT=kBT, L0=L0, span_fraction=f, span=span,
                           transverse_modes=transverse_modes)


def entropic_terms(net, kBT: float | None = None, transverse_modes: int = TRANSVERSE_MODES_2D) -> list[Term]:
    """:func:`~semiflex.energy.terms.network_terms` with the HookeanStretch replaced by an
    EntropicStretch: κ of each segment's species, the slack of each crosslink-to-crosslink span
    (:func:`crosslink_spans`; L_arc,span = L0,span + m L0,span²/(12 L_p), L0,span the span's
    reference length, so the network is stress free as built) shared by its elements in
    series, ``transverse_modes`` 1 (2D, default) or 2 (printed 3D (2.16)). Bending and
    crosslink terms are unchanged. The force–extension of a span does not depend on the number
    of interior nodes. ``kBT`` (pN·μm): one value for every segment, or None (default): each
    segment at its species' ``Species.kBT``."""
    central = [s.name for s in net.species if s.kappa == 0]
    if central:
        raise InputError(f"the entropic law needs a bending stiffness (L_p = κ/k_BT > 0); species {central} "
                         f"have κ = 0 (central forces)")
    terms = list(network_terms(net))
    i = _stretch_index(terms)
    kappa = np.array([s.kappa for s in net.species])[terms[i].group]
    if kBT is None:  # each segment at its species' temperature (Species.kBT, room temperature by default)
        kBT = np.array([s.kBT for s in net.species])[terms[i].group]
    terms[i] = entropic_stretch(terms[i], kappa, kBT, span=crosslink_spans(net),
                                transverse_modes=transverse_modes)
    return terms


def matched_hookean(term: EntropicStretch) -> HookeanStretch:
    """HookeanStretch with μ = k0·L0 per element: identical linear response about L0."""
    return HookeanStretch(nodes=term.nodes, weights=term.weights, d0=term.d0, group=term.group,
                          mu=term.linear_modulus)


def matched_hookean_terms(net, kBT: float | None = None, transverse_modes: int = TRANSVERSE_MODES_2D) -> list[Term]:
    """network_terms with each segment's μ set to its entropic linear modulus (k0·L0 of its span)."""
    terms = entropic_terms(net, kBT, transverse_modes)
    i = [j for j, t in enumerate(terms) if isinstance(t, EntropicStretch)][0]
    terms[i] = matched_hookean(terms[i])
    return terms
