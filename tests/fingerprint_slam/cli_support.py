"""What the command-line tests share."""

from __future__ import annotations

from fingerprint_slam.cli import main


def fails_in_one_line(argv, capsys) -> str:
    """Run ``fpslam argv`` and return its one error line; it must exit with status 2 and
    print exactly one line to stderr, no traceback."""
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]
