"""Eq. 5.18–5.19 against hand values."""

import numpy as np
import pytest

from aeroinspect.errors import ConfigError
from aeroinspect.features import fast_thresholds
from aeroinspect.features.thresholds import noise_sigma


@pytest.mark.parametrize(
    ("contrast", "expected"),
    [
        (0.0, (20, 1)),  # θ_min = 0 is raised to 1
        (0.01, (21, 1)),  # 128·0.01 = 1.28 → 21.28 → 21; 0.64 → 1
        (0.1, (33, 6)),  # 12.8 + 20 = 32.8 → 33; 6.4 → 6
        (0.25, (52, 16)),  # 32 + 20; 16
        (0.5, (84, 32)),
    ],
)
def test_adaptive_thresholds(contrast: float, expected: tuple[int, int]) -> None:
    assert fast_thresholds("adaptive", contrast) == expected


def test_fixed_thresholds_ignore_contrast() -> None:
    assert fast_thresholds("fixed", 0.4) == (20, 7)
    assert fast_thresholds("fixed", 0.4, fixed=(30, 9)) == (30, 9)


def test_omega_scales_the_contrast_term() -> None:
    assert fast_thresholds("adaptive", 0.1, omega=64) == (26, 3)  # 6.4 + 20; 3.2


@pytest.mark.parametrize(
    ("policy", "lam"), [("median", 0.1), ("adaptive", -0.1), ("adaptive", 1.5)]
)
def test_bad_arguments(policy: str, lam: float) -> None:
    with pytest.raises(ConfigError):
        fast_thresholds(policy, lam)


def test_the_noise_floor_raises_both_thresholds_and_zero_turns_it_off() -> None:
    # λ 0.01 gives (21, 1); σ̂ 9.5 with k 1 → θ_ini ≥ 38, θ_min ≥ 9.5 → 10 (half to even)
    assert fast_thresholds("adaptive", 0.01, noise=9.5, noise_factor=1.0) == (38, 10)
    assert fast_thresholds("adaptive", 0.01, noise=9.5, noise_factor=2.0) == (76, 19)
    assert fast_thresholds("adaptive", 0.01, noise=9.5, noise_factor=0.0) == (21, 1)
    # a well-lit frame: the formulas already lie above the floor
    assert fast_thresholds("adaptive", 0.214, noise=1.75, noise_factor=1.0) == (47, 14)
    assert fast_thresholds("fixed", 0.01, noise=9.5, noise_factor=1.0) == (20, 7)
    with pytest.raises(ConfigError, match="noise"):
        fast_thresholds("adaptive", 0.1, noise=-1.0, noise_factor=2.0)


@pytest.mark.parametrize("sigma", [1.0, 2.0, 5.0, 10.0])
def test_noise_sigma_recovers_added_gaussian_noise(sigma: float) -> None:
    rng = np.random.default_rng(int(sigma))
    ramp = np.tile(np.linspace(60, 190, 320), (240, 1))  # smooth: no noise of its own
    noisy = np.clip(np.rint(ramp + rng.normal(0, sigma, ramp.shape)), 0, 255).astype(np.uint8)
    assert noise_sigma(noisy) == pytest.approx(sigma, rel=0.1, abs=0.3)


def test_noise_sigma_of_flat_and_tiny_images_is_zero() -> None:
    assert noise_sigma(np.full((48, 64), 77, np.uint8)) == 0.0
    assert noise_sigma(np.zeros((2, 64), np.uint8)) == 0.0


def test_the_extractor_raises_its_thresholds_on_a_noisy_dark_frame(real_frames) -> None:
    """A real frame darkened ×0.05 with noise σ 2 and AFE-enhanced: the floor lifts θ_ini
    from the formula's 21 to about 4σ̂ and θ_min from 1 to about σ̂, and more of the
    keypoints sit where the undarkened frame has one (fewer noise corners); on the
    undarkened frame the thresholds are the formulas'."""
    from aeroinspect.enhance import afe, contrast, histogram
    from aeroinspect.features import ORBConfig, ORBExtractor

    frame = real_frames["euroc"]
    rng = np.random.default_rng(0)
    dark = np.clip(np.rint(frame * 0.05 + rng.normal(0, 2, frame.shape)), 0, 255).astype(np.uint8)
    lam = contrast(histogram(dark))
    enhanced = afe(dark)
    floored = ORBExtractor(ORBConfig(threshold="adaptive")).extract(enhanced, lam)
    literal = ORBExtractor(ORBConfig(threshold="adaptive", noise_factor=0.0)).extract(enhanced, lam)
    assert literal.thresholds == fast_thresholds("adaptive", lam)
    sigma = noise_sigma(enhanced)
    assert sigma > 5.0
    assert floored.thresholds == (round(4 * sigma), round(sigma))
    truth = ORBExtractor().extract(frame).xy

    def on_real_corners(xy: np.ndarray) -> float:
        return float((np.linalg.norm(xy[:, None] - truth[None], axis=2).min(1) <= 2).mean())

    assert on_real_corners(floored.xy) > 1.5 * on_real_corners(literal.xy)
    bright_lam = contrast(histogram(frame))
    bright = ORBExtractor(ORBConfig(threshold="adaptive")).extract(frame, bright_lam)
    assert bright.thresholds == fast_thresholds("adaptive", bright_lam)
