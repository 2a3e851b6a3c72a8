"""The CARMEN log reader on the real Freiburg log and on hand-written lines."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest

from bayesprog.errors import BayesProgError, DomainError
from fingerprint_slam.io.carmen import (
    CarmenFormatError,
    CarmenOdometry,
    carmen_records,
    flaser_bearings,
    read_carmen_scans,
)
from tests.conftest import shared_path

FLASER = "FLASER 4 1.0 2.0 81.91 3.5 0.1 0.2 0.3 0.1 0.2 0.3 12.5 host 12.6"


def _write(tmp_path, text: str, name: str = "log.txt", zipped: bool = False):
    path = tmp_path / name
    if zipped:
        with gzip.open(path, "wt") as handle:
            handle.write(text)
    else:
        path.write_text(text)
    return path


def test_freiburg_079_is_read_completely():
    path = shared_path("carmen/freiburg-079-corrected.log.gz")
    scans = list(read_carmen_scans(path))
    assert len(scans) == 4791
    first = scans[0]
    assert first.angles.size == 360
    assert math.degrees(first.angles[0]) == pytest.approx(-90.0)
    assert math.degrees(first.angles[-1]) == pytest.approx(89.5)
    assert first.max_range == pytest.approx(80.99)  # from PARAM robot_front_laser_max
    # the first FLASER line of the file, read by hand
    with gzip.open(path, "rt") as handle:
        line = next(raw for raw in handle if raw.startswith("FLASER"))
    fields = line.split()
    np.testing.assert_allclose(first.ranges, [float(v) for v in fields[2:362]])
    np.testing.assert_allclose(first.pose, [float(v) for v in fields[362:365]])
    assert first.timestamp == pytest.approx(float(fields[368]))
    assert 0.95 < np.mean([s.valid.mean() for s in scans[:200]]) <= 1.0  # 81.91 is "no return"


def test_records_include_odometry_with_line_numbers(tmp_path):
    text = (
        "# a comment\nPARAM robot_front_laser_max 50 host 1\n"
        + FLASER
        + "\nODOM 1 2 0.5 0.3 0.1 0 7.5 host 7.6\n"
    )
    records = list(carmen_records(_write(tmp_path, text)))
    assert [(line, kind) for line, kind, _ in records] == [(3, "FLASER"), (4, "ODOM")]
    scan, odom = records[0][2], records[1][2]
    assert scan.max_range == 50.0 and scan.valid.tolist() == [True, True, False, True]
    np.testing.assert_allclose(scan.angles, np.radians([-90, -45, 0, 45]))
    assert odom == CarmenOdometry(1, 2, 0.5, 0.3, 0.1, 0, 7.5)


def test_comments_unknown_lines_and_gzip_are_handled(tmp_path):
    text = (
        "\n".join(
            ["# header", "SYNC whatever 1 2", "NEFF 0.5", "", "FOO bar", FLASER, "ROBOTFOO 1 2 3"]
        )
        + "\n"
    )
    plain = list(read_carmen_scans(_write(tmp_path, text)))
    zipped = list(read_carmen_scans(_write(tmp_path, text, "log.gz", zipped=True)))
    assert len(plain) == len(zipped) == 1
    np.testing.assert_array_equal(plain[0].ranges, zipped[0].ranges)


def test_rear_laser_and_robotlaser1(tmp_path):
    rear = FLASER.replace("FLASER", "RLASER")
    robot = (
        "ROBOTLASER1 0 -1.5708 3.1416 0.0174533 8.0 0.01 0 3 1.0 2.0 3.0 0 "
        "0.1 0.2 0.3 0.0 0.0 0.3 0.5 0.1 0.4 0.2 0.3 42.0 host 42.1"
    )
    path = _write(tmp_path, "\n".join([FLASER, rear, robot]) + "\n")
    assert len(list(read_carmen_scans(path))) == 2  # FLASER and ROBOTLASER1 by default
    (r,) = read_carmen_scans(path, lasers=("RLASER",))
    np.testing.assert_allclose(r.angles, np.radians([90, 135, 180, 225]))
    (b,) = read_carmen_scans(path, lasers=("ROBOTLASER1",))
    np.testing.assert_allclose(b.angles, -1.5708 + 0.0174533 * np.arange(3))
    assert b.max_range == 8.0 and b.timestamp == 42.0
    np.testing.assert_allclose(b.pose, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="unknown laser line types"):
        list(read_carmen_scans(path, lasers=("SONAR",)))


def test_odd_beam_counts_span_both_ends():
    np.testing.assert_allclose(np.degrees(flaser_bearings(181))[[0, 90, 180]], [-90, 0, 90])


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        ("FLASER 4 1.0 2.0 3.0", "fields for 4 beams"),
        ("FLASER four 1 2", "number of beams 'four' is not an integer"),
        (FLASER.replace("2.0", "two", 1), "'two' is not a number"),
        (FLASER.replace("0.1 0.2 0.3 0.1", "0.1 nan 0.3 0.1", 1), "not finite"),
        ("ODOM 1 2 3", "ODOM: 4 fields"),
        ("ROBOTLASER1 0 -1.5 3.1 0.01 8 0.01 0 5 1 2", "line ends inside the 5 ranges"),
    ],
)
def test_malformed_known_lines_raise_with_the_line_number(tmp_path, line, problem):
    path = _write(tmp_path, f"# ok\n{FLASER}\n{line}\n{FLASER}\n")
    with pytest.raises(CarmenFormatError) as err:
        list(carmen_records(path))
    assert err.value.line == 3
    assert f"{path}:3:" in str(err.value) and problem in str(err.value)


# --- hardening (issue 15): sensor limits, damaged gzip, non-UTF-8, bounds -------------------


def _records_error(path) -> CarmenFormatError:
    with pytest.raises(CarmenFormatError) as err:
        list(carmen_records(path))
    assert isinstance(err.value, BayesProgError)
    return err.value


@pytest.mark.parametrize("value", ["-1", "nan", "inf", "0", "-inf", "1e308", "far"])
def test_front_laser_max_must_be_positive_and_finite(tmp_path, value):
    path = _write(tmp_path, f"# log\nPARAM robot_front_laser_max {value} host 1\n{FLASER}\n")
    error = _records_error(path)
    assert error.line == 2 and f"{path}:2: PARAM robot_front_laser_max '{value}'" in str(error)
    assert "positive, finite range" in str(error) or "is not a number" in str(error)


def test_rear_laser_max_is_checked_too_and_a_missing_value_is_named(tmp_path):
    error = _records_error(_write(tmp_path, "PARAM robot_rear_laser_max nan host 1\n"))
    assert ":1: PARAM robot_rear_laser_max 'nan' must be a positive" in str(error)
    error = _records_error(_write(tmp_path, "PARAM robot_front_laser_max\n", "b.log"))
    assert "b.log:1: PARAM robot_front_laser_max: missing the value" in str(error)


def test_a_zero_max_range_is_no_longer_replaced_by_80_m(tmp_path):
    # formerly `0` was falsy and silently became DEFAULT_MAX_RANGE; now it is refused, and
    # a real limit from PARAM is used as given
    path = _write(tmp_path, f"PARAM robot_front_laser_max 10 host 1\n{FLASER}\n")
    (scan,) = read_carmen_scans(path)
    assert scan.max_range == 10.0
    with pytest.raises(DomainError, match="max_range 0 must be a positive"):
        carmen_records(path, max_range=0)
    with pytest.raises(DomainError, match="max_range inf"):
        carmen_records(path, max_range=float("inf"))


def test_truncated_gzip_names_the_file(tmp_path):
    data = gzip.compress(("\n".join([FLASER] * 400) + "\n").encode())
    path = tmp_path / "cut.log.gz"
    path.write_bytes(data[: len(data) // 2])
    error = _records_error(path)
    assert str(path) in str(error) and "damaged gzip stream: the file ends inside" in str(error)
    assert "EOFError" in str(error)


def test_corrupt_gzip_data_and_crc_name_the_file(tmp_path):
    data = bytearray(gzip.compress(("\n".join([FLASER] * 400) + "\n").encode()))
    corrupt = bytearray(data)
    corrupt[20] ^= 0xFF  # inside the deflate stream
    path = tmp_path / "corrupt.log.gz"
    path.write_bytes(bytes(corrupt))
    error = _records_error(path)
    assert str(path) in str(error) and "damaged gzip stream: corrupt compressed data (zlib.error: "\
        in str(error)
    crc = bytearray(data)
    crc[-8] ^= 0x01  # the CRC32 of the trailer
    path = tmp_path / "crc.log.gz"
    path.write_bytes(bytes(crc))
    error = _records_error(path)
    assert "damaged gzip stream: corrupt compressed data (BadGzipFile: CRC check failed" in str(
        error)


def test_non_utf8_bytes_refuse_known_lines_only(tmp_path):
    path = tmp_path / "bytes.log"
    path.write_bytes(b"# caf\xe9 comment\nFOO \xff\xfe\nPARAM base_dev /dev/t\xe9ty host 1\n"
                     + FLASER.encode() + b"\n")
    assert len(list(read_carmen_scans(path))) == 1  # comments and unknown lines: skipped
    path.write_bytes(FLASER.replace(" 2.0 ", " 2.\xff0 ").encode("latin-1") + b"\n")
    error = _records_error(path)
    assert f"{path}:1: not UTF-8 text (invalid start byte at column" in str(error)
    path.write_bytes(b"PARAM robot_front_laser_max 5\xff0 host 1\n")
    assert f"{path}:1: not UTF-8 text" in str(_records_error(path))


def test_beam_counts_are_bounded_and_5000_digit_counts_named(tmp_path):
    error = _records_error(_write(tmp_path, "FLASER 99999999 1 2 3\n"))
    assert "number of beams 99999999 is above the limit of 65,536 (MAX_BEAMS)" in str(error)
    error = _records_error(_write(tmp_path, "FLASER " + "9" * 5000 + " 1 2\n", "b.log"))
    assert "number of beams a 5000-digit number is above the limit" in str(error)
    error = _records_error(_write(tmp_path, "FLASER -3 1 2\n", "c.log"))
    assert "number of beams -3 is negative" in str(error)


ROBOT = (
    "ROBOTLASER1 0 {start} 3.1416 {res} {max_range} 0.01 0 {n} {ranges} 0 "
    "0.1 0.2 0.3 0.0 0.0 0.3 0.5 0.1 0.4 0.2 0.3 42.0 host 42.1"
)


@pytest.mark.parametrize(
    ("fields", "problem"),
    [
        ({"res": "0"}, "a positive resolution"),
        ({"res": "-0.01"}, "a positive resolution"),
        ({"res": "3.2"}, "span 6.4 rad, more than one turn"),
        ({"start": "100"}, "start angle 100.0 rad lies beyond ±2π"),
        ({"max_range": "0"}, "max_range 0.0 must be a positive, finite range"),
        ({"max_range": "-1"}, "max_range -1.0 must be a positive"),
        ({"max_range": "nan"}, "header: not finite"),
        ({"res": "1e-300", "start": "1"}, "LaserScan.angles must be strictly increasing"),
    ],
)
def test_robotlaser1_limits_are_checked_where_they_are_read(tmp_path, fields, problem):
    values = {"start": "-1.5708", "res": "0.0174533", "max_range": "8.0", "n": 3,
              "ranges": "1.0 2.0 3.0"} | fields
    path = _write(tmp_path, f"# x\n{ROBOT.format(**values)}\n")
    error = _records_error(path)
    assert error.line == 2 and problem in str(error), str(error)


def test_unknown_laser_type_is_a_domain_error(tmp_path):
    with pytest.raises(DomainError, match="unknown laser line types"):
        read_carmen_scans(_write(tmp_path, FLASER + "\n"), lasers=("SONAR",))
