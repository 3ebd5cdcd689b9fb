"""The stage benchmark's program (bench/stages/main.cpp, `make bench-stages`) on the
simulated AVR: it must run every reference input to its end under every law and time what
it says it times. Its figures are not asserted: benchmarks measure, tests check."""
from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Dict, List

import pytest

import bench_stages
import simrobot

PERIOD = 0.05      # s, the program's
HOLD_MAX = 2.0     # s, the loop's longest Hold phase (control_loop.h, kHoldMaxTime)
MODES = (0, 1, 2)  # Paper, Feedforward, ComputedTorque


def poly4567_duration(amplitude: float, v_max: float, a_max: float) -> float:
    """Shortest T of the 4-5-6-7 law: max s' = 35/16, max s'' = 84 sqrt(5)/25 (App. B)."""
    return max(35 / 16 * amplitude / v_max,
               math.sqrt(84 * math.sqrt(5) / 25 * amplitude / a_max))


# T of each input from the report's Appendix B parameters (B.1-B.5), by TrajectoryKind.
DURATIONS = {
    1: 2.0 / 1.0,                                         # step: 2 m at 1 m/s
    2: poly4567_duration(2.0, 1.0, 3.0),                  # straight
    3: poly4567_duration(2 * math.pi, 5.0, 10.0),         # rotation
    4: poly4567_duration(2 * math.pi * 0.5, 0.8, 3.0),    # circle, R 0.5 m (arc length)
    5: 4.0,                                               # parking
}


@pytest.fixture(scope="module")
def stages(elf: Path) -> Dict[str, Dict[tuple, List[int]]]:
    return bench_stages.measure(simrobot.make_elf("bench-stages-elf", bench_stages.ELF))


def test_every_input_runs_to_its_end_under_every_law(stages) -> None:
    for kind, duration in DURATIONS.items():
        for mode in MODES:
            steps = len(stages["loop_step"][(kind, mode)])
            # State Trajectory: the input (t = 0 .. T) and a Hold phase of at most 2 s.
            assert math.floor(duration / PERIOD) <= steps <= \
                math.ceil((duration + HOLD_MAX) / PERIOD) + 1, (kind, mode, steps)


def test_the_reference_is_timed_only_while_the_input_runs(stages) -> None:
    for kind, duration in DURATIONS.items():
        for mode in MODES:
            timed = len(stages["trajectory_at"][(kind, mode)])
            # t = k T_s for k = 0, 1, ... while t <= T (float t: one step either way).
            assert abs(timed - (math.floor(duration / PERIOD) + 1)) <= 1, (kind, mode, timed)


def test_the_whole_step_costs_more_than_its_stages(stages) -> None:
    # Each stage is timed alone on the inputs the step gave it; the step runs them all
    # and more (the reference pose, the copies), so a timing that wrapped or missed work
    # would break this.
    parts = ("trajectory_at", "torque_law", "voltage_law", "carrier_step", "wheel_rates")
    for key, whole in stages["loop_step"].items():
        summed = sum(statistics.median(stages[p][key]) for p in parts)
        assert statistics.median(whole) > summed, (key, statistics.median(whole), summed)
