#!/usr/bin/env python3
"""`make bench-stages`: cycles of the control step's library stages on the AVR, printed as
a table and written to bench/stages.json.

The program bench/stages/main.cpp (`pio run -e bench_stages`: the firmware's flags) runs
the firmware's loop (FixedControlLoop) through each reference input under each controller
mode at 50 ms, on a robot that follows the desired wheel rates exactly, and times each
step whole (`loop_step`) and each stage the step ran alone, on the same inputs, with
Timer1 at the CPU clock. It runs here in the simulator, whose cycles are exact; it prints
the same lines on a real Uno.

  loop_step       BasicControlLoop::step: measurement, dead reckoning, reference, laws
                  (the firmware's step adds its glue: counts, monitor, telemetry, PWM)
  trajectory_at   Trajectory::at (with the derivative for feedforward and computed torque)
  torque_law      torque_law (computed torque: with the Coriolis term)
  wheel_rates     MotorMap::wheel_rates (the alpha-aware solve)
  motor_speeds    MotorMap::motor_speeds (the step runs it twice)
  carrier_step    carrier_step, the fine chord (dead reckoning)
  sincos_table    sincos_table (the step's trigonometry)
  voltage_law     VoltageLaw::step with both motors' friction_torque (compensation set)"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Dict, List

sys.path.insert(0, str(Path(__file__).resolve().parent))
import simrobot  # noqa: E402

ELF = simrobot.REPO / ".pio" / "build" / "bench_stages" / "firmware.elf"
KINDS = {1: "step", 2: "straight", 3: "rotation", 4: "circle", 5: "parking"}
MODES = {0: "paper", 1: "feedforward", 2: "computed-torque"}


def parse(lines: List[str]) -> Dict[str, Dict[tuple, List[int]]]:
    """{stage: {(kind, mode): [cycles per step]}}; a 0 is a stage the step did not run."""
    if not lines or not lines[0].startswith("stages "):
        raise RuntimeError("bench-stages: the program's first line is not `stages ...`")
    names = lines[0].split()[1:]
    out: Dict[str, Dict[tuple, List[int]]] = {n: {} for n in names}
    for line in lines[1:]:
        v = [int(x) for x in line.split()]
        if len(v) != 2 + len(names):
            raise RuntimeError(f"bench-stages: malformed line {line!r}")
        for name, c in zip(names, v[2:]):
            if c:
                out[name].setdefault((v[0], v[1]), []).append(c)
    return out


def stats(values: List[int]) -> Dict[str, int]:
    return {"median": int(statistics.median(values)), "max": max(values), "steps": len(values)}


def measure(elf: Path = ELF) -> Dict[str, Dict[tuple, List[int]]]:
    """Runs the program in the simulator; parse()'s result."""
    with simrobot.SimRobot(elf, ["--no-usb-chip"], duration=120) as robot:
        return parse(robot.text_lines(wall_timeout=300))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elf", type=Path, default=ELF)
    ap.add_argument("--out", type=Path, default=simrobot.REPO / "bench" / "stages.json")
    args = ap.parse_args()
    if not args.elf.is_file():
        print(f"bench-stages: no {args.elf} (make bench-stages-elf)", file=sys.stderr)
        return 1
    data = measure(args.elf)
    missing = [f"{KINDS[k]} {MODES[m]}" for k in KINDS for m in MODES
               if (k, m) not in data.get("loop_step", {})]
    if missing:
        print(f"bench-stages: no steps of {', '.join(missing)}", file=sys.stderr)
        return 1

    res: Dict[str, Dict] = {}
    w = max(len(n) for n in data)
    print(f"{'stage':<{w}}  {'median':>7}  {'max':>7}  (cycles, every step of 5 inputs x 3 modes)")
    for name, runs in data.items():
        allv = [c for v in runs.values() for c in v]
        res[name] = {"all": stats(allv),
                     "runs": {f"{KINDS[k]} {MODES[m]}": stats(v)
                              for (k, m), v in sorted(runs.items())}}
        print(f"{name:<{w}}  {res[name]['all']['median']:>7}  {res[name]['all']['max']:>7}")
    print()
    print(f"{'input, mode':<26}  {'loop_step':>15}  {'trajectory_at':>15}  {'torque_law':>15}")
    print(f"{'':<26}  {'median    max':>15}  {'median    max':>15}  {'median    max':>15}")
    for key in res["loop_step"]["runs"]:
        cells = []
        for stage in ("loop_step", "trajectory_at", "torque_law"):
            s = res[stage]["runs"].get(key)
            cells.append(f"{s['median']:>7} {s['max']:>7}" if s else f"{'-':>15}")
        print(f"{key:<26}  " + "  ".join(cells))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
    print(f"(ELF {args.elf}; written to {args.out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
