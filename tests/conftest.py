"""Shared fixtures. Real data is reached only through ``shared_data``."""

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.cli import main

DATA = Path(
    os.environ.get("AEROINSPECT_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real-data folder (../shared/data); skipped where absent, a failure under CI."""
    if not DATA.is_dir():
        message = f"real data folder {DATA} not found (expected ../shared/data beside the checkout)"
        if os.environ.get("CI"):
            pytest.fail(message + "; CI always has it")
        pytest.skip(message)
    return DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def textured(rng: np.random.Generator) -> np.ndarray:
    """A dim, textured ``(120, 160) uint8`` frame."""
    base = np.kron(rng.integers(10, 60, (12, 16)), np.ones((10, 10)))
    return np.clip(base + rng.normal(0, 3, base.shape), 0, 255).astype(np.uint8)


@dataclass
class Result:
    code: int
    out: str
    err: str


@pytest.fixture
def run(capsys: pytest.CaptureFixture[str]) -> Callable[..., Result]:
    """Run the CLI in-process: exit code, stdout, stderr."""

    def _run(*args: object) -> Result:
        capsys.readouterr()
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return Result(code, captured.out, captured.err)

    return _run
