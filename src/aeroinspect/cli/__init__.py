"""The ``aeroinspect`` command line: one sub-command per pipeline stage."""

import sys
from collections.abc import Sequence
from typing import Annotated

import typer

from aeroinspect import __version__
from aeroinspect.cli.calibrate import calibrate_command
from aeroinspect.cli.datasets import app as datasets_app
from aeroinspect.cli.demo import demo_command
from aeroinspect.cli.detect import app as detect_app
from aeroinspect.cli.enhance import enhance_command
from aeroinspect.cli.eval import app as eval_app
from aeroinspect.cli.features import app as features_app
from aeroinspect.cli.keypoints import app as keypoints_app
from aeroinspect.cli.onboard import compare_command, onboard_command, report_command
from aeroinspect.cli.ros import ros_command
from aeroinspect.cli.sim import app as sim_app
from aeroinspect.cli.slam import app as slam_app
from aeroinspect.errors import AeroinspectError

app = typer.Typer(
    name="aeroinspect",
    help="Autonomous visual inspection of dark, confined assets by a small drone.",
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"aeroinspect {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_show_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    """Autonomous visual inspection of dark, confined assets by a small drone."""


app.command("enhance")(enhance_command)
app.command("demo")(demo_command)
app.command("calibrate")(calibrate_command)
app.command("onboard")(onboard_command)
app.command("report")(report_command)
app.command("report-compare", hidden=True)(compare_command)  # `report compare A B`
app.command("ros")(ros_command)
app.add_typer(features_app, name="features")
app.add_typer(keypoints_app, name="keypoints")
app.add_typer(eval_app, name="eval")
app.add_typer(datasets_app, name="datasets")
app.add_typer(slam_app, name="slam")
app.add_typer(sim_app, name="sim")
app.add_typer(detect_app, name="detect")


def _fail(message: str) -> int:
    print(f"aeroinspect: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; bad input ends with one line on stderr and exit status 2."""
    args = list(sys.argv[1:] if argv is None else argv) or ["--help"]
    if args[:2] == ["report", "compare"]:  # a sub-command beside `report RECORDING`
        args = ["report-compare", *args[2:]]
    command = typer.main.get_command(app)
    try:
        result = command.main(args=args, prog_name="aeroinspect", standalone_mode=False)
    except typer.TyperException as exc:  # usage errors: bad option, missing argument
        return _fail(exc.format_message() if hasattr(exc, "format_message") else str(exc))
    except AeroinspectError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.filename or ''}: {exc.strerror or exc}")
    except (typer.Abort, KeyboardInterrupt):
        return 130
    return result if isinstance(result, int) else 0
