"""Tests of the ROS-free drive (sim_node.drive: base, lockstep, realtime) with a fake plant and a fake
clock: the brake and its watchdog, the zero-order hold, the soft lock-step, max_catch_up, tag pairing, stamps and the
publish schedule."""

from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import pytest

from sim_node.drive.base import Drive, DriveParams, JointSample, state_tag
from sim_node.drive.drive import make_drive
from sim_node.drive.lockstep import LockstepBusDrive, LockstepDrive
from sim_node.drive.realtime import RealtimeDrive
from sim_node.plants.two_link import TwoLinkPlant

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
    drive = make_drive(plant, n, params, STAMP0, clock, on_brake=lambda e: events.append(("brake", e)),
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
        make_drive(FakePlant(), 0, DriveParams(H, PERIOD))


def test_two_link_plant_through_the_drive_is_the_plant_itself():
    """The drive calls TwoLinkPlant.advance once per tick with whole periods: the result is
    bit-identical to advancing the plant directly."""
    ref = TwoLinkPlant((0.46, -0.9))
    ref.brake_engaged = False
    plant = TwoLinkPlant((0.46, -0.9))
    clock = Clock()
    drive = make_drive(plant, 2, DriveParams(H, PERIOD), STAMP0, clock)
    s = drive.tick()
    for k in range(50):
        tau = (300.0 + k, 80.0 - k)
        drive.command(tau, s.tag if s else 0)
        clock.t += PERIOD
        s = drive.tick()
        ref.advance(tau[0], tau[1], H, 10)
        assert s is not None and s.position == ref.positions() and s.velocity == ref.velocities()
        assert s.effort == list(tau)


# -- sync modes and the emulated fieldbus ------------------------------------------------------------

def segments(plant: FakePlant) -> List[Tuple[float, Tuple[float, ...], int, bool]]:
    """The plant's integration as (start time s, torques, steps, braked), one row per call."""
    out, t = [], 0.0
    for tau, h, n, braked in plant.calls:
        out.append((t, tau, n, braked))
        t += n * h
    return out


def acting_from(plant: FakePlant, tau: Sequence[float]) -> float:
    """The simulated time from which the plant was first integrated with ``tau`` (released)."""
    return next(t for t, c, n, braked in segments(plant) if c == tuple(tau) and not braked and n > 0)


def test_lockstep_without_delays_keeps_the_fast_path():
    drive, *_ = make()
    assert type(drive) is LockstepDrive and drive._bus is None
    assert drive.stats()["sync"] == "lockstep" and drive.stats()["command_validity_s"] is None


@pytest.mark.parametrize(
    "kw, cls",
    [
        ({}, LockstepDrive),
        ({"actuation_delay_s": 0.001}, LockstepBusDrive),
        ({"actuation_jitter_s": 0.001}, LockstepBusDrive),
        ({"sensor_delay_s": 0.001}, LockstepBusDrive),
        ({"sync": "realtime"}, RealtimeDrive),
        ({"sync": "realtime", "sensor_delay_s": 0.001}, RealtimeDrive),
    ],
)
def test_make_drive_builds_the_class_of_the_sync_mode_and_fieldbus(kw, cls):
    drive = make_drive(FakePlant(), 3, DriveParams(H, PERIOD, **kw))
    assert type(drive) is cls and drive.realtime == (cls is RealtimeDrive)
    assert (drive._bus is None) == (cls is LockstepDrive)
    assert "tick" not in vars(drive) and "command" not in vars(drive)


def test_realtime_never_waits_for_a_late_controller():
    drive, plant, clock, events = make(sync="realtime")
    s0 = run(drive, clock, 1)[0]
    drive.command([1.0, 1.0, 1.0], s0.tag)
    run(drive, clock, 10)  # no further command: lockstep would pause after one period
    assert plant.t == pytest.approx(s0.t + 10 * PERIOD) and drive.dropped_time == 0.0
    # the wall-clock gap of a stalled process is integrated in full, up to the 1 s cap
    t = plant.t
    drive.command([1.0, 1.0, 1.0])
    clock.t += 0.050
    drive.tick()
    assert plant.t == pytest.approx(t + 0.050, abs=1.01 * H)
    t = plant.t
    clock.t += 2.5
    drive.tick()
    assert plant.t == pytest.approx(t + 1.0, abs=1.01 * H)
    assert drive.counts.paused_in_gaps_s == pytest.approx(1.5) and events[-1] == ("pause", 1.5, 1.5)
    st = drive.stats()
    assert st["paused_s"] == pytest.approx(1.5) and st["paused_for_commands_s"] == 0.0


def test_realtime_a_command_acts_exactly_its_delay_after_arrival():
    d = 0.00234
    drive, plant, clock, events = make(sync="realtime", actuation_delay_s=d)
    run(drive, clock, 3, answer=True, tau=(1.0, 1.0, 1.0))
    clock.t += 0.00037  # the command arrives between two ticks
    t_arrival = plant.t + 0.00037
    assert drive.command([7.0, 7.0, 7.0])
    clock.t += PERIOD - 0.00037
    run(drive, clock, 5)
    # it acts from the plant step at or after its due time, not from a tick
    assert acting_from(plant, (7.0, 7.0, 7.0)) == pytest.approx(math.ceil((t_arrival + d) / H - 1e-6) * H, abs=1e-9)
    assert 0.0 <= acting_from(plant, (7.0, 7.0, 7.0)) - (t_arrival + d) < H


def test_zero_delay_realtime_command_acts_from_its_arrival_not_from_the_last_tick():
    drive, plant, clock, events = make(sync="realtime")
    run(drive, clock, 3, answer=True, tau=(1.0, 1.0, 1.0))
    t_tick = plant.t
    clock.t += 0.0006
    drive.command([5.0, 5.0, 5.0])
    clock.t += 0.0004
    drive.tick()
    assert acting_from(plant, (5.0, 5.0, 5.0)) == pytest.approx(t_tick + 0.0006, abs=1e-9)


def test_lockstep_with_an_actuation_delay_acts_later_in_simulated_time_and_still_waits():
    d = 0.003
    drive, plant, clock, events = make(actuation_delay_s=d)
    samples = run(drive, clock, 20, answer=True, tau=(1.0, 1.0, 1.0))
    assert len(samples) == 20 and drive.dropped_time == pytest.approx(0.0, abs=1e-12)
    t = plant.t
    drive.command([4.0, 4.0, 4.0], samples[-1].tag)
    # no further command: the world waits one period past that state, the command still in
    # flight (a pipeline: each command is held for its one period, never longer)
    again = run(drive, clock, 10)
    assert plant.t == pytest.approx(samples[-1].t + PERIOD, abs=1e-9) and plant.calls[-1][0] == (1.0, 1.0, 1.0)
    assert drive.stats()["paused_for_commands_s"] > 0.0
    assert again and again[-1].t == pytest.approx(plant.t)  # the paused world republishes its state
    # the controller answers again: the world runs on, and the command acts d after its arrival
    run(drive, clock, 5, answer=True, tau=(2.0, 2.0, 2.0))
    assert acting_from(plant, (4.0, 4.0, 4.0)) == pytest.approx(t + d, abs=1e-9)


def test_jitter_keeps_each_delay_in_range_and_the_order():
    d, j = 0.001, 0.002
    drive, plant, clock, events = make(
        sync="realtime", actuation_delay_s=d, actuation_jitter_s=j, command_validity_s=1.0
    )
    arrivals = []
    for k in range(200):
        clock.t += PERIOD
        drive.tick()
        arrivals.append(plant.t + drive._rest)
        drive.command([float(k + 1)] * 3)
    run(drive, clock, 10)
    acted = {}
    for t, tau, n, braked in segments(plant):
        if not braked and n > 0:
            acted.setdefault(tau[0], t)
    delays = [acted[k + 1.0] - arrivals[k] for k in range(200) if k + 1.0 in acted]
    # in order: a jittered command never overtakes, so some are superseded while in flight
    assert len(delays) > 100 and list(acted) == sorted(acted)
    assert all(d - 1e-9 <= x < d + j + PERIOD + H for x in delays)
    assert min(delays) < d + 0.2 * j and max(delays) > d + 0.8 * j


@pytest.mark.parametrize("sync", ["lockstep", "realtime"])
def test_sensor_delay_holds_a_sample_back_and_stamps_it_with_its_sample_time(sync):
    ds = 0.0025
    drive, plant, clock, events = make(sync=sync, sensor_delay_s=ds)
    published = []
    for _ in range(60):
        clock.t += PERIOD
        s = drive.tick()
        if s is not None:
            published.append((plant.t, s))
            drive.command([1.0, 1.0, 1.0], s.tag)
    assert len(published) > 40
    for t_out, s in published:
        assert ds - 1e-9 <= t_out - s.t < ds + PERIOD + H  # held back d, to one tick
        assert s.stamp_ns == STAMP0 + int(s.t * 1e9) and s.tag == state_tag(s.stamp_ns)
        assert s.position == [s.t] * 3  # the values of the sample time, not of the publication
    # the sample grid is regular
    ts = [s.t for _, s in published]
    assert all(b - a == pytest.approx(PERIOD, abs=1e-9) for a, b in zip(ts, ts[1:]))
    if sync == "lockstep":  # the world waits for the answer to a state only after its publication
        assert drive.dropped_time == pytest.approx(0.0, abs=1e-12)


def test_realtime_an_expired_command_brakes_until_a_valid_one_acts():
    validity = 0.02
    drive, plant, clock, events = make(sync="realtime", command_validity_s=validity)
    samples = run(drive, clock, 5, answer=True)
    last = samples[-1]
    # the controller stalls for 50 ms: its last command expires 20 ms past its state
    run(drive, clock, 50)
    segs = segments(plant)
    released_until = max(t + n * H for t, tau, n, braked in segs if not braked)
    assert released_until == pytest.approx(last.t + validity, abs=H + 1e-9)
    assert plant.brake_engaged and drive.brake_cause == "expired" and drive.counts.expiries == 1
    assert ("brake", True) in events
    assert drive.counts.braked_on_expiry_s == pytest.approx(plant.t - (last.t + validity), abs=H + 1e-9)
    # a command built from a state older than its validity is discarded when due: still braked
    drive.command([1.0, 1.0, 1.0], last.tag)
    run(drive, clock, 1)
    assert plant.brake_engaged and drive.counts.stale_commands == 1
    # a command answering a current state releases the brake
    current = run(drive, clock, 1)[0]
    drive.command([3.0, 3.0, 3.0], current.tag)
    run(drive, clock, 1)
    assert not plant.brake_engaged and events[-1] == ("brake", False)
    st = drive.stats()
    assert st["command_expiries"] == 1 and st["stale_commands"] == 1 and st["command_validity_s"] == validity


def test_realtime_validity_counts_the_emulated_bus_delays_as_planned():
    # a controller that answers at once is never expired by the delays the bus adds on purpose
    drive, plant, clock, events = make(
        sync="realtime",
        actuation_delay_s=0.008,
        actuation_jitter_s=0.004,
        sensor_delay_s=0.006,
        command_validity_s=0.003,
    )
    run(drive, clock, 300, answer=True)
    assert drive.counts.expiries == 0 and drive.counts.stale_commands == 0 and not plant.brake_engaged


def test_realtime_expiry_splits_the_catch_up_of_a_stalled_simulator():
    validity = 0.02
    drive, plant, clock, events = make(sync="realtime", command_validity_s=validity)
    last = run(drive, clock, 5, answer=True)[-1]
    n_calls = len(plant.calls)
    clock.t += 0.080  # this process was not scheduled for 80 ms
    drive.tick()
    catch_up = segments(plant)[n_calls:]
    released = [(t, n) for t, tau, n, braked in catch_up if not braked]
    braked = [(t, n) for t, tau, n, braked in catch_up if braked]
    # the stale torque up to its expiry only, then the brake for the rest of the 80 ms
    assert released and braked and released[-1][0] + released[-1][1] * H == pytest.approx(last.t + validity, abs=H)
    assert braked[0][0] == pytest.approx(last.t + validity, abs=H) and min(t for t, _ in braked) > max(
        t for t, _ in released
    )
    assert plant.t == pytest.approx(last.t + 0.080, abs=1.01 * H)
    assert drive.counts.expiries == 1 and drive.dropped_time == 0.0


def test_the_expiry_brake_never_increases_a_velocity():
    plant = TwoLinkPlant((0.46, -0.9))
    clock = Clock()
    drive = make_drive(plant, 2, DriveParams(H, PERIOD, sync="realtime"), STAMP0, clock)
    s = drive.tick()
    for _ in range(300):  # accelerate hard both ways
        drive.command((2000.0, -900.0), s.tag if s else 0)
        clock.t += PERIOD
        s = drive.tick() or s
    assert abs(plant.qd1) > 1.0 and abs(plant.qd2) > 1.0 and not plant.brake_engaged
    while not plant.brake_engaged:  # no command any more: valid for 20 ms, then expired
        clock.t += PERIOD
        drive.tick()
    speeds = [(abs(plant.qd1), abs(plant.qd2))]
    for _ in range(100):
        clock.t += PERIOD
        drive.tick()
        speeds.append((abs(plant.qd1), abs(plant.qd2)))
    assert drive.counts.expiries == 1 and plant.brake_engaged and speeds[-1] < speeds[0]
    assert all(b[0] <= a[0] and b[1] <= a[1] for a, b in zip(speeds, speeds[1:]))
    # the brake's own law, from any velocity
    for v in (-3.0, -1e-4, 0.0, 2e-4, 2.5):
        p = TwoLinkPlant((0.1, 0.2))
        p.qd1 = p.qd2 = v
        p.advance(1e4, -1e4, H, 1)
        assert abs(p.qd1) <= abs(v) and abs(p.qd2) <= abs(v)


def test_stats_report_the_real_time_factor_and_the_time_paused():
    drive, plant, clock, events = make()
    assert drive.stats()["since"] == "start"
    s = run(drive, clock, 5)[-1]
    drive.command([1.0, 1.0, 1.0], s.tag)
    run(drive, clock, 100, answer=True)
    run(drive, clock, 100)  # a controller that stopped: the lockstep world waits
    st = drive.stats()
    assert st["since"] == "first command" and st["wall_s"] == pytest.approx(0.2)
    assert st["paused_for_commands_s"] == pytest.approx(0.099, abs=2 * H)
    assert st["wall_s"] == pytest.approx(st["sim_s"] + st["paused_s"], abs=H)
    assert (
        st["real_time_factor"] == pytest.approx(st["sim_s"] / st["wall_s"], abs=1e-3) and st["real_time_factor"] < 0.6
    )
    rt, plant, clock, _ = make(sync="realtime", command_validity_s=0.5)
    run(rt, clock, 1, answer=True)
    run(rt, clock, 200)
    assert rt.stats()["real_time_factor"] == pytest.approx(1.0, abs=1e-3) and rt.stats()["paused_s"] == 0.0
    clock.t += 3.0  # a suspended process: 1 s integrated, 2 s dropped
    rt.tick()
    st = rt.stats()
    assert st["paused_s"] == pytest.approx(2.0) and st["paused_for_commands_s"] == 0.0
    assert st["wall_s"] == pytest.approx(st["sim_s"] + st["paused_s"], abs=H)
    assert st["real_time_factor"] == pytest.approx(st["sim_s"] / st["wall_s"], abs=1e-4)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"sync": "free"}, "sync"),
        ({"actuation_delay_s": -0.001}, "actuation_delay_s"),
        ({"actuation_jitter_s": math.nan}, "actuation_jitter_s"),
        ({"sensor_delay_s": math.inf}, "sensor_delay_s"),
        ({"command_validity_s": 0.0}, "command_validity_s"),
        ({"realtime_max_catch_up_s": -1.0}, "realtime_max_catch_up_s"),
        ({"sync": "realtime", "command_validity_s": 0.001}, "command_validity_s"),
    ],
)
def test_bad_sync_and_fieldbus_params(kw, match):
    with pytest.raises(ValueError, match=match):
        DriveParams(H, PERIOD, **kw)
    DriveParams(H, PERIOD, command_validity_s=0.001)  # not used in lockstep: no error


def _paper_loop_with_a_stall(stall_from_s: float, stall_s: float, until_s: float, **params) -> Tuple[float, Drive]:
    """The paper's closed loop (controller, funnel, payload at B) through a realtime drive on a
    fake clock; the controller answers every state at once except during the stall, when it
    sends nothing.  Returns max |qdot_j| / l_j over every plant step (eq. 61), and the drive."""
    from constrained_smc_ros.core.bounds import BoundArbiter
    from constrained_smc_ros.core.controller import ConstrainedController
    from constrained_smc_ros.core.paper import (
        DEG,
        PAPER_FUNNEL_A_C,
        PAPER_FUNNEL_B_C,
        PAPER_MARGIN_RAD_S,
        PAPER_PAYLOAD_FORCE_N,
        PAPER_WAYPOINTS,
    )
    from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
    from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
    from constrained_smc_ros.models.two_link import TwoLinkModel
    from constrained_smc_ros.models.two_link_equations import TwoLinkParams

    model = TwoLinkParams()
    waypoints = make_waypoints(PAPER_WAYPOINTS, model)
    seq = WaypointSequencer(waypoints, model, 0.005, "B")
    plant = TwoLinkPlant(waypoints[0].q, model)
    steps: List[Tuple[float, float, float, float]] = []
    plant.advance_steps = lambda tau, h, n: TwoLinkPlant.advance(plant, tau[0], tau[1], h, n, steps)
    clock = Clock(0.0)
    drive = make_drive(plant, 2, DriveParams(H, PERIOD, sync="realtime", **params), 0, clock)
    ctrl = ConstrainedController(SmcParams(**DEFAULT_EPS), TwoLinkModel(model), PAPER_MARGIN_RAD_S)
    arbiter = BoundArbiter(2, [100.0, 100.0], 6.0, {"velocity_bounds": 0.0}, fallback=1.0)
    worst = 0.0
    while plant.t < until_s:
        steps.clear()
        clock.t += PERIOD
        s = drive.tick()
        w1, w2 = seq.target.q
        for q1, q2, v1, v2 in steps:
            worst = max(
                worst,
                abs(v1) / ((PAPER_FUNNEL_A_C * (w1 - q1) ** 2 + PAPER_FUNNEL_B_C) * DEG),
                abs(v2) / ((PAPER_FUNNEL_A_C * (w2 - q2) ** 2 + PAPER_FUNNEL_B_C) * DEG),
            )
        if s is None:
            continue
        q, qd = tuple(s.position), tuple(s.velocity)
        if seq.update(s.t, q) == "B":
            plant.payload_force_n = PAPER_PAYLOAD_FORCE_N
        if stall_from_s <= s.t < stall_from_s + stall_s:
            continue
        bounds, rates = seq.funnel(q, qd, PAPER_FUNNEL_A_C, PAPER_FUNNEL_B_C)
        arbiter.update("velocity_bounds", s.t, bounds + bounds + rates + rates)
        drive.command(ctrl.step(q, qd, seq.target.q, *arbiter.effective(s.t)), s.tag)
    return worst, drive


def test_a_controller_stall_brakes_instead_of_violating_the_bound():
    """The stall acceptance: a 40 ms stall of the controller just after the payload
    pick-up at B.  Held for the whole stall, the stale torque takes joint 1 26 % over its
    bound; with the default validity (10 ms) the drive brakes and the bound holds."""
    stale, drive = _paper_loop_with_a_stall(5.63, 0.040, 5.8, command_validity_s=10.0)
    assert stale > 1.1 and drive.counts.expiries == 0
    safe, drive = _paper_loop_with_a_stall(5.63, 0.040, 5.8)
    assert safe < 0.97 and drive.counts.expiries == 1
    assert drive.counts.braked_on_expiry_s == pytest.approx(0.030, abs=2 * PERIOD)


def answer_with_validity(drive: Drive, clock: Clock, valid_for_s: float, ticks: int = 5) -> JointSample:
    """``ticks`` ticks, each published state answered at once by a command that carries its
    validity ``valid_for_s``; the last state answered."""
    last = None
    for _ in range(ticks):
        clock.t += PERIOD
        s = drive.tick()
        if s is not None:
            last = s
            drive.command((1.0, 2.0, 3.0), s.tag, valid_for_s)
    assert last is not None
    return last


@pytest.mark.parametrize("valid_for", [0.003, 0.007])
def test_realtime_a_command_carrying_its_validity_expires_that_long_past_its_state_sample(valid_for):
    """The controller's own validity (valid_for_us in the command) wins over command_validity_s:
    the command stops acting ``valid_for`` after the sample time of the state it was built from."""
    drive, plant, clock, events = make(sync="realtime", command_validity_s=0.02)
    last = answer_with_validity(drive, clock, valid_for)
    run(drive, clock, 30)  # the controller falls silent
    released_until = max(t + n * H for t, tau, n, braked in segments(plant) if not braked)
    assert released_until == pytest.approx(last.t + valid_for, abs=H + 1e-9)
    assert plant.brake_engaged and drive.brake_cause == "expired" and drive.counts.expiries == 1
    # a validity already over when the command arrives: discarded, the brake stays
    now = run(drive, clock, 1)[0]
    clock.t += 0.004
    drive.command((1.0, 1.0, 1.0), now.tag, 0.003)
    run(drive, clock, 1)
    assert plant.brake_engaged and drive.counts.stale_commands == 1


def test_lockstep_ignores_a_carried_validity():
    drive, plant, clock, events = make()
    samples = run(drive, clock, 3)
    drive.command((1.0, 1.0, 1.0), samples[-1].tag, 1e-6)
    run(drive, clock, 50, answer=True)
    assert not plant.brake_engaged and drive.counts.expiries == 0


def test_realtime_a_carried_validity_never_outlasts_the_drives_own_rule():
    """A late loop or a skewed clock that claims a long validity cannot make a stale command
    valid: it still expires ``command_validity_s`` past its state's publication."""
    validity = 0.005
    drive, plant, clock, events = make(sync="realtime", command_validity_s=validity)
    last = answer_with_validity(drive, clock, 10.0)  # "valid for 10 s"
    run(drive, clock, 30)
    released_until = max(t + n * H for t, tau, n, braked in segments(plant) if not braked)
    assert released_until == pytest.approx(last.t + validity, abs=H + 1e-9)
    assert plant.brake_engaged and drive.brake_cause == "expired"


def test_realtime_the_watchdog_still_fires_after_an_expiry():
    drive, plant, clock, events = make(sync="realtime", command_validity_s=0.005, command_timeout_s=0.1)
    run(drive, clock, 5, answer=True)
    run(drive, clock, 20)
    assert drive.brake_cause == "expired"
    run(drive, clock, 120)  # the controller is gone for longer than the watchdog's timeout
    assert plant.brake_engaged and drive.brake_cause == "watchdog"
