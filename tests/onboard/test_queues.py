"""The drop-oldest queue between pipeline stages."""

import threading

from aeroinspect.onboard.queues import DropOldest


def test_a_full_queue_drops_the_oldest_and_counts_it() -> None:
    seen: list[int] = []
    q: DropOldest[int] = DropOldest(2, seen.append)
    for i in range(5):
        q.put(i)
    assert q.dropped == 3 and len(q) == 2 and seen == [0, 1, 2]
    assert q.get() == 3 and q.get() == 4


def test_close_drains_or_drops() -> None:
    q: DropOldest[int] = DropOldest(3)
    q.put(1)
    q.put(2)
    q.close(drain=True)
    assert [q.get(), q.get(), q.get()] == [1, 2, None]
    seen: list[int] = []
    r: DropOldest[int] = DropOldest(3, seen.append)
    r.put(1)
    r.close(drain=False)
    r.put(2)  # after close: counted as dropped
    assert r.get() is None and r.dropped == 2 and seen == [1, 2]


def test_get_waits_for_a_producer() -> None:
    q: DropOldest[str] = DropOldest(1)
    threading.Timer(0.5, q.put, ("late",)).start()
    assert len(q) == 0  # empty when get() is called: the item it returns came later
    assert q.get(timeout=2.0) == "late"
    assert q.get(timeout=0.05) is None


def test_the_detector_thread_runs_nicer_than_the_rest() -> None:
    """Linux gives each thread its own nice value: the detector's goes up, the caller's
    (the odometry's, say) stays."""
    import os
    import threading

    from aeroinspect.onboard.pipeline import _nicer

    me = threading.get_native_id()
    before = os.getpriority(os.PRIO_PROCESS, me)
    seen: dict[str, int] = {}

    def detector() -> None:
        tid = threading.get_native_id()
        seen["start"] = os.getpriority(os.PRIO_PROCESS, tid)
        _nicer(5)
        seen["after"] = os.getpriority(os.PRIO_PROCESS, tid)

    t = threading.Thread(target=detector)
    t.start()
    t.join()
    assert seen["after"] == min(seen["start"] + 5, 19)
    assert os.getpriority(os.PRIO_PROCESS, me) == before
