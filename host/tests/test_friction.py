"""The host side of friction compensation: the record rebuilt from telemetry nibbles, the
ranges the robot takes, the values from a `dwt fit --json` file, the command's errors.
The nibble order here is written from docs/protocol.md, independently of link.py."""
from __future__ import annotations

import argparse
import json
import re
import struct
from pathlib import Path
from typing import List

import pytest

from conftest import run_dwt
from dwt import friction, link, model
from test_link import sample

RECORD = link.FrictionRecord(0.0021, 1.9e-6, 0.0032, 7.5e-7, 0.006, 0.025)


def pages_of(r: link.FrictionRecord, start: int, n: int, status: int = 0) -> List[link.Telemetry]:
    """Frames seq = start.. carrying r as docs/protocol.md says: frame seq holds nibble
    k = seq % 64 of the record's 24 bytes (c1, b1, c2, b2, c_J, b_J), then of the alpha
    sensor's 4 (all 0 here: disabled, zero 0), 0 for k >= 56, in its status_page's high 4
    bits; nibble 2j is byte j's low half, 2j + 1 its high half."""
    raw = struct.pack("<6f", r.coulomb1, r.viscous1, r.coulomb2, r.viscous2,
                      r.coulomb_joint, r.viscous_joint) + bytes(8)
    out = []
    for i in range(n):
        seq = (start + i) & 0xFFFF
        k = seq % 64
        nibble = (raw[k // 2] >> (4 * (k % 2))) & 0xF
        out.append(sample(seq=seq, step=seq + 100000, status_page=(nibble << 4) | status))
    return out


def feed(pages: link.FrictionPages, frames: List[link.Telemetry]) -> object:
    got = None
    for t in frames:
        got = pages.feed(t)
    return got


@pytest.mark.parametrize("start", [0, 5, 63, 65530])
def test_two_agreeing_cycles_give_the_record(start: int) -> None:
    pages = link.FrictionPages()
    frames = pages_of(RECORD, start, 200)
    seen = [pages.feed(t) for t in frames]
    first = next(i for i, r in enumerate(seen) if r is not None)
    # The first cycle that starts at a page 0 and the next one: never fewer than 128 frames.
    assert 128 <= first + 1 <= 128 + 63
    assert seen[-1] == friction.as_float32(RECORD)
    assert all(t.last_status == 0 for t in frames)


def test_the_status_stays_in_the_low_nibble() -> None:
    frames = pages_of(RECORD, 0, 128, status=11)
    assert {t.last_status for t in frames} == {11}
    assert feed(link.FrictionPages(), frames) == friction.as_float32(RECORD)


def test_a_lost_frame_starts_over() -> None:
    frames = pages_of(RECORD, 0, 256)
    del frames[40]  # seq 40 lost
    pages = link.FrictionPages()
    seen = [pages.feed(t) for t in frames]
    # After the gap, two whole cycles from page 0 (seq 64..127 and 128..191) are needed
    # again: seq 191 is frame 190 once seq 40 is gone.
    assert all(r is None for r in seen[:190])
    assert seen[190] == friction.as_float32(RECORD)


def test_nibbles_past_the_record_must_be_zero() -> None:
    # A firmware of schema 1 paged a 16-byte record at seq % 32: read at seq % 64 its
    # motors would show again where the joint's and the padding are. Not taken.
    frames = pages_of(RECORD, 0, 256)
    frames = [f if f.seq % 64 < 48 else sample(seq=f.seq, step=f.step, status_page=0x50)
              for f in frames]
    pages = link.FrictionPages()
    assert all(pages.feed(t) is None for t in frames)


def test_a_change_mid_cycle_is_not_taken_until_it_settles() -> None:
    new = link.FrictionRecord(0.001, 0.0, 0.001, 0.0, 0.0, 0.01)
    frames = pages_of(RECORD, 0, 96) + pages_of(new, 96, 224)
    pages = link.FrictionPages()
    seen = [pages.feed(t) for t in frames]
    # seq 0-63 old, 64-127 mixed, 128-191 new, 192-255 new: new settles at seq 255.
    assert seen[127] is None and seen[191] is None
    assert seen[255] == friction.as_float32(new)


def test_the_ranges_are_the_libraries() -> None:
    c_max, b_max, ramp = model.friction_limits()
    assert (c_max, b_max, ramp) == (0.005, 1e-5, 5.0)
    friction.check(link.FrictionRecord(0.00499, 9.9e-6, 0, 0))
    for bad in (link.FrictionRecord(0.005, 0, 0, 0), link.FrictionRecord(0, 0, 0, -1e-9),
                link.FrictionRecord(0, 0, float("nan"), 0)):
        with pytest.raises(ValueError, match="motor"):
            friction.check(bad)


def test_the_joint_ranges_are_the_libraries() -> None:
    # control.h: c_J < 0.1 N m, b_J < 0.1 N m s/rad, ramped over 0.05 rad/s of alphadot.
    assert model.friction_limits(model.JOINT_FRICTION) == pytest.approx((0.1, 0.1, 0.05),
                                                                        rel=1e-7)
    assert link.JOINT_FRICTION == model.JOINT_FRICTION
    assert not model.friction_ok(0, 0, 4) and not model.friction_ok(0, 0, 0)
    friction.check(link.FrictionRecord(0, 0, 0, 0, 0.0999, 0.0999))
    for bad in (link.FrictionRecord(0, 0, 0, 0, 0.1, 0), link.FrictionRecord(0, 0, 0, 0, 0, -0.0),
                link.FrictionRecord(0, 0, 0, 0, float("inf"), 0)):
        with pytest.raises(ValueError, match="the joint"):
            friction.check(bad)
    # A joint value is no motor value: 0.01 N m is fine at the joint, not at a rotor.
    with pytest.raises(ValueError, match="motor 1"):
        friction.check(link.FrictionRecord(0.01, 0, 0, 0, 0.01, 0))


def test_the_torque_through_the_binding() -> None:
    for w in (-600.0, -5.0, -1.0, 0.0, 2.5, 7.0, 480.0):
        expected = 0.002 * max(-1.0, min(1.0, w / 5.0)) + 2e-6 * w
        assert model.friction_torque(0.002, 2e-6, w) == pytest.approx(expected, rel=1e-12)


def _fit_json(path: Path, friction_rows: List[dict]) -> Path:
    path.write_text(json.dumps({"files": [], "motors": [], "friction": friction_rows}))
    return path


def test_values_from_a_fit(tmp_path: Path) -> None:
    f = _fit_json(tmp_path / "fit.json", [
        {"motor": 1, "coulomb": 0.002, "viscous": 2e-6, "refused": None},
        {"motor": 2, "coulomb": -3e-6, "viscous": 1.5e-6, "refused": None}])
    assert friction.from_fit_json(f) == link.FrictionRecord(0.002, 2e-6, 0.0, 1.5e-6)


def test_values_from_a_fit_with_the_joint(tmp_path: Path) -> None:
    # The joint fit's own motor values win over the motor-only ones: they were fitted with
    # the joint's friction beside them.
    f = tmp_path / "fit.json"
    joint = {"coulomb": 0.005, "viscous": 0.02, "refused": None,
             "motors": [{"motor": 1, "coulomb": 0.0019, "viscous": 2.1e-6},
                        {"motor": 2, "coulomb": 0.0021, "viscous": -1e-8}]}
    f.write_text(json.dumps({"friction": [
        {"motor": 1, "coulomb": 0.0025, "viscous": 3e-6, "refused": None},
        {"motor": 2, "coulomb": 0.0026, "viscous": 3e-6, "refused": None}],
        "joint_friction": joint}))
    assert friction.from_fit_json(f) == link.FrictionRecord(0.0019, 2.1e-6, 0.0021, 0.0,
                                                            0.005, 0.02)
    joint["refused"] = "alpha hardly moved"
    f.write_text(json.dumps({"friction": [
        {"motor": 1, "coulomb": 0.0025, "viscous": 3e-6, "refused": None},
        {"motor": 2, "coulomb": 0.0026, "viscous": 3e-6, "refused": None}],
        "joint_friction": joint}))
    assert friction.from_fit_json(f) == link.FrictionRecord(0.0025, 3e-6, 0.0026, 3e-6)


@pytest.mark.parametrize("rows, why", [
    ([{"motor": 1, "coulomb": 0.002, "viscous": 2e-6, "refused": None}], "no friction fit of motor 2"),
    ([{"motor": 1, "coulomb": None, "viscous": None, "refused": "too few rows"},
      {"motor": 2, "coulomb": 0.002, "viscous": 2e-6, "refused": None}], "refused: too few rows"),
    # NaN (json.dumps writes it) is not "below 0": max(0, nan) made it no compensation
    ([{"motor": 1, "coulomb": float("nan"), "viscous": 2e-6, "refused": None},
      {"motor": 2, "coulomb": 0.002, "viscous": 2e-6, "refused": None}],
     "motor 1: no finite numeric coulomb/viscous"),
    ([{"motor": 1, "coulomb": 0.002, "viscous": 2e-6, "refused": None},
      {"motor": 2, "coulomb": 0.002, "viscous": float("nan"), "refused": None}],
     "motor 2: no finite numeric coulomb/viscous"),
])
def test_an_unusable_fit_file_is_an_error(tmp_path: Path, rows: List[dict], why: str) -> None:
    f = _fit_json(tmp_path / "fit.json", rows)
    with pytest.raises(friction.FitFileError, match=why):
        friction.from_fit_json(f)
    r = run_dwt(["friction", "--port", "/dev/null", "--from-fit", str(f)])
    assert r.returncode == 1 and why in r.stderr, r.stderr


M2 = '{"motor": 2, "coulomb": 0.002, "viscous": 2e-6}'


@pytest.mark.parametrize("text, why", [
    # Each was a traceback (OverflowError, RecursionError) or got past the file's checks:
    ('{"friction": [{"motor": 1e400, "coulomb": 0, "viscous": 0}, %s]}' % M2,
     "motor inf is not an integer"),
    ('{"friction": [{"motor": 1, "coulomb": 1%s, "viscous": 0}, %s]}' % ("0" * 400, M2),
     "motor 1: no finite numeric"),
    ("[" * 100000, "not a `dwt fit --json` result"),
    # Infinity would be refused as out of range (exit 2) without naming the file; true
    # would be taken as 1 N m
    ('{"friction": [{"motor": 1, "coulomb": Infinity, "viscous": 0}, %s]}' % M2,
     "motor 1: no finite numeric"),
    ('{"friction": [{"motor": 1, "coulomb": true, "viscous": 0}, %s]}' % M2,
     "motor 1: no finite numeric"),
    # was taken as "no joint fit"
    ('{"friction": [{"motor": 1, "coulomb": 0, "viscous": 0}, %s], "joint_friction": [1]}' % M2,
     "joint_friction is not an object"),
])
def test_a_malformed_fit_file_is_an_error_naming_it(tmp_path: Path, text: str, why: str) -> None:
    f = tmp_path / "fit.json"
    f.write_text(text)
    with pytest.raises(friction.FitFileError, match=re.escape(why)):
        friction.from_fit_json(f)
    r = run_dwt(["friction", "--port", "/dev/null", "--from-fit", str(f)])
    assert r.returncode == 1 and why in r.stderr and str(f) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("args, code, why", [
    (["--set", "0.006", "0", "0", "0"], 2, "0 <= c < 0.005"),
    (["--set", "0.001", "0", "0"], 2, "expected 4 arguments"),
    (["--set", "0.001", "0", "0", "0", "--clear"], 2, "not allowed with"),
    (["--timeout", "0"], 2, "--timeout"),
    (["--joint", "0.1", "0"], 2, "0 <= c < 0.1"),
    (["--joint", "0.01"], 2, "expected 2 arguments"),
    (["--joint", "0.01", "0", "--clear"], 2, "--joint goes with --set"),
    ([], 1, "no such device"),
])
def test_command_errors(tmp_path: Path, args: List[str], code: int, why: str) -> None:
    r = run_dwt(["friction", "--port", str(tmp_path / "ttyNONE"), *args])
    assert r.returncode == code and why in r.stderr, r.stderr


@pytest.mark.parametrize("given, want", [
    ({"set": [1e-3, 1e-6, 2e-3, 2e-6]}, (1e-3, 1e-6, 2e-3, 2e-6, 0.006, 0.025)),
    ({"joint": [0.01, 0.03]}, (0.0021, 1.9e-6, 0.0032, 7.5e-7, 0.01, 0.03)),
])
def test_one_part_alone_keeps_the_other_as_held(given: dict, want: tuple) -> None:
    args = argparse.Namespace(**{"set": None, "joint": None, "clear": False, **given})
    assert friction._target(args, None, lambda: RECORD) == link.FrictionRecord(*want)


def test_both_parts_or_none_read_nothing() -> None:
    def held() -> link.FrictionRecord:
        raise AssertionError("read the robot")
    both = argparse.Namespace(set=[1e-3, 0, 1e-3, 0], joint=[0.01, 0], clear=False)
    assert friction._target(both, None, held) == link.FrictionRecord(1e-3, 0, 1e-3, 0, 0.01, 0)
    show = argparse.Namespace(set=None, joint=None, clear=False)
    assert friction._target(show, None, held) is None
    clear = argparse.Namespace(set=None, joint=None, clear=True)
    assert friction._target(clear, None, held) == link.FrictionRecord(0, 0, 0, 0)


class _VanishingPort:
    """A port that opened, then went away (unplugged; the simulated robot ended)."""

    def __init__(self, error: OSError) -> None:
        self.error = error
        self.closed = False

    @property
    def in_waiting(self) -> int:
        raise self.error

    def read(self, size: int = 1) -> bytes:
        raise self.error

    def write(self, data: bytes) -> int:
        raise self.error

    def close(self) -> None:
        self.closed = True


def test_a_port_lost_mid_command_is_named(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture) -> None:
    import serial

    from dwt import cli, logger
    port = _VanishingPort(serial.SerialException("device reports readiness to read but "
                                                 "returned no data"))
    monkeypatch.setattr(logger, "open_port", lambda path, baud=500000: port)
    assert cli.main(["friction", "--port", "/dev/ttyFAKE", "--clear"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("dwt: error: lost the serial port /dev/ttyFAKE (pyserial: device "
                          "reports readiness"), err
    assert "`dwt friction --port /dev/ttyFAKE` shows what the robot holds" in err, err
    assert "Traceback" not in err and port.closed


def test_other_os_errors_keep_their_own_message(monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture) -> None:
    from dwt import cli, logger
    port = _VanishingPort(PermissionError(13, "Permission denied", "/some/file"))
    monkeypatch.setattr(logger, "open_port", lambda path, baud=500000: port)
    assert cli.main(["friction", "--port", "/dev/ttyFAKE"]) == 1
    err = capsys.readouterr().err
    assert err == "dwt: error: /some/file: Permission denied\n", err
