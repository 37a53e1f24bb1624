"""Worker processes: a fresh interpreter on a socket pair.

Work that would fight the calling process for its interpreter lock (an ORB extraction's
Python glue, the detector's enhancement and post-processing) runs in a process of its
own. The worker is started with ``python -c`` (not multiprocessing's spawn, which would
run the caller's script again in it), is handed one end of a socket pair, and runs
``serve(conn)`` from the module named by the caller; it ends when ``serve`` returns —
on a None message, or when the caller is gone and the socket closes.
"""

import contextlib
import importlib
import os
import socket
import subprocess
import sys
import traceback
from multiprocessing.connection import Connection


def start(serve: str) -> tuple[subprocess.Popen, Connection]:
    """A worker running ``serve`` (``"package.module:function"``, called with the
    worker's end of the connection) and the caller's end of that connection."""
    ours, theirs = socket.socketpair()
    entry = "from aeroinspect.workers import _child; _child()"
    process = subprocess.Popen(
        [sys.executable, "-c", entry, str(theirs.fileno()), serve], pass_fds=[theirs.fileno()]
    )
    theirs.close()
    return process, Connection(ours.detach())


def stop(process: subprocess.Popen, conn: Connection, timeout: float = 2.0) -> None:
    """Ask the worker to end (a None message), wait ``timeout`` s, then kill it."""
    with contextlib.suppress(BrokenPipeError, OSError):
        conn.send(None)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    conn.close()


def exit_status(process: subprocess.Popen, timeout: float = 1.0) -> int | None:
    """The worker's exit status once it stopped (None: still running after ``timeout``)."""
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        return None


def _child() -> None:
    """The worker's entry: the socket's descriptor and ``module:function`` are its two
    arguments. The worker writes no files, so it leaves without the interpreter's
    teardown (with torch loaded, about a second of CPU that the caller's cores would pay
    after the work is done); an error that escapes ``serve`` is printed and exits 1."""
    conn = Connection(int(sys.argv[1]))
    module, function = sys.argv[2].split(":")
    code = 0
    try:
        getattr(importlib.import_module(module), function)(conn)
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        conn.close()
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)
