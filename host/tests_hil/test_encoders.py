"""LS7184 clock counting: the firmware's count1/count2 against what the simulated chips
sent (--tick-test: both channels at the same rate, on the same cycle, up then down)."""
from __future__ import annotations

from pathlib import Path

import pytest

import simrobot


@pytest.mark.parametrize("phase_us", [0.0, 7.3, 19.1])
def test_counts_exact_at_100khz_both_channels(elf: Path, phase_us: float) -> None:
    # While the loop runs: a Manual command on every frame (serial RX, command staging,
    # the step in Manual), the tick train at three phases against the firmware's timers.
    r = simrobot.tick_test(elf, 100_000, phase_us=phase_us, traffic=True)
    s = r["summary"]
    assert s["tick_test"]["opened"], "the firmware never enabled INT0 and INT1"
    assert s["watchdog_resets"] == 0
    # ~32,000 counts each way: beyond int16, so the firmware's count extension is tested.
    assert min(r["sent_up"]) > 30_000
    assert r["seen_peak"] == r["sent_up"], r
    assert r["seen_final"] == r["sent_net"], r
    # The probe saw the ISRs (what they cost is `make bench`'s encoder_isr_cycles).
    assert s["encoder_isr_cycles"]["max"] > 0


def test_step_own_cycles_leave_out_the_encoder_interrupts(elf: Path) -> None:
    # Both channels tick at 100 kHz through every step inside the tick train, so a step
    # of t cycles holds 2 x 100 kHz x t / 16 MHz encoder interrupts (one more or less per
    # channel at its ends), each costing what the ISR probe measured for it (37 or 38
    # cycles: counting up and down differ by one). Without traffic no other ISR runs then.
    r = simrobot.tick_test(elf, 100_000)
    s = r["summary"]
    total, own = s["step_cycles"]["values"], s["step_own_cycles"]["values"]
    isr = s["encoder_isr_cycles"]
    cheapest = 4 + 4 + min(isr["int0"]["min"], isr["int1"]["min"])  # response + RETI
    dearest = isr["max"]
    assert len(total) == len(own) > 20
    ticked = 0
    for t, o in zip(total, own):
        assert 0 < o <= t
        nested = t - o
        if nested == 0:
            continue  # outside the tick train: its reversal pause and after its end
        ticked += 1
        edges = 2 * 100e3 * t / 16e6
        assert (edges - 2) * cheapest <= nested <= (edges + 2) * dearest, (t, o, edges)
    assert ticked >= 20, "the steps inside the tick train were not told apart"
