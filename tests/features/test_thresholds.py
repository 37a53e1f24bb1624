"""Eq. 5.18–5.19 against hand values."""

import pytest

from aeroinspect.errors import ConfigError
from aeroinspect.features import fast_thresholds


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
