"""The one driver of every stepped computation, with observers (after ASE's ``Dynamics``).

A computation that advances in units of work — a kinetic Monte Carlo event or step
(:class:`semiflex.kinetics.engine.LabileSimulation`), an overdamped integrator step to the
next output time (:class:`semiflex.dynamics.overdamped.OverdampedIntegrator`), an oscillation
cycle (:func:`semiflex.dynamics.rheology.oscillate`), a strain of a quasi-static sweep
(:func:`semiflex.protocols.shear.strain_sweep`), a point of a frequency or force sweep
(:class:`Each`) — is a :class:`Stepper`. :class:`Driver`
runs any of them the same way, and everything that watches a run is an *observer* attached to
the driver: recorders of time series, checkpoint writers, progress reports (the callbacks of
:mod:`semiflex.progress`), logging. A new protocol writes ``start``/``advance``/``finished``
/``nsteps`` once and gets every observer; a new observer works with every protocol::

    drv = Driver(sim)
    drv.attach(lambda s: print(s.nsteps, s.t), interval=10)
    for s in drv.irun(max_steps=1000):   # or drv.run(max_steps=1000)
        ...

Semantics (the tests in tests/test_driver.py hold them):

* ``irun`` calls ``stepper.start()`` (which must be idempotent: a resumed or continued
  computation does not start again), then calls every observer attached with
  ``at_start=True`` and yields once; then, while the stepper is not ``finished`` and fewer
  than ``max_steps`` steps were taken in this call, it calls ``advance()``.
* ``advance()`` does one unit of work. A unit that does not advance ``nsteps`` (a load change
  of a creep schedule is applied between two kinetic steps) is not a step: it neither counts
  towards ``max_steps`` nor calls observers, and the loop tests ``finished`` again.
* After a step, the observers whose ``interval`` divides the new ``nsteps`` are called, in the
  order they were attached, with the stepper as their one argument, and ``irun`` yields.
  ``nsteps`` is the stepper's own count (a resumed kinetic run continues its step numbers), so
  an observer with interval k sees the same steps whether or not the run was interrupted.
* An observer may raise to stop the run; the exception propagates to the caller of ``irun``
  / ``run`` (the stepper stays in the state after the last completed step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Optional, Protocol, runtime_checkable

from semiflex.errors import InputError

__all__ = ["Stepper", "Observer", "Driver", "Each"]


@runtime_checkable
class Stepper(Protocol):
    """What :class:`Driver` runs."""

    @property
    def nsteps(self) -> int:
        """Steps completed so far (never decreases)."""

    @property
    def finished(self) -> bool:
        """True when no further step should be taken."""

    def start(self) -> None:
        """Bring the computation to its initial state; a no-op if already started."""

    def advance(self) -> None:
        """One unit of work (normally one step: ``nsteps`` increases by one)."""


Observer = Callable[[Stepper], None]
"""An observer: called with the stepper after the steps it is attached to."""


@dataclass(frozen=True)
class _Attached:
    observer: Observer
    interval: int
    at_start: bool


class Driver:
    """Runs a :class:`Stepper` and calls the attached observers (module docstring)."""

    def __init__(self, stepper: Stepper):
        if not isinstance(stepper, Stepper):
            raise InputError(f"{type(stepper).__name__} is not a Stepper (needs nsteps, finished, start, advance)")
        self.stepper = stepper
        self._observers: list[_Attached] = []
        #: steps taken by the last (or current) ``irun``/``run`` call
        self.steps_taken = 0

    def attach(self, observer: Observer, interval: int = 1, *, at_start: bool = True) -> "Driver":
        """Call ``observer(stepper)`` after every step whose ``nsteps`` is a multiple of
        ``interval`` (≥ 1), and once before the first step when ``at_start``. Returns the
        driver (attachments chain)."""
        if not callable(observer):
            raise InputError("an observer must be callable (it receives the stepper)")
        if int(interval) != interval or int(interval) < 1:
            raise InputError(f"observer interval must be an integer ≥ 1, got {interval!r}")
        self._observers.append(_Attached(observer, int(interval), bool(at_start)))
        return self

    def irun(self, max_steps: Optional[int] = None) -> Iterator[Stepper]:
        """Start, then step until finished or ``max_steps`` steps; yields the stepper at the
        start and after every step."""
        if max_steps is not None and (int(max_steps) != max_steps or max_steps < 0):
            raise InputError(f"max_steps must be an integer ≥ 0 or None, got {max_steps!r}")
        s = self.stepper
        self.steps_taken = 0
        s.start()
        for a in self._observers:
            if a.at_start:
                a.observer(s)
        yield s
        while not s.finished and (max_steps is None or self.steps_taken < max_steps):
            before = s.nsteps
            s.advance()
            if s.nsteps == before:  # not a step (e.g. a load change between two steps)
                continue
            self.steps_taken += 1
            n = s.nsteps
            for a in self._observers:
                if n % a.interval == 0:
                    a.observer(s)
            yield s

    def run(self, max_steps: Optional[int] = None) -> int:
        """:meth:`irun` to the end; returns the number of steps taken."""
        for _ in self.irun(max_steps):
            pass
        return self.steps_taken


class Each:
    """:class:`Stepper` over a sequence: step k computes ``fn(items[k])`` and appends it to
    ``results`` (a sweep whose points are independent computations: the frequencies of
    :func:`semiflex.protocols.rheology.run_rheology`, the forces of
    :func:`semiflex.protocols.creep.force_sweep`)."""

    def __init__(self, items, fn: Callable):
        self.items = list(items)
        self.fn = fn
        self.results: list = []

    @property
    def nsteps(self) -> int:
        return len(self.results)

    @property
    def finished(self) -> bool:
        return len(self.results) >= len(self.items)

    @property
    def last(self):
        """The result of the last step (None before the first)."""
        return self.results[-1] if self.results else None

    def start(self) -> None:
        pass

    def advance(self) -> None:
        self.results.append(self.fn(self.items[len(self.results)]))
