"""The client side of the build: a Dask client, and the rounds of seeds it submits until the
range is covered or a budget is spent (:func:`build_atlas`)."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from motionspec.atlas.file import atlas_document, seed_key, write_atlas
from motionspec.atlas.grid import (
    MAX_GRID_TARGETS,
    PROBES_PER_GRID_TARGET,
    TargetRange,
    _normalise,
    cell_centres,
    check_ranges,
    default_points,
    grid_targets,
    probe_targets,
)
from motionspec.atlas.seeding import _State, next_seeds
from motionspec.atlas.worker import build_seed
from motionspec.errors import MotionspecError, SolveError, SpecError

#: Retries of a seed task whose worker raised (a worker that dies is rescheduled by Dask).
RETRIES = 2

Progress = Callable[[str], None]


@contextmanager
def _client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, or of a LocalCluster of ``workers``
    single-threaded worker processes (the solvers are not thread-parallel)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SpecError("--scheduler", f"cannot connect to {scheduler} ({exc})",
                            "start one with `dask scheduler` and `dask worker ADDRESS`, or "
                            "leave --scheduler out for a local cluster") from None
        try:
            yield client
        finally:
            client.close()
        return
    # The scheduler's HTTP server (health, and the dashboard when bokeh is installed) on a
    # free loopback port: its default, 8787, may be taken by another cluster on the machine.
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client


def build_atlas(task_path: Path, ranges: Sequence[TargetRange], folder: Path, *,
                workers: int, scheduler: str | None = None, max_boxes: int = 20,
                seconds: float | None = None, box_seconds: float = 60.0,
                points: Sequence[int] | None = None, batch: int | None = None,
                equalities: Sequence[str] | None = None,
                parameters: list[dict[str, Any]] | dict[str, Any] | None = None,
                progress: Progress | None = None) -> dict[str, Any]:
    """Build (or resume) the atlas of ``task_path`` over ``ranges`` into ``folder``.

    Seeds are Dask tasks (:func:`build_seed`) on a LocalCluster of ``workers`` processes or
    on the cluster at ``scheduler``; ``batch`` seeds per round (default: ``workers``),
    ``max_boxes`` seeds in all, new rounds only within ``seconds``; re-planning keeps
    ``equalities`` (default: all); each box grows ``parameters`` (the task's
    ``inflate.parameters`` format; default: the task's). Writes and returns the
    ``atlas.json`` document.
    """
    from distributed import as_completed

    from motionspec.inflation import inflate_spec
    from motionspec.sip.kernels import build_kernels
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    say = progress or (lambda _m: None)
    start = time.perf_counter()
    task = load_task(task_path)
    check_ranges(ranges, task.targets)
    points = list(points or default_points(ranges))
    if math.prod(points) > MAX_GRID_TARGETS:
        raise SpecError("--grid", f"{math.prod(points)} grid targets in all: at most "
                        f"{MAX_GRID_TARGETS:,}", "give fewer --grid points per range")
    problem = compile_task(task)
    # Bad box parameters are bad input before any cluster starts (auto ones are checked by
    # picking them at the initial guess; each seed picks its own at its X*).
    inflate_spec(problem, problem.initial_guess(), parameters)
    labels = [eq.label for eq in problem.equalities]
    for name in equalities or ():
        if name not in labels:
            raise SpecError("--equalities", f"unknown equality {name!r}",
                            f"name one of {', '.join(labels)}")
    equalities = sorted(equalities) if equalities else None
    say("compiling the task's kernels once, into the kernel cache the workers load from")
    build_kernels(problem.point_function, task.solver.compile)
    grid = grid_targets(ranges, points)
    state = _State(grid, cell_centres(grid, points),
                   probe_targets(ranges, PROBES_PER_GRID_TARGET * len(grid)))
    targets = state.targets
    unit = _normalise(targets, ranges)
    names = [r.name for r in ranges]
    own = np.array([min(max(task.targets[r.name], r.lower), r.upper) for r in ranges])
    first = int(np.argmin(np.max(np.abs(unit[:len(grid)] - _normalise(own[None], ranges)),
                                 axis=1)))
    batch = batch or workers
    rounds = 0
    cluster_name = scheduler or f"LocalCluster({workers} workers)"
    say(f"atlas of {task.name} over {', '.join(names)}: {len(grid)} grid targets, "
        f"on {cluster_name}")
    doc: dict[str, Any] = {}

    def build() -> dict[str, Any]:  # atlas.json's record of how it was built
        return {"box_seconds": box_seconds, "max_boxes": max_boxes, "seconds": seconds,
                "batch": batch, "workers": workers, "scheduler": scheduler,
                "parameters": parameters, "rounds": rounds,
                "elapsed": round(time.perf_counter() - start, 3)}

    with _client(workers, scheduler) as client:
        while len(state.boxes) + len(state.failed) < max_boxes:
            if seconds is not None and time.perf_counter() - start > seconds:
                say("time budget spent: no new round")
                break
            room = max_boxes - len(state.boxes) - len(state.failed)
            seeds = next_seeds(state, unit, first, min(batch, room))
            if not seeds:
                break
            rounds += 1
            jobs = []
            for i, source in seeds:
                state.tried.add(i)
                target = {n: float(v) for n, v in zip(names, targets[i], strict=True)}
                jobs.append({
                    "task": str(Path(task_path).resolve()), "folder": str(folder.resolve()),
                    "key": seed_key(task.sha256, target, equalities, parameters),
                    "seed": target, "equalities": equalities, "parameters": parameters,
                    "initial": None if source is None else state.boxes[source]["x"],
                    "box_seconds": box_seconds, "grid": grid.tolist(),
                    "ranges": [[r.name, r.lower, r.upper] for r in ranges],
                    "centres": state.centres.tolist(), "probes": state.probes.tolist()})
            # key=: one task per seed in the scheduler, even if submitted twice; retries=: a
            # task that raised runs again (one whose worker died is rescheduled anyway).
            futures = {client.submit(build_seed, job, key=f"motionspec-seed-{job['key']}",
                                     retries=RETRIES, pure=False): k
                       for k, job in enumerate(jobs)}
            records: list[dict[str, Any] | None] = [None] * len(jobs)
            seen = set(np.flatnonzero(state.covered_by >= 0).tolist())
            done = len(state.boxes) + len(state.failed)
            for future in as_completed(futures):
                try:
                    record = records[futures[future]] = future.result()
                except MotionspecError:
                    raise
                except Exception as exc:  # retries spent, or a task that killed workers
                    raise SolveError(f"seed {jobs[futures[future]]['key']} of the atlas "
                                     f"failed on the cluster: {type(exc).__name__}: "
                                     f"{' '.join(str(exc).split())}") from None
                done += 1
                seen.update(record.get("covered", ()))
                what = ("resumed" if record["resumed"] else "built") \
                    if record["status"] == "box" else "failed"
                say(f"round {rounds}: seed {record['key']} {what}; {done} seeds done, "
                    f"coverage {len(seen) / len(grid):.1%}")
            for record in records:  # merged in seed order: the same atlas whoever finished
                assert record is not None
                state.add(record)
            doc = atlas_document(task, task_path, ranges, points, state, folder, build(),
                                 equalities)
            write_atlas(doc, folder / "atlas.json")
            say(f"{len(state.boxes)} boxes, {len(state.failed)} failed seeds, coverage "
                f"{state.share:.1%} of {len(grid)} grid targets")
    if not doc:
        doc = atlas_document(task, task_path, ranges, points, state, folder, build(),
                             equalities)
        write_atlas(doc, folder / "atlas.json")
    return doc
