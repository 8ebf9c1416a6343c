"""Helpers and assertions shared by the command-line tests."""

import sys
from pathlib import Path

from click.testing import CliRunner
from fapcodec_cli.main import main

# the installed command, for tests that run it as a user's shell would
FAPCODEC = Path(sys.executable).with_name("fapcodec")


def run(command, *args):
    """``fapcodec COMMAND ARGS...`` in-process; the click result."""
    return CliRunner().invoke(main, [command, *map(str, args)])


def run_quiet(command, *args):
    """:func:`run` without the progress bar."""
    return run(command, "--quiet", *args)


def assert_ok(result):
    assert result.exit_code == 0, (result.output, result.exception)
    assert "Traceback" not in result.output


def assert_user_error(result, *words):
    """Exit code 2 and one error line, fapcodec's own, and nothing else (a bad option's
    usage error too)."""
    assert result.exit_code == 2, (result.output, result.exception)
    output = result.output
    assert "Traceback" not in output
    error_lines = [line for line in output.splitlines() if line.startswith("fapcodec: error")]
    assert len(error_lines) == 1, output
    assert output.strip() == error_lines[0]  # nothing else printed
    for word in words:
        assert word in error_lines[0], output
    return error_lines[0]
