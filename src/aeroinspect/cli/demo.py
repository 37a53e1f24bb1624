"""``aeroinspect demo``: the built-in default job.

Until the simulated vessel inspection exists, the demo renders a dark view of a
vessel's riveted, welded, stained plates (spotlight only, mean grey level < 30), enhances
it with every method and writes the images, a comparison figure and the statistics.
"""

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aeroinspect.cli._common import console, staged_output, write_json
from aeroinspect.datasets.media import write_image
from aeroinspect.datasets.synthetic import dark_frame, inspection_scene
from aeroinspect.enhance import METHODS, image_stats
from aeroinspect.report.enhance import comparison_figure


def demo_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder.")] = Path(
        "out/demo"
    ),
    light: Annotated[float, typer.Option(help="Spotlight level (scales the scene).")] = 0.12,
    seed: Annotated[int, typer.Option(help="Seed of the generated scene and noise.")] = 0,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the stats.")] = None,
) -> None:
    """Enhance a generated dark vessel scene with every method; write the comparison figure."""
    dark = dark_frame(inspection_scene(seed=seed), light=light, seed=seed)
    results = {name: entry.fn(dark, entry.config_type()) for name, entry in METHODS.items()}
    stats = {name: image_stats(img).as_dict() for name, img in results.items()}
    with staged_output(output) as staging:
        for name, image in results.items():
            write_image(staging.path_for(output / f"{name}.png"), image)
        comparison_figure(
            results,
            staging.path_for(output / "compare.png"),
            f"generated dark vessel scene (light {light}, seed {seed})",
        )
        write_json(
            staging.path_for(output / "stats.json"),
            {"light": light, "seed": seed, "methods": stats},
        )
    table = Table(title=f"dark scene, light {light}: every enhancement method")
    for col in ("method", "mean", "contrast λ", "entropy (nats)", "FAST θ=20"):
        table.add_column(col, justify="left" if col == "method" else "right")
    for name, s in stats.items():
        table.add_row(
            name,
            f"{s['mean']:.1f}",
            f"{s['contrast']:.3f}",
            f"{s['entropy']:.3f}",
            str(s["fast_corners"]),
        )
    console.print(table)
    console.print(f"wrote {output / 'compare.png'} and one image per method to {output}")
    if json_path is not None:
        write_json(json_path, {"light": light, "seed": seed, "methods": stats})
