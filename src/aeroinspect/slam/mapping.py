"""Local mapping off the tracking path (ORB-SLAM's LocalMapping thread).

At a keyframe the tracker inserts the keyframe and its new points itself (cheap), copies
the local bundle-adjustment problem out of the map (:func:`ba.window_problem`) and hands it
to :class:`LocalMapper`, which solves it on a thread of its own: the compiled solver
releases the GIL, so on two cores tracking goes on with the next frames meanwhile.

The result is applied on a fixed schedule, ``delay`` frames after the solve was started
(``TrackerConfig.mapping_delay``): at the start of that frame the tracker takes it,
waiting for it only when the solver has not finished by then (counted in
:attr:`LocalMapper.waits` and :attr:`LocalMapper.waited`). A result is therefore never
applied earlier or later than its frame, whatever the machine's speed or load, and a run
is reproducible to the bit — applying results whenever they happened to be ready made
the trajectory depend on the timing: on a fresh install, where the solver's first call
compiles it, KITTI stereo's ATE went from 44 to 70 mm. It is applied as ORB-SLAM's map
does (:meth:`LocalMapper.collect`):

- the window's keyframes and points take their optimised values;
- what changed while the solver ran is carried along rigidly with the window's newest
  keyframe (its correction ``C = T_new · T_old⁻¹``): keyframes inserted since, the points
  they created, and the tracker's current pose (and its velocity's direction), so that
  the motion model sees no jump and the later keyframes stay consistent with their
  reference.

A keyframe that arrives while a solve is running is inserted at once and optimised by the
next solve, started as soon as the running one has been collected (ORB-SLAM aborts the
running BA instead; with one solver thread on two cores waiting for the next frame costs
less than starting over).
"""

import copy
import threading
import time
from dataclasses import dataclass

import numpy as np

from aeroinspect.slam.ba import WindowProblem, WindowSolution, apply, solve
from aeroinspect.slam.map import Map

MAPPING_MODES = ("thread", "inline")


@dataclass
class _Job:
    problem: WindowProblem
    points_before: int  # map points that existed when the problem was copied out
    keyframes_before: frozenset[int]  # keyframe ids that existed then
    done: threading.Event
    due: int  # the frame at whose start the result is applied
    solution: WindowSolution | None = None
    error: BaseException | None = None


class LocalMapper:
    """Solves one local BA problem at a time on a worker thread. ``hold``: an event the
    worker waits for before it solves (for tests: tracking must go on meanwhile).
    :attr:`solved` and :attr:`applied` count the solves finished and collected;
    :attr:`waits` the collections that had to wait for the solver, :attr:`waited` the
    seconds they waited in all."""

    def __init__(
        self, solver: str = "schur", reject: bool = False, hold: threading.Event | None = None
    ) -> None:
        self.solver, self.reject, self.hold = solver, reject, hold
        self._job: _Job | None = None
        self.solved = 0
        self.applied = 0
        self.waits = 0
        self.waited = 0.0

    @property
    def busy(self) -> bool:
        """A problem has been submitted and not yet collected."""
        return self._job is not None

    @property
    def due(self) -> int | None:
        """The frame at whose start the running solve's result is applied."""
        return None if self._job is None else self._job.due

    @property
    def problem(self) -> WindowProblem | None:
        """The problem being solved (or solved and not yet collected)."""
        return None if self._job is None else self._job.problem

    def submit(self, world: Map, problem: WindowProblem, due: int) -> None:
        """Start solving ``problem``; its result is applied by ``collect(world, due)``."""
        if self._job is not None:
            raise RuntimeError("local mapping is busy: collect the running solve first")
        job = _Job(
            problem,
            len(world.positions),
            frozenset(kf.id for kf in world.keyframes),
            threading.Event(),
            due,
        )
        self._job = job
        threading.Thread(target=self._work, args=(job,), name="local-ba", daemon=True).start()

    def _work(self, job: _Job) -> None:
        try:
            if self.hold is not None:
                self.hold.wait()
            job.solution = solve(job.problem, self.solver, reject=self.reject)
            self.solved += 1
        except BaseException as exc:  # re-raised on the tracking thread by collect()
            job.error = exc
        finally:
            job.done.set()

    def __deepcopy__(self, memo: dict) -> "LocalMapper":
        """A copy (of a tracker, say) waits for the running solve and holds its result,
        uncollected, as the original does."""
        self.wait()
        other = LocalMapper(self.solver, self.reject, self.hold)
        other.solved, other.applied = self.solved, self.applied
        other.waits, other.waited = self.waits, self.waited
        job = self._job
        if job is not None:
            done = threading.Event()
            done.set()
            other._job = _Job(
                copy.deepcopy(job.problem, memo),
                job.points_before,
                job.keyframes_before,
                done,
                job.due,
                copy.deepcopy(job.solution, memo),
                job.error,
            )
        return other

    def wait(self) -> None:
        """Block until the running solve (if any) has finished (not collected)."""
        if self._job is not None:
            self._job.done.wait()

    def collect(self, world: Map, frame: int) -> np.ndarray | None:
        """At the start of ``frame``: if the running solve is due (``frame`` ≥ the ``due``
        it was submitted with), wait for it if need be, write it into ``world`` and carry
        what was added since along with the window's newest keyframe; return that
        correction (4×4; None when nothing was due or that keyframe was culled
        meanwhile). A solve that failed raises its error here."""
        job = self._job
        if job is None or frame < job.due:
            return None
        if not job.done.is_set():
            t0 = time.perf_counter()
            job.done.wait()
            self.waits += 1
            self.waited += time.perf_counter() - t0
        self._job = None
        if job.error is not None:
            raise RuntimeError("local bundle adjustment failed") from job.error
        correction = apply(world, job.solution, job.problem.fixed, job.problem)
        self.applied += 1
        if correction is None:
            return None
        for kf in world.keyframes:
            if kf.id not in job.keyframes_before:
                kf.T_wc = correction @ kf.T_wc
        new = np.arange(job.points_before, len(world.positions))
        if len(new):
            world.positions[new] = world.positions[new] @ correction[:3, :3].T + correction[:3, 3]
        return correction
