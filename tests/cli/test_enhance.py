"""``aeroinspect enhance`` on images, folders and videos; stats, JSON, compare; bad input."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.datasets.media import VideoSink, count_frames, read_image, write_image
from aeroinspect.datasets.synthetic import dark_frame, inspection_scene
from aeroinspect.enhance import AFEConfig, afe, agcwd


@pytest.fixture
def dark() -> np.ndarray:
    return dark_frame(inspection_scene(120, 160, seed=1), seed=1)


def no_partial_left(root: Path) -> bool:
    return not [p for p in root.rglob("*") if "partial" in p.name]


def test_single_image_to_file(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "in.png", dark)
    result = run("enhance", tmp_path / "in.png", "-o", tmp_path / "out.png")
    assert result.code == 0, result.err
    np.testing.assert_array_equal(read_image(tmp_path / "out.png"), afe(dark))


def test_method_and_params_are_applied(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "in.png", dark)
    run("enhance", tmp_path / "in.png", "-o", tmp_path / "a.png", "-m", "agcwd")
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), agcwd(dark))
    run(
        "enhance",
        tmp_path / "in.png",
        "-o",
        tmp_path / "b.png",
        "-p",
        "beta_con=0.8",
        "--param",
        "sigma=2",
    )
    expected = afe(dark, AFEConfig(beta_con=0.8, sigma=2.0))
    np.testing.assert_array_equal(read_image(tmp_path / "b.png"), expected)


def test_folder_and_files_into_folder_with_stats(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "frames" / "000.png", dark)
    write_image(tmp_path / "frames" / "001.png", dark[::-1].copy())
    colour = np.dstack([dark, dark, dark // 2])
    write_image(tmp_path / "c.jpg", colour)
    result = run(
        "enhance",
        tmp_path / "frames",
        tmp_path / "c.jpg",
        "-o",
        tmp_path / "out",
        "--stats",
        "--json",
        tmp_path / "r.json",
    )
    assert result.code == 0, result.err
    assert sorted(
        p.relative_to(tmp_path / "out").as_posix() for p in (tmp_path / "out").rglob("*.*")
    ) == ["c.jpg", "frames/000.png", "frames/001.png"]
    assert read_image(tmp_path / "out" / "c.jpg").shape == colour.shape
    assert "000.png" in result.out and "→" in result.out
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["method"] == "afe" and report["config"]["beta_con"] == 0.3
    for item in report["items"]:
        assert item["after"]["contrast"] > item["before"]["contrast"]


def test_compare_writes_a_figure(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "in.png", dark)
    assert run("enhance", tmp_path / "in.png", "-o", tmp_path / "o", "--compare").code == 0
    figure = cv2.imread(str(tmp_path / "o" / "in_compare.png"))
    assert figure is not None and figure.shape[1] > 5 * figure.shape[0] / 2


def test_alpha_channel_is_kept(run, tmp_path: Path, dark: np.ndarray) -> None:
    alpha = np.full_like(dark, 77)
    write_image(tmp_path / "rgba.png", np.dstack([dark, dark, dark, alpha]))
    assert run("enhance", tmp_path / "rgba.png", "-o", tmp_path / "o.png").code == 0
    out = read_image(tmp_path / "o.png")
    assert out.shape[2] == 4 and (out[:, :, 3] == 77).all()


def test_video_in_video_out(run, tmp_path: Path, dark: np.ndarray) -> None:
    with VideoSink(tmp_path / "clip.avi", 20.0, dark.shape[1], dark.shape[0]) as sink:
        for i in range(12):
            sink.write(np.clip(dark.astype(int) + i, 0, 255).astype(np.uint8))
    result = run(
        "enhance",
        tmp_path / "clip.avi",
        "-o",
        tmp_path / "out",
        "-m",
        "agcwd",
        "--json",
        tmp_path / "v.json",
        "--compare",
    )
    assert result.code == 0, result.err
    assert count_frames(tmp_path / "out" / "clip.avi") == 12
    item = json.loads((tmp_path / "v.json").read_text())["items"][0]
    assert item["frames"] == 12 and 1 <= item["curve_recomputes"] < 12
    assert item["after"]["mean"] > item["before"]["mean"] + 20
    assert (tmp_path / "out" / "clip_compare.png").is_file()


def test_lime_real_photos_gain_contrast_and_corners(run, tmp_path: Path, shared_data: Path) -> None:
    """Acceptance: AFE raises λ and the FAST count of every real low-light photo."""
    images = shared_data / "lowlight_lime_real" / "images"
    result = run(
        "enhance",
        images,
        "-o",
        tmp_path / "out",
        "--method",
        "afe",
        "--stats",
        "--json",
        tmp_path / "lime.json",
    )
    assert result.code == 0, result.err
    items = json.loads((tmp_path / "lime.json").read_text())["items"]
    assert len(items) == 6
    for item in items:
        assert item["after"]["contrast"] > item["before"]["contrast"], item["input"]
        assert item["after"]["fast_corners"] > item["before"]["fast_corners"], item["input"]


def _fails_cleanly(result, out: Path, root: Path, match: str) -> None:
    assert result.code == 2
    assert result.err.count("\n") == 1, result.err
    assert match in result.err
    assert not out.exists() or not any(out.rglob("*"))
    assert no_partial_left(root)


def test_missing_input(run, tmp_path: Path) -> None:
    out = tmp_path / "out"
    _fails_cleanly(
        run("enhance", tmp_path / "nope.png", "-o", out), out, tmp_path, "no such file or folder"
    )


def test_corrupt_image_in_folder_leaves_no_partial_output(
    run, tmp_path: Path, dark: np.ndarray
) -> None:
    write_image(tmp_path / "in" / "a.png", dark)
    (tmp_path / "in" / "b.png").write_bytes(b"garbage")
    out = tmp_path / "out"
    _fails_cleanly(
        run("enhance", tmp_path / "in", "-o", out), out, tmp_path, "b.png: not a readable image"
    )


def test_empty_folder(run, tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    out = tmp_path / "out"
    _fails_cleanly(run("enhance", tmp_path / "in", "-o", out), out, tmp_path, "folder is empty")


def test_folder_with_junk(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "in" / "a.png", dark)
    (tmp_path / "in" / "readme.txt").write_text("junk")
    out = tmp_path / "out"
    _fails_cleanly(run("enhance", tmp_path / "in", "-o", out), out, tmp_path, "readme.txt")


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["-m", "retinex"], "unknown enhancement method"),
        (["-p", "nope=1"], "unknown parameter"),
        (["-p", "ksize=4"], "odd"),
    ],
)
def test_bad_method_or_param(
    run, tmp_path: Path, dark: np.ndarray, args: list[str], match: str
) -> None:
    write_image(tmp_path / "in.png", dark)
    out = tmp_path / "out"
    _fails_cleanly(run("enhance", tmp_path / "in.png", "-o", out, *args), out, tmp_path, match)


def test_refuses_to_overwrite_input(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "in.png", dark)
    result = run("enhance", tmp_path / "in.png", "-o", tmp_path / "in.png")
    assert result.code == 2 and "overwrite" in result.err
    np.testing.assert_array_equal(read_image(tmp_path / "in.png"), dark)


def test_output_name_collision(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "a" / "x.png", dark)
    write_image(tmp_path / "b" / "x.png", dark)
    result = run(
        "enhance", tmp_path / "a" / "x.png", tmp_path / "b" / "x.png", "-o", tmp_path / "out"
    )
    assert result.code == 2 and "both be written" in result.err


def test_config_file_then_param(run, tmp_path: Path, dark: np.ndarray) -> None:
    write_image(tmp_path / "in.png", dark)
    (tmp_path / "afe.yaml").write_text("beta_con: 0.8\nsigma: 3.0\n")
    result = run(
        "enhance",
        tmp_path / "in.png",
        "-o",
        tmp_path / "o.png",
        "--config",
        tmp_path / "afe.yaml",
        "-p",
        "sigma=2",
        "--json",
        tmp_path / "r.json",
    )
    assert result.code == 0, result.err
    expected = afe(dark, AFEConfig(beta_con=0.8, sigma=2.0))
    np.testing.assert_array_equal(read_image(tmp_path / "o.png"), expected)
    assert json.loads((tmp_path / "r.json").read_text())["config"]["sigma"] == 2.0
