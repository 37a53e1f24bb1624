"""``aeroinspect enhance``: enhance images, folders and videos; compare methods; print stats."""

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np
import typer
from rich.table import Table

from aeroinspect.cli._common import Staging, console, progress_bar, staged_output, write_json
from aeroinspect.config import build_config, load_yaml
from aeroinspect.datasets.media import (
    Source,
    VideoSink,
    is_image_path,
    is_video_path,
    iter_video,
    open_video,
    read_image,
    resolve_inputs,
    write_image,
)
from aeroinspect.enhance import (
    CURVE_METHODS,
    METHODS,
    ImageStats,
    VideoEnhancer,
    get_method,
    image_stats,
)
from aeroinspect.errors import InputError
from aeroinspect.report.enhance import comparison_figure

Enhancer = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Job:
    """One output file to produce from one input file of ``kind`` image or video."""

    source: Path
    target: Path
    kind: str


def plan_jobs(sources: list[Source], output: Path) -> list[Job]:
    """Map inputs to outputs: the same kind, same file names, under ``output``.

    One image (or video) with an ``output`` of the same kind writes exactly that file;
    otherwise ``output`` is a folder: images and videos go in it by name, a folder of
    images becomes a sub-folder of the same name.
    """
    single = len(sources) == 1 and sources[0].kind in ("image", "video")
    if single and (
        (sources[0].kind == "image" and is_image_path(output))
        or (sources[0].kind == "video" and is_video_path(output))
    ):
        jobs = [Job(sources[0].path, output, sources[0].kind)]
    else:
        if output.exists() and not output.is_dir():
            raise InputError(f"{output}: exists and is not a folder; give a folder for -o")
        jobs = []
        for src in sources:
            if src.kind == "folder":
                jobs += [Job(p, output / src.path.name / p.name, "image") for p in src.images]
            else:
                jobs.append(Job(src.path, output / src.path.name, src.kind))
    _check_targets(jobs)
    return jobs


def _check_targets(jobs: list[Job]) -> None:
    seen: dict[Path, Path] = {}
    for job in jobs:
        target = job.target.resolve()
        if target == job.source.resolve():
            raise InputError(f"{job.source}: the output would overwrite this input")
        if target in seen:
            raise InputError(f"{seen[target]} and {job.source} would both be written to {target}")
        seen[target] = job.source


def _with_alpha(enhancer: Enhancer, image: np.ndarray) -> np.ndarray:
    if image.ndim == 3 and image.shape[2] == 4:
        colour = enhancer(np.ascontiguousarray(image[:, :, :3]))
        return np.dstack([colour, image[:, :, 3]])
    return enhancer(image)


def _compare(image: np.ndarray, method: str, config: Any, path: Path, title: str) -> None:
    colour = image[:, :, :3] if image.ndim == 3 else image
    results = {
        name: entry.fn(colour, config if name == method else entry.config_type())
        for name, entry in METHODS.items()
    }
    comparison_figure(results, path, title)


def _mean_stats(items: list[ImageStats]) -> dict[str, float]:
    return {key: float(np.mean([asdict(s)[key] for s in items])) for key in asdict(items[0])}


class _Runner:
    """Runs the planned jobs into a staging area and gathers statistics."""

    def __init__(
        self,
        method: str,
        config: Any,
        reuse: bool,
        gate: float,
        stats: bool,
        compare: bool,
        staging: Staging,
    ) -> None:
        self.method, self.config, self.reuse, self.gate = method, config, reuse, gate
        self.want_stats, self.compare, self.staging = stats, compare, staging
        self.fn = get_method(method).fn
        self.records: list[dict[str, Any]] = []

    def _compare_path(self, job: Job) -> Path:
        return self.staging.path_for(job.target.with_name(f"{job.target.stem}_compare.png"))

    def image(self, job: Job) -> None:
        image = read_image(job.source)
        out = _with_alpha(lambda img: self.fn(img, self.config), image)
        write_image(self.staging.path_for(job.target), out)
        if self.compare:
            _compare(image, self.method, self.config, self._compare_path(job), job.source.name)
        record: dict[str, Any] = {"input": str(job.source), "output": str(job.target)}
        if self.want_stats:
            record["before"] = image_stats(image[..., :3]).as_dict()
            record["after"] = image_stats(out[..., :3]).as_dict()
        self.records.append(record)

    def video(self, job: Job, advance: Callable[[], None]) -> None:
        _, info = open_video(job.source)
        temporal = self.reuse and self.method in CURVE_METHODS
        video = VideoEnhancer(self.method, self.config, self.gate) if temporal else None
        before: list[ImageStats] = []
        after: list[ImageStats] = []
        frames = 0
        with VideoSink(
            self.staging.path_for(job.target), info.fps, info.width, info.height
        ) as sink:
            for frame in iter_video(job.source):
                out = video(frame) if video else self.fn(frame, self.config)
                sink.write(out)
                if frames == 0 and self.compare:
                    _compare(
                        frame,
                        self.method,
                        self.config,
                        self._compare_path(job),
                        f"{job.source.name}, frame 0",
                    )
                if self.want_stats:
                    before.append(image_stats(frame))
                    after.append(image_stats(out))
                frames += 1
                advance()
        record: dict[str, Any] = {
            "input": str(job.source),
            "output": str(job.target),
            "frames": frames,
        }
        if video:
            record["curve_recomputes"] = video.recomputes
        if self.want_stats:
            record["before"], record["after"] = _mean_stats(before), _mean_stats(after)
        self.records.append(record)


def _print_stats(records: list[dict[str, Any]]) -> None:
    table = Table(title="before → after (video: mean over frames)")
    for col in ("input", "mean", "contrast λ", "entropy (nats)", "FAST θ=20"):
        table.add_column(col, justify="left" if col == "input" else "right")
    for rec in records:
        b, a = rec["before"], rec["after"]
        table.add_row(
            Path(rec["input"]).name,
            f"{b['mean']:.1f} → {a['mean']:.1f}",
            f"{b['contrast']:.3f} → {a['contrast']:.3f}",
            f"{b['entropy']:.3f} → {a['entropy']:.3f}",
            f"{b['fast_corners']:.0f} → {a['fast_corners']:.0f}",
        )
    console.print(table)


def _frame_total(jobs: list[Job]) -> int:
    total = 0
    for job in jobs:
        if job.kind == "video":
            capture, _ = open_video(job.source)
            total += max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 1)  # an estimate
            capture.release()
        else:
            total += 1
    return total


def enhance_command(
    inputs: Annotated[
        list[Path], typer.Argument(metavar="INPUT...", help="Image files, image folders, videos.")
    ],
    output: Annotated[Path, typer.Option("--output", "-o", help="Output file or folder.")],
    method: Annotated[
        str, typer.Option("--method", "-m", help=f"One of: {', '.join(METHODS)}.")
    ] = "afe",
    config_file: Annotated[
        Path | None, typer.Option("--config", help="YAML file of the method's parameters.")
    ] = None,
    param: Annotated[
        list[str] | None,
        typer.Option("--param", "-p", help="Override a parameter, key=value (repeatable)."),
    ] = None,
    compare: Annotated[
        bool, typer.Option("--compare", help="Also write <name>_compare.png: every method.")
    ] = False,
    stats: Annotated[
        bool, typer.Option("--stats", help="Print mean, λ, entropy, FAST count before/after.")
    ] = False,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Write the results (with stats) as JSON.")
    ] = None,
    reuse: Annotated[
        bool, typer.Option(help="Videos: reuse the gamma curve while the entropy holds.")
    ] = True,
    entropy_gate: Annotated[
        float, typer.Option(help="Videos: entropy change (nats) that forces a new curve.")
    ] = 0.05,
) -> None:
    """Enhance low-light images, folders of images and videos (each written as the same kind).

    Example: aeroinspect enhance frames/ -o out/ --method afe --param beta_con=0.4 --stats
    """
    entry = get_method(method)
    mapping = load_yaml(config_file) if config_file else None
    config = build_config(entry.config_type, mapping, param or [], where=str(config_file))
    jobs = plan_jobs(resolve_inputs(inputs), output)
    want_stats = stats or json_path is not None
    with staged_output(output) as staging, progress_bar() as bar:
        runner = _Runner(method, config, reuse, entropy_gate, want_stats, compare, staging)
        task = bar.add_task(f"enhance ({method})", total=_frame_total(jobs))
        for job in jobs:
            if job.kind == "video":
                runner.video(job, lambda: bar.advance(task))
            else:
                runner.image(job)
                bar.advance(task)
    if stats:
        _print_stats(runner.records)
    if json_path is not None:
        write_json(json_path, {"method": method, "config": asdict(config), "items": runner.records})
    console.print(f"wrote {len(jobs)} output(s) to {output}")
