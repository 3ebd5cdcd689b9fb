"""The chip's interrupt timing on the simulated chip (sim/interrupt_delay.h): after SEI and
after RETI the ATmega328P runs exactly one more instruction before it serves a pending
interrupt (datasheet §7.7; instruction set manual, SEI and RETI). simavr 1.6 alone runs
two, which delayed every interrupt kept waiting and lost encoder counts in the tick test
that the chip would not lose. And an interrupt that wakes the chip from sleep responds
four cycles later than one that comes while it runs (§7.7.1), which simavr alone does not
charge; the firmware sleeps between interrupts (firmware/main.cpp). The program is
sim/checks/interrupt_timing.cpp."""
from __future__ import annotations

import functools
from pathlib import Path

import simrobot

ELF = simrobot.REPO / ".pio" / "build" / "sim_checks" / "firmware.elf"


@functools.lru_cache(maxsize=None)  # one run of the program answers both tests
def _lines() -> tuple:
    with simrobot.SimRobot(simrobot.make_elf("sim-checks-elf", ELF), ["--no-usb-chip"], duration=5) as robot:
        return tuple(robot.text_lines(wall_timeout=60))


def test_one_instruction_runs_after_sei_and_after_reti(elf: Path) -> None:
    # `sei; inc r16; inc r17; inc r17` with INT0 pending: the first entry sees r16 = 1 and
    # r17 = 0 (only the instruction after SEI ran); it makes INT0 pending again, and after
    # its RETI one instruction (inc r17) runs before the second entry: r16 = 1, r17 = 1.
    assert _lines()[0] == "1 0 1 1"


def test_an_interrupt_that_wakes_the_chip_responds_four_cycles_later(elf: Path) -> None:
    # Timer1's compare interrupt, entered from NOPs and then from idle sleep: the ISR's
    # TCNT1L reading at its first instruction counts the cycles since the match.
    awake, asleep = (int(v) for v in _lines()[1].split())
    assert 0 < awake < 200  # read after the match (CTC restarts at 0), before the next
    assert asleep - awake == 4
