"""VideoEnhancer: the entropy gate (Eq. 3.10–3.11), recompute counting, compensation."""

import math

import cv2
import numpy as np
import pytest

from aeroinspect.datasets.synthetic import darkening_sequence, inspection_scene
from aeroinspect.enhance import VideoEnhancer, afe, agcwd, agcwd_lut, entropy, histogram, iagcwd
from aeroinspect.errors import ConfigError


def uniform_levels(k: int, start: int = 10) -> np.ndarray:
    """An image whose k levels start..start+k−1 are equally frequent: H = ln k exactly."""
    return np.repeat(np.arange(start, start + k, dtype=np.uint8), 8 * 3).reshape(-1, 8 * 3)


def test_uniform_levels_have_entropy_ln_k() -> None:
    assert entropy(histogram(uniform_levels(20))) == pytest.approx(math.log(20))


def test_gate_reuses_within_005_and_recomputes_beyond() -> None:
    video = VideoEnhancer("agcwd", gate_row_step=1, compensate=False)
    first = uniform_levels(20)
    video(first)
    assert video.recomputes == 1
    # ln(21/20) = 0.0488 ≤ 0.05: the stored curve is reused, not recomputed
    reused = video(uniform_levels(21))
    assert video.recomputes == 1
    np.testing.assert_array_equal(reused, cv2.LUT(uniform_levels(21), agcwd_lut(histogram(first))))
    # ln(22/20) = 0.0953 > 0.05 against the *stored* entropy: recompute
    out = video(uniform_levels(22))
    assert video.recomputes == 2
    np.testing.assert_array_equal(out, agcwd(uniform_levels(22)))
    assert video.frames == 3 and video.recompute_rate == pytest.approx(2 / 3)


def test_gate_compares_with_stored_not_previous_frame() -> None:
    video = VideoEnhancer("agcwd", gate_row_step=1)
    for k in (40, 41, 42):  # each step 0.024-0.025 nats, 40 → 42 is 0.0488
        video(uniform_levels(k))
    assert video.recomputes == 1
    video(uniform_levels(43))  # ln(43/40) = 0.072 > 0.05
    assert video.recomputes == 2


def test_reused_frame_differs_from_per_frame_result() -> None:
    video = VideoEnhancer("agcwd", gate_row_step=1, compensate=False)
    video(uniform_levels(20))
    second = uniform_levels(21)
    assert not np.array_equal(video(second), agcwd(second))


def test_zero_gate_recomputes_every_changed_frame() -> None:
    video = VideoEnhancer("agcwd", entropy_gate=0.0, gate_row_step=1)
    for k in (20, 21, 22, 23):
        video(uniform_levels(k))
    assert video.recomputes == 4


@pytest.mark.parametrize(("method", "fn"), [("agcwd", agcwd), ("iagcwd", iagcwd), ("afe", afe)])
def test_recompute_frames_equal_the_per_frame_method(method: str, fn) -> None:
    frames = list(darkening_sequence(inspection_scene(96, 128, seed=3), frames=30, seed=1))
    video = VideoEnhancer(method)
    for i, frame in enumerate(frames):
        before = video.recomputes
        out = video(frame)
        if video.recomputes > before:
            np.testing.assert_array_equal(out, fn(frame), err_msg=f"frame {i}")
    assert 1 <= video.recomputes < len(frames)


def test_compensation_tracks_a_darkening_video_closely() -> None:
    frames = list(darkening_sequence(inspection_scene(120, 160, seed=0), frames=60, seed=0))
    refs = [agcwd(f) for f in frames]

    def close(compensate: bool) -> float:
        video = VideoEnhancer("agcwd", compensate=compensate)
        return float(
            np.mean(
                [np.abs(video(f).astype(int) - r) <= 3 for f, r in zip(frames, refs, strict=True)]
            )
        )

    assert close(True) >= 0.99
    assert close(False) < close(True)


def test_bright_frames_use_the_negative_curve() -> None:
    frames = list(
        darkening_sequence(
            inspection_scene(96, 128, seed=2), frames=10, start_mean=170, end_mean=165, seed=0
        )
    )
    video = VideoEnhancer("iagcwd")
    outs = [video(f) for f in frames]
    assert video.recomputes < len(frames) // 2
    for frame, out in zip(frames, outs, strict=True):
        assert np.mean(np.abs(out.astype(int) - iagcwd(frame)) <= 3) > 0.99


def test_colour_frames_keep_their_shape() -> None:
    grey = inspection_scene(48, 64, seed=0)
    out = VideoEnhancer("afe")(np.dstack([grey, grey, grey]))
    assert out.shape == (48, 64, 3)


def test_reset_forgets_everything() -> None:
    video = VideoEnhancer()
    video(uniform_levels(20))
    video.reset()
    assert (video.frames, video.recomputes, video.recompute_rate) == (0, 0, 0.0)


@pytest.mark.parametrize(
    "kwargs", [{"method": "clahe"}, {"entropy_gate": -1.0}, {"gate_row_step": 0}]
)
def test_bad_settings_are_refused(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        VideoEnhancer(**kwargs)
