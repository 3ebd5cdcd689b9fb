"""How far apart two runs of the same reference input are (the robot and a simulation of
it, say): RMS and max |difference| of the traces over the time both cover. Pure numpy."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Sequence, Tuple

import numpy as np
import numpy.typing as npt

from .csvlog import Run, time_axis

# The traces compared: (column, short name, unit). The path is compared as a distance.
TRACES: Sequence[Tuple[str, str, str]] = (
    ("v5_mps", "v5", "m/s"), ("w5_radps", "w5", "rad/s"),
    ("thd1_radps", "thd1", "rad/s"), ("thd2_radps", "thd2", "rad/s"),
    ("tau1_Nm", "tau1", "N m"), ("tau2_Nm", "tau2", "N m"), ("alpha_rad", "alpha", "rad"),
)
PATH_COLUMNS: Sequence[str] = ("x5_m", "y5_m")
NEEDED: Sequence[str] = (*(c for c, _, _ in TRACES), *PATH_COLUMNS)
TIME_SLACK = 1e-9  # relative: a time this close to the common span is in it


class CompareError(ValueError):
    """Two runs that cannot be compared (no common time, a column missing)."""


@dataclass(frozen=True)
class Difference:
    rms: float
    max: float
    unit: str


@dataclass(frozen=True)
class Comparison:
    overlap_s: float   # the time span both runs cover
    rows: int          # RUN's rows in it that were compared
    left_out: int      # RUN's rows in it left out for a NaN (in RUN, or OTHER's near it)
    # by short name ("v5", ...), and "path": the planet-carrier's distance, in mm
    differences: Dict[str, Difference]

    def summary(self, other_name: str) -> str:
        parts = [f"{name} RMS {d.rms:.3g} {d.unit} (max {d.max:.3g})"
                 for name, d in self.differences.items() if name != "path"]
        path = self.differences["path"]
        parts.append(f"path RMS {path.rms:.3g} mm (max {path.max:.3g} mm)")
        nan = f"; left out {self.left_out} rows with NaN" if self.left_out else ""
        return (f"compared with {other_name} over {self.overlap_s:.2f} s ({self.rows} rows): "
                + ", ".join(parts) + nan)


def _check_columns(run: Run) -> None:
    missing = [c for c in NEEDED if c not in run]
    if missing:
        raise CompareError(f"{run.path}: cannot compare without the columns "
                           f"{', '.join(missing)}")


def _difference(d: npt.NDArray[np.float64], unit: str) -> Difference:
    return Difference(float(np.sqrt(np.mean(d * d))), float(np.max(np.abs(d))), unit)


def compare(run: Run, other: Run) -> Comparison:
    """OTHER interpolated (linearly) onto RUN's time axis; RUN's rows outside the time
    both cover are left out, and so are rows with a NaN. Raises CompareError."""
    _check_columns(run)
    _check_columns(other)
    t_run, t_other = time_axis(run), time_axis(other)
    # A row without a time cannot be placed; one with a NaN value is still placed, so
    # that the NaN spreads to the rows of RUN beside it instead of being bridged over.
    placed = np.isfinite(t_other)
    t_other = t_other[placed]
    if t_other.size and np.any(np.diff(t_other) <= 0):
        raise CompareError(f"{other.path}: its time axis is not increasing, cannot "
                           "interpolate it")
    timed = t_run[np.isfinite(t_run)]
    for r, n in ((run, timed.size), (other, t_other.size)):
        if n < 2:
            raise CompareError(f"{r.path}: {n} row{'s' if n != 1 else ''} with a time, "
                               "2 needed to compare")
    start, end = max(timed.min(), t_other[0]), min(timed.max(), t_other[-1])
    if end <= start:
        raise CompareError(
            f"{run.path.name} ({timed.min():.3f}..{timed.max():.3f} s) and "
            f"{other.path.name} ({t_other[0]:.3f}..{t_other[-1]:.3f} s) do not overlap "
            "in time")
    # Times written with 10 digits (csvlog.write_array) and in full (CsvWriter) differ in
    # the last: a row at an end of the span is in it all the same (interp holds the end).
    slack = TIME_SLACK * max(1.0, abs(start), abs(end))
    inside = np.isfinite(t_run) & (t_run >= start - slack) & (t_run <= end + slack)
    t = t_run[inside]
    ours = {c: run[c][inside] for c in NEEDED}
    theirs = {c: np.interp(t, t_other, other[c][placed]) for c in NEEDED}
    finite = np.ones(t.size, dtype=bool)
    for c in NEEDED:
        finite &= np.isfinite(ours[c]) & np.isfinite(theirs[c])
    rows = int(finite.sum())
    if rows < 2:
        raise CompareError(f"{run.path.name} and {other.path.name} have {rows} common "
                           f"sample{'s' if rows != 1 else ''} (2 needed) over "
                           f"{start:.3f}..{end:.3f} s")
    diff: Dict[str, Difference] = {
        name: _difference(theirs[c][finite] - ours[c][finite], unit)
        for c, name, unit in TRACES}
    dx, dy = (theirs[c][finite] - ours[c][finite] for c in PATH_COLUMNS)
    diff["path"] = _difference(1000.0 * np.hypot(dx, dy), "mm")
    return Comparison(float(end - start), rows, int(t.size - rows), diff)
