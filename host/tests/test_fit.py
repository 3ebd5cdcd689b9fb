"""`dwt fit`: motor R and K_emf from firmware logs (host/dwt/fit.py).

- synthetic logs computed here from the motor equation, noise-free (recovery to 1e-6)
  and with Gaussian current noise (within 3 standard errors);
- bad input: missing columns, empty file, too few usable samples (exit 1 with a message);
- end to end: `dwt hil` on the simulated robot with known non-default motor constants,
  then `dwt fit` on the logs (skipped when the simulator cannot be built)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import pytest

from conftest import HOST, run_dwt
from dwt import csvlog, fit, hil, model

REPO = HOST.parent
SIM = REPO / hil.SIM_BINARY
ELF = REPO / hil.FIRMWARE_ELF
BATTERY = 22.2


# ---- synthetic logs ----------------------------------------------------------------------

def synthetic_log(path: Path, r: Tuple[float, float], k: Tuple[float, float], n: int = 600,
                  noise_a: float = 0.0, seed: int = 1, idle_tail: int = 20,
                  clipped_row: Optional[int] = None, period: float = 0.01) -> None:
    """A firmware-log CSV computed here from the motor equation, with the conventions of
    fit.py's docstring: rotor speeds w_k at the step instants t_k (smooth) and linear in
    between, so the period of row k has the mean m_k = (w_{k-1} + w_k)/2, logged as wheel
    rates at the alpha of row k-1 (model.wheel_rates, the inverse of motor_speeds);
    row k's current |V_{k-1} - K w_k| / R (read at t_k under the previous row's pwm).
    pwm is 0 (brake) in some running rows; the last `idle_tail` rows are Idle (bridge
    asleep, zero current whatever the speed: must be ignored)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * period
    w = np.column_stack([400 * np.sin(2 * np.pi * t / 3.1) + 100 * np.sin(2 * np.pi * t / 0.7),
                         300 * np.cos(2 * np.pi * t / 2.3) - 150])         # rotor [rad/s]
    m = np.vstack([w[:1], 0.5 * (w[:-1] + w[1:])])
    alpha = 0.6 * np.sin(2 * np.pi * t / 5.0)
    g = model.params().gearhead
    thd = np.array([model.wheel_rates(alpha[max(j - 1, 0)], m[j] / g) for j in range(n)])
    pwm = np.round(np.column_stack([200 * np.sin(2 * np.pi * t / 1.7),
                                    180 * np.cos(2 * np.pi * t / 1.3)]) +
                   20 * rng.standard_normal((n, 2)))
    pwm = np.clip(pwm, -241, 241)
    pwm[50:60] = 0                       # brake while running
    state = np.ones(n)
    state[n - idle_tail:] = 0
    pwm[n - idle_tail:] = 0
    amps = np.zeros((n, 2))
    for j in range(2):
        amps[1:, j] = np.abs(pwm[:-1, j] / 255 * BATTERY - k[j] * w[1:, j]) / r[j]
    if noise_a > 0:
        amps = np.abs(amps + noise_a * rng.standard_normal((n, 2)))
    amps[state == 0] = 0.0               # asleep: no current, whatever the speed and V
    if clipped_row is not None:
        amps[clipped_row, 0] = 4.995     # ADC at full scale: must be ignored
    cols: Dict[str, np.ndarray] = {c: np.zeros(n) for c in
                                   (*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS)}
    cols.update(t_s=t, thd1_radps=thd[:, 0], thd2_radps=thd[:, 1], alpha_rad=alpha,
                seq=np.arange(n), step=np.arange(n) + 5, state=state, pwm1=pwm[:, 0],
                pwm2=pwm[:, 1], i1_A=amps[:, 0], i2_A=amps[:, 1])
    names = list(cols)
    csvlog.write_array(path, np.column_stack([cols[c] for c in names]), names)


R_TRUE, K_TRUE = (12.5, 9.0), (0.0231, 0.0305)


def test_logs_with_and_without_the_alpha_sensor_columns_fit_alike(tmp_path: Path) -> None:
    """synthetic_log writes the columns of schema 1 and 2 (up to usb_state); the same log
    with schema 3's alpha_angle and alpha_status appended fits to the same values."""
    old, new = tmp_path / "old.csv", tmp_path / "new.csv"
    synthetic_log(old, R_TRUE, K_TRUE)
    run = csvlog.read_run(old)
    assert not run.has_alpha_sensor and run.is_firmware_log
    data = np.column_stack([run.data, np.full(len(run.data), 777.0), np.ones(len(run.data))])
    csvlog.write_array(new, data, [*run.columns, *csvlog.ALPHA_SENSOR_COLUMNS])
    a = fit.fit_runs([old], battery=BATTERY, current_offset=0.0)
    b = fit.fit_runs([new], battery=BATTERY, current_offset=0.0)
    for ma, mb in zip(a.motors, b.motors):
        assert ma.resistance == pytest.approx(R_TRUE[ma.motor - 1], rel=1e-6)
        assert (ma.resistance, ma.k_emf, ma.samples) == (mb.resistance, mb.k_emf, mb.samples)
    r = run_dwt(["fit", str(old)])
    assert r.returncode == 0 and "R" in r.stdout, r.stderr


def test_noise_free_recovery(tmp_path: Path) -> None:
    log = tmp_path / "synthetic.csv"
    synthetic_log(log, R_TRUE, K_TRUE, clipped_row=200)
    res = fit.fit_runs([log], battery=BATTERY, current_offset=0.0)
    for m, mf in enumerate(res.motors):
        assert mf.resistance == pytest.approx(R_TRUE[m], rel=1e-6)
        assert mf.k_emf == pytest.approx(K_TRUE[m], rel=1e-6)
        assert mf.rms_residual < 1e-6
        assert mf.timing == "+0.00,before" and mf.other_side_fraction == 0.0
    # pairs of rows (j, j+1) with j >= 1 (row 0's speed needs row -1) whose voltages (rows
    # j-1, j) are known: rows 1..578 (the idle tail starts at 580), 578 pairs; the clipped
    # current of motor 1 takes two
    assert res.motors[1].samples == 578
    assert res.motors[0].samples == 576


def test_noisy_recovery_within_three_sigma(tmp_path: Path) -> None:
    log = tmp_path / "noisy.csv"
    sigma = 0.004  # [A], about one ADC LSB
    synthetic_log(log, R_TRUE, K_TRUE, n=1500, noise_a=sigma, seed=7)
    res = fit.fit_runs([log], battery=BATTERY, current_offset=0.0)
    for m, mf in enumerate(res.motors):
        assert abs(mf.resistance - R_TRUE[m]) < 3 * mf.se_resistance, mf
        assert abs(mf.k_emf - K_TRUE[m]) < 3 * mf.se_k_emf, mf
        # an equation averages two samples: its residual is R x the current noise / sqrt 2
        assert mf.rms_residual == pytest.approx(R_TRUE[m] * sigma / np.sqrt(2), rel=0.1)
        assert mf.samples > 0.99 * (1500 - 22)  # the trimming leaves Gaussian noise alone


def test_cli_table_and_json(tmp_path: Path) -> None:
    log, copy, out = tmp_path / "s.csv", tmp_path / "s2.csv", tmp_path / "fit.json"
    synthetic_log(log, R_TRUE, K_TRUE)
    shutil.copyfile(log, copy)  # two runs of the same robot (one file twice is refused)
    r = run_dwt(["fit", str(log), str(copy), "--current-offset", "0", "--json", str(out)])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].split()[0] == "motor" and lines[1].split()[0] == "1"
    assert lines[3].startswith("params")
    fitted = json.loads(out.read_text())["motors"]
    mean_r = sum(m["resistance"] for m in fitted) / 2
    to_use = next(ln for ln in lines if ln.startswith("to use them:"))  # after the tables
    assert f"resistance = real({mean_r:.4g})" in to_use and to_use.endswith("flash again")
    data = json.loads(out.read_text())
    assert [m["motor"] for m in data["motors"]] == [1, 2]
    assert data["motors"][1]["k_emf"] == pytest.approx(K_TRUE[1], rel=1e-6)
    assert data["motors"][1]["samples"] == 2 * 578          # both files, never paired
    assert data["defaults"]["resistance"] > 0 and data["battery_V"] == BATTERY


@pytest.mark.parametrize("second", ["same", "dot", "link"])
def test_one_log_named_twice_is_refused(tmp_path: Path, second: str) -> None:
    """Its rows would count double: the fit would weight that run twice without a word."""
    log, out = tmp_path / "s.csv", tmp_path / "fit.json"
    synthetic_log(log, R_TRUE, K_TRUE)
    other = {"same": log, "dot": tmp_path / "." / "s.csv", "link": tmp_path / "l.csv"}[second]
    if second == "link":
        other.symlink_to(log)
    r = run_dwt(["fit", str(log), str(other), "--json", str(out)])
    assert r.returncode == 2, r.stderr
    assert "the same log given twice" in r.stderr and "count double" in r.stderr
    assert "Traceback" not in r.stderr and not out.exists() and r.stdout == ""


def test_a_json_write_that_fails_keeps_the_earlier_fit(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """A write that fails part-way (a full disk: the file opened and truncated, then
    ENOSPC) must leave the fit.json from before as it was."""
    from dwt.cli import main
    log, out = tmp_path / "s.csv", tmp_path / "fit.json"
    synthetic_log(log, R_TRUE, K_TRUE)
    out.write_text('{"earlier": true}\n')
    real_write_text = Path.write_text

    def full_disk(self: Path, data: str, *a: object, **kw: object) -> int:
        if self.suffix == ".json":
            real_write_text(self, "")  # opened for writing: truncated
            raise OSError(28, "No space left on device", str(self))
        return real_write_text(self, data, *a, **kw)

    monkeypatch.setattr(Path, "write_text", full_disk)
    rc = main(["fit", str(log), "--current-offset", "0", "--json", str(out)])
    monkeypatch.undo()
    assert rc == 1  # the CLI's error for an OSError
    assert json.loads(out.read_text()) == {"earlier": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.json", "s.csv"]  # no leftovers


# ---- bad input ---------------------------------------------------------------------------

def test_missing_columns_is_exit_1(tmp_path: Path) -> None:
    log = tmp_path / "sim.csv"   # a `dwt sim` CSV: the 20 columns, no firmware columns
    csvlog.write_array(log, np.zeros((5, len(csvlog.COLUMNS))))
    r = run_dwt(["fit", str(log)])
    assert r.returncode == 1
    assert "missing columns" in r.stderr and "pwm1" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("text", ["", ",".join([*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS])])
def test_empty_file_is_exit_1(tmp_path: Path, text: str) -> None:
    log = tmp_path / "empty.csv"
    log.write_text(text + ("\n" if text else ""))
    r = run_dwt(["fit", str(log)])
    assert r.returncode == 1 and "error" in r.stderr and "Traceback" not in r.stderr
    assert ("empty" in r.stderr) if not text else ("usable samples" in r.stderr)


def test_too_few_usable_samples_is_exit_1(tmp_path: Path) -> None:
    log = tmp_path / "idle.csv"
    synthetic_log(log, R_TRUE, K_TRUE, n=100, idle_tail=95)   # 5 running rows
    r = run_dwt(["fit", str(log)])
    assert r.returncode == 1 and "usable samples" in r.stderr, r.stderr


def test_bad_timing_is_a_usage_error(tmp_path: Path) -> None:
    log = tmp_path / "s.csv"
    synthetic_log(log, R_TRUE, K_TRUE, n=100)
    for spec in (["--timing", "0,sideways"], ["--timing", "1.5,before"],
                 ["--timing", "0,before"] * 3):
        r = run_dwt(["fit", str(log), *spec])
        assert r.returncode == 2 and "--timing" in r.stderr, r.stderr


def test_missing_file_is_exit_1(tmp_path: Path) -> None:
    r = run_dwt(["fit", str(tmp_path / "nope.csv")])
    assert r.returncode == 1 and "Traceback" not in r.stderr


# ---- the simulated robot -------------------------------------------------------------------

# Known, non-default constants (params.h: R 16 ohm, K 0.019).
SIM_R, SIM_K = 12.0, 0.023
# Tolerances, from the error budget of these runs (10 ms period, currents 20-150 mA):
# - the current reading: truncated twice (10-bit ADC, 4.88 mA per LSB, then whole mA) and
#   scaled by simavr with 1023/5000 where the firmware assumes 1024/5000 (0.1 %). fit.py
#   adds the mean truncation back, which leaves a uniform +-2.4 mA (sigma 1.4 mA, x R =
#   17 mV: the RMS residual seen), but is exact only on average: with one LSB 3-25 % of
#   a reading, the correction's leftover is worth a few tenths of a percent of R;
# - the reading instant: the sim samples the ADC's input 1.5 ADC clocks after each
#   conversion starts (sim/adc_hold.h), motor 1 at the previous step's second poll, motor
#   2 at t_j; the default Timing says so (fit.firmware_timings, from step_cycles). A
#   Timing off by 0.2 period trades off against R (fit.py docstring): 1.5 % on motor 2
#   with the simulator that converted at the ADCL read and offset 0; here, told the old
#   simulator's timing (motor 1 at t_j, motor 2 0.2 period late), motor 2 came 1.5 % low;
# - no inductance in the sim: the current follows the voltage at once, as assumed.
# K is fixed by the speed range (V up to ~15 V against ~20 mV noise): within 0.15 %.
# Hence R within 1 % (0.3 % seen), K within 0.5 %.
R_TOL, K_TOL = 0.01, 0.005


@pytest.fixture(scope="module")
def simulator() -> None:
    if os.environ.get("DWT_SKIP_HIL") == "1":
        pytest.skip("DWT_SKIP_HIL=1")
    if not (SIM.is_file() and ELF.is_file()):
        try:
            res = subprocess.run(["make", "firmware", "sim"], cwd=REPO, capture_output=True,
                                 text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as e:
            pytest.skip(f"cannot build the simulator (make firmware sim): {e}")
        if res.returncode != 0 or not (SIM.is_file() and ELF.is_file()):
            pytest.skip("cannot build the simulator (make firmware sim): "
                        + (res.stderr.strip().splitlines() or ["failed"])[-1])


def hil_log(tmp_path: Path, trajectory: str, extra: Sequence[str] = ()) -> Path:
    out = tmp_path / f"{trajectory}.csv"
    sim_args = ["--motor-resistance", str(SIM_R), "--motor-k-tau", str(SIM_K), *extra]
    r = run_dwt(["hil", "--trajectory", trajectory, "--period-ms", "10", "--out", str(out),
                 "--repo", str(REPO), "--timeout", "40", *[f"--sim-arg={a}" for a in sim_args]],
                timeout=50)
    assert r.returncode == 0, r.stderr
    return out


def test_fit_recovers_the_simulated_motor_constants(tmp_path: Path, simulator: None) -> None:
    # parking: large accelerations (current); circle with friction: steady currents
    logs = [hil_log(tmp_path, "parking"),
            hil_log(tmp_path, "circle", ["--motor-viscous", "2e-6", "--motor-coulomb", "5e-4"])]
    out = tmp_path / "fit.json"
    r = run_dwt(["fit", *map(str, logs), "--json", str(out)])
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    for m in json.loads(out.read_text())["motors"]:
        assert m["resistance"] == pytest.approx(SIM_R, rel=R_TOL), m
        assert m["k_emf"] == pytest.approx(SIM_K, rel=K_TOL), m
        assert m["samples"] > 1200 and m["rms_residual"] < 0.05   # [V]: ~ R x 1.4 mA
    # the same Timing given (--timing overrides it) fits the same; the default's one
    timings = [m["timing"] for m in json.loads(out.read_text())["motors"]]
    assert timings == ["-1+d,before", "+0.00,before"]
    first = out.read_text()
    r = run_dwt(["fit", *map(str, logs), "--timing=-1+d,before", "--timing", "0,before",
                 "--json", str(out)])
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["motors"] == json.loads(first)["motors"]


# A filtered current sense (sim --sense-model filtered: reading = duty x |i|, fit.py
# SENSE_MODELS). |i| = reading / duty divides the reading's error by the duty: the +-2.4 mA
# left after the truncation correction becomes up to +-24 mA at the 10 % duty floor, and
# the correction's leftover bias (a few tenths of a percent of R above) grows by as much
# as 1 / duty. Hence R within 10 %; K, fixed by the speed range as above, within 1 %.
R_TOL_FILTERED, K_TOL_FILTERED = 0.10, 0.01


def test_fit_undoes_a_filtered_current_sense(tmp_path: Path, simulator: None) -> None:
    extra = ["--sense-model", "filtered"]
    logs = [hil_log(tmp_path, "parking", extra),
            hil_log(tmp_path, "circle", ["--motor-viscous", "2e-6", "--motor-coulomb", "5e-4",
                                         *extra])]
    out = tmp_path / "fit.json"
    r = run_dwt(["fit", *map(str, logs), "--sense", "filtered", "--json", str(out)])
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    for m in json.loads(out.read_text())["motors"]:
        assert m["sense"] == "filtered", m
        assert m["resistance"] == pytest.approx(SIM_R, rel=R_TOL_FILTERED), m
        assert m["k_emf"] == pytest.approx(SIM_K, rel=K_TOL_FILTERED), m
    # The default model on the same logs is far off: the option is what makes them usable.
    r = run_dwt(["fit", *map(str, logs), "--json", str(out)])
    assert r.returncode == 0, r.stderr
    for m in json.loads(out.read_text())["motors"]:
        assert m["sense"] == "instant" and abs(m["resistance"] / SIM_R - 1) > R_TOL_FILTERED, m
