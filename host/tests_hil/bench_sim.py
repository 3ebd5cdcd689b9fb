#!/usr/bin/env python3
"""`make bench-sim`: figures of the firmware measured in the simulated robot, merged into
bench/results.json (other benches keep their keys) and printed as a table.

  flash_bytes, ram_static_bytes   avr-size of the ELF (text + data, data + bss)
  stack_peak_bytes                highest painted-stack mark over every run below and two
                                  joystick runs (the USB stack enumerating and polling)
  step_cycles_median / _max       control-step cycles (GPIOR0 marker) over the steps of
                                  the five trajectories x three controller modes
                                  (state Trajectory only)
  step_own_cycles_median / _max   the same steps without the interrupts nested in them
                                  (the encoders' grow with the speed): the step's own work
  encoder_isr_cycles              max cycles one encoder interrupt costs (response + ISR
                                  + RETI) during a 100 kHz tick test
  max_lossless_tick_hz            highest --tick-test rate (both channels, same cycle)
                                  up to which the firmware's counts equal the counts
                                  sent at every rate tried: from 100 kHz up in 2 kHz
                                  steps, each at three phases of the tick train, with a
                                  Manual command on every frame (serial RX and command
                                  handling running); lossless is not monotonic in the
                                  rate, so a bisection would report lucky rates
  hil_realtime_factor             simulated / wall seconds of a `dwt hil` circle run
  watchdog_feed_max_us            longest interval between two WDRs over every run above
                                  but the tick tests (50 ms: its time-out is 64 ms typical)
  watchdog_feed_max_ratio         longest interval between two WDRs over the time-out in
                                  force, over the runs above and parking and the circle
                                  under computed torque at 5 ms (time-out 32 ms)
  watchdog_feed_late_max_us       most a WDR-to-WDR interval exceeded the control period
                                  in those runs (firmware/watchdog.cpp allows 6 ms)"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import simrobot  # noqa: E402

KINDS = ("step", "straight", "rotation", "circle", "parking")
JOYSTICK_DESC = "test/data/joystick/freedom24-synthetic.hex"
JOYSTICK_SCRIPT = "test/data/joystick/forward_button1.txt"
PARK_SCRIPT = "test/data/joystick/park_button10.txt"
JOYSTICK = ("--joystick-descriptor", JOYSTICK_DESC, "--joystick-script", JOYSTICK_SCRIPT)
TICK_PHASES_US = (0.0, 7.3, 19.1)  # not multiples of the 4 us timer tick or of each other
MODES = ("paper", "feedforward", "computed-torque")
STATE_TRAJECTORY = 1


def avr_size(elf: Path) -> tuple:
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    text, data = sec.get(".text", 0), sec.get(".data", 0)
    bss = sec.get(".bss", 0) + sec.get(".noinit", 0)
    return text + data, data + bss


def write_results(out: Path, res: dict, note: str) -> None:
    """Merges res into the JSON file out (other benches keep their keys) and prints it."""
    merged = {}
    if out.is_file():
        try:
            merged = json.loads(out.read_text())
        except json.JSONDecodeError:
            merged = {}
    merged.update(res)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
    w = max(len(k) for k in res)
    print(f"{'measure':<{w}}  value")
    for k, v in res.items():
        print(f"{k:<{w}}  {v:g}" if isinstance(v, float) else f"{k:<{w}}  {v}")
    print(f"({note}; written to {out})")


def hil_run(elf: Path, kind: str, mode: str, tmp: Path, period_ms: int = 50) -> dict:
    csv = tmp / f"{kind}-{mode}-{period_ms}.csv"
    summ = tmp / f"{kind}-{mode}-{period_ms}.json"
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--trajectory", kind,
                        "--controller", mode, "--period-ms", str(period_ms), "--out", str(csv),
                        "--elf", str(elf), "--simulator", str(simrobot.SIM),
                        "--sim-arg=--summary", f"--sim-arg={summ}"],
                       capture_output=True, text=True, cwd=simrobot.REPO, timeout=900)
    if r.returncode != 0:
        raise RuntimeError(f"dwt hil {kind} {mode} failed: {r.stderr[-800:]}")
    s = json.loads(summ.read_text())
    from dwt.csvlog import read_run
    run = read_run(csv)
    steps = [int(st) for st, state in zip(run["step"], run["state"])
             if int(state) == STATE_TRAJECTORY]

    def picked(key: str) -> list:
        values = s[key].get("values", [])
        return [values[k] for k in steps if k < len(values)]

    return {"summary": s, "step_cycles": picked("step_cycles"),
            "step_own_cycles": picked("step_own_cycles")}


def lossless_at(elf: Path, hz: float) -> bool:
    return all(simrobot.tick_test(elf, hz, phase_us=p, traffic=True)["lossless"]
               for p in TICK_PHASES_US)


def max_lossless(elf: Path, start: float = 100e3, step: float = 2e3,
                 top: float = 400e3) -> int:
    """The last rate of an upward scan from `start` before the first loss (below `start`:
    a downward scan to the first rate without loss, 0 if none)."""
    if not lossless_at(elf, start):
        hz = start - step
        while hz > 0 and not lossless_at(elf, hz):
            hz -= step
        return int(max(hz, 0.0))
    hz = start
    while hz + step <= top and lossless_at(elf, hz + step):
        hz += step
    return int(hz)


def joystick_runs(elf: Path, tmp: Path) -> list:
    """Summaries of runs with the joystick enumerating and driving: the stick (Manual), and
    button 10's parking input (USB polling during the longest control steps)."""
    out = []
    for name, script, seconds in (("drive", JOYSTICK_SCRIPT, 5), ("park", PARK_SCRIPT, 6.5)):
        summary = tmp / f"joystick-{name}.json"
        subprocess.run([str(simrobot.SIM), "--elf", str(elf), "--duration", f"{seconds:g}",
                        "--summary", str(summary), *JOYSTICK[:2], "--joystick-script",
                        script], cwd=simrobot.REPO, check=True,
                       capture_output=True, text=True)
        out.append(json.loads(summary.read_text()))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=simrobot.REPO)
    ap.add_argument("--out", type=Path, default=simrobot.REPO / "bench" / "results.json")
    ap.add_argument("--elf", type=Path, default=None)
    args = ap.parse_args()
    elf = args.elf or simrobot.find_elf()
    if elf is None:
        print("bench-sim: no firmware ELF (make firmware)", file=sys.stderr)
        return 1

    flash, ram = avr_size(elf)
    stack = 0
    feed = ratio = late = 0.0

    def watched(summ: dict) -> None:
        nonlocal ratio, late
        ratio = max(ratio, summ["watchdog_feed_max_ratio"])
        late = max(late, summ["watchdog_feed_late_max_us"])
    cycles, own = [], []
    rtf = 0.0
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as d:
        for kind in KINDS:
            for mode in MODES:
                r = hil_run(elf, kind, mode, Path(d))
                stack = max(stack, r["summary"]["stack_peak_bytes"])
                feed = max(feed, r["summary"]["watchdog_feed_max_us"])
                watched(r["summary"])
                cycles += r["step_cycles"]
                own += r["step_own_cycles"]
                if kind == "circle" and mode == "paper":
                    s = r["summary"]
                    rtf = s["sim_seconds"] / s["wall_seconds"] if s["wall_seconds"] else 0.0
        for summ in joystick_runs(elf, Path(d)):
            stack = max(stack, summ["stack_peak_bytes"])
            feed = max(feed, summ["watchdog_feed_max_us"])
            watched(summ)
        for kind in ("parking", "circle"):
            r = hil_run(elf, kind, "computed-torque", Path(d), period_ms=5)
            stack = max(stack, r["summary"]["stack_peak_bytes"])
            watched(r["summary"])
    tick = simrobot.tick_test(elf, 100e3)
    stack = max(stack, tick["summary"]["stack_peak_bytes"])
    isr = tick["summary"]["encoder_isr_cycles"]["max"]
    tick_max = max_lossless(elf)

    res = {
        "flash_bytes": flash,
        "ram_static_bytes": ram,
        "stack_peak_bytes": stack,
        "step_cycles_median": int(statistics.median(cycles)) if cycles else 0,
        "step_cycles_max": max(cycles) if cycles else 0,
        "step_own_cycles_median": int(statistics.median(own)) if own else 0,
        "step_own_cycles_max": max(own) if own else 0,
        "encoder_isr_cycles": isr,
        "max_lossless_tick_hz": tick_max,
        "hil_realtime_factor": round(rtf, 3),
        "watchdog_feed_max_us": round(feed, 1),
        "watchdog_feed_max_ratio": round(ratio, 3),
        "watchdog_feed_late_max_us": round(late, 1),
    }
    write_results(args.out, res, f"ELF {elf}; {len(cycles)} control steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
