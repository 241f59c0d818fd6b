"""Bell's law for force-dependent crosslink unbinding (6.1, 6.13) and constant rebinding (6.14).

Every crossing of a spring network is a *site*, bonded (a spring of stiffness k joins the two
filaments) or open. A bonded site carrying the spring force f = k|r| (pN) unbinds with

    k_off(f) = p_off · exp(f δ / k_BT)                                        (6.1, 6.13)

and an open site rebinds with the constant k_on = p_on (6.14), with zero initial spring
force. ``p_off`` and ``p_on`` are rates per unit *simulation time* (the dissertation's
pseudo time, Sec. 6.2.3: the unknown barrier exp(E_b/k_BT) is lumped into p_off); with
physical rates (s⁻¹) the same numbers give physical time. Unloaded, every site is an
independent two-state process whose stationary bonded fraction is p_on/(p_on + p_off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex.errors import InputError, NumericalError

from semiflex.units import KBT  # pN·μm, defined once

SCHEMES = ("dissertation", "gillespie")

__all__ = ["Kinetics", "SCHEMES", "KBT"]


@dataclass(frozen=True)
class Kinetics:
    """Rates and the time-stepping scheme of the breaking/rebinding process.

    p_off : unloaded unbinding rate (per unit simulation time).
    p_on : rebinding rate of an open site (per unit simulation time).
    delta : Bell's distance δ, μm (0.01 μm in Sec. 6.2.3).
    kBT : thermal energy, pN·μm.
    scheme : "dissertation" (fixed-window pseudo-time steps, Sec. 6.2.3) or "gillespie"
        (event-driven kinetic Monte Carlo, Sec. 7.2).
    window : (lo, hi) bounds on the expected number of unbinding events per step of the
        dissertation scheme (0.5 < Σ p_i,off < 1.5); the step scale is reset to put the
        expectation at ``target`` when it leaves the window.
    target : expected events per step after a rescaling (1).
    count : what the window counts: "off" (unbinding events, as in Sec. 6.2.3) or "all"
        (unbinding and rebinding).
    max_force : forces above this (pN) are clipped in the exponential (also never beyond
        exp(700), the overflow guard).
    """

    p_off: float = 0.2
    p_on: float = 0.8
    delta: float = 0.01
    kBT: float = KBT
    scheme: str = "gillespie"
    window: tuple[float, float] = (0.5, 1.5)
    target: float = 1.0
    count: str = "off"
    max_force: float = 1e4

    def __post_init__(self) -> None:
        for name in ("p_off", "p_on", "kBT"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"kinetics.{name} must be a positive number, got {v!r}")
        if not (np.isfinite(self.delta) and self.delta >= 0):
            raise InputError(f"kinetics.delta must be ≥ 0 μm, got {self.delta!r}")
        if self.scheme not in SCHEMES:
            raise InputError(f"kinetics.scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if len(self.window) != 2:
            raise InputError(f"kinetics.window must be [lo, hi], got {self.window!r}")
        lo, hi = (float(v) for v in self.window)
        object.__setattr__(self, "window", (lo, hi))
        if not (0 < lo < self.target < hi):
            raise InputError(f"kinetics.window must satisfy 0 < lo < target < hi, got {self.window}, "
                             f"target {self.target}")
        if not (self.max_force > 0):  # also NaN
            raise InputError(f"kinetics.max_force must be a positive force (pN), got {self.max_force!r}")
        if self.count not in ("off", "all"):
            raise InputError(f"kinetics.count must be 'off' or 'all', got {self.count!r}")

    @property
    def f_beta(self) -> float:
        """Force scale k_BT/δ of Bell's law, pN (0.41 pN for the defaults)."""
        return self.kBT / self.delta if self.delta > 0 else np.inf

    @property
    def bonded_fraction_unloaded(self) -> float:
        """Stationary bonded fraction without load, p_on/(p_on + p_off)."""
        return self.p_on / (self.p_on + self.p_off)

    def off_rates(self, force: np.ndarray) -> np.ndarray:
        """k_off(f) = p_off exp(f δ/k_BT) for force magnitudes f (pN), 1/s. The exponent is
        capped at min(max_force δ/k_BT, 700); a rate that is still not finite (p_off above
        1.8e4 /s at the cap) is a NumericalError, not a rate: the event chosen and the time
        step would be wrong (an infinite total rate gives τ = 0 and picks the last site)."""
        x = np.asarray(force, float) * (self.delta / self.kBT)
        with np.errstate(over="ignore"):  # an overflow is the inf checked next
            k = self.p_off * np.exp(np.minimum(x, min(self.max_force * self.delta / self.kBT, 700.0)))
        if not np.all(np.isfinite(k)):
            raise NumericalError(
                f"Bell's law overflows: p_off = {self.p_off:g} /s times exp(f δ/k_BT) at f up to "
                f"{float(np.nanmax(np.asarray(force, float))):.4g} pN (δ = {self.delta:g} μm) is not a finite rate; "
                f"lower kinetics.max_force (the cap of f, pN) or p_off")
        return k

    def to_dict(self) -> dict:
        return {"p_off": self.p_off, "p_on": self.p_on, "delta": self.delta, "kBT": self.kBT,
                "scheme": self.scheme, "window": list(self.window), "target": self.target,
                "count": self.count, "max_force": self.max_force}

    @classmethod
    def from_dict(cls, d: dict) -> "Kinetics":
        if not isinstance(d, dict):
            raise InputError(f"kinetics must be a table, got {d!r}")
        allowed = {"p_off", "p_on", "delta", "kBT", "scheme", "window", "target", "count", "max_force"}
        unknown = set(d) - allowed
        if unknown:
            raise InputError(f"kinetics: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
        kw = dict(d)
        if "window" in kw:
            kw["window"] = tuple(kw["window"])
        return cls(**kw)
