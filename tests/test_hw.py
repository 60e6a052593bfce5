"""The Galil client against the emulator: framing, errors, timeouts, the jog hazard.

The emulators run on a :class:`VirtualClock` with in-process links (lock-step time):
every timing claim is made on that clock, so no test depends on the machine's speed or
load. A few tests go over real TCP on the wall clock, for what only sockets show
(segments, a fresh socket for the emergency stop); they assert no upper bound on time.
"""

from __future__ import annotations

import time

import pytest

from wmra.errors import InvalidValueError
from wmra.hw import (
    GalilClient,
    GalilCommandError,
    GalilEmulator,
    LinkBrokenError,
    VirtualClock,
)


@pytest.fixture
def clock():
    return VirtualClock()


@pytest.fixture
def emu(clock):
    e = GalilEmulator(axes=8, lag=0.005, clock=clock)
    yield e
    e.close()


@pytest.fixture
def client(emu):
    c = GalilClient.in_process(emu, timeout=0.3)
    yield c
    c.close()


@pytest.fixture
def tcp():
    """An emulator serving TCP on the wall clock, and a client on a socket."""
    with GalilEmulator(axes=8, lag=0.005) as e:
        c = GalilClient(e.host, e.port, timeout=0.3)
        yield e, c
        c.close()


@pytest.fixture(params=["in-process", "tcp"])
def linked(request, emu, client):
    """(emulator, client) over either link: the protocol is the same on both."""
    if request.param == "in-process":
        return emu, client
    return request.getfixturevalue("tcp")


def _wait_until(predicate, timeout=10.0):
    """Wall-clock wait for a TCP test: generous, it only fails if the event never comes."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


# -- clocks --------------------------------------------------------------------------------
def test_virtual_clock_runs_timers_in_order_at_their_due_times():
    clock = VirtualClock(start=1.0)
    seen = []
    a = clock.every(0.3, lambda: seen.append(("a", round(clock.now(), 9))), "a")
    clock.every(0.5, lambda: seen.append(("b", round(clock.now(), 9))), "b")
    clock.sleep(0.2)
    assert seen == [] and clock.now() == pytest.approx(1.2)
    clock.advance(0.8)
    assert seen == [("a", 1.3), ("b", 1.5), ("a", 1.6), ("a", 1.9), ("b", 2.0)]
    a.cancel()
    clock.advance(0.6)
    assert seen[5:] == [("b", 2.5)]
    with pytest.raises(InvalidValueError, match="finite time >= 0"):
        clock.advance(-1.0)
    with pytest.raises(InvalidValueError, match="interval"):
        clock.every(0.0, lambda: None, "z")


def test_a_callback_that_sleeps_moves_the_clock_on():
    clock = VirtualClock()
    times = []

    def slow():
        times.append(clock.now())
        clock.sleep(0.25)  # e.g. a client waiting out its timeout inside the watchdog

    others = []
    clock.every(0.1, slow, "slow")
    clock.every(0.15, lambda: others.append(clock.now()), "other")
    clock.advance(0.3)
    # fired at 0.1, slept to 0.35: its own ticks at 0.2 and 0.3 were skipped, the other
    # timer's at 0.15 and 0.3 ran during that sleep
    assert times == [pytest.approx(0.1)] and clock.now() == pytest.approx(0.35)
    assert others == [pytest.approx(0.15), pytest.approx(0.3)]
    clock.advance(0.1)
    assert times == [pytest.approx(0.1), pytest.approx(0.4)]
    assert clock.now() == pytest.approx(0.65)


# -- the client ----------------------------------------------------------------------------
def test_framing_plain_data_compound_and_split(linked):
    emu, client = linked
    assert client.command("WH") == ["IHA"]  # data, then CR LF and ':'
    assert client.command("SH A") == [""]  # just ':'
    assert client.command("DP 100,-5;TP AB") == ["", "100, -5"]  # one ':' per part
    emu.faults.split = True  # every byte on its own (one TCP segment, one recv)
    assert client.tell_position("AB") == {"A": 100, "B": -5}
    emu.faults.split = False
    emu.faults.unsolicited = True  # high-bit bytes (CW1) before the reply are dropped
    assert client.tell_position("A") == {"A": 100}
    assert emu.log[-1] == "TP A"


def test_rejected_command_carries_tc1_text(linked):
    emu, client = linked
    with pytest.raises(GalilCommandError, match="TC 1: Unrecognized command") as info:
        client.command("bg A")  # case-sensitive
    assert info.value.code == 1 and info.value.command == "bg A"
    emu.faults.force_error["JG"] = 7
    with pytest.raises(GalilCommandError, match="TC 7: Command not valid while running"):
        client.jog({"A": 10})
    # the rejected part of a compound line is named; the link stays usable
    emu.faults.force_error.clear()
    with pytest.raises(GalilCommandError) as info:
        client.command("SH A;XQ;TP A")
    assert info.value.command == "XQ"
    assert client.broken is None and client.tell_position("A") == {"A": 0}


def test_range_and_line_checks_send_nothing(emu, client):
    sent = client.commands_sent
    with pytest.raises(InvalidValueError, match=r"JG A=30000000 out of range"):
        client.jog({"A": 30_000_000})
    with pytest.raises(InvalidValueError, match="an integer is needed"):
        client.jog({"A": 1.5})
    with pytest.raises(InvalidValueError, match="an integer is needed"):
        client.jog({"A": True})
    with pytest.raises(InvalidValueError, match="each once, from 'A', 'B'"):
        client.begin("AZ")
    with pytest.raises(InvalidValueError, match="exceeds the controller's 80"):
        client.command("MG " + "1" * 80)
    with pytest.raises(InvalidValueError, match="CR or LF"):
        client.command("ST\rBG A")
    assert client.commands_sent == sent and emu.log == []


def test_timeout_breaks_the_link_and_the_stop_goes_on_a_fresh_link(emu, client, clock):
    client.jog({"A": 5000})
    client.begin("A")
    clock.advance(0.1)  # 20 ms ramp at the default AC, then the 5 ms lag
    assert emu.speeds()["A"] == pytest.approx(5000, abs=1)
    emu.faults.frozen = True  # the controller stops answering
    t0 = clock.now()
    with pytest.raises(LinkBrokenError, match=r"timeout after 0\.3 s"):
        client.tell_position("A")
    assert clock.now() - t0 == pytest.approx(0.3)  # exactly the timeout, on the clock
    assert client.broken is not None
    sent = client.commands_sent
    with pytest.raises(LinkBrokenError, match="reopen"):
        client.jog({"A": 0})  # never sent on a broken link
    assert client.commands_sent == sent
    assert emu.speeds()["A"] == pytest.approx(5000, abs=1)  # still jogging: the hazard
    # a frozen controller still executes what it reads: the stop is sent, not acknowledged
    assert client.emergency_stop() is False
    assert emu.log[-1] == "ST"
    clock.advance(0.1)  # 20 ms ramp down at the default DC, then the 5 ms lag
    assert emu.speeds()["A"] == 0.0
    emu.faults.frozen = False
    assert client.emergency_stop() is True


def test_timeout_over_tcp_and_emergency_stop_on_a_fresh_socket(tcp):
    emu, client = tcp
    client.jog({"A": 5000})
    client.begin("A")
    assert _wait_until(lambda: emu.speeds()["A"] > 4900)
    emu.faults.frozen = True
    t0 = time.monotonic()
    with pytest.raises(LinkBrokenError, match="timeout"):
        client.tell_position("A")
    assert time.monotonic() - t0 >= 0.29  # never before the timeout (a load only adds)
    assert client.broken is not None
    emu.faults.frozen = False
    client.emergency_stop()
    assert emu.log[-1] == "ST"
    assert _wait_until(lambda: abs(emu.speeds()["A"]) < 1.0)


def test_delayed_reply_lets_its_delay_pass_and_a_longer_one_times_out(emu, client, clock):
    emu.faults.delay = 0.1
    t0 = clock.now()
    assert client.tell_position("A") == {"A": 0}
    assert clock.now() - t0 == pytest.approx(0.1)
    emu.faults.delay = 0.5  # longer than the 0.3 s timeout
    with pytest.raises(LinkBrokenError, match="timeout"):
        client.tell_position("A")
    assert clock.now() - t0 == pytest.approx(0.4)


def test_garbled_reply_breaks_the_link(linked):
    emu, client = linked
    emu.faults.garble = 1
    with pytest.raises(LinkBrokenError, match="garbled"):
        client.tell_position("A")
    client.reopen()  # explicit; nothing moves by itself
    assert client.tell_position("A") == {"A": 0}


def test_dropped_link_leaves_the_axis_jogging_until_a_stop(emu, client, clock):
    client.jog({"B": -3000})
    client.begin("B")
    emu.faults.drop_after = len(emu.log)  # the next command kills the connection
    with pytest.raises(LinkBrokenError, match="closed by the controller"):
        client.tell_position("B")
    clock.advance(0.1)
    assert emu.speeds()["B"] == pytest.approx(-3000, abs=1e-3)  # keeps jogging
    emu.faults.drop_after = None
    client.reopen()
    clock.advance(0.1)
    assert emu.speeds()["B"] == pytest.approx(-3000, abs=1e-3)  # reopening resumes nothing new
    client.stop("B")
    clock.advance(0.1)
    assert emu.speeds()["B"] == 0.0


def test_emulator_ramps_at_ac_and_dc(emu, client, clock):
    client.acceleration({"C": 20_000})
    client.deceleration({"C": 40_000})
    client.jog({"C": 2000})
    client.begin("C")
    clock.advance(0.05)  # the 0.1 s ramp to 2000 counts/s is half done, 5 ms lag behind
    assert 1000 - 20_000 * 0.005 == pytest.approx(emu.speeds()["C"], abs=15)
    clock.advance(0.15)
    assert emu.speeds()["C"] == pytest.approx(2000, abs=1e-3)
    client.stop("C")
    clock.advance(0.025)  # half of the 0.05 s ramp down, 5 ms lag behind
    assert 1000 + 40_000 * 0.005 == pytest.approx(emu.speeds()["C"], abs=30)
    clock.advance(0.1)
    assert emu.speeds()["C"] == 0.0
    counts = client.tell_position("C")["C"]
    # 0.1 s ramp (100) + 0.1 s at speed (200) + 0.05 s ramp down (50): 350 counts
    assert isinstance(counts, int) and counts == pytest.approx(350, abs=2)
    client.motor_off("C")
    with pytest.raises(GalilCommandError, match="TC 20"):
        client.begin("C")  # begin with the motor off


def test_emulator_rejects_bad_construction():
    with pytest.raises(InvalidValueError, match="axes must be an integer in 1-8"):
        GalilEmulator(axes=9)
    with pytest.raises(InvalidValueError, match="lag must be a finite number >= 0"):
        GalilEmulator(lag=float("nan"))
    with pytest.raises(InvalidValueError, match="timeout must be a finite number > 0"):
        GalilClient("127.0.0.1", 1, timeout=0.0, connect=False)


# -- WMRA-II mapping ---------------------------------------------------------------------
def test_radians_counts_round_trip_and_signs():
    import numpy as np

    from wmra.hw import AxisMap, Wmra2Mapping

    m = Wmra2Mapping()
    assert m.arm_axes == "ABCDEFG" and m.wheel_axes == "AB"
    assert m.arm[0].counts_per_rad == pytest.approx(100 * 2000 / (2 * np.pi))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-3, 3, 7)
        back = m.arm_angles(m.arm_counts(q))
        # within one count
        assert np.all(np.abs(back - q) <= 0.5 / np.array([a.counts_per_rad for a in m.arm]) + 1e-12)
    flipped = AxisMap("C", 10.0, 1000, sign=-1, offset=0.5)
    assert flipped.counts(0.5) == 0 and flipped.counts(0.6) == -round(0.1 * 10 * 1000 / (2 * np.pi))
    assert flipped.angle(flipped.counts(1.2)) == pytest.approx(1.2, abs=1 / flipped.counts_per_rad)
    left, right = m.wheel_jog(1.0, 1.0)["A"], m.wheel_jog(1.0, 1.0)["B"]
    assert left == -right  # the right motor is mirrored
    with pytest.raises(InvalidValueError, match="finite"):
        m.arm_jog([0, 0, 0, float("nan"), 0, 0, 0])


# -- supervisor ----------------------------------------------------------------------------
@pytest.fixture
def guarded(wmra_robot):
    from wmra.hw import Supervisor

    stops = []
    sup = Supervisor(
        wmra_robot, stops.append, deadline=0.05, max_joint_accel=1e9, max_wheel_accel=1e9
    )
    sup.arm()
    return sup, stops


def test_non_finite_command_sends_nothing_and_latches(guarded, wmra_robot):
    import numpy as np

    from wmra.hw import SupervisorFaultError

    sup, stops = guarded
    state = wmra_robot.state(wmra_robot.home, [0, 0, 0])
    bad = np.zeros(9)
    bad[3] = np.nan
    with pytest.raises(SupervisorFaultError, match="non-finite"):
        sup.command(bad, state, 0.05)
    assert sup.state == "faulted" and len(stops) == 1
    with pytest.raises(SupervisorFaultError, match="faulted"):
        sup.command(np.zeros(9), state, 0.05)  # latched
    with pytest.raises(SupervisorFaultError, match="rearm"):
        sup.arm()
    sup.rearm()
    sup.arm()
    arm, wheels = sup.command(np.zeros(9), state, 0.05)
    assert not arm.any() and not wheels.any()


def test_caps_keep_direction_and_limits_stop_only_outward(guarded, wmra_robot):
    import numpy as np
    from hypothesis import given, settings
    from hypothesis import strategies as st

    sup, _ = guarded
    state = wmra_robot.state(wmra_robot.home, [0, 0, 0])
    caps = wmra_robot.velocity_limit

    @settings(max_examples=60, deadline=None)
    @given(st.lists(st.floats(-50, 50), min_size=9, max_size=9))
    def check(values):
        qdot = np.array(values)
        # dt small enough that no joint could reach a limit within the period
        arm, wheels = sup.command(qdot, state, 0.01)
        assert np.all(np.abs(arm) <= caps + 1e-9)
        assert np.all(np.abs(wheels) <= wmra_robot.drive.max_wheel_speed + 1e-9)
        full = np.concatenate([qdot[:7], wmra_robot.drive.wheel_rates(qdot[7], qdot[8])])
        out = np.concatenate([arm, wheels])
        i = int(np.argmax(np.abs(full)))
        if abs(full[i]) > 1e-9:  # one factor: the request scaled, direction kept
            scale = out[i] / full[i]
            assert 0.0 < scale <= 1.0 + 1e-12
            np.testing.assert_allclose(out, scale * full, atol=1e-9)

    check()
    # joint 2 at its upper limit: outward motion stopped, inward allowed
    q = wmra_robot.home.copy()
    q[1] = wmra_robot.upper[1] - 0.001
    at_limit = wmra_robot.state(q, [0, 0, 0])
    arm, _ = sup.command(np.r_[0, 0.5, 0, 0, 0, 0, 0, 0, 0], at_limit, 0.05)
    assert arm[1] == 0.0
    arm, _ = sup.command(np.r_[0, -0.5, 0, 0, 0, 0, 0, 0, 0], at_limit, 0.05)
    assert arm[1] == pytest.approx(-0.5)


def test_slew_limit(wmra_robot):
    import numpy as np

    from wmra.hw import Supervisor

    sup = Supervisor(wmra_robot, lambda r: None, max_joint_accel=2.0)
    sup.arm()
    state = wmra_robot.state(wmra_robot.home, [0, 0, 0])
    arm, _ = sup.command(np.r_[1.0, 0, 0, 0, 0, 0, 0, 0, 0], state, 0.05)
    assert arm[0] == pytest.approx(0.1)  # 2 rad/s² for 50 ms
    arm, _ = sup.command(np.r_[1.0, 0, 0, 0, 0, 0, 0, 0, 0], state, 0.05)
    assert arm[0] == pytest.approx(0.2)


def test_watchdog_stall_faults_and_stops(wmra_robot, clock):
    import numpy as np

    from wmra.hw import Supervisor

    stops = []
    sup = Supervisor(wmra_robot, stops.append, deadline=0.05, clock=clock)
    sup.arm()
    sup.start_watchdog()  # checks every deadline / 4 = 12.5 ms of the clock
    try:
        sup.command(np.zeros(9), wmra_robot.state(wmra_robot.home, [0, 0, 0]), 0.05)
        clock.advance(0.05)
        assert sup.state == "armed" and not stops  # not late yet
        clock.advance(0.0125)  # the check at 62.5 ms finds 62.5 ms without a command
        assert sup.state == "faulted" and "watchdog" in sup.fault_reason
        assert stops == ["watchdog: no command for more than 0.05 s"]
    finally:
        sup.stop_watchdog()


def test_watchdog_thread_on_the_wall_clock(guarded, wmra_robot):
    import numpy as np

    sup, stops = guarded
    sup.start_watchdog()
    try:
        sup.command(np.zeros(9), wmra_robot.state(wmra_robot.home, [0, 0, 0]), 0.05)
        # the state turns "faulted" just before the stop goes out: wait for both
        assert _wait_until(lambda: sup.state == "faulted" and bool(stops))
        assert "watchdog" in sup.fault_reason and stops
    finally:
        sup.stop_watchdog()


def test_session_stops_on_keyboard_interrupt_and_reraises(wmra_robot, emu, client, clock):
    from wmra.hw import Supervisor

    sup = Supervisor(wmra_robot, lambda reason: client.stop(), deadline=1.0, clock=clock)
    client.jog({"A": 2000})
    client.begin("A")
    clock.advance(0.1)
    with pytest.raises(KeyboardInterrupt), sup.session():
        raise KeyboardInterrupt
    assert "ST" in emu.log and sup.state == "faulted"
    clock.advance(0.1)
    assert emu.speeds()["A"] == 0.0


# -- the loop ------------------------------------------------------------------------------
def _rig():
    """Two emulators (10 ms motor lag) on one virtual clock, wired in-process."""
    from wmra.hw.loop import HardwareRig

    return HardwareRig.lockstep(lag=0.01, timeout=0.3)


@pytest.mark.parametrize(
    ("variant", "bounds", "ee_bound", "platform_bound"),
    # measured in lock-step: seed 2.47 mm / 20.5 mm and 5.44 mm / 1.24 mm; sns (with the
    # scenario's manipulability floor and the catch-up cap on the platform-driving task)
    # 0.62 mm / 18.7 mm and 0.81 mm / 0.12 mm. (Before the catch-up cap, sns's
    # platform-first tool parted from the simulation by 0.21 m: the saturated set changed
    # from one period to the next where the tool cannot be met.)
    [("ee-first-all", "seed", 0.003, 0.025), ("platform-first-all", "seed", 0.006, 0.0015),
     ("ee-first-all", "sns", 0.0015, 0.03), ("platform-first-all", "sns", 0.0015, 0.0005)],
)  # fmt: skip
def test_wmra_spherical_through_the_emulators_tracks_the_simulation(
    scenario_run, variant, bounds, ee_bound, platform_bound
):
    import numpy as np

    from wmra.hw.loop import compare, run_hardware
    from wmra.scenarios import build, get_scenario

    sim = scenario_run("wmra-spherical", variant, bounds=bounds)
    sc = get_scenario("wmra-spherical").with_variant(variant, bounds=bounds)
    steps = sim.log.rows - 1  # 1200, and 1210 with the speed ramps of sns
    assert steps == (1200 if bounds == "seed" else 1210)
    runs = []
    for _ in range(2):
        rig, arm, wheels = _rig()
        try:
            runs.append(run_hardware(build(sc), rig))
        finally:
            arm.close()
            wheels.close()
        assert runs[-1].loop_time == pytest.approx(steps * sc.dt)  # lock-step time
        # the heartbeat programs ran the whole time, saw a new beat every period and
        # never fired; the run halted them at its clean end (after the stop)
        for emu in (arm, wheels):
            assert emu.variables["hbstop"] == 0 and not emu.threads
            assert sum(p.startswith("hbeat=") for p in emu.log) == steps + 2  # +set-up, +0
            assert emu.log[-2:] == ["ST", "HX1"]
    hw = runs[0]
    assert hw.overruns == 0 and hw.log.meta["overruns"] == 0  # none in lock-step time
    d = compare(hw.log, sim.log)
    assert d["sim_vs_hw_ee_max_m"] < ee_bound
    assert d["sim_vs_hw_platform_max_m"] < platform_bound
    assert hw.faults == [] and hw.log.complete and hw.log.rows == steps + 1
    assert hw.commands_sent > 4 * steps  # two jogs and two reads per period
    # deterministic: the second run read the same encoder counts
    for field in ("arm", "platform", "ee_pos"):
        np.testing.assert_array_equal(runs[1].log[field], hw.log[field])


def test_link_lost_mid_run_stops_every_axis():
    from wmra.hw.loop import run_hardware
    from wmra.scenarios import build, get_scenario

    rig, arm, wheels = _rig()
    try:
        setup = build(get_scenario("wmra-spherical").with_variant("ee-first-all"))
        # the arm controller's link dies mid-run, at period 197 (set-up: 14 command parts,
        # then 4 per period: the jog, the heartbeat, the read, the program's state)
        arm.faults.drop_after = 800
        with pytest.raises(LinkBrokenError):
            run_hardware(setup, rig)
        t_fault = rig.clock.now()
        assert 0.0 < t_fault < 60.0
        assert "ST" in arm.log[-3:] and "ST" in wheels.log[-3:]
        assert max(abs(v) for v in arm.speeds().values()) > 1.0  # moving when it broke
        rig.clock.advance(0.1)  # ramps at 100 rad/s² from < 1 rad/s, then the 10 ms lag
        assert max(abs(v) for v in arm.speeds().values()) < 1.0  # [counts/s]
        assert max(abs(v) for v in wheels.speeds().values()) < 1.0
    finally:
        arm.close()
        wheels.close()


def test_joint_limits_never_crossed_under_random_commands(wmra_robot, clock):
    import numpy as np

    from wmra.hw import Supervisor, Wmra2Mapping

    mapping, dt, a = Wmra2Mapping(), 0.01, 20.0
    rng = np.random.default_rng(11)
    emu = GalilEmulator(axes=8, lag=0.001, clock=clock)
    client = GalilClient.in_process(emu, timeout=0.3)
    q = wmra_robot.upper - np.radians(8.0)  # every joint 8° from its upper limit
    q[::2] = wmra_robot.lower[::2] + np.radians(8.0)  # every other one near the lower
    client.define_position(mapping.arm_counts(q))
    ramp = {m.axis: round(a * m.counts_per_rad) for m in mapping.arm}  # axes ramp at a
    client.acceleration(ramp)
    client.deceleration(ramp)
    client.jog({m.axis: 0 for m in mapping.arm})
    client.begin(mapping.arm_axes)
    sup = Supervisor(
        wmra_robot, lambda r: client.stop(), max_joint_accel=a, deadline=1.0, clock=clock
    )
    sup.arm()
    worst = -np.inf
    for _ in range(150):
        state = wmra_robot.state(q, [0, 0, 0])
        toward = np.where(np.arange(7) % 2 == 0, -1.0, 1.0)  # mostly toward the limits
        qdot = np.concatenate([toward * rng.uniform(-0.5, 3.0, 7), [0, 0]])
        arm, _ = sup.command(qdot, state, dt)
        client.jog(mapping.arm_jog(arm))
        clock.sleep(dt)
        q = mapping.arm_angles(client.tell_position(mapping.arm_axes))
        worst = max(worst, float(np.max(np.maximum(q - wmra_robot.upper, wmra_robot.lower - q))))
    client.stop()
    client.close()
    emu.close()
    assert worst < 0.0  # never past a limit (measured: -0.9992° at the closest)
    assert worst > np.radians(-3.0)  # and the commands did drive the joints up to the margin


def test_rejected_command_mid_run_stops_and_raises():
    from wmra.hw.loop import run_hardware
    from wmra.scenarios import build, get_scenario

    rig, arm, wheels = _rig()
    try:
        setup = build(get_scenario("wmra-spherical").with_variant("ee-first-all"))
        real = rig.wheels.commands
        calls = {"n": 0}

        def commands(parts):
            calls["n"] += 1
            if calls["n"] == 100:  # a jog and a read per period: period 50
                wheels.faults.force_error["JG"] = 7  # the controller refuses
            return real(parts)

        rig.wheels.commands = commands
        with pytest.raises(GalilCommandError, match="TC 7"):
            run_hardware(setup, rig)
        assert arm.log[-1] == "ST" and wheels.log[-1] == "ST"
        rig.clock.advance(0.1)
        assert max(abs(v) for v in arm.speeds().values()) < 1.0  # [counts/s]
    finally:
        arm.close()
        wheels.close()


def test_real_time_emulated_loop_over_tcp_runs_and_stops():
    """The wall-clock loop over sockets: it runs, logs and stops.

    Its tracking and its overruns depend on the machine's load, so they are reported by
    ``python -m bench.hw``, not asserted here; the watchdog deadline, the exchange timeouts
    and the heartbeat timeout are generous (5 s), so a busy machine cannot fault the run
    either.
    """
    from wmra.hw import Wmra2Mapping
    from wmra.hw.loop import HardwareRig, run_hardware
    from wmra.scenarios import build, get_scenario

    sc = get_scenario("wmra-spherical").with_variant("ee-first-all")
    with GalilEmulator(axes=8, lag=5e-4) as arm, GalilEmulator(axes=2, lag=5e-4) as wheels:
        rig = HardwareRig(
            GalilClient(arm.host, arm.port, timeout=5.0),
            GalilClient(wheels.host, wheels.port, timeout=5.0),
            Wmra2Mapping(),
        )
        # 3 s of wall time
        hw = run_hardware(
            build(sc), rig, time_scale=20.0, deadline=5.0, exchange_timeout=5.0,
            heartbeat_timeout=5.0,
        )  # fmt: skip
        assert hw.faults == [] and hw.log.complete
        assert 0 <= hw.overruns <= hw.log.rows - 1 and hw.log.meta["overruns"] == hw.overruns
        assert arm.log[-2:] == ["ST", "HX1"] and wheels.log[-2:] == ["ST", "HX1"]
        assert _wait_until(lambda: max(abs(v) for v in arm.speeds().values()) < 1.0)


def test_sigterm_in_a_session_stops_and_raises(wmra_robot):
    import os
    import signal

    from wmra.hw import Supervisor

    stops = []
    sup = Supervisor(wmra_robot, stops.append, deadline=1.0)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"), sup.session():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)  # interrupted by the handler
    assert stops and sup.state == "faulted"
    assert signal.getsignal(signal.SIGTERM) is not None  # the previous handler is back


def test_a_stalled_wheel_stops_the_run_within_a_period_and_says_why(tmp_path):
    """The left wheel's drive dies (its axis holds still whatever it is told): each
    period the solver gives the platform motion the wheel does not make, and the tool
    falls behind its path. The loop stops every axis in the period the tool passes
    max_tool_error, keeps the log, and the error says why the levels were not met. A
    stalled arm joint instead is taken over by the others: no stop."""
    import numpy as np

    from wmra.hw import TrackingError
    from wmra.hw.loop import DEFAULT_MAX_TOOL_ERROR, run_hardware
    from wmra.scenarios import RunLog, build, get_scenario, run, why_not_met

    setup = build(get_scenario("wmra-spherical").with_variant("ee-first-all"))
    rig, arm, wheels = _rig()
    log_path = tmp_path / "hw.npz"
    try:
        wheels.faults.stalled = {"A"}  # the left wheel
        with pytest.raises(TrackingError) as info:
            run_hardware(setup, rig, log_path=log_path, max_tool_error=DEFAULT_MAX_TOOL_ERROR)
        exc = info.value
        assert exc.limit == DEFAULT_MAX_TOOL_ERROR == 0.05
        # caught in the period it passed the limit: the tool moves < 5 mm per period here
        assert exc.limit < exc.error < exc.limit + 0.005
        assert str(exc).startswith(f"tracking lost at t = {exc.t:.4g} s: the tool "
                                   f"{1e3 * exc.error:.1f} mm from its waypoint")  # fmt: skip
        assert arm.log[-1] == "ST" and wheels.log[-1] == "ST"
        rig.clock.advance(0.2)  # the wheels ramp down from their faster speed
        assert max(abs(v) for v in arm.speeds().values()) < 1.0  # [counts/s]
        assert max(abs(v) for v in wheels.speeds().values()) < 1.0
    finally:
        arm.close()
        wheels.close()
    log = RunLog.load(log_path)
    assert not log.complete and log.meta["faults"] == [f"TrackingError: {exc}"]
    assert exc.why == why_not_met(log) and exc.why[0].startswith("level 1 ")
    err = np.linalg.norm(log["ee_pos"] - log["ee_pos_des"], axis=1)
    assert err[-1] == pytest.approx(exc.error) and np.all(err[:-1] <= exc.limit)
    assert log["t"][-1] == pytest.approx(exc.t) and 0.0 < exc.t < 5.0
    # without the stop (the default) the run goes on, further and further off
    rig, arm, wheels = _rig()
    try:
        wheels.faults.stalled = {"A"}
        hw = run_hardware(setup, rig, max_steps=200)
        err = np.linalg.norm(hw.log["ee_pos"] - hw.log["ee_pos_des"], axis=1)
        assert hw.log.complete and err.max() > 4 * exc.limit
        with pytest.raises(InvalidValueError, match="max_tool_error must be a finite distance"):
            run_hardware(setup, rig, max_tool_error=0.0)
        with pytest.raises(InvalidValueError, match=r"reference must be 1211 finite tool"):
            run_hardware(setup, rig, max_tool_error=0.05, reference=np.zeros((10, 3)))
    finally:
        arm.close()
        wheels.close()
    # platform-first: the tool gives way by design (0.25 m off its waypoints in the
    # simulation), so measured against the simulation's tool the run goes to its end
    pf = build(get_scenario("wmra-spherical").with_variant("platform-first-all"))
    sim = run("wmra-spherical", "platform-first-all", progress=False)
    assert sim.metrics["ee_pos_err_max"] > 0.2
    rig, arm, wheels = _rig()
    try:
        hw = run_hardware(pf, rig, max_tool_error=DEFAULT_MAX_TOOL_ERROR,
                          reference=sim.log["ee_pos"])  # fmt: skip
        assert hw.log.complete and hw.faults == []
    finally:
        arm.close()
        wheels.close()
    # a stalled elbow: the other joints and the platform take its part, the tool stays on
    rig, arm, wheels = _rig()
    try:
        arm.faults.stalled = {"B"}  # joint 2
        hw = run_hardware(setup, rig, max_steps=400, max_tool_error=DEFAULT_MAX_TOOL_ERROR)
    finally:
        arm.close()
        wheels.close()
    err = np.linalg.norm(hw.log["ee_pos"] - hw.log["ee_pos_des"], axis=1)
    assert hw.faults == [] and err.max() < DEFAULT_MAX_TOOL_ERROR


def test_the_platform_caps_hold_at_the_supervisor_too(wmra_robot):
    """A command that spins the platform at 3 rad/s (a controller that ignores its yaw
    rate cap) leaves the supervisor at the stack's 1 rad/s, the whole command scaled by
    one factor; the slew limit's blends keep it; an explicit cap overrides; a bad cap is
    refused."""
    import math

    import numpy as np

    from wmra.hw import Supervisor
    from wmra.limits import PlatformSpeedLimit

    drive = wmra_robot.drive
    state = wmra_robot.state(wmra_robot.home, [0, 0, 0])
    sup = Supervisor(wmra_robot, lambda r: None, limits=[PlatformSpeedLimit(yaw=1.0)],
                     max_joint_accel=1e6, max_wheel_accel=1e6)  # fmt: skip
    assert sup.platform_caps == (math.inf, 1.0)
    sup.arm()
    qdot = np.r_[0.3, 0, 0, 0, 0, 0, 0, 0.2, 3.0]
    arm, wheels = sup.command(qdot, state, 0.05)
    v, w = drive.platform_rates(*wheels)
    assert w == pytest.approx(1.0) and v == pytest.approx(0.2 / 3)
    assert arm[0] == pytest.approx(0.1)  # the arm by the same factor: direction kept
    # under the slew limit the command ramps toward the capped one and never passes it
    slow = Supervisor(wmra_robot, lambda r: None, limits=[PlatformSpeedLimit(yaw=1.0)],
                      max_wheel_accel=20.0)  # fmt: skip
    slow.arm()
    yaw = [drive.platform_rates(*slow.command(qdot, state, 0.05)[1])[1] for _ in range(40)]
    assert max(yaw) <= 1.0 + 1e-12 and yaw[-1] == pytest.approx(1.0)
    assert np.all(np.diff(yaw) >= -1e-12)
    own = Supervisor(wmra_robot, lambda r: None, platform_caps=(0.1, math.inf),
                     max_joint_accel=1e6, max_wheel_accel=1e6)  # fmt: skip
    own.arm()
    _, wheels = own.command(np.r_[0, 0, 0, 0, 0, 0, 0, 0.5, 0.2], state, 0.05)
    assert drive.platform_rates(*wheels) == pytest.approx((0.1, 0.04))
    free = Supervisor(wmra_robot, lambda r: None, max_joint_accel=1e6, max_wheel_accel=1e6)
    free.arm()
    _, wheels = free.command(np.r_[0, 0, 0, 0, 0, 0, 0, 0.0, 3.0], state, 0.05)
    assert drive.platform_rates(*wheels)[1] == pytest.approx(3.0)  # no cap: none applied
    with pytest.raises(InvalidValueError, match="platform caps"):
        Supervisor(wmra_robot, lambda r: None, platform_caps=(0.0, 1.0))
