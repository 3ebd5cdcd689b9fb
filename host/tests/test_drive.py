"""`dwt drive`: its script and key parsing, the keep-alive, and whole drives against the
stand-in robot (fake_robot_sim.py, real time) from a script and from a terminal."""
from __future__ import annotations

import os
import pty
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, List

import numpy as np
import pytest

from conftest import HOST, StandIn, run_dwt
from procwait import reap
from dwt import csvlog, link
from dwt.drive import (KEEPALIVE_S, TAKE_S, TELEMETRY_LOST_S, V_STEP, W_STEP, Keys,
                       ManualDriver, Script, ScriptError, Setpoint, apply_key)


def test_script_holds_each_line_until_the_next_and_ends_at_stop() -> None:
    s = Script.parse("# a comment\n0.5 0.3 0\n\n1.0 0.2 -1.5  # turn right\n2 stop\n", 0.5, 2.5)
    assert s.at(0.0) == Setpoint()                 # before the first line: standing
    assert s.at(0.5) == s.at(0.99) == Setpoint(0.3, 0.0)
    assert s.at(1.0) == s.at(1.999) == Setpoint(0.2, -1.5)
    assert s.at(2.0) is None and s.at(5.0) is None


@pytest.mark.parametrize("text, where", [
    ("0 0.1 0\n", "no `T stop` line"),
    ("0 0.1\n1 stop\n", "line 1"),
    ("0 0.1 0\n0 0.2 0\n1 stop\n", "line 2: times"),
    ("-1 0 0\n1 stop\n", "line 1: times"),
    ("0 0.6 0\n1 stop\n", "line 1: |v5| <= 0.5"),
    ("0 0 3\n1 stop\n", "line 1: |v5| <= 0.5 m/s and |w5| <= 2.5"),
    ("0 nan 0\n1 stop\n", "line 1: not a finite"),
    ("1 stop\n2 0 0\n", "line 2: after the `stop` line"),
    ("0 go 0\n1 stop\n", "line 1: expected"),
])
def test_script_errors_name_the_line(text: str, where: str) -> None:
    with pytest.raises(ScriptError, match=None) as e:
        Script.parse(text, 0.5, 2.5)
    assert where in str(e.value)


def test_keys_arrows_letters_and_split_sequences() -> None:
    k = Keys()
    assert k.feed(b"w\x1b[A\x1b[B") == ["up", "up", "down"]
    assert k.feed(b"\x1b[") == [] and k.feed(b"D") == ["left"]   # split across reads
    assert k.feed(b"\x1bOC") == ["right"]                        # application cursor mode
    assert k.feed(b"\x1bq") == ["quit"]                          # a lone Esc is ignored
    assert k.feed(b"A S d x Q") == ["left", "zero", "down", "zero", "right", "zero", "zero",
                                    "zero", "quit"]


def test_apply_key_steps_on_a_grid_within_the_caps() -> None:
    sp = Setpoint()
    for _ in range(3):
        sp = apply_key(sp, "up", 0.25, 2.5)
    assert sp.v5 == 0.25                               # capped at --v-max
    sp = apply_key(apply_key(Setpoint(0.1, 0), "up", 1, 10), "down", 1, 10)
    assert sp.v5 == V_STEP                             # back exactly, no float drift
    sp = apply_key(Setpoint(), "right", 1, 10)
    assert sp.w5 == -W_STEP                            # right turns clockwise (w5 < 0)
    assert apply_key(Setpoint(0.3, 1.0), "zero", 1, 10) == Setpoint()


class FakeReader:
    def __init__(self) -> None:
        self.sent: List[bytes] = []

    def write_command(self, payload: bytes) -> None:
        self.sent.append(payload)


def frame(step: int, state: int = link.STATE_IDLE, period_us: int = 50000,
          faults: int = 0, alpha_status: int = link.ALPHA_OFF, rx_rejects: int = 0,
          last_status: int = 0) -> link.Telemetry:
    fields = {name: 0 for name in link.Telemetry.__dataclass_fields__}
    fields.update(type=1, version=link.SCHEMA_VERSION, step=step, period_us=period_us, state=state,
                  faults=faults, t=0.0, alpha_sensor=(alpha_status << 14) | 1234,
                  rx_rejects=rx_rejects, status_page=last_status)
    return link.Telemetry(**fields)


def test_the_set_point_is_sent_on_change_and_kept_alive() -> None:
    """Manual goes out at once on a key, and again whenever KEEPALIVE_S has passed, never
    before the period is configured."""
    now = [0.0]
    typed: List[bytes] = []
    r = FakeReader()
    d = ManualDriver(r, 50, keys=lambda: typed.pop(0) if typed else b"",  # type: ignore[arg-type]
                     clock=lambda: now[0])
    d.on_poll()
    d.on_frame(frame(0))                     # the firmware is up: Stop (re-arms), Config
    assert [p[0] for p in r.sent] == [link.TYPE_STOP, link.TYPE_CONFIG]
    assert d.on_poll() is False
    d.on_frame(frame(1))                     # the period shows: driving
    assert d.phase == "driving"
    sent_at = []
    for i in range(100):                     # 1 s in 10 ms polls, a key at 0.33 s
        now[0] = 0.01 * i
        if i == 33:
            typed.append(b"w")
        if i % 5 == 0:
            d.on_frame(frame(2 + i // 5))    # the robot's frames, 50 ms apart
        n = len(r.sent)
        d.on_poll()
        if len(r.sent) > n:
            sent_at.append(now[0])
    manuals = [p for p in r.sent if p[0] == link.TYPE_MANUAL]
    assert len(manuals) == len(sent_at)
    assert max(np.diff(sent_at)) <= KEEPALIVE_S + 0.01 + 1e-9   # one poll late at most
    assert min(np.diff(sent_at)) >= 0.01 - 1e-9
    assert pytest.approx(0.33) in sent_at                        # the key: sent at once
    v5 = [link.struct.unpack("<BBfff", p)[3] for p in manuals]
    assert v5[0] == 0 and v5[-1] == pytest.approx(V_STEP)


def test_the_drive_ends_when_no_good_frame_comes() -> None:
    """The robot's frames stop coming (its TX line broken, or every frame corrupt) while a
    script drives: the script's clock runs on the frames, so its set-point would be held
    and kept alive for ever with the robot out of sight. Past TELEMETRY_LOST_S without a
    frame no Manual goes out any more and the drive ends; the firmware's own time-out then
    stops the robot 200 ms after the last one."""
    now = [0.0]
    r = FakeReader()
    script = Script.parse("0 0.2 0\n60 stop\n", 0.5, 2.5)
    d = ManualDriver(r, 50, script=script, clock=lambda: now[0])  # type: ignore[arg-type]
    d.on_frame(frame(0))
    d.on_frame(frame(1))                                    # configured: driving
    last_frame, manual_at = 0.0, []
    for i in range(300):                                    # 3 s in 10 ms polls
        now[0] = 0.01 * i
        if i % 5 == 0 and now[0] < 1.0:                     # frames for the first second
            d.on_frame(frame(2 + i // 5, link.STATE_MANUAL))
            last_frame = now[0]
        n = len(r.sent)
        ended = d.on_poll()
        manual_at += [now[0]] * sum(p[0] == link.TYPE_MANUAL for p in r.sent[n:])
        if ended:
            break
    assert d.phase == "no-telemetry"
    assert now[0] - last_frame == pytest.approx(TELEMETRY_LOST_S, abs=0.011)
    assert manual_at[-1] - last_frame <= TELEMETRY_LOST_S  # none after the loss


def test_before_a_frame_shows_our_manual_a_silence_may_be_a_reset() -> None:
    """A set-up done on frames from before the port's open is followed by the reset's
    silence (a bootloader's 1.5 s; test_reset_on_open.py): until a frame shows the robot
    running our Manual, only TAKE_S without a frame ends the drive."""
    now = [0.0]
    d = ManualDriver(FakeReader(), 50, keys=lambda: b"", clock=lambda: now[0])  # type: ignore[arg-type]
    d.on_frame(frame(0))
    d.on_frame(frame(1))                                    # configured: driving
    now[0] = 2.0
    assert d.on_poll() is False and d.phase == "driving"
    now[0] = TAKE_S + 0.01
    assert d.on_poll() is True and d.phase == "no-telemetry"


def test_a_script_runs_from_the_first_frame_of_its_manual_not_on_stale_frames() -> None:
    """Frames older than the drive (a simulator's pty kept 5 s of them while nobody read
    it) come in a burst: Idle, the default period. The set-up takes them as done, but the
    script's clock starts at the first frame that shows the robot in Manual, and only
    frames from then on are logged. Before, the 2 s script "ran" on 100 stale frames and
    the drive ended with exit 0, the robot never moved."""
    now = [0.0]
    script = Script.parse("0 0.2 0\n2.0 stop\n", 0.5, 2.5)
    d = ManualDriver(FakeReader(), 50, script=script,  # type: ignore[arg-type]
                     clock=lambda: now[0])
    d.on_poll()
    for step in range(100):                  # the burst: no wall time passes
        d.on_frame(frame(step))
        assert d.phase in ("boot", "config", "driving") and not d.keep(frame(step))
        d.on_poll()
    assert d.phase == "driving"
    kept = 0
    for k in range(100):                     # the robot now: 50 ms a frame, in Manual
        now[0] += 0.05
        t = frame(100 + k, link.STATE_MANUAL if k >= 3 else link.STATE_IDLE)
        d.on_frame(t)
        kept += d.keep(t)
        if d.phase != "driving":
            break
    # Manual from the 4th fresh frame, its time 0: 2 s of script end 40 frames after it,
    # and the frames from it to that one are the log.
    assert d.phase == "done" and k == 3 + 40, (d.phase, k)
    assert kept == 41


def test_a_restart_before_the_manual_shows_only_sets_the_robot_up_again() -> None:
    """Frames a USB-serial chip kept from before the reset that opening the port made
    (Idle, the default period) carry the set-up to driving; after the bootloader's silence
    the new boot's frames (the step from 0) mean: set it up again, not "restarted" (as
    before). Once a frame has shown our Manual running, a restart ends the drive."""
    now = [0.0]
    script = Script.parse("0 0.2 0\n2.0 stop\n", 0.5, 2.5)
    r = FakeReader()
    d = ManualDriver(r, 50, script=script,  # type: ignore[arg-type]
                     clock=lambda: now[0])
    d.on_poll()
    for step in (500, 501, 502):             # the stale frames: driving on them
        d.on_frame(frame(step))
        d.on_poll()
    assert d.phase == "driving" and r.sent[-1][0] == link.TYPE_MANUAL
    now[0] += 1.5                            # Optiboot's silence
    n = len(r.sent)
    d.on_frame(frame(0))                     # the new boot: Stop, Config again
    assert d.phase == "config" and not d.on_poll()
    assert [p[0] for p in r.sent[n:]] == [link.TYPE_STOP, link.TYPE_CONFIG]
    d.on_frame(frame(1))
    d.on_poll()
    assert d.phase == "driving" and r.sent[-1][0] == link.TYPE_MANUAL
    d.on_frame(frame(2, link.STATE_MANUAL))  # taken: the script's time 0
    assert d.keep(frame(2, link.STATE_MANUAL))
    d.on_frame(frame(0))                     # a reset while driving ends it
    assert d.phase == "restarted" and d.until(frame(0))


def test_a_manual_the_robot_never_takes_ends_the_drive() -> None:
    now = [0.0]
    script = Script.parse("0 0.2 0\n2.0 stop\n", 0.5, 2.5)
    d = ManualDriver(FakeReader(), 50, script=script,  # type: ignore[arg-type]
                     clock=lambda: now[0])
    d.on_poll()
    for step in range(400):                  # Idle on, 50 ms a frame
        d.on_frame(frame(step))
        d.on_poll()
        now[0] += 0.05
        if d.phase not in ("boot", "config", "driving"):
            break
    assert d.phase == "not-taken" and d.until(frame(0))
    assert TAKE_S <= now[0] <= TAKE_S + 0.2


def test_three_refusals_end_the_drive() -> None:
    d = ManualDriver(FakeReader(), 50, keys=lambda: b"")  # type: ignore[arg-type]
    d.on_frame(frame(0))
    d.on_frame(frame(1))
    for k in range(3):
        d.on_frame(frame(2 + k, link.STATE_MANUAL, faults=link.FAULT_BAD_FRAME))
    assert d.phase == "refused" and d.until(frame(9))


def chassis_driver(typed: List[bytes], alpha_status: int = link.ALPHA_OFF,
                   script: "Script | None" = None) -> "tuple[ManualDriver, FakeReader, list]":
    """A --chassis driver, driving after two frames that show the sensor's alpha_status;
    the notices it gave go to the list."""
    r, notes = FakeReader(), []
    d = ManualDriver(r, 50, keys=lambda: typed.pop(0) if typed else b"",  # type: ignore[arg-type]
                     chassis=True, script=script, notify=notes.append)
    d.on_frame(frame(0, alpha_status=alpha_status))
    d.on_frame(frame(1, alpha_status=alpha_status))
    return d, r, notes


def chassis_sent(r: FakeReader) -> List[tuple]:
    return [link.struct.unpack("<BBfff", p)[3:] for p in r.sent if p[0] == link.TYPE_CHASSIS]


@pytest.mark.parametrize("status", [link.ALPHA_OFF, link.ALPHA_ERROR])
def test_chassis_keys_stop_at_0_while_the_alpha_sensor_does_not_read(status: int) -> None:
    """--chassis: the set-points are the chassis' (v6, w6), sent as TYPE_CHASSIS; the keys
    stop at v6 = 0 rather than go backwards when the latest frame shows no reading, and
    the user is told why once."""
    with pytest.raises(ScriptError, match="only goes forward"):
        Script.parse("0 -0.1 0\n1 stop\n", 0.5, 2.5, forward_only=True)
    assert Script.parse("0 0.1 0\n1 -0.1 0\n2 stop\n", 0.5, 2.5).reverse_line == 2
    d, r, notes = chassis_driver([b"s"], status)
    assert d.phase == "driving"
    d.on_poll()                              # "down" at v6 = 0: stays 0
    assert d.setpoint.v5 == 0
    sent = [p for p in r.sent if p[0] not in (link.TYPE_STOP, link.TYPE_CONFIG)]
    assert sent and all(p[0] == link.TYPE_CHASSIS for p in sent)
    assert chassis_sent(r)[-1] == (0.0, 0.0)
    d.on_poll()
    assert len(notes) == 1 and "reverses only while its alpha sensor reads" in notes[0]
    assert link.alpha_status_name(status) in notes[0]


def test_chassis_keys_reverse_while_the_alpha_sensor_reads() -> None:
    d, r, notes = chassis_driver([b"s", b"s"], link.ALPHA_OK)
    d.on_poll()
    d.on_poll()
    assert d.setpoint.v5 == pytest.approx(-2 * V_STEP) and notes == []
    assert chassis_sent(r)[-1][0] == pytest.approx(-2 * V_STEP)
    d.on_frame(frame(2, link.STATE_CHASSIS, alpha_status=link.ALPHA_ERROR))  # one bad reading
    typed = [b"s"]
    d.keys = lambda: typed.pop(0) if typed else b""
    d.on_poll()                     # further back: not while the latest frame has no reading
    assert d.setpoint.v5 == 0 and len(notes) == 1


def test_a_reversing_script_needs_the_alpha_sensor_before_anything_moves() -> None:
    script = Script.parse("0 0.2 0\n1 -0.1 0\n2 stop\n", 0.5, 2.5)
    d, r, _ = chassis_driver([], link.ALPHA_OFF, script)
    assert d.phase == "no-reverse" and d.until(frame(2))
    d.on_poll()
    assert chassis_sent(r) == []
    d, r, _ = chassis_driver([], link.ALPHA_OK, script)
    assert d.phase == "driving"
    d.on_poll()
    assert chassis_sent(r) == [(pytest.approx(0.2), 0.0)]


def test_a_refused_reverse_ends_the_drive() -> None:
    """The firmware refuses a reversing Chassis while its sensor has not read within 0.25
    s: BadReference in status_page, one more rx_rejects. The drive ends at once."""
    d, r, _ = chassis_driver([b"s"], link.ALPHA_OK)
    d.on_poll()
    assert chassis_sent(r)[-1][0] < 0
    # a BadReference of an earlier command (no new refusal) changes nothing
    d.on_frame(frame(2, link.STATE_CHASSIS, alpha_status=link.ALPHA_OK, last_status=10))
    assert d.phase == "driving"
    refused = frame(3, link.STATE_IDLE, faults=link.FAULT_BAD_FRAME,
                    alpha_status=link.ALPHA_ERROR, rx_rejects=1, last_status=10)
    d.on_frame(refused)
    assert d.phase == "reverse-refused" and d.until(frame(4)) and d.keep(refused)


@pytest.mark.parametrize("status, lost", [(link.ALPHA_ERROR, True), (link.ALPHA_OK, False)])
def test_a_stop_on_the_encoder_fault_while_reversing_names_the_alpha_sensor(
        status: int, lost: bool) -> None:
    """kFaultEncoder while the chassis reverses: the alpha sensor stopped reading (its
    status in that frame says no reading), else an encoder's count jump."""
    d, r, _ = chassis_driver([b"s"], link.ALPHA_OK)
    d.on_poll()
    d.on_frame(frame(2, link.STATE_CHASSIS, alpha_status=link.ALPHA_OK))
    d.on_frame(frame(3, link.STATE_IDLE, faults=link.FAULT_ENCODER, alpha_status=status))
    assert d.phase == "faulted" and d.stopped_by == link.FAULT_ENCODER
    assert d.alpha_lost is lost


def test_a_stop_by_the_feedback_monitor_ends_the_drive_but_an_old_one_does_not() -> None:
    """The monitor's bits are latched until a start: a bit already set when the session
    begins is an earlier run's (the Manual clears it); one that comes while driving ends it."""
    reversed1 = 1 << 13
    d = ManualDriver(FakeReader(), 50, keys=lambda: b"")  # type: ignore[arg-type]
    d.on_frame(frame(0, faults=reversed1))
    d.on_frame(frame(1, faults=reversed1))                  # configured: driving
    assert d.phase == "driving"
    d.on_frame(frame(2, faults=reversed1))                  # still the old run's
    d.on_frame(frame(3, link.STATE_MANUAL))                 # our Manual cleared it
    assert d.phase == "driving" and not d.until(frame(3))
    tripped = frame(4, link.STATE_IDLE, faults=reversed1)   # tripped now
    d.on_frame(tripped)
    assert d.phase == "faulted" and d.until(frame(5)) and d.stopped_by == reversed1
    assert d.keep(tripped)  # the log ends with the frame that says why


@pytest.mark.parametrize("robot", [1.0], indirect=True)
def test_drive_from_a_script(robot: StandIn, tmp_path: Path) -> None:
    script = tmp_path / "s.txt"
    script.write_text("0 0.3 0\n0.5 0 1.0\n1.0 stop\n")
    out = tmp_path / "d.csv"
    r = run_dwt(["drive", "--port", str(robot.link), "--out", str(out), "--script",
                 str(script)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert robot.last_command() == "stop"
    got = robot.commands()
    assert got[:2] == ["stop", "config"]
    manuals = [g for g in " ".join(got).split("manual")[1:]]
    values = {tuple(m.split()[:2]) for m in manuals}
    assert values == {("0.300", "0.000"), ("0.000", "1.000")}
    run = csvlog.read_run(out)
    manual = run["state"] == link.STATE_MANUAL
    assert manual.sum() >= 15                       # about 1 s of 50 ms frames
    assert set(np.round(run["v5_ref_mps"][manual], 3)) == {0.3, 0.0}
    assert set(np.round(run["w5_ref_radps"][manual], 3)) == {0.0, 1.0}
    assert not (run["faults"].astype(int) & 1).any()   # never a command time-out


@pytest.mark.parametrize("robot", [1.0], indirect=True)
def test_drive_from_the_keyboard(robot: StandIn, tmp_path: Path) -> None:
    """A terminal on stdin: two presses of up (a letter and an arrow), one left, then q.
    The q goes once dwt drive's status line (stderr, a line a second) shows a frame of the
    robot driving the last set-point: q ends the drive at once, so a q typed as soon as the
    stand-in had the Manual could come before its next frame (a loaded machine), and the
    log's last Manual frame was still the one before the left."""
    master, slave = pty.openpty()
    out = tmp_path / "k.csv"
    env = dict(os.environ, PYTHONPATH=str(HOST))
    proc = subprocess.Popen([sys.executable, "-m", "dwt", "drive", "--port", str(robot.link),
                             "--out", str(out)], stdin=slave, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    os.close(slave)
    err: List[bytes] = []   # stderr's lines so far, read as they come
    assert proc.stderr is not None
    reader = threading.Thread(target=lambda: err.extend(iter(proc.stderr.readline, b"")),
                              daemon=True)
    reader.start()
    try:
        def wait_for(pred: Callable[[], bool], what: str) -> None:
            end = time.monotonic() + 20
            while not pred():
                assert proc.poll() is None and time.monotonic() < end, what
                time.sleep(0.02)
        wait_for(lambda: any(c == "manual" for c in robot.commands()), "no Manual sent")
        os.write(master, b"w\x1b[A")
        wait_for(lambda: "0.200" in robot.commands(), "up twice not sent")
        os.write(master, b"a")
        wait_for(lambda: "0.500" in robot.commands(), "left not sent")
        wait_for(lambda: any(b"v5 +0.20 m/s (robot +0.20)  w5 +0.50 rad/s (robot +0.50)" in e
                             for e in err[:]), "no frame of the robot driving (0.2, 0.5)")
        os.write(master, b"q")
        proc.wait(timeout=20)
        reader.join(timeout=20)
    finally:
        reap(proc)
        os.close(master)
    stderr = b"".join(err).decode(errors="replace")
    assert proc.returncode == 0, stderr
    assert robot.last_command() == "stop"
    run = csvlog.read_run(out)
    last = run["state"] == link.STATE_MANUAL
    assert run["v5_ref_mps"][last][-1] == pytest.approx(0.2, abs=1e-6)
    assert run["w5_ref_radps"][last][-1] == pytest.approx(0.5, abs=1e-6)


def test_drive_refuses_a_bad_script_and_a_missing_terminal(tmp_path: Path) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("0 0.3 0\n")
    r = run_dwt(["drive", "--port", "/dev/null", "--out", str(tmp_path / "x.csv"),
                 "--script", str(bad)], cwd=tmp_path)
    assert r.returncode == 2 and "no `T stop` line" in r.stderr
    r = run_dwt(["drive", "--port", "/dev/null", "--out", str(tmp_path / "x.csv")],
                cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert r.returncode == 2 and "needs a terminal" in r.stderr
    r = run_dwt(["drive", "--port", "/dev/null", "--out", str(tmp_path / "x.csv"),
                 "--v-max", "1.5"], cwd=tmp_path)
    assert r.returncode == 2 and "--v-max <= 1 m/s" in r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_a_robot_that_restarts_ends_the_drive(tmp_path: Path) -> None:
    """After a reset the firmware is Idle again; a drive that kept sending its set-points
    would set it moving by itself. It ends instead (exit 1), with a Stop."""
    robot = StandIn(tmp_path, 1.0, "--restart-at", "1.0")
    try:
        script = tmp_path / "s.txt"
        script.write_text("0 0.2 0\n5 stop\n")
        r = run_dwt(["drive", "--port", str(robot.link), "--out", str(tmp_path / "d.csv"),
                     "--script", str(script)], cwd=tmp_path)
        last = robot.last_command()
    finally:
        robot.close()
    assert r.returncode == 1 and "the robot restarted" in r.stderr, r.stderr
    assert last == "stop"


@pytest.mark.parametrize("reading", [None, 4321])
def test_a_reversing_chassis_script_on_the_stand_in(tmp_path: Path, reading: "int | None") -> None:
    """Without a reading alpha sensor the script is refused (exit 2, naming its line) once
    the robot's frames say so, before it drives; with one it reverses."""
    extra = [] if reading is None else ["--alpha-reading", str(reading)]
    robot = StandIn(tmp_path, 1.0, *extra)
    try:
        script = tmp_path / "s.txt"
        script.write_text("0 0.2 0\n0.4 -0.15 0.5\n0.8 stop\n")
        r = run_dwt(["drive", "--port", str(robot.link), "--out", str(tmp_path / "d.csv"),
                     "--script", str(script), "--chassis"], cwd=tmp_path)
        last, got = robot.last_command(), robot.commands()
    finally:
        robot.close()
    assert last == "stop"
    if reading is None:
        assert r.returncode == 2, r.stderr
        assert "line 2: the chassis only goes forward" in r.stderr, r.stderr
        assert "alpha sensor: off" in r.stderr and "chassis" not in got
    else:
        assert r.returncode == 0, r.stderr
        sent = " ".join(got)   # the stand-in's record: "chassis V W" per command
        assert "chassis 0.200 0.000" in sent and "chassis -0.150 0.500" in sent, got
        run = csvlog.read_run(tmp_path / "d.csv")
        assert set(run["alpha_status"]) == {1.0} and set(run["alpha_angle"]) == {reading}


def test_a_sensor_that_stops_reading_ends_a_reversing_drive(tmp_path: Path) -> None:
    """The stand-in's sensor fails 1 s into the drive: the next reversing Chassis is
    refused (BadReference), and the drive ends with exit 1 and a Stop."""
    robot = StandIn(tmp_path, 1.0, "--alpha-reading", "100", "--alpha-lost-at", "1.0")
    try:
        script = tmp_path / "s.txt"
        script.write_text("0 -0.1 0\n5 stop\n")
        r = run_dwt(["drive", "--port", str(robot.link), "--out", str(tmp_path / "d.csv"),
                     "--script", str(script), "--chassis"], cwd=tmp_path)
        last = robot.last_command()
    finally:
        robot.close()
    assert r.returncode == 1, r.stderr
    assert "refused to reverse the chassis (dwt::Status BadReference)" in r.stderr, r.stderr
    assert "(now: error)" in r.stderr, r.stderr
    assert last == "stop"
    run = csvlog.read_run(tmp_path / "d.csv")
    assert run["t_s"][-1] < 2.0 and run["alpha_status"][-1] == 2


def test_frames_that_never_show_idle_are_not_called_no_frame(tmp_path: Path) -> None:
    # As for `dwt run` (test_run.py): the stand-in loses every Stop and still drives the
    # circle a first run left it on; the frames came, so "no telemetry frame" was wrong.
    robot = StandIn(tmp_path, 1.0, "--lose-stops", "1000000")
    script = tmp_path / "s.txt"
    script.write_text("0 0.1 0\n1 stop\n")
    try:
        r = run_dwt(["run", "--port", str(robot.link), "--out", str(tmp_path / "a.csv"),
                     "--trajectory", "circle", "--timeout", "1.5"], cwd=tmp_path)
        assert r.returncode == 1, r.stderr
        r = run_dwt(["drive", "--port", str(robot.link), "--out", str(tmp_path / "d.csv"),
                     "--script", str(script), "--timeout", "1"], cwd=tmp_path)
    finally:
        robot.close()
    assert r.returncode == 1, r.stderr
    assert "no telemetry frame" not in r.stderr, r.stderr
    assert "did not stop" in r.stderr and "(the last: trajectory)" in r.stderr, r.stderr


def test_an_overrun_ends_the_drive_only_as_a_stop() -> None:
    """kFaultOverrun in a frame of the running robot, or of the idle one, is a step that
    started late, and the drive goes on; in the Idle frame right after a running one it is
    the firmware's stop after a hung step."""
    d = ManualDriver(FakeReader(), 5, keys=lambda: b"")  # type: ignore[arg-type]
    d.on_frame(frame(0, period_us=5000))
    d.on_frame(frame(1, period_us=5000))                    # configured: driving
    d.on_frame(frame(2, faults=link.FAULT_OVERRUN, period_us=5000))  # late, while idle
    d.on_frame(frame(3, period_us=5000))
    assert d.phase == "driving" and d.stopped_by == 0
    d.on_frame(frame(4, link.STATE_MANUAL, period_us=5000))
    d.on_frame(frame(5, link.STATE_MANUAL, faults=link.FAULT_OVERRUN, period_us=5000))
    assert d.phase == "driving" and d.stopped_by == 0
    d.on_frame(frame(6, link.STATE_MANUAL, period_us=5000))
    d.on_frame(frame(7, link.STATE_IDLE, faults=link.FAULT_OVERRUN, period_us=5000))
    assert d.phase == "faulted" and d.stopped_by == link.FAULT_OVERRUN
    assert link.stop_reasons(d.stopped_by)[0].startswith("a control step ran two periods over")
