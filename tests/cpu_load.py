"""A bounded CPU load for `make test-loaded`: ``--workers`` processes spinning at normal
priority for at most ``--seconds``, each ending early when the process that started it
is gone. Not a test (pytest collects only test_*.py)."""

import argparse
import multiprocessing
import os
import time


def spin(seconds: float, parent: int) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end and os.getppid() == parent:
        for _ in range(200_000):  # about 10 ms of arithmetic between checks
            pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--seconds", type=float, default=3600.0)
    args = parser.parse_args()
    me = os.getpid()
    workers = [multiprocessing.Process(target=spin, args=(args.seconds, me), daemon=True)
               for _ in range(args.workers)]  # fmt: skip
    for w in workers:
        w.start()
    for w in workers:
        w.join()


if __name__ == "__main__":
    main()
