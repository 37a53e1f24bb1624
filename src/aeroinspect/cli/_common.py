"""Helpers shared by the CLI commands: staged output, JSON results, consoles."""

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

console = Console()
err_console = Console(stderr=True)


class Staging:
    """Collect output files in a hidden folder; move them into place only when all succeeded.

    A failure part-way leaves no partial output behind: the folder is deleted instead.
    """

    def __init__(self, beside: Path) -> None:
        beside.parent.mkdir(parents=True, exist_ok=True)
        self.root = Path(tempfile.mkdtemp(prefix=f".{beside.name}.partial-", dir=beside.parent))
        self._moves: list[tuple[Path, Path]] = []

    def path_for(self, final: Path) -> Path:
        """A staged path that will become ``final`` on :meth:`commit`."""
        staged = self.root / str(len(self._moves)) / final.name
        staged.parent.mkdir(parents=True)
        self._moves.append((staged, final))
        return staged

    def commit(self) -> None:
        for staged, final in self._moves:
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(staged, final)
        shutil.rmtree(self.root)

    def abort(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


@contextmanager
def staged_output(beside: Path) -> Iterator[Staging]:
    """Context manager around :class:`Staging`: commit on success, abort on any exception."""
    staging = Staging(beside)
    try:
        yield staging
    except BaseException:
        staging.abort()
        raise
    staging.commit()


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` as indented JSON, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(payload, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)


def progress_bar() -> Progress:
    """A progress bar on stderr (vanishes when done; silent when stderr is not a terminal)."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
        disable=not err_console.is_terminal,
    )
