"""The simulator's memory over a long run: its probes (sim/stats.h) must not keep one value
per event. An encoder interrupt is an event ~40,000 times a second per channel at the
robot's top speed, so 4 bytes kept per edge grew a simulated hour of driving past 1 GB."""
from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import simrobot

RATE_HZ = 100_000  # --tick-test: both channels at this rate (sim/tick_test.h)


def peak_rss_kib(elf: Path, seconds: float) -> int:
    """The simulator's peak resident memory [KiB] over a --tick-test run of `seconds`: its
    VmHWM, read while it runs (a child's ru_maxrss would count the forked Python too)."""
    peak = 0
    with tempfile.TemporaryDirectory(prefix="dwt-sim-mem-") as d:
        with open(Path(d) / "stderr", "w+") as err:
            p = subprocess.Popen([str(simrobot.SIM), "--elf", str(elf), "--duration",
                                  f"{seconds:g}", "--tick-test", str(RATE_HZ),
                                  "--summary", str(Path(d) / "s.json")],
                                 stdout=subprocess.DEVNULL, stderr=err)
            status = Path(f"/proc/{p.pid}/status")
            while p.poll() is None:
                try:
                    for line in status.read_text().splitlines():
                        if line.startswith("VmHWM:"):
                            peak = max(peak, int(line.split()[1]))
                except (OSError, ValueError):
                    pass  # it has just exited
                time.sleep(0.02)
            err.seek(0)
            assert p.returncode == 0, err.read()
    return peak


def test_memory_does_not_grow_with_encoder_edges(elf: Path) -> None:
    short, long = 3.0, 11.0
    # The longer run has 8 s more of ticking: 2 channels x 100 kHz x 8 s = 1.6 million
    # encoder interrupts (and a USB-task call after nearly each, as the wake-up ends
    # loop()'s sleep). One uint32 kept per interrupt alone is 6.4 MB (6,250 KiB) more.
    edges = 2 * RATE_HZ * (long - short)
    kept_per_edge_kib = edges * 4 / 1024
    grown = peak_rss_kib(elf, long) - peak_rss_kib(elf, short)
    assert grown < kept_per_edge_kib / 4, (grown, kept_per_edge_kib)
