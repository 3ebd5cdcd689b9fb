#!/usr/bin/env python3
"""`make bench-usb`: what the USB host stack costs, merged into bench/results.json.

  usb_flash_bytes, usb_ram_bytes  the firmware ELF minus the same firmware built without
                                  the USB files (firmware/usb_host.cpp, max3421e.cpp,
                                  joystick.cpp; firmware/usb_weak.cpp then links), so the
                                  HID parser and decoder they pull from lib/dwt count too
  step_start_jitter_us            spread of the TIMER1_COMPA-to-step-start latency in the
                                  simulated robot while the USB stack enumerates a joystick
                                  and polls it (simulator summary)"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import simrobot  # noqa: E402
from bench_sim import JOYSTICK, avr_size, write_results  # noqa: E402

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=simrobot.REPO)
    ap.add_argument("--out", type=Path, default=simrobot.REPO / "bench" / "results.json")
    args = ap.parse_args()
    elf = simrobot.find_elf()
    if elf is None or not simrobot.SIM.is_file():
        print("bench-usb: build the firmware and the simulator first (make firmware sim)",
              file=sys.stderr)
        return 1
    flash, ram = avr_size(elf)
    with tempfile.TemporaryDirectory(prefix="bench-usb-") as d:
        bare_flash, bare_ram = avr_size(simrobot.build_without_usb(args.repo, Path(d)))
        summary = Path(d) / "summary.json"
        subprocess.run([str(simrobot.SIM), "--elf", str(elf), "--duration", "5",
                        "--summary", str(summary), *JOYSTICK], cwd=args.repo, check=True,
                       capture_output=True, text=True)
        s = json.loads(summary.read_text())
    if not s["usb"].get("enumerated"):
        print("bench-usb: the simulated joystick did not enumerate", file=sys.stderr)
        return 1
    res = {
        "usb_flash_bytes": flash - bare_flash,
        "usb_ram_bytes": ram - bare_ram,
        "flash_bytes_without_usb": bare_flash,
        "ram_static_bytes_without_usb": bare_ram,
        "step_start_jitter_us": s["step_start_jitter_us"],
        "usb_task_cycles_max": s["usb_task_cycles"]["max"],
    }
    write_results(args.out, res,
                  f"ELF {elf}; {s['step_start_latency_cycles']['count']} step starts")
    return 0


if __name__ == "__main__":
    sys.exit(main())
