"""Tests of the ROS-free drive (sim_node.drive) with a fake plant and a fake clock: the brake and
its watchdog, the zero-order hold, the soft lock-step, max_catch_up, tag pairing, stamps and the
publish schedule."""

from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import pytest

from sim_node.drive import Drive, DriveParams, JointSample, state_tag
from sim_node.plant import TwoLinkPlant

H = 1e-4
PERIOD = 1e-3
STAMP0 = 1_700_000_000_123_456_789


class FakePlant:
    """Counts steps; position = simulated time, velocity = last torque (0 while braked)."""

    def __init__(self, n: int = 3) -> None:
        self.n = n
        self.t = 0.0
        self.brake_engaged = True
        self.calls: List[Tuple[Tuple[float, ...], float, int, bool]] = []

    def advance_steps(self, tau: Sequence[float], h: float, n: int) -> None:
        self.calls.append((tuple(tau), h, n, self.brake_engaged))
        for _ in range(n):
            self.t += h

    def positions(self) -> List[float]:
        return [self.t] * self.n

    def velocities(self) -> List[float]:
        return [0.0] * self.n if self.brake_engaged else [self.calls[-1][0][0] if self.calls else 0.0] * self.n

    def efforts(self, tau: Sequence[float]) -> List[float]:
        return [0.0] * self.n if self.brake_engaged else list(tau)


class Clock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def make(n: int = 3, **kw) -> Tuple[Drive, FakePlant, Clock, List]:
    plant, clock, events = FakePlant(n), Clock(), []
    params = DriveParams(step_s=kw.pop("step_s", H), publish_period_s=kw.pop("period", PERIOD), **kw)
    drive = Drive(plant, n, params, STAMP0, clock, on_brake=lambda e: events.append(("brake", e)),
                  on_pause=lambda p, total: events.append(("pause", round(p, 6), round(total, 6))))
    return drive, plant, clock, events


def run(drive: Drive, clock: Clock, ticks: int, dt: float = PERIOD, answer: bool = False,
        tau: Sequence[float] = (1.0, 2.0, 3.0)) -> List[JointSample]:
    """``ticks`` ticks ``dt`` apart; with ``answer``, a command tagged with each published state
    (a controller that answers at once)."""
    out = []
    for _ in range(ticks):
        clock.t += dt
        s = drive.tick()
        if s is not None:
            out.append(s)
            if answer:
                drive.command(tau, s.tag)
    return out


def test_braked_until_the_first_command_then_torques_are_held():
    drive, plant, clock, events = make()
    samples = run(drive, clock, 10)
    assert plant.brake_engaged and events == []
    assert len(samples) == 10 and all(s.effort == [0.0] * 3 for s in samples)
    assert all(c[3] for c in plant.calls)  # braked steps
    # the braked world runs on in real time: 10 steps of 0.1 ms per 1 ms tick
    assert plant.t == pytest.approx(10 * PERIOD) and sum(c[2] for c in plant.calls) == 100
    assert drive.command([5.0, 6.0, 7.0], samples[-1].tag)
    assert not plant.brake_engaged and events == [("brake", False)]
    s = run(drive, clock, 1)[0]
    assert plant.calls[-1] == ((5.0, 6.0, 7.0), H, 10, False) and s.effort == [5.0, 6.0, 7.0]
    # zero-order hold: the same command again on the next tick, if the lock-step allows it
    drive.command([5.0, 6.0, 7.0], s.tag)
    run(drive, clock, 1)
    assert plant.calls[-1][0] == (5.0, 6.0, 7.0)


@pytest.mark.parametrize("tau", [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [1.0, math.nan, 2.0], [math.inf, 0.0, 0.0], []])
def test_wrong_length_or_non_finite_commands_are_ignored(tau):
    drive, plant, clock, events = make()
    assert drive.command(tau) is False
    assert plant.brake_engaged and events == [] and drive.tau == (0.0, 0.0, 0.0)
    # not counted by the watchdog either: an accepted command releases, a bad one does not refresh
    drive.command([1.0, 1.0, 1.0])
    clock.t += 0.4
    drive.command(tau)
    clock.t += 0.2
    drive.tick()
    assert plant.brake_engaged and [e for e in events if e[0] == "brake"] == [("brake", False), ("brake", True)]


def test_watchdog_engages_the_brake_after_command_timeout_of_wall_clock():
    drive, plant, clock, events = make(command_timeout_s=0.05, max_command_hold_s=1.0)
    drive.command([1.0, 1.0, 1.0])
    run(drive, clock, 49)  # 49 ms: within the timeout
    assert not plant.brake_engaged
    run(drive, clock, 2)  # 51 ms
    assert plant.brake_engaged and events == [("brake", False), ("brake", True)]
    n_before = len(plant.calls)
    samples = run(drive, clock, 20)
    assert all(c[3] for c in plant.calls[n_before:]) and all(s.effort == [0.0] * 3 for s in samples)
    drive.command([2.0, 2.0, 2.0])
    assert not plant.brake_engaged and events[-1] == ("brake", False)


def test_lock_step_pauses_the_world_for_a_late_controller():
    drive, plant, clock, events = make()
    s0 = run(drive, clock, 1)[0]
    drive.command([1.0, 1.0, 1.0], s0.tag)
    t_state = s0.t
    run(drive, clock, 10)  # no further command: at most one period past the commanded state
    assert plant.t == pytest.approx(t_state + PERIOD)
    assert drive.dropped_time == pytest.approx(9 * PERIOD)
    # a paused world republishes its state every 5 ticks, same stamp
    before = len(plant.calls)
    again = run(drive, clock, 10)
    assert len(plant.calls) == before and len(again) == 2 and again[0].stamp_ns == again[1].stamp_ns
    assert again[0].t == pytest.approx(t_state + PERIOD)
    # the answer to that state lets the world run one more period
    drive.command([1.0, 1.0, 1.0], again[-1].tag)
    s = run(drive, clock, 1)[0]
    assert s.t == pytest.approx(t_state + 2 * PERIOD)


def test_a_controller_answering_every_state_runs_the_world_in_real_time():
    drive, plant, clock, events = make()
    run(drive, clock, 1, answer=True)
    samples = run(drive, clock, 200, answer=True)
    assert len(samples) == 200 and drive.dropped_time == pytest.approx(0.0, abs=1e-12)
    stamps = [s.stamp_ns for s in samples]
    assert all(b - a == pytest.approx(1_000_000, abs=2) for a, b in zip(stamps, stamps[1:]))
    assert stamps[-1] == STAMP0 + int(samples[-1].t * 1e9)
    assert all(s.tag == state_tag(s.stamp_ns) for s in samples)


def test_stale_commands_count_from_their_state_and_untagged_ones_from_arrival():
    drive, plant, clock, events = make()
    samples = run(drive, clock, 5)  # braked: 5 ms of simulated time
    old = samples[0]
    # a command built from a 4 ms old state may be held only until 1 ms after that state: the
    # world waits (it does not integrate the stale torque)
    drive.command([1.0, 1.0, 1.0], old.tag)
    run(drive, clock, 1)
    assert plant.t == pytest.approx(samples[-1].t) and plant.calls[-1][3]  # no released step
    # untagged (tag 0) or unknown tags: counted from arrival
    for tag in (0, 12345):
        t0 = plant.t
        drive.command([1.0, 1.0, 1.0], tag)
        run(drive, clock, 3)
        assert plant.t == pytest.approx(t0 + PERIOD)


def test_max_catch_up_limits_a_scheduling_stall_and_reports_it():
    drive, plant, clock, events = make(max_command_hold_s=10.0, max_catch_up_s=0.003)
    drive.command([1.0, 1.0, 1.0])
    clock.t += 0.050  # not scheduled for 50 ms
    drive.tick()
    assert plant.calls[-1][2] == 30  # 3 ms of 0.1 ms steps
    assert drive.dropped_time == pytest.approx(0.047, abs=1.01e-4)
    assert events[-1][0] == "pause" and events[-1][1] == pytest.approx(0.047, abs=1.01e-4)
    clock.t += 0.002
    drive.tick()
    assert plant.calls[-1][2] in (20, 21) and len(events) == 2  # within the limit: not reported


def test_tags_are_forgotten_beyond_256_states():
    drive, plant, clock, events = make()
    first = run(drive, clock, 1, answer=True)[0]
    run(drive, clock, 300, answer=True)
    t = plant.t
    drive.command([9.0, 9.0, 9.0], first.tag)  # unknown now: counts from arrival
    run(drive, clock, 1)
    assert plant.calls[-1][0] == (9.0, 9.0, 9.0) and plant.t == pytest.approx(t + PERIOD)


def test_state_tag_is_the_low_32_bits_of_the_stamp_in_us_never_0():
    assert state_tag(1_234_567_891_000) == 1_234_567_891 & 0xFFFFFFFF
    assert state_tag((1 << 32) * 1000) == 1
    assert state_tag(999) == 1


def test_bad_params():
    for kw in ({"step_s": 0.0}, {"publish_period_s": -1.0}, {"command_timeout_s": math.inf},
               {"max_command_hold_s": -0.1}, {"max_catch_up_s": math.nan}):
        args = {"step_s": H, "publish_period_s": PERIOD, **kw}
        with pytest.raises(ValueError):
            DriveParams(**args)
    with pytest.raises(ValueError):
        Drive(FakePlant(), 0, DriveParams(H, PERIOD))


def test_two_link_plant_through_the_drive_is_the_plant_itself():
    """The drive calls TwoLinkPlant.advance once per tick with whole periods: the result is
    bit-identical to advancing the plant directly."""
    ref = TwoLinkPlant((0.46, -0.9))
    ref.brake_engaged = False
    plant = TwoLinkPlant((0.46, -0.9))
    clock = Clock()
    drive = Drive(plant, 2, DriveParams(H, PERIOD), STAMP0, clock)
    s = drive.tick()
    for k in range(50):
        tau = (300.0 + k, 80.0 - k)
        drive.command(tau, s.tag if s else 0)
        clock.t += PERIOD
        s = drive.tick()
        ref.advance(tau[0], tau[1], H, 10)
        assert s is not None and s.position == ref.positions() and s.velocity == ref.velocities()
        assert s.effort == list(tau)
