"""Telemetry is lossless at every control step, at 50 ms and at 5 ms (issue 3): the
heaviest step (parking under computed torque) logged through `dwt hil`, and every step
of the run must arrive, in order, with no frame the firmware had to drop, and no step may
overrun its period."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dwt import link
from dwt.csvlog import read_run

import simrobot

TX_OVERFLOW = next(bit for bit, name in link.FAULTS.items() if name == "tx-overflow")
OVERRUN = next(bit for bit, name in link.FAULTS.items() if name == "overrun")


@pytest.mark.parametrize("period_ms", [50, 5])
def test_every_step_arrives(elf: Path, period_ms: int, tmp_path: Path) -> None:
    csv = tmp_path / "run.csv"
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--trajectory", "parking",
                        "--controller", "computed-torque", "--period-ms", str(period_ms),
                        "--out", str(csv), "--elf", str(elf), "--simulator", str(simrobot.SIM)],
                       capture_output=True, text=True, cwd=simrobot.REPO, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    run = read_run(csv)
    seq, step = run["seq"].astype(int), run["step"].astype(int)
    # The run lasts 4 s plus its hold: at least that many steps, one frame each.
    assert len(step) >= 4.0 / (period_ms * 1e-3)
    assert np.all(np.diff(step) == 1), "a control step sent no frame"
    assert np.all(np.diff(seq) % 65536 == 1), "a sequence number was skipped"
    assert not np.any(run["faults"].astype(int) & TX_OVERFLOW), "the firmware dropped a frame"
    # Issue 3: the time base "must also run at 5 ms without overrun" (the heaviest step).
    assert not np.any(run["overruns"].astype(int)), "a control step overran its period"
    assert not np.any(run["faults"].astype(int) & OVERRUN), "the overrun fault was raised"


def test_a_port_nobody_has_open_keeps_only_a_few_frames(elf: Path) -> None:
    """The Uno's USB-serial chip drops what the Uno sends while no host has its port open
    (the host's driver reads only an open port). The simulator does the same beyond
    kUnheardBytes (1 KiB, sim/serial_link.cpp), plus at most that much in the pty's kernel
    buffer: a host that opens the port after the robot ran alone gets at most 2 KiB of old
    frames (17 of 120 bytes), then a gap, then the frames of now. It used to get all of
    them, up to the kernel's buffer and 64 KiB more, with gaps where those had
    overflowed. In real time (--realtime): frames the firmware sent between our read of
    the first one and our close, while the port was still open, reach the next host as
    well. Run as fast as it could, the simulator made many of them whenever this process
    was held off the CPU a moment (a loaded CI got 23 old frames where 19 are allowed);
    in real time 0.1 s of that is two frames. 3 s of wall time make 60 frames (7.2 KB),
    well over 2 KiB."""
    import time
    with simrobot.SimRobot(elf, ["--no-usb-chip", "--realtime"], duration=600) as robot:
        next(robot.frames(wall_timeout=30))
        robot.release()
        time.sleep(3.0)
        robot.reopen()
        got = robot.next_frames(60)
        summary = robot.stop()
    frame_bytes = link.TELEMETRY_SIZE + 4  # COBS code byte, CRC-16, the 0x00 delimiter
    seqs = [t.seq for t in got]
    gaps = [i for i in range(1, len(seqs)) if (seqs[i] - seqs[i - 1]) & 0xFFFF != 1]
    assert gaps, seqs  # the frames sent while nobody listened are gone
    old = gaps[0]
    # 2 KiB of them, and the one or two that came while we read the first.
    assert old <= 2048 // frame_bytes + 2, seqs[:old + 3]
    # The gap is what the simulator dropped: its count of those bytes, to the two frames
    # cut at its ends.
    missing = ((seqs[old] - seqs[old - 1]) & 0xFFFF) - 1
    assert abs(summary["serial"]["unheard"] - missing * frame_bytes) <= 2 * frame_bytes, \
        (summary["serial"], missing)
    # From the gap on, every frame: a host that has the port open loses nothing.
    assert all((seqs[i] - seqs[i - 1]) & 0xFFFF == 1 for i in range(old + 1, len(seqs)))
