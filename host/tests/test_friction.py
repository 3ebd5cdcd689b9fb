"""The host side of friction compensation: the record rebuilt from telemetry nibbles, the
ranges the robot takes, the values from a `dwt fit --json` file, the command's errors.
The nibble order here is written from docs/protocol.md, independently of link.py."""
from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import List

import pytest

from conftest import run_dwt
from dwt import friction, link, model
from test_link import sample

RECORD = link.FrictionRecord(0.0021, 1.9e-6, 0.0032, 7.5e-7)


def pages_of(r: link.FrictionRecord, start: int, n: int, status: int = 0) -> List[link.Telemetry]:
    """Frames seq = start.. carrying r as docs/protocol.md says: frame seq holds nibble
    k = seq % 32 of the record's 16 bytes in its status_page's high 4 bits; nibble 2j is
    byte j's low half, 2j + 1 its high half."""
    raw = struct.pack("<4f", r.coulomb1, r.viscous1, r.coulomb2, r.viscous2)
    out = []
    for i in range(n):
        seq = (start + i) & 0xFFFF
        k = seq % 32
        nibble = (raw[k // 2] >> (4 * (k % 2))) & 0xF
        out.append(sample(seq=seq, step=seq + 100000, status_page=(nibble << 4) | status))
    return out


def feed(pages: link.FrictionPages, frames: List[link.Telemetry]) -> object:
    got = None
    for t in frames:
        got = pages.feed(t)
    return got


@pytest.mark.parametrize("start", [0, 5, 31, 65530])
def test_two_agreeing_cycles_give_the_record(start: int) -> None:
    pages = link.FrictionPages()
    frames = pages_of(RECORD, start, 100)
    seen = [pages.feed(t) for t in frames]
    first = next(i for i, r in enumerate(seen) if r is not None)
    # The first cycle that starts at a page 0 and the next one: never fewer than 64 frames.
    assert 64 <= first + 1 <= 64 + 31
    assert seen[-1] == friction.as_float32(RECORD)
    assert all(t.last_status == 0 for t in frames)


def test_the_status_stays_in_the_low_nibble() -> None:
    frames = pages_of(RECORD, 0, 64, status=11)
    assert {t.last_status for t in frames} == {11}
    assert feed(link.FrictionPages(), frames) == friction.as_float32(RECORD)


def test_a_lost_frame_starts_over() -> None:
    frames = pages_of(RECORD, 0, 128)
    del frames[40]  # seq 40 lost
    pages = link.FrictionPages()
    seen = [pages.feed(t) for t in frames]
    # After the gap, two whole cycles from page 0 (seq 64..127) are needed again.
    assert all(r is None for r in seen[:126])
    assert seen[126] == friction.as_float32(RECORD)


def test_a_change_mid_cycle_is_not_taken_until_it_settles() -> None:
    new = link.FrictionRecord(0.001, 0.0, 0.001, 0.0)
    frames = pages_of(RECORD, 0, 48) + pages_of(new, 48, 112)
    pages = link.FrictionPages()
    seen = [pages.feed(t) for t in frames]
    # seq 0-31 old, 32-63 mixed, 64-95 new, 96-127 new: new settles at seq 127.
    assert seen[63] is None and seen[95] is None
    assert seen[127] == friction.as_float32(new)


def test_the_ranges_are_the_libraries() -> None:
    c_max, b_max, ramp = model.friction_limits()
    assert (c_max, b_max, ramp) == (0.005, 1e-5, 5.0)
    friction.check(link.FrictionRecord(0.00499, 9.9e-6, 0, 0))
    for bad in (link.FrictionRecord(0.005, 0, 0, 0), link.FrictionRecord(0, 0, 0, -1e-9),
                link.FrictionRecord(0, 0, float("nan"), 0)):
        with pytest.raises(ValueError, match="motor"):
            friction.check(bad)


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


@pytest.mark.parametrize("rows, why", [
    ([{"motor": 1, "coulomb": 0.002, "viscous": 2e-6, "refused": None}], "no friction fit of motor 2"),
    ([{"motor": 1, "coulomb": None, "viscous": None, "refused": "too few rows"},
      {"motor": 2, "coulomb": 0.002, "viscous": 2e-6, "refused": None}], "refused: too few rows"),
])
def test_an_unusable_fit_file_is_an_error(tmp_path: Path, rows: List[dict], why: str) -> None:
    f = _fit_json(tmp_path / "fit.json", rows)
    with pytest.raises(friction.FitFileError, match=why):
        friction.from_fit_json(f)
    r = run_dwt(["friction", "--port", "/dev/null", "--from-fit", str(f)])
    assert r.returncode == 1 and why in r.stderr, r.stderr


@pytest.mark.parametrize("args, code, why", [
    (["--set", "0.006", "0", "0", "0"], 2, "0 <= c < 0.005"),
    (["--set", "0.001", "0", "0"], 2, "expected 4 arguments"),
    (["--set", "0.001", "0", "0", "0", "--clear"], 2, "not allowed with"),
    (["--timeout", "0"], 2, "--timeout"),
    ([], 1, "no such device"),
])
def test_command_errors(tmp_path: Path, args: List[str], code: int, why: str) -> None:
    r = run_dwt(["friction", "--port", str(tmp_path / "ttyNONE"), *args])
    assert r.returncode == code and why in r.stderr, r.stderr
