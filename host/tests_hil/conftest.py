"""HIL tests: the firmware ELF in the simulated robot (build/dwt-robot-sim). The session
builds both (`make firmware sim`) and skips every test, saying why, only when the ELF
cannot be built; a simulator that does not build is a failure (make test-hil builds it)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # procwait
import simrobot  # noqa: E402


@pytest.fixture(scope="session")
def elf() -> Path:
    # DWT_HIL_ELF: test a given ELF (e.g. a trimmed build) with the simulator as built.
    given = os.environ.get("DWT_HIL_ELF")
    if given:
        if not simrobot.SIM.is_file():
            pytest.fail("build/dwt-robot-sim is missing (make sim)")
        return Path(given)
    ok, tail = simrobot.build()
    if not simrobot.SIM.is_file():
        pytest.fail(f"the simulator did not build (make sim):\n{tail}")
    elf = simrobot.find_elf()
    if not ok or elf is None:
        pytest.skip(f"the firmware ELF cannot be built (make firmware):\n{tail}")
    return elf
