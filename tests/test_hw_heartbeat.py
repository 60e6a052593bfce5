"""The on-controller heartbeat, fault detection in periods, and the bring-up check (#17).

Everything that is not about wall-clock time runs on a :class:`VirtualClock` with
in-process links: the heartbeat program runs in the emulator's time, statement by
statement, so its timing claims are exact on that clock. The SIGKILL test is about wall
time (a host process that dies): it runs three processes and measures the stop in the
emulators' own clock (``TIME``) and positions, polled generously; the emulator's program
acts at its own instants however late the loaded machine lets anyone look.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wmra.errors import InvalidValueError
from wmra.hw import (
    GalilClient,
    GalilCommandError,
    GalilEmulator,
    Heartbeat,
    HeartbeatError,
    LinkBrokenError,
    VirtualClock,
    heartbeat_program,
)
from wmra.hw.heartbeat import POLL_MS, program_listing, timeout_samples

SAMPLE = 1000 / 1.024e6  # one TIME count at TM 1000 [s]
DOCS = Path(__file__).resolve().parents[1] / "docs" / "hardware.md"


@pytest.fixture
def clock():
    return VirtualClock()


@pytest.fixture
def emu(clock):
    e = GalilEmulator(axes=2, lag=0.01, clock=clock)
    yield e
    e.close()


@pytest.fixture
def client(emu):
    c = GalilClient.in_process(emu, timeout=0.15)
    yield c
    c.close()


def _lockstep_rig():
    from wmra.hw.loop import HardwareRig

    return HardwareRig.lockstep(lag=0.01, timeout=0.3)


def _setup(variant="ee-first-all"):
    from wmra.scenarios import build, get_scenario

    return build(get_scenario("wmra-spherical").with_variant(variant))


def _motion(emu):
    return [p for p in emu.log if p.startswith(("SH", "JG", "BG", "DP"))]


# -- the program and the emulator's interpreter ---------------------------------------------
def test_program_text_timeout_in_samples_and_bad_timeouts():
    text = heartbeat_program(0.2)
    lines = text.splitlines()
    assert lines[0] == "#WMRAHB" and "ST" in lines and "JP #HBLOOP,(TIME-hbt0)<205" in lines
    assert all(len(line) <= 80 for line in lines)  # the controller's line buffer
    assert timeout_samples(0.2) == 205  # 0.2 s at 976.5625 us per sample, rounded up
    assert timeout_samples(0.2, sample_time=500) == 410
    assert "<410" in heartbeat_program(0.2, sample_time=500)
    with pytest.raises(InvalidValueError, match=r"in \[0.03, 60\] s"):
        heartbeat_program(0.02)
    with pytest.raises(InvalidValueError, match="poll must be an integer"):
        heartbeat_program(0.2, poll=0)


def test_documentation_lists_the_program_the_code_downloads():
    listing = program_listing(0.2)
    doc = DOCS.read_text(encoding="utf-8")
    assert listing in doc, "docs/hardware.md must hold program_listing(0.2) verbatim"


def test_interpreter_left_to_right_if_else_and_labels(emu, client):
    program = "\n".join(
        [
            "#MAIN",
            "a=2+3*4",  # left to right: (2+3)*4
            "b=2+(3*4)",
            "IF (a=20)",
            "c=1",
            "ELSE",
            "c=2",
            "ENDIF",
            "IF (a<>20);d=1;ELSE;d=2;ENDIF",
            "n=0",
            "#LOOP",
            "n=n+1",
            "JP #LOOP,n<5",
            "EN",
        ]
    )
    client.download(program)
    client.command("XQ #MAIN,2")
    assert client.value("_XQ2") == -1  # ran to EN at once: no WT in it
    assert [client.value(v) for v in ("a", "b", "c", "d", "n")] == [20, 14, 1, 2, 5]


@pytest.mark.parametrize(
    ("program", "code"),
    [
        ("#A\nMG 1\nEN", 1),  # output from a program: not emulated
        ("#A\nIF (1)\nEN", 63),  # IF without ENDIF
        ("#A\na=(1+2\nEN", 59),  # mismatched parentheses
        ("#A\n#A\nEN", 61),  # duplicate label
        ("#TOOLONGLABEL\nEN", 61),  # labels have up to 7 characters
        ("#A\nWT 10,1\nEN", 1),  # WT in samples: not emulated
        ("#A\nXQ #B,2\nEN", 1),  # threads from a thread: not emulated
    ],
)
def test_a_program_the_emulator_cannot_run_is_refused_with_the_tc_code(client, program, code):
    with pytest.raises(GalilCommandError, match=rf"'DL' \(TC {code}:") as info:
        client.download(program)
    assert info.value.code == code
    assert client.broken is None and client.tell_position("A") == {"A": 0}  # still in step


def test_program_commands_from_the_host_threads_and_st(emu, client):
    for command in ("IF (1)", "JP #A", "EN", "WT 10"):
        with pytest.raises(GalilCommandError, match="TC 2: Command only valid from program"):
            client.command(command)
    with pytest.raises(GalilCommandError, match="TC 10"):
        client.command("XQ #NONE,1")  # no program yet
    client.download("#A\nWT 10\nJP #A\n")
    client.command("XQ #A,3")
    assert client.value("_XQ3") >= 0 and client.value("_XQ0") == -1
    with pytest.raises(GalilCommandError, match="TC 19: Application strand already executing"):
        client.command("XQ #A,3")
    with pytest.raises(GalilCommandError, match="TC 17: ED, BN and DL not valid"):
        client.download("#B\nEN")  # not while a program runs; the lines were not sent
    assert emu.downloads[-1].startswith("#A")
    with pytest.raises(GalilCommandError, match="TC 6"):
        client.command("XQ #A,8")  # threads 0-7
    client.command("ST A")  # an axis: the thread goes on
    assert client.value("_XQ3") >= 0
    client.command("ST")  # ST alone halts every thread too
    assert client.value("_XQ3") == -1
    client.command("XQ #A,3;HX3")
    assert client.value("_XQ3") == -1
    with pytest.raises(GalilCommandError, match="TC 1"):
        client.command("MG nothing")  # an undefined variable


def test_download_framing_over_tcp_and_in_process():
    with GalilEmulator(axes=2) as emu:
        client = GalilClient(emu.host, emu.port, timeout=2.0)
        try:
            client.download(heartbeat_program())
            assert emu.program is not None and "#HBLOOP" in emu.program.labels
            assert client.tell_position("AB") == {"A": 0, "B": 0}  # in step after '::'
            emu.faults.force_error["DL"] = 17
            with pytest.raises(GalilCommandError, match=r"'DL' \(TC 17"):
                client.download(heartbeat_program())
            assert client.command("WH") == ["IHA"]  # the lines were not executed
            assert emu.log[-2:] == ["TC1", "WH"]
        finally:
            client.close()


# -- the heartbeat on the controller --------------------------------------------------------
def _jog_and_beat(client, clock, hb, beats, interval):
    client.jog({"A": 4500, "B": -4500})
    client.begin("AB")
    for _ in range(beats):
        client.command(hb.beat())
        last = clock.now()
        clock.sleep(interval)
    return last


def _stop_instant(emu, clock, horizon):
    """The first instant [s] (1 ms steps) at which the axes no longer jog."""
    end = clock.now() + horizon
    while clock.now() < end:
        emu.advance()
        if not any(ax.moving for ax in emu.axes.values()):
            return clock.now()
        clock.sleep(0.001)
    return None


@pytest.mark.parametrize("timeout", [0.2, 0.5])
def test_heartbeat_program_stops_every_axis_when_the_host_goes_silent(emu, client, clock, timeout):
    hb = Heartbeat(client, "wheels", timeout)
    hb.install()
    last = _jog_and_beat(client, clock, hb, beats=20, interval=0.05)  # a host, then silence
    t_stop = _stop_instant(emu, clock, horizon=2.0)
    assert t_stop is not None, "the heartbeat program never stopped the axes"
    # not before the timeout (less one sample: TIME counts whole samples), and at most two
    # polls (it looks every 10 ms) and a millisecond step late
    assert last + timeout - SAMPLE <= t_stop <= last + timeout + 2 * POLL_MS / 1000 + 0.001
    assert emu.variables["hbstop"] * SAMPLE == pytest.approx(t_stop, abs=0.0011)
    assert client.value("_XQ1") == -1  # ST alone halted the program too
    clock.advance(0.3)
    assert max(abs(v) for v in emu.speeds().values()) < 1.0  # [counts/s]
    with pytest.raises(HeartbeatError, match=r"stopped every axis: .* no heartbeat for"):
        hb.verify()


@pytest.mark.parametrize(("interval", "fires"), [(0.19, False), (0.21, True)])
def test_heartbeat_fires_on_a_gap_longer_than_its_timeout_only(emu, client, clock, interval, fires):
    hb = Heartbeat(client, "wheels", 0.2)
    hb.install()
    _jog_and_beat(client, clock, hb, beats=30, interval=interval)
    assert (emu.variables["hbstop"] > 0) is fires
    assert all(ax.moving for ax in emu.axes.values()) is not fires


def test_install_refuses_when_a_program_already_runs_in_its_thread(emu, client, clock):
    Heartbeat(client, "wheels").install()  # another host's watchdog
    with pytest.raises(HeartbeatError, match="already runs a program in thread 1"):
        Heartbeat(client, "wheels").install()
    clock.advance(0.3)  # no heartbeat: that one fires and ends, then a new host may start
    Heartbeat(client, "wheels").install()


# -- the loop: refusals, detection in periods, partitions -----------------------------------
@pytest.mark.parametrize(
    ("controller", "command", "code", "needle"),
    [
        ("arm", "DL", 17, r"refused the heartbeat program: controller rejected 'DL' \(TC 17"),
        ("wheels", "DL", 60, r"refused the heartbeat program: controller rejected 'DL' \(TC 60"),
        ("arm", "XQ", 19, r"did not start the heartbeat program: .*'XQ #WMRAHB,1' \(TC 19"),
        ("wheels", "XQ", 10, r"did not start the heartbeat program: .*'XQ #WMRAHB,1' \(TC 10"),
    ],
)
def test_a_controller_refusing_dl_or_xq_refuses_the_run_and_sends_no_motion(
    controller, command, code, needle
):
    from wmra.hw.loop import run_hardware

    rig, arm, wheels = _lockstep_rig()
    try:
        {"arm": arm, "wheels": wheels}[controller].faults.force_error[command] = code
        with pytest.raises(HeartbeatError, match=needle) as info:
            run_hardware(_setup(), rig)
        assert f"the {controller} controller at" in str(info.value)
        assert "nothing moves without its heartbeat" in str(info.value)
        assert _motion(arm) == [] and _motion(wheels) == []
        assert not arm.threads and not wheels.threads  # an installed one was halted again
        assert rig.arm.timeout == rig.wheels.timeout == 0.3  # the clients' own, restored
    finally:
        arm.close()
        wheels.close()


def test_a_controller_that_acknowledges_xq_without_running_the_program_sends_no_motion(
    monkeypatch,
):
    from wmra.hw.loop import run_hardware

    rig, arm, wheels = _lockstep_rig()
    try:
        monkeypatch.setattr(wheels, "_execute_thread", lambda arg: None)  # ':' but no thread
        with pytest.raises(HeartbeatError, match=r"wheels controller at .* is not running the"):
            run_hardware(_setup(), rig)
        assert _motion(arm) == [] and _motion(wheels) == []
        assert "XQ #WMRAHB,1" in wheels.log and wheels.log.count("MG _XQ1") == 2  # before, after
    finally:
        arm.close()
        wheels.close()


def test_exchange_timeout_is_derived_from_the_period():
    from wmra.hw.loop import exchange_timeout_for, run_hardware

    assert exchange_timeout_for(0.05) == pytest.approx(0.15)  # 3 periods
    assert exchange_timeout_for(0.005) == 0.05  # the floor for real networks
    assert exchange_timeout_for(0.05, periods=5, floor=0.01) == pytest.approx(0.25)
    rig, arm, wheels = _lockstep_rig()
    try:
        with pytest.raises(InvalidValueError, match=r"at least 3 periods \(0.15 s"):
            run_hardware(_setup(), rig, heartbeat_timeout=0.1)
        assert arm.log == []  # checked before anything is sent
        hw = run_hardware(_setup(), rig, max_steps=20)
        assert hw.exchange_timeout == pytest.approx(0.15) and hw.heartbeat_timeout == 0.2
        assert hw.log.rows == 21 and hw.log.meta["exchange_timeout"] == pytest.approx(0.15)
    finally:
        arm.close()
        wheels.close()


def test_frozen_controller_is_detected_within_4_periods_and_the_other_stopped_at_once():
    from wmra.hw.loop import run_hardware

    rig, arm, wheels = _lockstep_rig()
    try:
        period = 0.05
        real = rig.arm.command
        frozen = {}

        def command(line):
            if line.startswith("JG "):
                frozen["jogs"] = frozen.get("jogs", 0) + 1
                if frozen["jogs"] == 300:  # the arm controller freezes mid-run
                    arm.faults.frozen = True
                    frozen["at"] = rig.clock.now()
            return real(line)

        rig.arm.command = command
        with pytest.raises(LinkBrokenError, match=r"timeout after 0\.15 s"):
            run_hardware(_setup(), rig)
        stops = [t for p, t in zip(wheels.log, wheels.log_times, strict=True) if p == "ST"]
        detected = stops[0] - frozen["at"]
        assert detected <= 4 * period + 1e-9  # measured: 3 periods, the exchange timeout
        assert detected == pytest.approx(3 * period)
        # the wheels' ST went out at once, before the arm's emergency stop waited its timeout
        arm_stops = [t for p, t in zip(arm.log, arm.log_times, strict=True) if p == "ST"]
        assert stops[0] <= arm_stops[0]
        rig.clock.advance(0.1)
        assert max(abs(v) for v in wheels.speeds().values()) < 1.0
        assert max(abs(v) for v in arm.speeds().values()) < 1.0  # it executes what it reads
    finally:
        arm.close()
        wheels.close()


def test_partitioned_host_the_heartbeat_stops_what_the_host_cannot_reach():
    from wmra.hw.loop import run_hardware

    rig, arm, wheels = _lockstep_rig()
    try:
        real = rig.arm.commands
        cut = {}

        def commands(parts):
            cut["n"] = cut.get("n", 0) + 1
            if cut["n"] == 400:  # a jog and a read per period: the arm's link is cut
                arm.faults.partitioned = True
                beats = [t for p, t in zip(arm.log, arm.log_times, strict=True) if "hbeat=" in p]
                cut["beat"], cut["logged"] = beats[-1], len(arm.log)
            return real(parts)

        rig.arm.commands = commands
        with pytest.raises(LinkBrokenError, match="timeout"):
            run_hardware(_setup(), rig)
        assert "ST" in wheels.log[-2:]  # the host stopped what it could reach ...
        assert len(arm.log) == cut["logged"]  # ... not the arm: nothing arrived, no ST
        rig.clock.advance(0.5)
        arm.advance()
        assert not any(ax.moving for ax in arm.axes.values())
        assert max(abs(v) for v in arm.speeds().values()) < 1.0  # [counts/s]
        # stopped by its own program, in its own time: the timeout after the last beat
        period, timeout = 0.05, 0.2
        fired = arm.variables["hbstop"] * SAMPLE
        assert cut["beat"] + timeout - 2 * SAMPLE <= fired <= cut["beat"] + timeout + 2 * period
        assert not arm.threads
    finally:
        arm.close()
        wheels.close()


# -- wall clock: TCP runs, the bring-up command, the host killed ----------------------------
@pytest.mark.parametrize(("time_scale", "steps"), [(10.0, 400), (1.0, 40)])
def test_heartbeat_never_fires_in_real_time_runs_over_tcp(time_scale, steps):
    """The program on wall-clock emulators over TCP: each period's beat arrives, nothing fires.

    The default 0.2 s is held exactly in lock-step (``test_hw``'s full runs of both
    variants assert that it never fired); here the heartbeat, watchdog and exchange
    timeouts are generous, so a loaded machine cannot fault the run.
    """
    from wmra.hw import Wmra2Mapping
    from wmra.hw.loop import HardwareRig, run_hardware

    with GalilEmulator(axes=8) as arm, GalilEmulator(axes=2) as wheels:
        rig = HardwareRig(
            GalilClient(arm.host, arm.port, timeout=5.0),
            GalilClient(wheels.host, wheels.port, timeout=5.0),
            Wmra2Mapping(),
        )
        hw = run_hardware(
            _setup(), rig, time_scale=time_scale, max_steps=steps, heartbeat_timeout=2.0,
            exchange_timeout=5.0, deadline=5.0,
        )  # fmt: skip
        assert hw.faults == [] and hw.log.rows == steps + 1
        for emu in (arm, wheels):
            assert emu.variables["hbstop"] == 0 and not emu.threads
            assert sum(p.startswith("hbeat=") for p in emu.log) == steps + 2
            assert emu.log[-2:] == ["ST", "HX1"]


def test_hw_check_identifies_verifies_reads_and_moves_nothing(capsys):
    from wmra.cli import main

    with GalilEmulator(axes=8) as arm, GalilEmulator(axes=2) as wheels:
        wheels.axes["B"].position = 1234.0
        argv = ["hw", "check", "--arm", f"{arm.host}:{arm.port}",
                "--wheels", f"{wheels.host}:{wheels.port}"]  # fmt: skip
        assert main([*argv, "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert set(doc) == {"arm", "wheels"}
        assert doc["arm"]["firmware"].startswith("GalilEmulator 8 axes")
        assert doc["arm"]["heartbeat_line"] >= 0 and doc["arm"]["heartbeat_samples"] == 205
        assert list(doc["arm"]["positions"]) == list("ABCDEFG")
        assert doc["wheels"]["positions"] == {"A": 0, "B": 1234}
        assert doc["wheels"]["speeds"] == {"A": 0, "B": 0}
        assert main(argv) == 0
        table = capsys.readouterr().out
        assert "heartbeat program: ran in thread 1" in table and "nothing was moved" in table
        for emu in (arm, wheels):
            assert _motion(emu) == [] and not emu.threads  # halted again
            assert "XQ #WMRAHB,1" in emu.log
        wheels.faults.force_error["DL"] = 17
        with pytest.raises(SystemExit) as info:
            main(argv)
        err = capsys.readouterr().err
        assert info.value.code == 2 and err.count("\n") == 1
        assert "the wheels controller at" in err and "'DL' (TC 17" in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["hw", "check"], "needs --arm HOST:PORT, --wheels HOST:PORT, or both"),
        (["hw", "check", "--arm", "127.0.0.1:1"], "the arm controller: cannot connect to"),
        (["hw", "check", "--arm", "box"], "argument --arm: must be HOST:PORT"),
        (["hw", "check", "--arm", "h:1", "--heartbeat-timeout", "0"], "--heartbeat-timeout"),
        (["hw", "run", "wmra-spherical", "--emulate", "--heartbeat-timeout", "0.1"],
         "heartbeat_timeout must be at least 3 periods"),
    ],
)  # fmt: skip
def test_hw_check_and_run_bad_input_one_line_exit_2(capsys, argv, needle):
    from wmra.cli import main

    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and needle in err and err.count("\n") == 1


def _spawn_emulator(axes):
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmra", "hw", "emulator", "--axes", str(axes), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline()  # "Galil emulator with N axes on HOST:PORT"
    m = re.search(r"on (\S+):(\d+)$", line.strip())
    if m is None:
        proc.kill()
        pytest.fail(f"no address from the emulator: {line!r}")
    return proc, m.group(1), int(m.group(2))


def _kill_host_mid_run(ahost, aport, whost, wport, arm, wheels):
    """Run ``wmra hw run`` on the two emulators, SIGKILL it while it drives them.

    Returns the samples (per controller: (TIME, counts) read after the kill) or, when the
    host was not driving at the kill (a loaded machine made it fault, and its ST stopped
    everything first), None and why.
    """
    host = subprocess.Popen(
        [sys.executable, "-m", "wmra", "hw", "run", "wmra-spherical", "--quiet",
         "--arm", f"{ahost}:{aport}", "--wheels", f"{whost}:{wport}",
         "--exchange-timeout", "2"],  # the kill is the fault under test, not a slow reply
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    # a fresh install compiles the kernels first (100 s and more on a loaded machine):
    # the deadline only guards against a hang, the kill waits for the wheels to move
    end = time.monotonic() + 900.0
    moving = False
    while time.monotonic() < end and host.poll() is None:
        if abs(wheels.tell_velocity("AB")["A"]) > 500:  # the wheelchair is moving
            moving = True
            break
        time.sleep(0.02)
    if moving:
        time.sleep(0.3)  # mid-run
    host.send_signal(signal.SIGKILL)
    host.wait(timeout=30)
    if host.returncode != -signal.SIGKILL:
        return None, f"the run ended by itself: {host.stderr.read()[-300:]!r}"
    if not moving:  # killed before its heartbeat program ran: nothing to measure
        return None, "the host did not drive the wheels within 900 s"
    # a program halted without firing was halted by the host's ST: it faulted first
    if any(c.value("_XQ1") == -1 and c.value("hbstop") == 0 for c in (arm, wheels)):
        return None, f"the host stopped before the kill: {host.stderr.read()[-300:]!r}"
    # reads of both, in each one's clock, until a second after its program saw the last beat
    readers = {"arm": (arm, "ABCDEFGH"), "wheels": (wheels, "AB")}
    t0 = {name: c.value("hbt0") for name, (c, _) in readers.items()}
    samples: dict[str, list] = {name: [] for name in readers}
    while any(not s or s[-1][0] < t0[n] + 1.0 / SAMPLE for n, s in samples.items()):
        for name, (client, axes) in readers.items():
            t, counts = client.commands(["MG TIME", f"TP {axes}"])
            samples[name].append((float(t), client.parse_counts("TP", axes, counts)))
        time.sleep(0.002)
    return samples, ""


def test_sigkill_of_the_host_mid_run_the_controllers_stop_every_axis():
    """Three processes: two emulators (the controllers) and ``wmra hw run``, killed.

    Measured in each emulator's own clock: ``hbt0`` is the ``TIME`` at which its program
    saw the last heartbeat (no later than 10 ms after it arrived, which was before the
    kill); from then on, no position read after ``hbt0 + 0.3 s - 10 ms`` may differ from
    the final one by more than 2 counts (timeout 0.2 s + 2 periods, measured from the
    kill at the latest). The reads are polled over TCP as often as the machine allows;
    late polls only thin the samples, they do not move the emulator's stop. A loaded
    machine may make the host fault before the kill (its own ST then stops everything):
    such an attempt proves nothing and is made again, three times at most.
    """
    timeout, period, poll = 0.2, 0.05, POLL_MS / 1000
    spoiled = []
    for _attempt in range(3):
        procs = []
        try:
            for axes in (8, 2):
                procs.append(_spawn_emulator(axes))
            (_, ahost, aport), (_, whost, wport) = procs
            arm = GalilClient(ahost, aport, timeout=10.0)
            wheels = GalilClient(whost, wport, timeout=10.0)
            samples, why = _kill_host_mid_run(ahost, aport, whost, wport, arm, wheels)
            if samples is None:
                spoiled.append(why)
                continue
            for name, client in (("arm", arm), ("wheels", wheels)):
                hbt0, hbstop = client.value("hbt0"), client.value("hbstop")
                assert client.value("_XQ1") == -1 and hbstop > hbt0, f"{name}: did not fire"
                final = samples[name][-1][1]
                bound = hbt0 + (timeout + 2 * period - poll) / SAMPLE
                late = [(t, c) for t, c in samples[name] if t > bound]
                moving = [t for t, c in late if any(abs(c[a] - final[a]) > 2 for a in c)]
                assert len(late) >= 3, f"{name}: too few reads after the bound"
                assert moving == [], f"{name}: moving {(moving[0] - hbt0) * SAMPLE:.3f} s on"
                # the program's own record: it fired the timeout (at most a poll) later
                fired = (hbstop - hbt0) * SAMPLE
                assert timeout - SAMPLE <= fired <= timeout + poll + 2 * SAMPLE
            arm.close()
            wheels.close()
            return
        finally:
            for proc, _, _ in procs:
                proc.kill()
                proc.wait(timeout=30)
    pytest.fail(f"the host was never driving when killed: {spoiled}")
