"""Filament species and their length and orientation distributions.

A length distribution provides ``sample(rng, n)``, ``mean()`` and ``expect(f)`` (the
average ⟨f(L)⟩ = ∫ f(L) P(L) dL used by the theory module, A.15/A.18). An orientation
distribution provides ``sample(rng, n)`` (angles in radians) and ``order_parameter``.
Every object here is a frozen dataclass with ``to_dict``/``from_dict`` so configurations
and HDF5 files round-trip exactly.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy  # submodules load on first use (SciPy ≥ 1.9): scipy.integrate only for expect()

from semiflex import limits
from semiflex.errors import InputError

from semiflex.units import KBT  # pN·μm, defined once


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be positive and finite, got {value!r}")
    return v


def _exact_zero(value) -> bool:
    """A number (not a bool) equal to 0: κ or ℓ_b of a central-force species."""
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) \
        and float(value) == 0.0


# ----------------------------------------------------------------------------- lengths
@dataclass(frozen=True)
class Monodisperse:
    """All filaments have length L (μm)."""

    L: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "L", limits.check("length", self.L, "length L"))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.full(n, self.L)

    def mean(self) -> float:
        return self.L

    def expect(self, f: Callable[[np.ndarray], Any]) -> float:
        return float(np.asarray(f(np.array([self.L])))[0])

    @property
    def max_length(self) -> float:
        return self.L

    def to_dict(self) -> dict:
        return {"kind": "mono", "L": self.L}


@dataclass(frozen=True)
class Bidisperse:
    """Short filaments of length L_s and long ones of length L_l = r·L_s (Sec. 3.3.1).

    The composition is given either as the number fraction of long filaments
    ``long_number_fraction`` = N_l/N, or as the length-density fraction
    ``long_length_fraction`` = ρ_l/ρ (3.7–3.8); exactly one must be set. Sampling gives
    exactly round(N·N_l/N) long filaments (composition is not left to chance).
    """

    L_short: float
    ratio: float
    long_number_fraction: float | None = None
    long_length_fraction: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "L_short", limits.check("length", self.L_short, "L_short"))
        r = _positive("ratio r = L_l/L_s", self.ratio)
        if r < 1:
            raise InputError(f"ratio r = L_l/L_s must be ≥ 1, got {r}")
        limits.check("length", r * self.L_short, f"L_long = ratio·L_short = {r:g}·{self.L_short:g}")
        object.__setattr__(self, "ratio", r)
        nf, lf = self.long_number_fraction, self.long_length_fraction
        if (nf is None) == (lf is None):
            raise InputError("bidisperse: give exactly one of long_number_fraction, long_length_fraction")
        for name, v in (("long_number_fraction", nf), ("long_length_fraction", lf)):
            if v is not None and not (0.0 <= float(v) <= 1.0):
                raise InputError(f"bidisperse: {name} must lie in [0, 1], got {v}")

    @property
    def L_long(self) -> float:
        return self.ratio * self.L_short

    @property
    def number_fraction(self) -> float:
        """N_l / N."""
        if self.long_number_fraction is not None:
            return float(self.long_number_fraction)
        phi = float(self.long_length_fraction)
        # ρ_l/ρ = x r / (x r + 1 - x)  ⇒  x = φ / (r - φ (r - 1))
        return phi / (self.ratio - phi * (self.ratio - 1.0))

    @property
    def length_fraction(self) -> float:
        """ρ_l / ρ."""
        x = self.number_fraction
        return x * self.ratio / (x * self.ratio + 1.0 - x)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        n_long = int(round(n * self.number_fraction))
        out = np.full(n, self.L_short)
        out[rng.permutation(n)[:n_long]] = self.L_long
        return out

    def mean(self) -> float:
        x = self.number_fraction
        return (1 - x) * self.L_short + x * self.L_long

    def expect(self, f: Callable[[np.ndarray], Any]) -> float:
        x = self.number_fraction
        v = np.asarray(f(np.array([self.L_short, self.L_long])), dtype=float)
        return float((1 - x) * v[0] + x * v[1])

    @property
    def max_length(self) -> float:
        return self.L_long if self.number_fraction > 0 else self.L_short

    def to_dict(self) -> dict:
        d = {"kind": "bidisperse", "L_short": self.L_short, "ratio": self.ratio}
        if self.long_number_fraction is not None:
            d["long_number_fraction"] = float(self.long_number_fraction)
        else:
            d["long_length_fraction"] = float(self.long_length_fraction)
        return d


@dataclass(frozen=True)
class TruncatedExponential:
    """Exponential lengths with a cutoff (3.11): P(L) = e^{-(L-ℓ0)/ℓ}/ℓ for L ≥ ℓ0.

    Parameterised by the mean ⟨L⟩ = ℓ0 + ℓ (3.12) and the cutoff ℓ0 (the dissertation
    uses ℓ0 = L0/4). There is no upper cap: the distribution is exactly (3.11).
    """

    mean_length: float
    cutoff: float

    def __post_init__(self) -> None:
        m = limits.check("length", self.mean_length, "mean_length")
        c = float(self.cutoff)
        if not np.isfinite(c) or c < 0 or c >= m:
            raise InputError(f"exponential: cutoff ℓ0 must satisfy 0 ≤ ℓ0 < mean_length, got ℓ0={c}, mean={m}")
        object.__setattr__(self, "mean_length", m)
        object.__setattr__(self, "cutoff", c)

    @property
    def scale(self) -> float:
        """ℓ = ⟨L⟩ − ℓ0."""
        return self.mean_length - self.cutoff

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.cutoff + rng.exponential(self.scale, size=n)

    def mean(self) -> float:
        return self.mean_length

    def expect(self, f: Callable[[np.ndarray], Any]) -> float:
        ell, l0 = self.scale, self.cutoff
        # substitute L = l0 + ell*t, t ~ Exp(1); Gauss–Laguerre is exact for polynomials and
        # very accurate for the smooth integrands of A.15; quad checks the tail.
        val, _ = scipy.integrate.quad(lambda t: float(np.asarray(f(np.array([l0 + ell * t])))[0]) * np.exp(-t),
                                0.0, np.inf, epsabs=1e-13, epsrel=1e-11, limit=200)
        return float(val)

    @property
    def max_length(self) -> float:
        return np.inf

    def to_dict(self) -> dict:
        return {"kind": "exponential", "mean_length": self.mean_length, "cutoff": self.cutoff}


@dataclass(frozen=True)
class UserLengths:
    """Any user-supplied length distribution.

    ``dist`` is either a frozen ``scipy.stats`` distribution (sampled with the network's
    Generator; mean and expectations by quadrature) or a callable ``f(rng, n) -> lengths``;
    for a callable, ``mean()`` and ``expect()`` use a fixed seeded sample of
    ``n_estimate`` draws (documented Monte Carlo, deterministic).
    """

    dist: Any
    n_estimate: int = 200_000
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (hasattr(self.dist, "rvs") or callable(self.dist)):
            raise InputError("user length distribution must be a scipy.stats frozen distribution or a callable f(rng, n)")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if hasattr(self.dist, "rvs"):
            out = np.asarray(self.dist.rvs(size=n, random_state=rng), dtype=float)
        else:
            out = np.asarray(self.dist(rng, n), dtype=float)
        if out.shape != (n,) or not np.all(np.isfinite(out)) or np.any(out <= 0):
            raise InputError("user length distribution must return n positive finite lengths")
        if n:
            limits.check("length", out.min(), "shortest length drawn from the user distribution")
            limits.check("length", out.max(), "longest length drawn from the user distribution")
        return out

    def _estimate_sample(self) -> np.ndarray:
        if "s" not in self._cache:
            self._cache["s"] = self.sample(np.random.default_rng(12345), self.n_estimate)
        return self._cache["s"]

    def mean(self) -> float:
        if hasattr(self.dist, "mean"):
            return float(self.dist.mean())
        return float(self._estimate_sample().mean())

    def expect(self, f: Callable[[np.ndarray], Any]) -> float:
        if hasattr(self.dist, "expect"):
            return float(self.dist.expect(lambda x: float(np.asarray(f(np.array([x])))[0])))
        return float(np.mean(f(self._estimate_sample())))

    @property
    def max_length(self) -> float:
        if hasattr(self.dist, "support"):
            return float(self.dist.support()[1])
        return float(self._estimate_sample().max())

    def to_dict(self) -> dict:
        raise InputError("a user-supplied (callable/scipy) length distribution cannot be serialised; "
                         "save the built network instead")


LengthDistribution = Monodisperse | Bidisperse | TruncatedExponential | UserLengths


def length_distribution_from_dict(d: dict) -> LengthDistribution:
    if not isinstance(d, dict) or "kind" not in d:
        raise InputError(f"length distribution must be a table with a 'kind' field, got {d!r}")
    kind = d["kind"]
    args = {k: v for k, v in d.items() if k != "kind"}
    classes = {"mono": Monodisperse, "monodisperse": Monodisperse, "bidisperse": Bidisperse,
               "exponential": TruncatedExponential}
    if kind not in classes:
        raise InputError(f"unknown length distribution kind {kind!r}; expected one of mono, bidisperse, exponential")
    for k, v in args.items():  # every parameter of these distributions is a number
        _require_number(v, f"length distribution {kind!r}: {k}")
    try:
        return classes[kind](**args)
    except TypeError as exc:
        raise InputError(f"length distribution {kind!r}: {exc}") from None


def _require_number(v, what: str) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InputError(f"{what} must be a number, got {v!r}")


# ------------------------------------------------------------------------ orientations
@dataclass(frozen=True)
class Isotropic:
    """Uniformly random filament orientations."""

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(0.0, 2.0 * np.pi, size=n)

    @property
    def order_parameter(self) -> float:
        return 0.0

    @property
    def director(self) -> float:
        return 0.0

    def to_dict(self) -> dict:
        return {"kind": "isotropic"}


@dataclass(frozen=True)
class Nematic:
    """Nematic orientations P(θ) = exp(α cos 2(θ−θ_n)) / (2π I0(α)) (B.11).

    α is solved from the order parameter S = I1(α)/I0(α) (B.12); θ_n is the director
    angle (radians). Sampling: 2(θ−θ_n) is von Mises with concentration α.
    """

    S: float
    director: float = 0.0

    def __post_init__(self) -> None:
        try:
            S = float(self.S)
        except (TypeError, ValueError):
            raise InputError(f"nematic order parameter S must be a number, got {self.S!r}") from None
        if not (0.0 <= S < 1.0):
            raise InputError(f"nematic order parameter S must lie in [0, 1), got {S}")
        object.__setattr__(self, "S", S)
        object.__setattr__(self, "director", float(self.director))

    @property
    def alpha(self) -> float:
        from semiflex.theory import nematic_alpha

        return nematic_alpha(self.S)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        a = self.alpha
        psi = rng.vonmises(0.0, a, size=n) if a > 0 else rng.uniform(-np.pi, np.pi, size=n)
        # P(θ) has period π; also flip half the filaments so directions cover [0, 2π)
        flip = rng.integers(0, 2, size=n) * np.pi
        return np.mod(self.director + 0.5 * psi + flip, 2.0 * np.pi)

    @property
    def order_parameter(self) -> float:
        return self.S

    def to_dict(self) -> dict:
        return {"kind": "nematic", "S": self.S, "director": self.director}


OrientationDistribution = Isotropic | Nematic


def orientation_from_dict(d: dict) -> OrientationDistribution:
    if not isinstance(d, dict) or "kind" not in d:
        raise InputError(f"orientation must be a table with a 'kind' field, got {d!r}")
    kind = d["kind"]
    if kind == "isotropic":
        return Isotropic()
    if kind == "nematic":
        try:
            return Nematic(S=d["S"], director=d.get("director", 0.0))
        except KeyError:
            raise InputError("nematic orientation needs 'S'") from None
    raise InputError(f"unknown orientation kind {kind!r}; expected isotropic or nematic")


# ----------------------------------------------------------------------------- species
@dataclass(frozen=True)
class Species:
    """A filament species.

    Parameters
    ----------
    name : label used in crosslink rules and reports.
    mu : stretching modulus μ, pN.
    kappa : bending modulus κ, pN·μm² (κ = L_p k_BT, 2.7; see ``from_persistence_length``);
        exactly 0 for central-force filaments (:attr:`central`): a diluted lattice without
        bending; random networks (Mikado, 3D rods, imported filaments) refuse it (they are floppy
        without bending, and their mesh rule is in units of ℓ_b).
    lengths : length distribution.
    orientation : orientation distribution (default isotropic).
    kBT : thermal energy k_BT, pN·μm, at which L_p = κ/k_BT is quoted (default room temperature,
        4.1e-3; ``from_persistence_length`` records the one it was given).
    """

    name: str
    mu: float
    kappa: float
    lengths: LengthDistribution
    orientation: OrientationDistribution = Isotropic()
    kBT: float = KBT

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"species name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "mu", limits.check("mu", self.mu, f"species {self.name!r}: mu"))
        if _exact_zero(self.kappa):
            object.__setattr__(self, "kappa", 0.0)  # central forces: no bending term, no ℓ_b ranges
        else:
            object.__setattr__(self, "kappa", _positive(f"species {self.name!r}: kappa", self.kappa))
        object.__setattr__(self, "kBT", _positive(f"species {self.name!r}: kBT", self.kBT))
        if self.central:
            return
        # the ranges of docs/formats.md ("Physical ranges"): ℓ_b, then ℓ_b/⟨L⟩
        lb = limits.check("l_b", np.sqrt(self.kappa / self.mu),
                          f"species {self.name!r}: l_b = sqrt(kappa/mu) = sqrt({self.kappa:g}/{self.mu:g})")
        if hasattr(self.lengths, "mean"):
            limits.check("lb_over_L", lb / self.lengths.mean(),
                         f"species {self.name!r}: l_b/<L> = {lb:.3g}/{self.lengths.mean():.3g}")

    @classmethod
    def from_bending_length(cls, name: str, mu: float, l_b: float, lengths, orientation=Isotropic()):
        """Species with κ = μ ℓ_b² (ℓ_b = sqrt(κ/μ), Sec. 2.1.3); ℓ_b = 0 exactly: central forces."""
        if _exact_zero(l_b):
            return cls(name, limits.check("mu", mu, f"species {name!r}: mu"), 0.0, lengths, orientation)
        l_b = limits.check("l_b", l_b, f"species {name!r}: l_b")  # before squaring: no overflow
        mu = limits.check("mu", mu, f"species {name!r}: mu")
        return cls(name, mu, mu * l_b ** 2, lengths, orientation)

    @classmethod
    def from_persistence_length(cls, name: str, mu: float, Lp: float, lengths,
                                orientation=Isotropic(), kBT: float = KBT):
        """Species with κ = L_p k_BT (2.7); L_p in μm, k_BT in pN·μm."""
        Lp, kBT = _positive(f"species {name!r}: Lp", Lp), _positive("kBT", kBT)
        mu = limits.check("mu", mu, f"species {name!r}: mu")
        limits.check("l_b", np.sqrt(Lp * kBT / mu), f"species {name!r}: l_b = sqrt(Lp·kBT/mu) from Lp = {Lp:g}")
        return cls(name, mu, Lp * kBT, lengths, orientation, kBT)

    @property
    def l_b(self) -> float:
        """Bending length ℓ_b = sqrt(κ/μ), μm (0 for central forces)."""
        return float(np.sqrt(self.kappa / self.mu))

    @property
    def central(self) -> bool:
        """κ = 0: central-force filaments (stretching only; no bending term)."""
        return self.kappa == 0.0

    @property
    def persistence_length(self) -> float:
        """L_p = κ / k_BT, μm, at the species' own k_BT (``kBT``)."""
        return self.kappa / self.kBT

    def to_dict(self) -> dict:
        d = {"name": self.name, "mu": self.mu, "kappa": self.kappa,
             "lengths": self.lengths.to_dict(), "orientation": self.orientation.to_dict()}
        if self.kBT != KBT:  # room temperature is left out: files and identities stay as they were
            d["kBT"] = self.kBT
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Species":
        if not isinstance(d, dict):
            raise InputError(f"species must be a table, got {d!r}")
        unknown = set(d) - {"name", "mu", "kappa", "l_b", "Lp", "lengths", "orientation", "kBT"}
        if unknown:
            raise InputError(f"species: unknown field(s) {sorted(unknown)}")
        name = d.get("name")
        if "mu" not in d or "lengths" not in d:
            raise InputError(f"species {name!r}: needs 'mu' and 'lengths'")
        lengths = length_distribution_from_dict(d["lengths"])
        orient = orientation_from_dict(d.get("orientation", {"kind": "isotropic"}))
        for k in ("mu", "kappa", "l_b", "Lp", "kBT"):
            if k in d:
                _require_number(d[k], f"species {name!r}: {k}")
        given = [k for k in ("kappa", "l_b", "Lp") if k in d]
        if len(given) != 1:
            raise InputError(f"species {name!r}: give exactly one of kappa, l_b, Lp (got {given})")
        kBT = d.get("kBT", KBT)
        if given[0] == "kappa":
            return cls(name, d["mu"], d["kappa"], lengths, orient, kBT)
        if given[0] == "l_b":
            sp = cls.from_bending_length(name, d["mu"], d["l_b"], lengths, orient)
            return sp if kBT == KBT else dataclasses.replace(sp, kBT=kBT)
        return cls.from_persistence_length(name, d["mu"], d["Lp"], lengths, orient, kBT)
