"""Mutations of valid files for the fuzz targets, and the property they check.

``make test`` runs a fixed, derandomised budget (``AEROINSPECT_FUZZ_EXAMPLES``, 40 a
target); ``make fuzz`` runs many more, with fresh randomness."""

import os
from collections.abc import Callable
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from aeroinspect.errors import ConfigError, InputError

EXAMPLES = int(os.environ.get("AEROINSPECT_FUZZ_EXAMPLES", "40"))
FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize="AEROINSPECT_FUZZ_EXAMPLES" not in os.environ,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    database=None,
)


@st.composite
def mutated(draw: st.DrawFn, valid: bytes) -> bytes:
    """``valid`` changed by one to four edits, or replaced by random bytes or text."""
    kind = draw(st.sampled_from(["edit", "edit", "edit", "bytes", "text"]))
    if kind == "bytes":
        return draw(st.binary(max_size=300))
    if kind == "text":
        return draw(st.text(max_size=200)).encode("utf-8", "surrogatepass")
    data = bytearray(valid)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "cut", "insert", "delete", "lines", "swap"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "flip" and data:
            data[at] = draw(st.integers(0, 255))
        elif op == "cut":
            del data[at:]
        elif op == "insert":
            noise = draw(st.sampled_from([b"", b"-", b"nan", b"inf", b"1e999", b":", b",",
                                          b"\n", b"\x00", b"\xff\xfe", b"[", b"{", b"'",
                                          b"<", b"</", b"&", b" 0 ", b"-1"]))  # fmt: skip
            data[at:at] = noise or draw(st.binary(max_size=8))
        elif op == "delete":
            del data[at : at + draw(st.integers(1, 20))]
        elif op == "lines":
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines = lines[:i] + lines[i + 1 :] if draw(st.booleans()) else [*lines, lines[i]]
            data = bytearray(b"\n".join(lines))
        elif op == "swap" and len(data) > 1:
            j = draw(st.integers(0, len(data) - 1))
            data[at], data[j] = data[j], data[at]
    return bytes(data)


def holds(parse: Callable[[Path], object], path: Path, data: bytes) -> None:
    """The property: ``parse`` returns, or raises one of our errors naming ``path``."""
    path.write_bytes(data)
    try:
        parse(path)
    except (InputError, ConfigError) as exc:
        assert path.name in str(exc), f"the error does not name the file: {exc}"
