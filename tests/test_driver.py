"""The one driver with observers (semiflex.driver, issue 17 item 2): its semantics on a toy
stepper, and the four protocols that run on it (kinetics, overdamped integration, oscillation,
strain sweep) seen through an observer that the protocol does not know about."""
from __future__ import annotations

import numpy as np
import pytest

from semiflex import Box, Monodisperse, Species
from semiflex.driver import Driver, Stepper
from semiflex.errors import InputError
from semiflex.generate import CrosslinkSpec, Density, NetworkSpec, build_network


class Toy:
    """Counts to ``n``; every ``idle``-th call of advance is not a step (like a load change)."""

    def __init__(self, n=10, idle=0, first=0):
        self.n, self.idle, self.k, self.calls, self.started = n, idle, first, 0, 0

    @property
    def nsteps(self):
        return self.k

    @property
    def finished(self):
        return self.k >= self.n

    def start(self):
        self.started += 1

    def advance(self):
        self.calls += 1
        if self.idle and self.calls % self.idle == 0:
            return
        self.k += 1


def test_observers_fire_at_multiples_of_their_interval_in_attach_order():
    seen = []
    toy = Toy(10, idle=3)
    drv = Driver(toy)
    drv.attach(lambda s: seen.append(("a", s.nsteps)), 1, at_start=False)
    drv.attach(lambda s: seen.append(("b", s.nsteps)), 4)
    assert drv.run() == 10
    assert toy.started == 1
    assert toy.calls == 10 + 4  # calls 3, 6, 9, 12 were not steps
    assert seen[0] == ("b", 0)  # at the start, only the at_start observer
    a = [n for w, n in seen if w == "a"]
    b = [n for w, n in seen if w == "b"]
    assert a == list(range(1, 11))  # not-a-step units call nobody
    assert b == [0, 4, 8]
    i4 = seen.index(("a", 4))
    assert seen[i4 + 1] == ("b", 4)  # same step: order of attachment


def test_max_steps_counts_steps_and_a_continued_run_keeps_the_stepper_count():
    toy = Toy(10, idle=2)
    seen = []
    drv = Driver(toy).attach(lambda s: seen.append(s.nsteps), 3, at_start=False)
    assert drv.run(max_steps=4) == 4 and toy.nsteps == 4
    assert drv.run(max_steps=100) == 6 and toy.finished  # start() again: the stepper's no-op
    assert seen == [3, 6, 9]
    assert Driver(toy).run() == 0  # finished: no step


def test_irun_yields_at_start_and_after_each_step_and_an_observer_can_stop_the_run():
    toy = Toy(5)
    assert [s.nsteps for s in Driver(toy).irun()] == [0, 1, 2, 3, 4, 5]

    class Stop(Exception):
        pass

    def stop_at_3(s):
        if s.nsteps == 3:
            raise Stop

    toy = Toy(10)
    with pytest.raises(Stop):
        Driver(toy).attach(stop_at_3, at_start=False).run()
    assert toy.nsteps == 3


def test_resumed_count():
    seen = []
    Driver(Toy(12, first=5)).attach(lambda s: seen.append(s.nsteps), 2).run()
    assert seen == [5, 6, 8, 10, 12]  # at the start (5), then the multiples of 2


def test_bad_inputs_are_refused():
    with pytest.raises(InputError, match="Stepper"):
        Driver(object())
    drv = Driver(Toy())
    with pytest.raises(InputError, match="callable"):
        drv.attach(3)
    for bad in (0, -2, 1.5):
        with pytest.raises(InputError, match="interval"):
            drv.attach(print, bad)
    with pytest.raises(InputError, match="max_steps"):
        drv.run(max_steps=-1)
    assert isinstance(Toy(), Stepper)


# ------------------------------------------------------------------ the protocols on the driver
@pytest.fixture(scope="module")
def spring_net():
    sp = Species.from_bending_length("actin", 1.0, 0.012, Monodisperse(2.0))
    net, _ = build_network(NetworkSpec(Box.square(3.0), (sp,), (Density(L_over_lambda=8.0),),
                                       crosslinks=CrosslinkSpec(mode="spring", k=100.0), max_segment=0.1, seed=4))
    return net


@pytest.mark.slow
def test_kinetics_through_its_driver_with_an_outside_observer(spring_net):
    from semiflex.kinetics.bell import Kinetics
    from semiflex.kinetics.engine import EngineOptions, LabileSimulation, Schedule

    def sim():
        return LabileSimulation.create(spring_net, Kinetics(p_off=0.5, p_on=2.0, scheme="gillespie"),
                                       Schedule.creep(0.5, 0.3, 1.0), bonded_fraction=0.8, seed=5,
                                       options=EngineOptions(record_every=2))

    ref = sim().run(max_steps=40)
    s = sim()
    seen = []
    drv = s.driver()
    drv.attach(lambda x: seen.append((x.nsteps, x.t, x.n_breaks + x.n_binds)), 5, at_start=False)
    assert drv.run(max_steps=40) == 40
    assert [n for n, _, _ in seen] == [5, 10, 15, 20, 25, 30, 35, 40]
    a, b = ref.series_arrays(), s.series_arrays()
    for k in a:  # the series observer attached by driver() records what run() records
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    ev = ref.event_arrays()
    t40 = ref.t
    assert seen[-1][1] == t40 and seen[-1][2] == ev["step"].size


def test_integrator_oscillation_and_sweep_report_through_observers(spring_net):
    from semiflex.dynamics import Drag, PermanentField, drag_matrix, oscillate
    from semiflex.dynamics.overdamped import OutputTimes, OverdampedIntegrator, Sine
    from semiflex.energy.model import EnergyModel
    from semiflex.protocols.shear import strain_sweep

    m = EnergyModel(spring_net)
    D = drag_matrix(m, Drag.slender_body())
    reports = []
    osc = oscillate(PermanentField(m), D, 0.5, 1e-3, steps_per_cycle=32, progress=reports.append)
    cyc = [r.done for r in reports if r.total is None]
    assert cyc == list(range(1, len(cyc) + 1)) and reports[-1].done == reports[-1].total == len(cyc)
    assert len(cyc) == osc.transient_cycles + osc.measure_cycles

    times = np.linspace(0.0, 2.0, 9)
    integ = OverdampedIntegrator(PermanentField(m), D, Sine(1e-3, 0.5))
    tr = OverdampedIntegrator(PermanentField(m), D, Sine(1e-3, 0.5)).run(times)
    grid = OutputTimes(integ, times)
    g = []
    Driver(grid).attach(lambda s: g.append(s.integrator.gamma)).run()
    np.testing.assert_array_equal(g, tr.gamma)  # an outside recorder sees the trajectory's states

    sw_reports = []
    sw = strain_sweep(m, [0.01, 0.02, 0.03], progress=sw_reports.append)
    done = [(r.done, r.info["gamma"]) for r in sw_reports if r.stage == "sweep"]
    assert done == [(1, 0.01), (2, 0.02), (3, 0.03)]
    assert sw.converged


def test_each_steps_through_a_sequence():
    from semiflex.driver import Each

    seen = []
    e = Each([1, 2, 3], lambda v: v * v)
    assert e.last is None
    Driver(e).attach(lambda s: seen.append((s.nsteps, s.last))).run()
    assert e.results == [1, 4, 9] and seen == [(0, None), (1, 1), (2, 4), (3, 9)]


@pytest.mark.slow  # ≥ 4 s: a long check (README)
def test_force_sweep_is_one_creep_run_per_force(spring_net):
    from semiflex.kinetics.bell import Kinetics
    from semiflex.protocols.creep import CreepConfig, force_sweep, run_creep

    cfg = CreepConfig(t_end=0.2, kinetics=Kinetics(p_off=0.2, p_on=0.8, delta=0.05), seed=3)
    sweep = force_sweep(spring_net, [0.05, 0.1], cfg)
    assert [r.force for r in sweep] == [0.05, 0.1]
    one = run_creep(spring_net, cfg, force=0.1)
    np.testing.assert_array_equal(sweep[1].record.gamma, one.record.gamma)
    assert sweep[1].record.gamma[-1] > sweep[0].record.gamma[-1] > 0
