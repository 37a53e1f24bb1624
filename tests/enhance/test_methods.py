"""Every method: shapes and dtypes, colour handling, bad input (kornia-style grouping)."""

import cv2
import numpy as np
import pytest

from aeroinspect.enhance import METHODS, check_image, enhance, on_luminance
from aeroinspect.errors import ConfigError, InvalidImageError

NAMES = list(METHODS)


@pytest.mark.parametrize("name", NAMES)
def test_grey_in_grey_out(name: str, textured: np.ndarray) -> None:
    out = enhance(textured, name)
    assert out.shape == textured.shape and out.dtype == np.uint8
    assert out is not textured


@pytest.mark.parametrize("name", NAMES)
def test_bgr_in_bgr_out_chroma_kept(name: str, textured: np.ndarray) -> None:
    bgr = np.dstack([textured, np.clip(textured * 1.3, 0, 255), textured // 2]).astype(np.uint8)
    out = enhance(bgr, name)
    assert out.shape == bgr.shape and out.dtype == np.uint8
    before = cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb).astype(int)
    after = cv2.cvtColor(out, cv2.COLOR_BGR2YCrCb).astype(int)
    grey_out = enhance(np.ascontiguousarray(before[:, :, 0].astype(np.uint8)), name)
    # the luminance is what the grey method gives on Y (colour round trip: ±3 levels)
    assert np.abs(after[:, :, 0] - grey_out).mean() < 1.5
    # chroma survives except where RGB saturates
    unsaturated = (out.max(axis=2) < 250) & (out.min(axis=2) > 5)
    assert np.abs(after[:, :, 1:] - before[:, :, 1:])[unsaturated].mean() < 2.0


@pytest.mark.parametrize("name", NAMES)
def test_grey_colour_image_stays_grey(name: str, textured: np.ndarray) -> None:
    out = enhance(np.dstack([textured] * 3), name).astype(int)
    assert np.abs(out[:, :, 0] - out[:, :, 2]).max() <= 2


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((0, 5), np.uint8), "empty"),
        (np.zeros((4, 4), np.float32), "dtype"),
        (np.zeros((4, 4), np.uint16), "dtype"),
        (np.zeros((4, 4, 2), np.uint8), "shape"),
        (np.zeros((4,), np.uint8), "shape"),
        ([[1, 2], [3, 4]], "numpy array"),
    ],
)
@pytest.mark.parametrize("name", NAMES)
def test_bad_input_is_refused(name: str, image: object, match: str) -> None:
    with pytest.raises(InvalidImageError, match=match):
        enhance(image, name)  # type: ignore[arg-type]


def test_unknown_method_lists_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match="afe"):
        enhance(np.zeros((4, 4), np.uint8), "retinex")


def test_check_image_returns_the_same_array(textured: np.ndarray) -> None:
    assert check_image(textured) is textured


def test_on_luminance_passes_contiguous_y(textured: np.ndarray) -> None:
    seen = []

    def fn(y: np.ndarray) -> np.ndarray:
        seen.append(y.flags["C_CONTIGUOUS"])
        return y

    on_luminance(np.dstack([textured] * 3), fn)
    assert seen == [True]
