"""A certified motion atlas over task space: many boxes whose re-plannable sets cover a range.

One certified box re-plans a small neighbourhood of one plan. ``motionspec atlas`` covers a
*range* of targets (``ball.x`` in [-1, 1.7] cm, ``ball.height`` in [2.5, 3.5] cm) with many
boxes, built as Dask tasks (:mod:`dask.distributed`), one task per **seed**:

    seed target -> plan (certified) -> inflate (the task's ``inflate:``) -> reach -> cover

and re-plans from the one box that reaches the requested targets.

**Coverage, and what "provably" means.** The range is sampled by a regular grid of targets
(``points_per_axis`` per range). A grid target is *covered* when some box's
:class:`~motionspec.replan.Replanner`, built by :meth:`Replanner.from_file` (which replays
the box's certificate before trusting it), re-plans it successfully: every equality holds
to 1e-6 and the motion lies in the certified box, so it is certified safe for all t. The
coverage is the share of grid targets covered; the holes are the others. The centre of
each cell of the grid is probed the same way (``covered_centres``), and so are
``PROBES_PER_GRID_TARGET`` targets per grid target of a Halton sequence over the ranges
(``covered_probes``, :func:`probe_targets`): with every equality kept the boxes' patches of
targets can leave thin cracks between covered grid targets. The build and
:meth:`Atlas.solve` solve every target of a box from the same start (:class:`SubBoxes`), so
every probed target the atlas calls covered is re-planned by it. Between probed targets
nothing is claimed: ``Atlas.solve`` re-plans every request afresh, from a box re-checked
the same way.

**Seeding** runs in rounds, each round a batch of seeds chosen from the coverage so far:
first the grid target nearest the task's own targets and targets spread over the range;
then, greedily, the uncovered grid targets where a box shaped like those built so far
would cover the most (:func:`next_seeds`), each warm-started from the plan of the box that
covers its nearest covered neighbour; once no untried grid target is uncovered, the cell
centres no box re-plans, then the probes no box re-plans. Rounds depend only on the boxes
already built, never on which worker finished first, so a re-run (resume) or a run that
lost a worker builds the same boxes. The build ends when every grid target, cell centre
and probe is covered, ``max_boxes`` seeds were tried, the time budget is spent, or no
untried uncovered target is left.

**Files** (every one written atomically, as it finishes), in ``DIR/boxes/`` under a key
that hashes the task's SHA-256 and the seed target: ``KEY.plan.json``, ``KEY.box.json``
(usable by every command: ``motionspec replan DIR/boxes/KEY.box.json``), ``KEY.reach.json``
(``motionspec reach``'s document over the range's targets), or ``KEY.failed.json`` for a
seed whose plan or box could not be certified. A seed task whose box file exists skips the
plan and the inflation: re-running the same command resumes. ``DIR/atlas.json``
(``schemas/atlas.schema.json``) is rewritten after every round.

**Kernels** are compiled once, by the client, into the kernel cache folder
(:func:`motionspec.sip.kernels.cache_dir`, ``$MOTIONSPEC_CACHE``) before any task is
submitted; workers load them from there (workers on other machines need the same folder,
and ``DIR`` and the task file at the same paths).
"""

from __future__ import annotations

from motionspec.atlas.build import RETRIES, Progress, build_atlas
from motionspec.atlas.cover import SubBoxes, cover
from motionspec.atlas.file import (
    FORMAT,
    REACH_FIX,
    atlas_document,
    read_reach,
    seed_key,
    write_atlas,
)
from motionspec.atlas.grid import (
    GRID_POINTS,
    MAX_GRID_TARGETS,
    MAX_PROBES_PER_GRID_TARGET,
    PROBES_PER_GRID_TARGET,
    TargetRange,
    cell_centres,
    check_ranges,
    default_points,
    grid_cells,
    grid_targets,
    probe_targets,
)
from motionspec.atlas.index import NearIndex
from motionspec.atlas.lookup import Atlas, AtlasSolution
from motionspec.atlas.seeding import next_seeds
from motionspec.atlas.worker import REACH_SAMPLES, REACH_SPLITS, build_seed
from motionspec.errors import AtlasUnreachable

__all__ = [
    "FORMAT",
    "GRID_POINTS",
    "MAX_GRID_TARGETS",
    "MAX_PROBES_PER_GRID_TARGET",
    "PROBES_PER_GRID_TARGET",
    "REACH_FIX",
    "REACH_SAMPLES",
    "REACH_SPLITS",
    "RETRIES",
    "Atlas",
    "AtlasSolution",
    "AtlasUnreachable",
    "NearIndex",
    "Progress",
    "SubBoxes",
    "TargetRange",
    "atlas_document",
    "build_atlas",
    "build_seed",
    "cell_centres",
    "check_ranges",
    "cover",
    "default_points",
    "grid_cells",
    "grid_targets",
    "next_seeds",
    "probe_targets",
    "read_reach",
    "seed_key",
    "write_atlas",
]
