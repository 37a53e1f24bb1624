"""AGCWD and IAGCWD against values computed by hand on a 4-pixel histogram.

Image [50, 50, 100, 200]: PDF(50) = 1/2, PDF(100) = PDF(200) = 1/4, PDF_max = 1/2, PDF_min = 0.
PDF_wd = 1/2, 1/(2√2), 1/(2√2); Σ = 1/2 + 1/√2.
CDF_wd(50) = √2 − 1 → γ(50) = 2 − √2 = 0.585786; CDF_wd(100) = 1/√2 → γ(100) = 0.292893;
CDF_wd(200) = 1 → γ(200) = 0.
F(50) = 255·(50/255)^0.585786 = 98.187; F(100) = 255·(100/255)^0.292893 = 193.851;
F(200) = 255. Truncated at τ = 0.3: F(100) = 255·(100/255)^0.3 = 192.565,
F(200) = 255·(200/255)^0.3 = 237.076.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeroinspect.enhance import (
    AGCWDConfig,
    IAGCWDConfig,
    agcwd,
    agcwd_lut,
    histogram,
    iagcwd,
    iagcwd_lut,
    weighted_gamma,
)

DIM = np.array([[50, 50], [100, 200]], dtype=np.uint8)


def test_weighted_gamma_matches_hand_values() -> None:
    gamma = weighted_gamma(histogram(DIM), alpha=0.5)
    assert gamma[50] == pytest.approx(2 - math.sqrt(2))
    assert gamma[99] == pytest.approx(2 - math.sqrt(2))
    assert gamma[100] == pytest.approx(1 - 1 / math.sqrt(2))
    assert gamma[200] == pytest.approx(0.0, abs=1e-12)
    assert gamma[0] == pytest.approx(1.0)


def test_agcwd_output_matches_hand_values() -> None:
    assert agcwd(DIM).tolist() == [[98, 98], [194, 255]]


def test_alpha_changes_the_curve() -> None:
    # α = 1: PDF_wd = PDF, CDF(50) = 1/2 → F(50) = 255·(50/255)^0.5 = 112.9
    assert agcwd_lut(histogram(DIM), AGCWDConfig(alpha=1.0))[50] == 113


def test_iagcwd_truncates_gamma_at_tau_for_dim_images() -> None:
    assert iagcwd(DIM).tolist() == [[98, 98], [193, 237]]
    # τ = 0.6 truncates γ(50) = 0.586 too: 255·(50/255)^0.6 = 95.6
    assert iagcwd(DIM, IAGCWDConfig(tau=0.6))[0, 0] == 96


def test_iagcwd_bright_image_goes_through_its_negative() -> None:
    bright = 255 - DIM  # [205, 205, 155, 55], mean 155 → t ≥ 0
    assert iagcwd(bright).tolist() == [[255 - 98, 255 - 98], [255 - 193, 255 - 237]]


def test_iagcwd_classifies_mean_128_as_bright() -> None:
    image = np.array([[100, 156]], dtype=np.uint8)  # mean 128 → t = 0 → bright
    lut = iagcwd_lut(histogram(image))
    negative_lut = iagcwd_lut(histogram(np.array([[99, 155]], dtype=np.uint8)))
    # the negative [155, 99] (mean 127) is dim; the bright table is its mirror
    assert lut[100] == 255 - negative_lut[155]
    assert lut[156] == 255 - negative_lut[99]


@pytest.mark.parametrize("fn", [agcwd, iagcwd])
@pytest.mark.parametrize("level", [0, 17, 128, 255])
def test_constant_image_is_returned_unchanged(fn, level: int) -> None:
    image = np.full((8, 9), level, dtype=np.uint8)
    np.testing.assert_array_equal(fn(image), image)


def test_uniform_histogram_is_degenerate() -> None:
    image = np.arange(256, dtype=np.uint8).reshape(16, 16)  # PDF_max = PDF_min
    assert weighted_gamma(histogram(image), 0.5) is None
    np.testing.assert_array_equal(agcwd(image), image)


histograms = st.lists(st.integers(0, 50), min_size=256, max_size=256).filter(
    lambda h: sum(1 for v in h if v) >= 2
)


@settings(max_examples=200, deadline=None)
@given(histograms, st.floats(0.1, 1.0), st.floats(0.0, 0.9))
def test_tables_are_monotonic_and_in_range(hist: list[int], alpha: float, tau: float) -> None:
    h = np.asarray(hist, dtype=np.float64)
    for lut in (agcwd_lut(h, AGCWDConfig(alpha)), iagcwd_lut(h, IAGCWDConfig(alpha, tau))):
        assert lut.dtype == np.uint8 and lut.shape == (256,)
        assert np.all(np.diff(lut.astype(int)) >= 0)
        assert lut[0] == 0 and lut[255] == 255


def test_agcwd_brightens_a_dark_frame(textured: np.ndarray) -> None:
    out = agcwd(textured)
    assert out.mean() > textured.mean() + 30
    assert out.std() > textured.std()
