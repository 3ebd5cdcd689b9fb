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
