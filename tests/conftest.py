"""Shared fixtures. Real data is reached only through ``shared_data``."""

import os
import re
import shutil
import subprocess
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


def _wall_sequence(
    path: Path, frames: int, rate: float = 20.0, dark: range = range(0), start: float = 0.0
) -> Path:
    """A stereo EuRoC sequence of a textured wall 3.3 m away (12 px disparity) sliding
    1 px per frame at ``rate`` Hz from time ``start``; frames in ``dark`` are flat grey
    (the lights went out)."""
    from aeroinspect.camera import CameraRig, PinholeCamera
    from aeroinspect.datasets.base import Frame
    from aeroinspect.datasets.euroc import write_euroc
    from aeroinspect.datasets.synthetic import inspection_scene

    cam = PinholeCamera(400.0, 400.0, 320.0, 240.0, (640, 480))
    T = np.eye(4)
    T[0, 3] = -0.1
    scene = inspection_scene(480, 720, seed=5)
    out = []
    for i in range(frames):
        if i in dark:
            left = right = np.full((480, 640), 90, np.uint8)
        else:
            left = np.ascontiguousarray(scene[:, 28 + i : 668 + i])
            right = np.ascontiguousarray(scene[:, 40 + i : 680 + i])  # 12 px to the left
        out.append(Frame(i, start + i / rate, left, right))
    write_euroc(path, out, CameraRig(cam, rate, cam, T))
    return path


@pytest.fixture
def wall_sequence() -> Callable[..., Path]:
    """``wall_sequence(path, frames, rate=20, dark=range(0), start=0)`` (see above)."""
    return _wall_sequence


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

PROBE = """<script>
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  const decoded = images.filter((i) => i.complete && i.naturalWidth > 0);
  document.body.setAttribute("data-images", images.length);
  document.body.setAttribute("data-decoded", decoded.length);
});
</script></body>"""


def _in_browser(page: Path) -> tuple[int, int, str]:
    """(images, decoded, the DOM) of ``page`` as headless Chromium renders it."""
    probed = page.with_name("probed.html")
    probed.write_text(page.read_text().replace("</body>", PROBE))
    out = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
         "--dump-dom", probed.as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    body = re.search(r'<body[^>]*data-images="(\d+)"[^>]*data-decoded="(\d+)"', out.stdout)
    assert body, f"the page script did not run: {out.stdout[:300]!r}"
    return int(body.group(1)), int(body.group(2)), out.stdout


@pytest.fixture(scope="session")
def browser() -> Callable[[Path], tuple[int, int, str]]:
    """Headless Chromium (Debian's ``chromium``, which `make` installs): ``browser(page)``
    gives (images, images decoded, the DOM) of an HTML page. Skipped where absent, a
    failure under CI."""
    if CHROMIUM is None:
        message = "Debian's chromium is not installed (make installs it)"
        if os.environ.get("CI"):
            pytest.fail(message + "; CI always has it")
        pytest.skip(message)
    return _in_browser
