"""The one progress protocol of every long computation.

A function that can take a while accepts ``progress``: ``None`` (the default: nothing is
reported) or a callable that receives a frozen :class:`Progress` after each unit of work::

    def show(p: Progress) -> None:
        print(p.stage, p.done, p.total, dict(p.info))

    run_creep(net, cfg, progress=show)

* ``stage`` names what is being done: ``"build"``, ``"response"``, ``"minimise"``, ``"sweep"``,
  ``"stiffen"``, ``"creep"``, ``"rheology"``, ``"converge"``, ``"study"``, ``"integrate"`` (one
  function may report several stages through the same callback, e.g. ``measure_shear`` reports
  ``"response"`` and then ``"minimise"``, a stiffening sweep ``"stiffen"`` with the
  ``"minimise"`` and ``"response"`` stages of every point).
* ``done`` is how much of the stage is finished, in the unit the stage states (steps,
  iterations, events, simulated time, runs). Within one call it never decreases between two
  reports of the same stage; a stage that starts again (each strain of a sweep is a new
  minimisation) starts again from its beginning.
* ``total`` is where ``done`` ends, in the same unit, or ``None`` when that is not known in
  advance (an iteration limit is not an estimate: a minimiser reports ``total=None``, and
  when it ends one last report with ``total == done``). ``done == total`` means the stage ended.
* ``info`` is a read-only mapping of what a display may show beside the count: numbers (with
  their unit in the key where they have one, e.g. ``omega_rad_s``), short strings (``step``:
  what runs now) and, where a unit of work has a result, that result (``level``, ``record``).

Library code never prints or draws; the command line turns these reports into progress bars
(``semiflex.cli``). A callback may raise to stop the computation (``StopIteration`` stops
L-BFGS-B cleanly, with an unconverged result).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Mapping, Optional

__all__ = ["Progress", "ProgressCallback", "report"]


@dataclass(frozen=True)
class Progress:
    """One progress report: ``done`` of ``total`` (None: unknown) units of ``stage``, with
    ``info`` for display. See the module docstring for the meaning of each field."""

    stage: str
    done: float
    total: Optional[float] = None
    info: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def fraction(self) -> Optional[float]:
        """done/total in [0, 1], or None when the total is unknown (or zero)."""
        if not self.total:
            return None
        return min(1.0, max(0.0, self.done / self.total))


ProgressCallback = Callable[[Progress], None]
"""What every ``progress=`` parameter takes (or None)."""


def report(progress: Optional[ProgressCallback], stage: str, done: float, total: Optional[float] = None,
           **info: Any) -> None:
    """Send ``Progress(stage, done, total, info)`` to ``progress`` (nothing when it is None)."""
    if progress is not None:
        progress(Progress(stage, done, total, MappingProxyType(info)))
