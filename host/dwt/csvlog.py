"""The CSV schema of docs/design.md (host logs and simulations), reading and writing."""
from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, TextIO, Union

import numpy as np
import numpy.typing as npt

# The first 20 columns, exactly as in docs/design.md.
COLUMNS: Sequence[str] = (
    "t_s", "v5_ref_mps", "v5_mps", "w5_ref_radps", "w5_radps", "thd1_ref_radps", "thd1_radps",
    "thd2_ref_radps", "thd2_radps", "x5_ref_m", "y5_ref_m", "x5_m", "y5_m", "th5_rad",
    "alpha_rad", "x6_m", "y6_m", "th6_rad", "tau1_Nm", "tau2_Nm",
)
# Firmware logs append these.
FIRMWARE_COLUMNS: Sequence[str] = (
    "seq", "step", "state", "mode", "kind", "faults", "overruns", "step_cycles", "count1",
    "count2", "i1_A", "i2_A", "vtau1_V", "vtau2_V", "vemf1_V", "vemf2_V", "vf1_V", "vf2_V",
    "pwm1", "pwm2", "joy_buttons", "joy_x", "joy_y", "usb_state",
)
# Then, in logs of telemetry schema 3 on, the alpha sensor's reading: its angle (0..16383,
# 16384 a turn) and its status (0 off, 1 reading, 2 error). Logs written before have
# neither and are firmware logs all the same (Run.is_firmware_log).
ALPHA_SENSOR_COLUMNS: Sequence[str] = ("alpha_angle", "alpha_status")

Number = Union[int, float]


def _fmt(v: Number) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v)) if math.isfinite(v) else str(float(v))


class CsvWriter:
    """Row-at-a-time writer; flushes every `flush_every` rows so a crash loses little.
    lazy: the file is created with the first row, so a run that logs nothing leaves a
    file already at `path` (an earlier log, say) as it was."""

    def __init__(self, path: Union[str, Path], columns: Sequence[str],
                 flush_every: int = 1, lazy: bool = False) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        self._f: Optional[TextIO] = None
        self._flush_every = max(1, flush_every)
        self.rows = 0
        if not lazy:
            self._open()

    def _open(self) -> TextIO:
        f = open(self.path, "w", newline="", encoding="ascii")
        f.write(",".join(self.columns) + "\n")
        self._f = f
        return f

    def write(self, row: Sequence[Number]) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"row of {len(row)} values for {len(self.columns)} columns")
        f = self._f if self._f is not None else self._open()
        f.write(",".join(_fmt(v) for v in row) + "\n")
        self.rows += 1
        if self.rows % self._flush_every == 0:
            f.flush()

    def close(self) -> None:
        if self._f is not None and not self._f.closed:
            self._f.flush()
            self._f.close()

    def __enter__(self) -> "CsvWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_array(path: Union[str, Path], data: npt.NDArray[np.float64],
                columns: Sequence[str] = COLUMNS) -> None:
    """Writes a (rows, len(columns)) array with a header line."""
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise ValueError(f"data of shape {data.shape} for {len(columns)} columns")
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", fmt="%.10g")
    with replacing(path) as tmp, open(tmp, "w", newline="", encoding="ascii") as f:
        f.write(",".join(columns) + "\n")
        f.write(buf.getvalue())


@contextlib.contextmanager
def replacing(path: Union[str, Path]) -> Iterator[Path]:
    """A temporary path beside `path` that replaces it when the block succeeds; on an error
    (a full disk, say) it is removed and `path` stays as it was. A `path` that exists and is
    not a regular file (/dev/null, /dev/stdout, a FIFO) is written to, not replaced: the
    temporary file is then in the system's temporary directory, copied into it at the end."""
    dest = Path(path)
    if dest.exists() and not dest.is_file() and not dest.is_dir():
        with tempfile.TemporaryDirectory(prefix="dwt-") as d:
            tmp = Path(d) / f"out{dest.suffix}"
            yield tmp
            with open(tmp, "rb") as src, open(dest, "wb") as out:
                shutil.copyfileobj(src, out)
        return
    # The suffix stays last: what writes it may go by the extension (savefig does).
    tmp = dest.with_name(f".{dest.stem}.{os.getpid()}.tmp{dest.suffix}")
    try:
        yield tmp
        os.replace(tmp, dest)
    except OSError as e:
        if e.filename is not None and Path(e.filename) == tmp:  # name the file meant
            raise OSError(e.errno, e.strerror, str(dest)) from None
        raise
    finally:
        if tmp.exists():
            tmp.unlink()


class PlotError(ValueError):
    """The figure of a run cannot be drawn (a bad title, values no axis can scale to).
    Raised by plot.py; defined here so that the CLI catches it without matplotlib."""


class CsvFormatError(ValueError):
    """A file that is not a CSV of the schema."""


@dataclass
class Run:
    """A CSV of the schema, column by column."""
    path: Path
    columns: List[str]
    data: npt.NDArray[np.float64]
    truncated: bool = False  # the file's last line was cut off (e.g. power lost mid-write)

    def __getitem__(self, name: str) -> npt.NDArray[np.float64]:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(name) from None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    @property
    def is_firmware_log(self) -> bool:
        """The firmware columns are there (ALPHA_SENSOR_COLUMNS need not be: older logs)."""
        return all(c in self.columns for c in FIRMWARE_COLUMNS)

    @property
    def has_alpha_sensor(self) -> bool:
        """A log of schema 3 on: the alpha sensor's columns are there."""
        return all(c in self.columns for c in ALPHA_SENSOR_COLUMNS)

    def as_dict(self) -> Dict[str, npt.NDArray[np.float64]]:
        return {c: self.data[:, i] for i, c in enumerate(self.columns)}


def read_run(path: Union[str, Path]) -> Run:
    """Reads a CSV of the schema. Raises OSError or CsvFormatError. A last line without
    its newline (a log cut off mid-write, e.g. by a power loss) is left out and marked in
    Run.truncated."""
    p = Path(path)
    # utf-8-sig: a header saved by a spreadsheet may start with a byte-order mark.
    with open(p, newline="", encoding="utf-8-sig", errors="replace") as f:
        text = f.read()
    # (a line ending in "\r" was cut between the "\r" and the "\n": it is whole)
    # A figure or other binary file (`dwt plot run.png` for run.csv): say so, not what the
    # csv module makes of its bytes. No text CSV holds a NUL; errors="replace" marks the
    # bytes that are not UTF-8.
    head = text[:4096]
    if "\x00" in head or head.count("\ufffd") > 8:
        raise CsvFormatError(f"{p}: not a CSV (binary data: a figure or other non-text file?)")
    truncated = bool(text) and not text.endswith(("\n", "\r")) and "\n" in text
    if truncated:
        text = text[:text.rindex("\n") + 1]
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as e:
        raise CsvFormatError(f"{p}: not a CSV ({e})") from None
    if not rows:
        raise CsvFormatError(f"{p}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise CsvFormatError(f"{p}: not a DWT run CSV (missing columns {', '.join(missing)})")
    body: List[List[float]] = []
    for i, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        if len(r) != len(header):
            raise CsvFormatError(f"{p}:{i}: {len(r)} fields, header has {len(header)}")
        try:
            body.append([float(x) for x in r])
        except ValueError as e:
            raise CsvFormatError(f"{p}:{i}: {e}") from None
    data = np.array(body, dtype=float).reshape(len(body), len(header))
    return Run(p, header, data, truncated)


def time_axis(run: Run) -> np.ndarray:
    """The run's time axis: t_s, except for firmware logs whose t_s is not increasing (t
    is 'time since the run started': it stops or restarts while idle): then steps x the
    control period. Here rather than in plot.py: compare.py needs it without matplotlib."""
    t = run["t_s"]
    if not run.is_firmware_log or t.size < 2 or np.all(np.diff(t) > 0):
        return t
    dts = np.diff(t)[np.diff(run["step"]) == 1]
    dts = dts[dts > 0]
    dt = float(np.median(dts)) if dts.size else 0.05
    return t[0] + (run["step"] - run["step"][0]) * dt


def header_of(path: Union[str, Path]) -> List[str]:
    with open(path, newline="", encoding="utf-8-sig", errors="replace") as f:
        return [h.strip() for h in next(csv.reader(f), [])]

