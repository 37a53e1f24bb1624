"""``aeroinspect demo``: the built-in default job, the simulated inspection of a dark
pressure vessel (``sim run`` with its defaults). ``--quick`` instead enhances a generated
dark view of a vessel's riveted, welded, stained plates with every method, in seconds.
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
    quick: Annotated[
        bool, typer.Option(help="Only the enhancement comparison on a generated dark scene.")
    ] = False,
    light: Annotated[
        float | None, typer.Option(help="Light level (flight: 1.0; quick scene: 0.12).")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of the noise.")] = 0,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the summary.")] = None,
    cpu_factor: Annotated[
        float, typer.Option(help="Flight: the VO's latency = its CPU time × this.")
    ] = 1.0,
    lockstep: Annotated[
        bool, typer.Option(help="Flight: the VO instantaneous in simulated time.")
    ] = False,
) -> None:
    """Fly the default inspection mission in the dark simulated vessel with the afe front
    end, each VO pose reaching the controller after the VO's compute time, and write the
    report (a few minutes on 2 cores); --quick: enhancement only."""
    if not quick:
        from aeroinspect.cli.sim import run_command

        run_command(
            output,
            light=1.0 if light is None else light,
            seed=seed,
            json_path=json_path,
            lockstep=lockstep,
            cpu_factor=cpu_factor,
        )
        return
    light = 0.12 if light is None else light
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
