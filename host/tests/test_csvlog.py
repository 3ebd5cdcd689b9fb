"""Reading run CSVs: what other tools and interrupted writes leave behind."""
from __future__ import annotations

from pathlib import Path

import pytest

from dwt import csvlog, logger

HEADER = ",".join(csvlog.COLUMNS)


def row(i: int) -> str:
    return ",".join(str(i + k / 100) for k in range(len(csvlog.COLUMNS)))


def test_a_header_with_a_byte_order_mark(tmp_path: Path) -> None:
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + f"{HEADER}\r\n{row(0)}\r\n{row(1)}\r\n".encode())
    run = csvlog.read_run(p)
    assert run.columns == list(csvlog.COLUMNS)
    assert run["t_s"].tolist() == [0.0, 1.0] and not run.truncated
    assert csvlog.header_of(p) == list(csvlog.COLUMNS)


def test_a_csv_error_is_a_format_error(tmp_path: Path) -> None:
    p = tmp_path / "huge.csv"
    p.write_text(f'{HEADER}\n"{"9" * 200_000}"\n')   # a field above csv's 131072-char limit
    with pytest.raises(csvlog.CsvFormatError, match="huge.csv"):
        csvlog.read_run(p)


def test_a_binary_file_is_named_as_such(tmp_path: Path) -> None:
    # a PNG's signature and IHDR chunk: what `dwt plot run.png` would read
    p = tmp_path / "run.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)) * 4)
    with pytest.raises(csvlog.CsvFormatError, match=r"run.png: not a CSV \(binary data"):
        csvlog.read_run(p)


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_a_last_line_cut_off_is_left_out_and_marked(tmp_path: Path, newline: str) -> None:
    p = tmp_path / "cut.csv"
    whole = newline.join([HEADER, row(0), row(1), row(2)]) + newline
    p.write_text(whole, newline="")
    run = csvlog.read_run(p)
    assert len(run.data) == 3 and not run.truncated
    # cut inside the last number of row 2 ("2.19" -> "2.1"): it would still parse
    p.write_text(whole[:-len(newline) - 1], newline="")
    run = csvlog.read_run(p)
    assert run["t_s"].tolist() == [0.0, 1.0] and run.truncated
    if newline == "\r\n":   # cut between "\r" and "\n": the row is whole
        p.write_text(whole[:-1], newline="")
        run = csvlog.read_run(p)
        assert len(run.data) == 3 and not run.truncated


def test_is_firmware_log_needs_all_firmware_columns(tmp_path: Path) -> None:
    p = tmp_path / "fw.csv"
    with csvlog.CsvWriter(p, logger.LOG_COLUMNS) as w:
        w.write([0.0] * len(logger.LOG_COLUMNS))
    assert csvlog.read_run(p).is_firmware_log
    p.write_text(f"{HEADER},seq\n{row(0)},7\n")     # seq but no step
    run = csvlog.read_run(p)
    assert "seq" in run and not run.is_firmware_log


def test_logs_end_with_the_alpha_sensor_columns() -> None:
    """Schema 3: the sensor's angle (bits 0-13 of alpha_sensor) and status (bits 14-15)."""
    from test_link import sample
    assert logger.LOG_COLUMNS[-2:] == ("alpha_angle", "alpha_status")
    assert logger.LOG_COLUMNS[:-2] == (*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS)
    maker = logger.RowMaker()
    for field, angle, status in ((0x7FFF, 16383, 1), (0x8000, 0, 2), (0, 0, 0)):
        row = maker.row(sample(alpha_sensor=field))
        assert len(row) == len(logger.LOG_COLUMNS)
        assert row[-2:] == [angle, status]


def test_a_log_from_before_the_alpha_sensor_is_a_firmware_log(tmp_path: Path) -> None:
    old = tmp_path / "old.csv"
    cols = (*csvlog.COLUMNS, *csvlog.FIRMWARE_COLUMNS)
    with csvlog.CsvWriter(old, cols) as w:
        w.write([0.0] * len(cols))
    run = csvlog.read_run(old)
    assert run.is_firmware_log and not run.has_alpha_sensor
    with pytest.raises(KeyError):
        run["alpha_status"]
    new = tmp_path / "new.csv"
    with csvlog.CsvWriter(new, logger.LOG_COLUMNS) as w:
        w.write([0.0] * len(logger.LOG_COLUMNS))
    assert csvlog.read_run(new).has_alpha_sensor
