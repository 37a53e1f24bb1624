"""The top-level command: --version, --help everywhere, one-line usage errors."""

import subprocess
import sys

import pytest

from aeroinspect import __version__


def test_version(run) -> None:
    result = run("--version")
    assert result.code == 0 and result.out.strip() == f"aeroinspect {__version__}"


@pytest.mark.parametrize(
    "command",
    [
        [],
        ["enhance"],
        ["demo"],
        ["features"],
        ["features", "extract"],
        ["features", "stereo"],
        ["eval"],
        ["eval", "ape"],
        ["eval", "rpe"],
        ["datasets"],
        ["datasets", "info"],
        ["slam", "run"],
        ["sim"],
        ["sim", "run"],
        ["sim", "features"],
        ["sim", "record"],
    ],
)
def test_help_on_every_command(run, command: list[str]) -> None:
    result = run(*command, "--help")
    assert result.code == 0
    assert "Usage" in result.out


def test_no_arguments_shows_help(run) -> None:
    result = run()
    assert result.code == 0 and "enhance" in result.out and "demo" in result.out


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["enhance"], "Missing argument"),
        (["enhance", "x.png", "--bogus"], "No such option"),
        (["frobnicate"], "No such command"),
    ],
)
def test_usage_errors_are_one_line_exit_2(run, args: list[str], match: str) -> None:
    result = run(*args)
    assert result.code == 2
    assert result.err.count("\n") == 1 and match in result.err
    assert result.err.startswith("aeroinspect: error:")


def test_console_script_exit_status() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "aeroinspect", "enhance", "missing.png", "-o", "out"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr.strip() == "aeroinspect: error: missing.png: no such file or folder"
