"""FAST thresholds: ORB-SLAM3's fixed pair, or the thesis' contrast-adaptive pair (§5.3.2).

Adaptive (Eq. 5.18–5.19), with λ the normalised contrast std/255 of the frame::

    θ_ini = round(ω·λ + 20),   θ_min = max(1, round(ω·λ / 2)),   ω = 128
"""

from aeroinspect.errors import ConfigError

POLICIES = ("fixed", "adaptive")


def fast_thresholds(
    policy: str,
    contrast: float,
    fixed: tuple[int, int] = (20, 7),
    omega: float = 128.0,
) -> tuple[int, int]:
    """``(θ_ini, θ_min)`` for ``policy`` ``"fixed"`` or ``"adaptive"`` at contrast λ ∈ [0, 1]."""
    if policy == "fixed":
        return fixed
    if policy != "adaptive":
        raise ConfigError(f"unknown threshold policy {policy!r}; choose one of {POLICIES}")
    if not 0.0 <= contrast <= 1.0:
        raise ConfigError(f"contrast λ must lie in [0, 1], got {contrast}")
    return round(omega * contrast + 20.0), max(1, round(omega * contrast / 2.0))
