"""Oscillatory rheology: G′(ω), G″(ω), LAOS harmonics, relaxation and creep.

Two routes to the dynamic modulus G*(ω) = G′ + iG″ (pN/μm, 2D):

* **frequency domain** (permanent crosslinks, exact linear response about a relaxed state):
  with x = Re(x̂ e^{iωt}) and γ = Re(γ0 e^{iωt}), (1) of :mod:`semiflex.dynamics.overdamped`
  linearises to (E_xx + iω D) x̂ = −E_xγ γ0, so

      G*(ω) = (1/A) [E_γγ − E_γxᵀ (E_xx + iω D)⁻¹ E_xγ]                              (R1)

  — the static linear response G as ω → 0 and the affine (Born) modulus E_γγ/A as ω → ∞.
  One complex sparse LU per frequency. The relaxation times are the generalised
  eigenvalues E_xx v = λ D v, τ = 1/λ (:func:`relaxation_modes`).
* **time domain** (any network, also labile crosslinks and large amplitudes): integrate
  γ(t) = γ0 sin ωt (or σ(t) = σ0 sin ωt) cycle by cycle until the fitted G* of successive
  cycles agrees to ``transient_tol``, confirmed by the next cycle (with stochastic kinetics a
  fixed number of cycles; those cycles are discarded and reported, :class:`_Cycles`), then fit
  the fundamental harmonic (plus a constant and a linear drift, which absorb the slow tail
  of modes with τ ≫ 2π/ω) over ``measure_cycles`` whole cycles: σ = σ′ sin ωt + σ″ cos ωt
  gives G′ = σ′/γ0, G″ = σ″/γ0. Higher harmonics (LAOS) and the Lissajous loop of the last
  cycle are returned alongside.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from semiflex.errors import InputError, NotRigidError
from semiflex.dynamics.overdamped import OverdampedIntegrator, Sine, StepLoad, block_times
from semiflex.driver import Driver
from semiflex.progress import ProgressCallback, report

__all__ = ["fit_harmonics", "Oscillation", "oscillate", "frequency_response", "relaxation_modes",
           "step_strain", "step_stress", "StepResponse", "log_omegas"]

_SHEAR = 1


def log_omegas(lo: float, hi: float, n: int) -> np.ndarray:
    """n angular frequencies (rad/s) spaced logarithmically from lo to hi."""
    if not (0 < lo <= hi) or n < 1:
        raise InputError(f"frequency range needs 0 < lo ≤ hi and n ≥ 1, got {lo}, {hi}, {n}")
    return np.geomspace(lo, hi, n)


def fit_harmonics(t, y, omega: float, n_harmonics: int = 1, trend: bool = True) -> np.ndarray:
    """Least-squares coefficients of y ≈ c0 [+ c1 t] + Σ_k (s_k sin kωt + c_k cos kωt).

    Returns complex amplitudes A_k = s_k + i c_k, k = 1 … n_harmonics (so that the k-th
    harmonic is Im(A_k e^{ikωt})).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    # the trend in units of the record's span: unscaled, a period beyond ~1e14 s made the sin
    # and cos columns round-off beside it, and the fit returned G′ = G″ = 0 at ω = 1e-300
    span = float(np.ptp(t)) if t.size else 0.0
    cols = [np.ones_like(t)] + ([(t - t.mean()) / (span if span > 0 else 1.0)] if trend else [])
    off = len(cols)
    for k in range(1, n_harmonics + 1):
        cols += [np.sin(k * omega * t), np.cos(k * omega * t)]
    M = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(M, y, rcond=None)
    s = coef[off::2]
    c = coef[off + 1::2]
    return s + 1j * c


@dataclass(frozen=True)
class Oscillation:
    """Steady oscillatory response at one frequency.

    omega (rad/s), amplitude (strain γ0 or stress σ0 pN/μm, per ``control``); G_storage,
    G_loss (pN/μm) from the fundamental; harmonics (n,) complex amplitudes of the measured
    response (stress for strain control, strain for stress control); intensity ratios
    I_k/I_1; transient_cycles discarded and transient_change (relative change of G* between
    the last two single-cycle fits); lissajous (γ, σ) over the last cycle; steps per cycle,
    factorisations, wall time s; bonded fraction mean (labile) or None.
    """

    omega: float
    amplitude: float
    control: str
    G_storage: float
    G_loss: float
    harmonics: np.ndarray
    intensity_ratios: np.ndarray
    transient_cycles: int
    transient_change: float
    measure_cycles: int
    steps_per_cycle: int
    lissajous_strain: np.ndarray
    lissajous_stress: np.ndarray
    n_factorizations: int
    n_events: int
    bonded_fraction: float | None
    G_stderr: float
    residual: float
    wall_s: float

    @property
    def G_star(self) -> complex:
        return complex(self.G_storage, self.G_loss)

    @property
    def tan_delta(self) -> float:
        return self.G_loss / self.G_storage if self.G_storage else np.inf

    def to_dict(self) -> dict:
        return {"omega": self.omega, "amplitude": self.amplitude, "control": self.control,
                "G_storage": self.G_storage, "G_loss": self.G_loss, "tan_delta": self.tan_delta,
                "intensity_ratios": self.intensity_ratios.tolist(),
                "transient_cycles": self.transient_cycles, "transient_change": self.transient_change,
                "measure_cycles": self.measure_cycles, "steps_per_cycle": self.steps_per_cycle,
                "n_factorizations": self.n_factorizations, "n_events": self.n_events,
                "harmonics": {"sin": self.harmonics.real.tolist(), "cos": self.harmonics.imag.tolist()},
                "lissajous": {"strain": self.lissajous_strain.tolist(), "stress": self.lissajous_stress.tolist()},
                "bonded_fraction": self.bonded_fraction, "G_stderr": self.G_stderr, "residual": self.residual, "wall_s": self.wall_s}


def _G_star(t, gamma, stress, omega, amp, control, n_harm=1):
    if control == "strain":
        H = fit_harmonics(t, stress, omega, n_harm)
        return H[0] / amp, H
    H = fit_harmonics(t, gamma, omega, n_harm)
    return amp / H[0], H


class _Cycles:
    """:class:`semiflex.driver.Stepper` of :func:`oscillate`: one step is one cycle of the
    drive; finished once the transient is over and ``measure_cycles`` more cycles ran, or
    after ``max_cycles`` (then ``n_transient`` is None).

    Deterministic cycles (permanent crosslinks, or labile ones before any site has broken or
    bound): let Δ_k = |G*_k − G*_{k−1}| between the fits of cycles k − 1 and k. The transient
    ends (after at least ``min_transient`` cycles) at the first cycle k with Δ_k ≤
    ``transient_tol`` |G*|, and the end is *confirmed* by the next cycle: Δ_{k+1} ≤ the
    tolerance, with the changes shrinking, q = Δ_{k+1}/Δ_k < 1, fast enough that the rest of a
    geometric tail, Δ_{k+1} q/(1 − q), is within the tolerance too. An end that is not
    confirmed is dropped and the search goes on. The confirming cycle is the first measured
    one, so a transient that has decayed costs no extra cycle (with ``measure_cycles`` ≥ 2).
    A slow drift (a 3D network of floppy rods: 4e-4 |G*| per cycle for tens of cycles, G′
    10 % off the exact value) passed the one-step test and is now no steady state.

    Stochastic kinetics, once a crosslink has broken or bound: the cycles scatter, so the
    transient is a fixed ``min_transient`` cycles (or, if the events began later, every cycle
    before the present one). A labile network whose sites do not change is deterministic and
    meets the permanent network's rule; it used to get the fixed transient too."""

    def __init__(self, integ, omega, amplitude, control, n, min_transient, measure_cycles, max_cycles,
                 transient_tol, stochastic):
        self.integ, self.omega, self.amplitude, self.control = integ, omega, amplitude, control
        self.T = 2 * np.pi / omega
        self.n, self.min_transient, self.measure_cycles = n, min_transient, measure_cycles
        self.max_cycles, self.transient_tol, self.stochastic = max_cycles, transient_tol, stochastic
        self.trajectories: list = []  # per cycle: Trajectory (t, γ, σ, bonded)
        self.G: list = []
        self.change = np.inf
        self.n_transient = None
        self.confirmed = False

    @property
    def nsteps(self) -> int:
        return len(self.trajectories)

    @property
    def finished(self) -> bool:
        k = len(self.trajectories)
        return k >= self.max_cycles or (self.n_transient is not None and self.confirmed
                                        and k >= self.n_transient + self.measure_cycles)

    def start(self) -> None:
        pass

    def _delta(self, j: int) -> float:
        """Δ between the cycles j − 1 and j (0-based)."""
        return abs(self.G[j] - self.G[j - 1])

    def _tol(self, j: int) -> float:
        """The tolerance on Δ at cycle j: ``transient_tol`` |G*_j| (absolute if G*_j = 0)."""
        G = self.G[j]
        return self.transient_tol * abs(G) if G != 0 else self.transient_tol

    def advance(self) -> None:
        integ, n, k = self.integ, self.n, len(self.trajectories)
        times = integ.t + self.T * np.arange(n + 1) / n
        times[-1] = (k + 1) * self.T
        tr = integ.run(times)
        self.trajectories.append(tr)
        Gk, _ = _G_star(tr.t, tr.gamma, tr.stress, self.omega, self.amplitude, self.control)
        self.G.append(Gk)
        j = len(self.G) - 1
        if j >= 1:
            d = self._delta(j)
            self.change = d / abs(Gk) if Gk != 0 else d
        if self.stochastic and integ.n_events > 0:  # the kinetics have begun: the cycles scatter
            if self.n_transient is None and len(self.G) >= self.min_transient:
                self.n_transient = max(self.min_transient, j)
            self.confirmed = self.n_transient is not None
            return
        if j < 1:
            return
        if self.n_transient is not None and not self.confirmed:
            self.confirmed = self._confirms(j)
            if not self.confirmed:
                self.n_transient = None  # not settled after all: look again from this cycle
        if self.n_transient is None and j >= self.min_transient and self._delta(j) <= self._tol(j):
            self.n_transient = j  # everything before this (stable) cycle is transient

    def _confirms(self, j: int) -> bool:
        """Does cycle j confirm the end of the transient found at cycle j − 1?"""
        d, prev, tol = self._delta(j), self._delta(j - 1), self._tol(j)
        if d > tol:
            return False
        q = d / prev if prev > 0 else (0.0 if d == 0 else np.inf)
        return q < 1 and d * q / (1 - q) <= tol


def oscillate(field, drag, omega: float, amplitude: float, *, control: str = "strain",
              steps_per_cycle: int = 128, measure_cycles: int = 2, min_transient: int = 1,
              max_cycles: int = 40, transient_tol: float = 1e-3, n_harmonics: int = 7,
              fixed=None, rtol: float = 1e-7, backend: str = "auto",
              progress: ProgressCallback | None = None) -> Oscillation:
    """Oscillatory shear at ω (rad/s) with amplitude γ0 (strain control) or σ0 (pN/μm, stress
    control), from the unstrained state; see the module docstring for the procedure.
    ``progress`` (:mod:`semiflex.progress`) gets stage ``"cycles"`` after every cycle: done =
    cycles, total None (the run stops once G* settles), info ``omega_rad_s``, ``max_cycles``;
    and a last report with total = done."""
    if steps_per_cycle < 16 or measure_cycles < 1 or min_transient < 0 or max_cycles < min_transient + measure_cycles:
        raise InputError("need steps_per_cycle ≥ 16, measure_cycles ≥ 1, max_cycles ≥ min_transient + measure_cycles")
    if amplitude == 0:
        raise InputError("oscillation amplitude must be nonzero")
    t0 = time.perf_counter()
    loading = Sine(float(amplitude), float(omega))
    integ = OverdampedIntegrator(field, drag, loading, control=control, fixed=fixed, rtol=rtol, backend=backend)
    n = steps_per_cycle
    cycles = _Cycles(integ, omega, amplitude, control, n, min_transient, measure_cycles, max_cycles,
                     transient_tol, stochastic=hasattr(field, "kinetic_step"))
    drv = Driver(cycles).attach(
        lambda c: report(progress, "cycles", c.nsteps, None, omega_rad_s=float(omega), max_cycles=int(max_cycles)),
        at_start=False)
    drv.run()
    cyc, Gs, n_tr, change = cycles.trajectories, cycles.G, cycles.n_transient, cycles.change
    if n_tr is None or not cycles.confirmed or len(cyc) < n_tr + measure_cycles:
        drift = change <= transient_tol  # small changes, but they did not shrink: a drift
        raise InputError(f"the oscillation at ω = {omega:g} rad/s did not reach a steady state in "
                         f"{max_cycles} cycles (last change of G* {change:.1e} per cycle"
                         + (f", within transient_tol {transient_tol:g} but not shrinking: G* drifts, e.g. "
                            "floppy parts of the network wander; no modulus is reported"
                            if drift else "") + "); raise max_cycles")
    report(progress, "cycles", len(cyc), len(cyc), omega_rad_s=float(omega), max_cycles=int(max_cycles))
    meas = cyc[n_tr:n_tr + measure_cycles]
    t = np.concatenate([m.t[1:] for m in meas])
    g = np.concatenate([m.gamma[1:] for m in meas])
    s = np.concatenate([m.stress[1:] for m in meas])
    Gst, H = _G_star(t, g, s, omega, amplitude, control, n_harmonics)
    per = np.array(Gs[n_tr:n_tr + measure_cycles])
    err = float(np.sqrt(np.mean(np.abs(per - per.mean()) ** 2) / max(per.size - 1, 1))) if per.size > 1 else 0.0
    amp = np.abs(H)
    I = amp / amp[0]  # one abs for all: I[0] is exactly 1 (numpy's and Python's complex abs differ by 1 ulp)
    labile = meas[0].bonded_fraction is not None
    bf = float(np.mean(np.concatenate([m.bonded_fraction for m in meas]))) if labile else None
    last = meas[-1]
    return Oscillation(omega=float(omega), amplitude=float(amplitude), control=control,
                       G_storage=float(Gst.real), G_loss=float(Gst.imag), harmonics=H, intensity_ratios=I,
                       transient_cycles=n_tr, transient_change=float(change), measure_cycles=measure_cycles,
                       steps_per_cycle=n, lissajous_strain=last.gamma.copy(), lissajous_stress=last.stress.copy(),
                       n_factorizations=integ.n_factorizations, n_events=integ.n_events,
                       bonded_fraction=bf, G_stderr=err, residual=integ.max_residual,
                       wall_s=time.perf_counter() - t0)


def _reduced(model, D, x, F, fixed):
    x = model.zeros() if x is None else np.asarray(x, float)
    F = np.eye(getattr(model, "dim", 2)) if F is None else np.asarray(F, float)
    H, HuF, HFF = model.second_derivatives(x, F)
    b = HuF[:, _SHEAR]
    c = float(HFF[_SHEAR, _SHEAR])
    D = sp.csr_matrix(D)
    if fixed is not None and len(fixed):
        keep = np.ones(model.n_free, bool)
        keep[np.asarray(fixed, np.int64)] = False
        idx = np.nonzero(keep)[0]
        H, D, b = H[idx][:, idx], D[idx][:, idx], b[idx]
    return sp.csc_matrix(H), sp.csc_matrix(D), b, c


def frequency_response(model, drag, omegas, *, x=None, F=None, fixed=None) -> np.ndarray:
    """Exact linear G*(ω) (R1), complex (n_ω,), pN/μm, of an
    :class:`~semiflex.energy.model.EnergyModel` about the equilibrium (x, F) (default the
    undeformed, stress-free reference). ``fixed``: DOFs clamped at 0 (as in the integrator)."""
    H, D, b, c = _reduced(model, drag, x, F, fixed)
    out = np.empty(len(np.atleast_1d(omegas)), complex)
    for i, w in enumerate(np.atleast_1d(omegas)):
        if not (np.isfinite(w) and w > 0):
            raise InputError(f"angular frequency must be positive, got {w!r}")
        lu = spla.splu((H + 1j * w * D).tocsc(), permc_spec="COLAMD")
        y = lu.solve(b.astype(complex))
        out[i] = (c - b @ y) / model.area
    return out


def relaxation_modes(model, drag, k: int = 6, *, x=None, F=None, fixed=None):
    """The k slowest relaxation rates λ (1/s, ascending) and modes (n, k) of
    E_xx v = λ D v (D-orthonormal), at the state (x, F). Relaxation times τ = 1/λ.
    ARPACK starts from a fixed pseudo-random vector (seed 0) instead of its own random one, so
    repeated calls agree bit for bit (and so do the step responses timed by λ).

    A network with floppy parts has zero modes, whose "rates" are round-off of either sign
    (±2e-14 /s on a 3D network of rods held by single springs, which would have made a slowest
    relaxation time of ±5e13 s): a rate within n ε max(diag E_xx / diag D) of zero is a zero
    mode, and the answer is a NotRigidError (no finite slowest relaxation time)."""
    H, D, b, c = _reduced(model, drag, x, F, fixed)
    n = H.shape[0]
    if k >= n - 1:
        import scipy.linalg as sla

        lam, V = sla.eigh(H.toarray(), D.toarray())
        lam, V = lam[:k], V[:, :k]
    else:
        try:
            v0 = np.random.default_rng(0).standard_normal(n)
            lam, V = spla.eigsh(H, k=k, M=D, sigma=0.0, which="LM", v0=v0)
        except RuntimeError as exc:
            raise NotRigidError(f"E_xx is singular (floppy modes): {exc}") from None
        o = np.argsort(lam)
        lam, V = lam[o], V[:, o]
    round_off = n * np.finfo(float).eps * float(np.max(H.diagonal() / D.diagonal()))
    zero = np.abs(lam) <= round_off
    if zero.any():
        raise NotRigidError(f"E_xx has {int(zero.sum())} zero modes among its {k} slowest (floppy parts; "
                            f"|λ| ≤ {round_off:.1e} /s, round-off): no finite slowest relaxation time")
    return lam, V


@dataclass(frozen=True)
class StepResponse:
    """Response to a step: t (s), gamma, stress (pN/μm); ``modulus`` G(t) = σ(t)/γ0 for a
    step strain, ``compliance`` J(t) = γ(t)/σ0 (μm/pN) for a step stress."""

    control: str
    amplitude: float
    t: np.ndarray
    gamma: np.ndarray
    stress: np.ndarray
    n_factorizations: int
    residual: float
    wall_s: float

    @property
    def modulus(self) -> np.ndarray:
        return self.stress / self.amplitude

    @property
    def compliance(self) -> np.ndarray:
        return self.gamma / self.amplitude


def _step(field, drag, control, amplitude, t_first, t_end, steps_per_block, fixed, rtol, backend, progress,
          h_max=None):
    integ = OverdampedIntegrator(field, drag, StepLoad(float(amplitude)), control=control, fixed=fixed,
                                 rtol=rtol, backend=backend)
    tr = integ.run(block_times(t_first, t_end, steps_per_block, h_max=h_max), progress)
    return StepResponse(control=control, amplitude=float(amplitude), t=tr.t, gamma=tr.gamma, stress=tr.stress,
                        n_factorizations=tr.n_factorizations, residual=tr.residual, wall_s=tr.wall_s)


def step_strain(field, drag, gamma0: float, t_first: float, t_end: float, *, steps_per_block: int = 16,
                h_max: float | None = None, fixed=None, rtol: float = 1e-7, backend: str = "auto",
                progress=None) -> StepResponse:
    """Stress relaxation after a step strain γ0 at t = 0: G(t) from the affine (Born)
    modulus at t = 0⁺ down to the static G; logarithmic time steps from ``t_first`` to
    ``t_end`` (s), at most ``h_max``."""
    return _step(field, drag, "strain", gamma0, t_first, t_end, steps_per_block, fixed, rtol, backend, progress,
                 h_max)


def step_stress(field, drag, sigma0: float, t_first: float, t_end: float, *, steps_per_block: int = 16,
                h_max: float | None = None, fixed=None, rtol: float = 1e-7, backend: str = "auto",
                progress=None) -> StepResponse:
    """Creep under a step stress σ0 (pN/μm) at t = 0: the affine elastic jump γ = σ0/G_affine,
    then the smooth viscous approach to σ0/G (or, with labile crosslinks, creep)."""
    return _step(field, drag, "stress", sigma0, t_first, t_end, steps_per_block, fixed, rtol, backend, progress,
                 h_max)
