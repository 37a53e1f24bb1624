"""AFE (Eq. 5.1–5.17) against an independent float64 reference implementation."""

import numpy as np
import pytest

from aeroinspect.enhance import AFEConfig, afe, contrast, histogram, iagcwd
from aeroinspect.errors import ConfigError


def gaussian_blur_reference(image: np.ndarray, sigma: float, ksize: int) -> np.ndarray:
    """I * G_σ with the kernel of Eq. 5.16, normalised, separable, mirrored borders."""
    r = ksize // 2
    x = np.arange(-r, r + 1)
    k = np.exp(-(x**2) / (2 * sigma**2))
    k /= k.sum()
    padded = np.pad(image.astype(np.float64), r, mode="reflect")
    rows = sum(k[i] * padded[:, i : i + image.shape[1]] for i in range(ksize))
    return sum(k[i] * rows[i : i + image.shape[0], :] for i in range(ksize))


def afe_reference(image: np.ndarray, cfg: AFEConfig, with_contrast: bool) -> np.ndarray:
    I = image.astype(np.float64)  # noqa: E741 (the thesis names the image I)
    g_mask = I - gaussian_blur_reference(image, cfg.sigma, cfg.ksize)
    out = I + cfg.alpha_sha * g_mask
    if with_contrast:
        out += cfg.beta_con * (iagcwd(image, cfg.iagcwd).astype(np.float64) - I)
    return np.clip(np.rint(out), 0, 255)


def test_low_contrast_branch_adds_the_contrast_mask(textured: np.ndarray) -> None:
    cfg = AFEConfig()
    assert contrast(histogram(textured)) <= 0.25
    out = afe(textured, cfg).astype(np.float64)
    assert np.abs(out - afe_reference(textured, cfg, with_contrast=True)).max() <= 1
    assert np.abs(out - afe_reference(textured, cfg, with_contrast=False)).max() > 3


def test_high_contrast_branch_only_sharpens(rng: np.random.Generator) -> None:
    image = np.where(rng.random((60, 80)) < 0.5, 20, 230).astype(np.uint8)  # λ ≈ 0.43
    cfg = AFEConfig()
    assert contrast(histogram(image)) > 0.25
    out = afe(image, cfg).astype(np.float64)
    assert np.abs(out - afe_reference(image, cfg, with_contrast=False)).max() <= 1


def test_contrast_split_is_inclusive() -> None:
    image = np.array([[0, 0, 0, 100]], dtype=np.uint8)
    lam = contrast(histogram(image))
    at = afe(image, AFEConfig(contrast_split=lam, alpha_sha=0.0))
    below = afe(image, AFEConfig(contrast_split=lam - 1e-9, alpha_sha=0.0))
    assert not np.array_equal(at, image)  # λ ≤ split → contrast term applied
    np.testing.assert_array_equal(below, image)  # λ > split, no sharpening → unchanged


def test_parameters_are_honoured(textured: np.ndarray) -> None:
    for cfg in (AFEConfig(alpha_sha=0.5, beta_con=0.8), AFEConfig(sigma=2.0, ksize=7)):
        out = afe(textured, cfg).astype(np.float64)
        assert np.abs(out - afe_reference(textured, cfg, with_contrast=True)).max() <= 1


def test_output_is_clipped_not_wrapped() -> None:
    image = np.zeros((9, 9), dtype=np.uint8)
    image[4, 4] = 250  # sharpening overshoots above 255 at the peak, below 0 around it
    out = afe(image)
    assert out[4, 4] == 255
    assert out.min() == 0


@pytest.mark.parametrize("level", [0, 90, 255])
def test_constant_image_is_unchanged(level: int) -> None:
    image = np.full((10, 12), level, dtype=np.uint8)
    np.testing.assert_array_equal(afe(image), image)


@pytest.mark.parametrize("kwargs", [{"ksize": 4}, {"ksize": 0}, {"sigma": 0.0}])
def test_bad_parameters_are_refused(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        AFEConfig(**kwargs)
