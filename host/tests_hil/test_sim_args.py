"""The simulator's own command line and input files (sim/main.cpp, sim/README.md): a bad
value is refused before the run, exit 2 with the option named, never run as 0 or as an
undefined cast; an ELF libsimavr cannot load is refused before it reads it (an x86-64 one
crashed it); outputs that cannot be written fail at startup; odd HID hats still encode."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import List, Sequence

import pytest

import simrobot
from test_usb import DATA, ENUM_BY_S, F_LOST, USB_RUNNING, _between

NEUTRAL = str(DATA / "neutral.txt")
FREEDOM = DATA / "freedom24-synthetic.hex"
FREEDOM_HAT = "09 39 15 00 25 07 35 00 46 3B 01 65 14 75 04 95 01 81 42 65 00"


def _sim(elf: Path, args: Sequence[str], timeout: float = 20) -> subprocess.CompletedProcess:
    # --duration first: a case's own --duration comes later and wins. A refusal comes at
    # once; the old parser ran some of these for ever (--duration -1), hence the timeout.
    return subprocess.run([str(simrobot.SIM), "--elf", str(elf), "--duration", "0.2", *args],
                          capture_output=True, text=True, stdin=subprocess.DEVNULL,
                          timeout=timeout)


def _refused(r: subprocess.CompletedProcess, option: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr[-1000:])
    assert f"dwt-robot-sim: {option}: " in r.stderr, r.stderr[-1000:]
    assert not r.stdout.startswith("pty:"), "the run started"


GLITCH = ["--encoder-glitch-at", "0.1", "--encoder-glitch-count", "3"]
TICK = ["--duration", "2", "--tick-test", "1000"]

BAD = [
    ("--duration", ["abc"]), ("--duration", ["-1"]), ("--duration", ["nan"]),
    ("--duration", ["inf"]), ("--duration", ["0"]),
    ("--tick-test", ["abc"]), ("--tick-test", ["1000"]),  # window does not fit in 0.2 s
    ("--tick-test-phase-us", TICK + ["-1e6"]), ("--tick-test-phase-us", TICK + ["1e30"]),
    ("--tick-test-commands-hz", TICK + ["1e-20"]),
    ("--encoder-glitch-at", ["inf", "--encoder-glitch-count", "3"]),
    ("--encoder-glitch-at", ["1e30", "--encoder-glitch-count", "3"]),
    ("--encoder-glitch-spacing-us", GLITCH + ["-5"]),
    ("--encoder-glitch-spacing-us", GLITCH + ["1e30"]),
    ("--encoder-glitch-count", ["5"]),  # without --encoder-glitch-at
    ("--encoder-glitch-count", ["1e12", "--encoder-glitch-at", "0.1"]),
    ("--serial-garbage-bytes", ["1e12", "--serial-garbage-at", "0.1"]),
    ("--serial-garbage-at", ["inf", "--serial-garbage-bytes", "10"]),
    ("--serial-truncated-at", ["abc"]), ("--serial-truncated-at", ["1e30"]),
    ("--hang-at", ["inf"]),
    ("--stall-wheel", ["abc"]), ("--stall-wheel", ["1e12"]), ("--stall-wheel", ["1.5"]),
    ("--ls7184-mode", ["1e20"]), ("--ls7184-mode", ["3"]),
    ("--miswire-encoder", ["abc"]), ("--cut-sense", ["1e12"]),
    ("--cut-encoder", ["3"]), ("--cut-encoder-at", ["1.0"]),  # the latter without --cut-encoder
    ("--cut-encoder-at", ["-1", "--cut-encoder", "1"]),
    ("--seed", ["-5"]), ("--log", ["1e12"]),
    ("--plant-hz", ["1e30"]), ("--trace-hz", ["0", "--trace-csv", os.devnull]),
    ("--battery", ["abc"]), ("--motor-resistance", ["0"]), ("--motor-k-tau", ["nan"]),
    ("--motor-viscous", ["-1"]),
    ("--backlash", ["-1"]), ("--backlash", ["nan"]), ("--backlash", ["abc"]),
    ("--backlash", ["31"]),  # degrees of play: beyond 30 a gear train is broken, not worn
    ("--plant-torque-map", ["energy"]), ("--plant-torque-map", ["Report"]),
    ("--sense-model", ["average"]),
    ("--plant-inertia-scale", ["0.2"]), ("--plant-inertia-scale", ["nan"]),
    ("--plant-inertia-scale", ["4.5"]), ("--plant-wheel-radius", ["0.029"]),
    ("--plant-wheel-radius", ["40"]),  # millimetres where metres are asked
    ("--joint-viscous", ["-1"]), ("--joint-coulomb", ["101"]), ("--joint-coulomb", ["nan"]),
    ("--front-axle-viscous", ["-1"]), ("--front-axle-coulomb", ["nan"]),
    ("--rear-axle-viscous", ["101"]), ("--rear-axle-coulomb", ["abc"]),
    ("--rear-track", ["0.099"]), ("--rear-track", ["200"]),  # millimetres where metres are asked
    ("--rear-wheel-radius", ["0.081"]), ("--rear-wheel-radius", ["nan"]),
    ("--eeprom", ["/nonexistent-dir/eeprom.bin"]),  # cannot be created
    ("--joystick-nak-rate", ["abc"]), ("--joystick-nak-rate", ["1"]),
    ("--joystick-plug", ["inf"]), ("--joystick-unplug", ["1e20"]),
    ("--joystick-replug", ["--joystick-unplug", "1.0", "--joystick-replug", "0.5"]),
    ("--joystick-replug", ["1.0"]),  # without --joystick-unplug
    ("--joystick-script", [NEUTRAL]),  # without --joystick-descriptor
    ("--joystick-descriptor", [str(FREEDOM), "--no-usb-chip"]),
    ("--alpha-sensor", ["abc"]), ("--alpha-sensor", ["16384"]),  # 14 bits a turn
    ("--alpha-sensor", ["1.5"]), ("--alpha-sensor", ["-1"]),
    ("--alpha-sensor-reversed", []), ("--alpha-sensor-fail-at", ["1.0"]),  # without it
    ("--alpha-sensor-fail-at", ["inf", "--alpha-sensor", "0"]),
    ("--alpha-sensor-fail-at", ["-1", "--alpha-sensor", "0"]),
    # Its value is optional, but a value given must be a time.
    ("--reset-on-open", ["abc"]), ("--reset-on-open", ["-1"]), ("--reset-on-open", ["nan"]),
    ("--reset-on-open", ["1e30"]),
    ("--open-stale-bytes", ["100"]),  # without --reset-on-open
    ("--open-stale-bytes", ["1025", "--reset-on-open"]),  # beyond the 1 KiB the link keeps
    ("--open-stale-bytes", ["-1", "--reset-on-open"]),
    ("--open-stale-bytes", ["1.5", "--reset-on-open"]),
]


@pytest.mark.parametrize("option,rest", BAD, ids=[f"{o} {' '.join(r)}" for o, r in BAD])
def test_bad_value_is_refused(elf: Path, option: str, rest: List[str]) -> None:
    _refused(_sim(elf, [option, *rest]), option)


def test_the_axle_friction_options_reach_the_summary(elf: Path) -> None:
    """Each one lands in the summary's plant; without them no friction, and the rear
    wheels' assumed track and radius (l6 = l5 = 0.2 m, r6 = r = 0.04 m: dynamics.h)."""
    import json
    given = [("--front-axle-viscous", "front_axle_viscous", 0.001),
             ("--front-axle-coulomb", "front_axle_coulomb", 0.002),
             ("--rear-axle-viscous", "rear_axle_viscous", 0.003),
             ("--rear-axle-coulomb", "rear_axle_coulomb", 0.004),
             ("--rear-track", "rear_track_m", 0.3),
             ("--rear-wheel-radius", "rear_wheel_radius_m", 0.05)]
    defaults = {key: 0.0 for _, key, _ in given}
    defaults.update(rear_track_m=0.2, rear_wheel_radius_m=0.04)
    with_them = [x for option, _, v in given for x in (option, f"{v:g}")]
    for args, want in ((with_them, {key: v for _, key, v in given}), ([], defaults)):
        r = _sim(elf, args)
        assert r.returncode == 0, r.stderr[-1000:]
        plant = json.loads(r.stdout.strip().splitlines()[-1])["plant"]
        assert {k: plant[k] for k in want} == pytest.approx(want), args


@pytest.mark.parametrize("args,hold", [(["--reset-on-open"], 1.5),
                                       (["--reset-on-open", "--no-usb-chip"], 1.5),
                                       (["--reset-on-open", "0.25"], 0.25),
                                       (["--reset-on-open", "0"], 0.0), ([], None)])
def test_reset_on_open_value_is_optional(elf: Path, args: List[str], hold: object) -> None:
    """Without a value (the next argument an option, or none), Optiboot's 1.5 s; nobody
    opened the pty, so no reset; the option is in --help."""
    import json
    r = _sim(elf, args)
    assert r.returncode == 0, r.stderr[-1000:]
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["reset_on_open_s"] == hold and s["open_resets"] == 0 and s["resets"] == 0
    assert s["serial"]["first_opens"] == 0
    if not args:
        h = subprocess.run([str(simrobot.SIM), "--help"], capture_output=True, text=True)
        assert h.returncode == 0 and "--reset-on-open [S]" in h.stderr and "1.5 s" in h.stderr


def _cut(src: Path, dst: Path, n: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n])
    return dst


@pytest.mark.parametrize("which", ["x86", "truncated", "header_only", "text", "dev_null"])
def test_elf_that_simavr_cannot_load_is_refused(elf: Path, tmp_path: Path, which: str) -> None:
    path = {"x86": Path("/bin/true"),  # segfaulted inside libsimavr's elf_read_firmware
            "truncated": tmp_path / "t.elf", "header_only": tmp_path / "h.elf",
            "text": simrobot.REPO / "README.md", "dev_null": Path(os.devnull)}[which]
    if which == "truncated":
        _cut(elf, path, 1000)
    if which == "header_only":
        _cut(elf, path, 52)
    _refused(_sim(path, []), "--elf")


@pytest.mark.parametrize("option", ["--trace-csv", "--profile", "--summary"])
def test_unwritable_output_fails_at_startup(elf: Path, tmp_path: Path, option: str) -> None:
    r = _sim(elf, [option, str(tmp_path / "no-such-dir" / "out")])
    _refused(r, option)
    assert "cannot write" in r.stderr


def test_pty_link_never_replaces_a_file(elf: Path, tmp_path: Path) -> None:
    keep = tmp_path / "notes.txt"
    keep.write_text("mine\n")
    _refused(_sim(elf, ["--pty-link", str(keep)]), "--pty-link")
    assert keep.read_text() == "mine\n"
    # A symlink (a previous run's) is replaced, and removed when the run ends.
    old = tmp_path / "pty"
    old.symlink_to("/dev/null")
    r = _sim(elf, ["--pty-link", str(old)])
    assert r.returncode == 0 and r.stdout.startswith("pty: /dev/"), r.stderr[-1000:]
    assert not old.is_symlink()


@pytest.mark.parametrize("setting", ["maxpkt0=264", "ep_mps=0x108", "vid=0x10000",
                                     "interval=-1", "maxpkt0=abc", "extra_iface=2"])
def test_usb_setting_that_does_not_fit_is_refused(elf: Path, tmp_path: Path,
                                                  setting: str) -> None:
    desc = tmp_path / "d.hex"
    desc.write_text(f"# usb: {setting}\n" + FREEDOM.read_text())
    r = _sim(elf, ["--joystick-descriptor", str(desc), "--joystick-script", NEUTRAL])
    assert r.returncode == 2 and setting in r.stderr, (r.returncode, r.stderr[-1000:])


@pytest.mark.parametrize("line,why", [("0.1 nan 0 0 0 c 0", "x is not a finite number"),
                                      ("0.1 inf 0 0 0 c 0", "x is not a finite number"),
                                      ("0.1 abc 0 0 0 c 0", "x is not a finite number"),
                                      # bytes that are no text: quoted as \xNN
                                      ("0.1 \x01\xfeq 0 0 0 c 0",
                                       "x is not a finite number: \\x01\\xfeq"),
                                      ("0.1 0 0 0 0 3x 0", "bad joystick script line")])
def test_bad_script_line_is_refused(elf: Path, tmp_path: Path, line: str, why: str) -> None:
    script = tmp_path / "s.txt"
    script.write_bytes(f"0.0 0 0 0 0 c 0\n{line}\n".encode("latin-1"))
    r = _sim(elf, ["--joystick-descriptor", str(FREEDOM), "--joystick-script", str(script)])
    assert r.returncode == 2 and f"{script}:2: {why}" in r.stderr, r.stderr[-1000:]


def test_directory_as_script_is_refused(elf: Path, tmp_path: Path) -> None:
    r = _sim(elf, ["--joystick-descriptor", str(FREEDOM), "--joystick-script", str(tmp_path)])
    assert r.returncode == 2 and "not a regular file" in r.stderr, r.stderr[-1000:]


# The Freedom's hat (4 bits, 0..7) replaced. 32 bits: 1 << size overflowed a 32-bit shift.
# INT32_MIN..0x10000 (17 = Logical Min, 4 bytes; 27 = Logical Max, 4 bytes): hi - lo + 1,
# lo - 1 overflowed int32. 0..0x10000 in 20 bits: the parser stores it shifted right by 2,
# so the centred value hi + 1 read back as hi, a direction (and the asleep report as a
# stick). The first two were undefined behaviour that gave the right bytes on x86 without
# a sanitizer; the third was wrong on any build.
HATS = {
    "32bit": "09 39 15 00 25 07 35 00 46 3B 01 65 14 75 20 95 01 81 42 65 00",
    "int32min_to_0x10000": "09 39 17 00 00 00 80 27 00 00 01 00 35 00 46 3B 01 65 14 "
                           "75 20 95 01 81 42 65 00",
    "0_to_0x10000_20bit": "09 39 15 00 27 00 00 01 00 35 00 46 3B 01 65 14 75 14 95 01 "
                          "81 42 65 00",
}


@pytest.mark.parametrize("hat", list(HATS))
def test_odd_hat_fields_encode(elf: Path, tmp_path: Path, hat: str) -> None:
    text = FREEDOM.read_text()
    assert FREEDOM_HAT in text
    desc = tmp_path / f"{hat}.hex"
    desc.write_text(text.replace(FREEDOM_HAT, HATS[hat]))
    # sleep.txt: stick forward with button 1, the receiver's asleep report (hat centred)
    # from 1.2 s, awake with the hat east from 2.2 s.
    args = ["--joystick-descriptor", str(desc), "--joystick-script", str(DATA / "sleep.txt")]
    with simrobot.SimRobot(elf, args, duration=2.8) as s:
        frames = list(s.frames())
        err = s.proc.stderr.read() if s.proc.stderr else ""
        summ = s.summary()
    assert "runtime error" not in err, err[-2000:]  # UBSan, when the simulator has it
    assert summ["end_state"] == "duration_reached" and summ["usb"]["enumerated"], summ["usb"]
    awake = _between(frames, ENUM_BY_S, 1.18)
    assert awake and all(f.usb_state == USB_RUNNING and f.joy_buttons == 1 and
                         f.faults & F_LOST == 0 for f in awake)
    asleep = _between(frames, 1.25, 2.18)
    assert asleep and all(f.faults & F_LOST for f in asleep), "centred hat not seen"
    again = _between(frames, 2.25, 9.9)
    assert again and all(f.faults & F_LOST == 0 and f.joy_buttons == 1 for f in again)


def test_dwt_hil_names_a_descriptor_the_simulator_quotes_in_other_bytes(
        elf: Path, tmp_path: Path) -> None:
    # The simulator quoted the bad token as it was, not UTF-8 here, and `dwt hil` died in
    # the thread reading its stderr (a traceback) and gave no reason. Now the simulator
    # writes the bytes that are not printable ASCII as \xNN (joystick_script.h,
    # printable_token); test_hil.py checks `dwt hil` against a simulator that does not.
    import sys
    desc = tmp_path / "d.hex"
    desc.write_bytes(b"09 \x84\x52\x13\n")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--out", str(tmp_path / "j.csv"),
                        "--joystick-descriptor", str(desc), "--joystick-script", NEUTRAL,
                        "--elf", str(elf), "--simulator", str(simrobot.SIM)],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-1000:]
    assert f"before its pty was ready: usb: {desc}: bad hex \\x84R\\x13" in r.stderr, \
        r.stderr[-1000:]
    assert not (tmp_path / "j.csv").exists()


def test_dwt_hil_says_the_simulators_duration_ended_the_run(elf: Path, tmp_path: Path) -> None:
    """A --sim-arg=--duration shorter than the run: the simulator ends (exit 0) and its
    pty with it. That read as "serial port lost", a cable fault; it is the duration."""
    from test_reference_inputs import _dwt
    out = tmp_path / "c.csv"
    r = _dwt(["hil", "--trajectory", "circle", "--out", str(out), "--elf", str(elf),
              "--simulator", str(simrobot.SIM), "--sim-arg=--duration", "--sim-arg=3"],
             timeout=120)
    assert r.returncode == 1, r.stderr[-2000:]
    assert "the run did not finish: the simulator's --duration ran out first" in r.stderr
    assert "Traceback" not in r.stderr and out.exists()   # the rows up to the end are kept
