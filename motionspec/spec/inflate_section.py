"""A task's ``inflate:`` section checked against the task, and the backend names it uses.

:func:`resolve_inflate` is shared by the loader (which checks the file) and by
:mod:`motionspec.inflation` (which also reads ``--parameters`` and tasks built by hand), so
both report the same problems; errors are built by the caller's :data:`ErrorAt`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from motionspec import registry as _registry
from motionspec.errors import SpecError
from motionspec.spec.messages import did_you_mean, listing
from motionspec.spec.model import PostureSpec
from motionspec.spec.schemas import load_schema
from motionspec.spec.yaml_io import KeyPath

__all__ = ["ErrorAt", "check_backend_name", "inflate_schema", "resolve_inflate"]

#: Raises nothing itself: builds the error for (key path, problem, fix), which the caller
#: raises, so the loader can add a line number and other callers need not.
ErrorAt = Callable[[KeyPath, str, str], SpecError]


def inflate_schema() -> dict[str, Any]:
    """The JSON Schema of a task's ``inflate:`` section (a part of the task schema)."""
    section: dict[str, Any] = load_schema("task")["properties"]["inflate"]
    return section


def check_backend_name(name: Any, path: KeyPath, fail: ErrorAt, *, verified: bool) -> None:
    """``name`` must be a registered backend (and a verified one when ``verified``)."""
    backends = _registry.backends()
    names = backends.names()
    if name not in backends:
        raise fail(path, f"unknown backend {name!r}",
                   f"{did_you_mean(str(name), names)}use one of: {', '.join(names)}")
    if verified and not getattr(backends.get(name), "verified", False):
        proven = [n for n in names if getattr(backends.get(n), "verified", False)]
        raise fail(path, f"backend {name!r} samples, it cannot certify a box",
                   f"use one of: {', '.join(proven)}")


def resolve_inflate(
    raw: Mapping[str, Any], joints: Sequence[str], groups: Mapping[str, Sequence[str]],
    n_free: int, fail: ErrorAt, posture: PostureSpec | None = None,
) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """A schema-valid ``inflate:`` section -> (indices into X = [T, P], labels).

    Checks what the schema cannot: joint and group names against the planned joints, each
    index against the ``n_free`` free coefficients, a parameter listed twice, the length of
    explicit weights, and the backend against the registry. Paths start at ``inflate``.
    """
    base: KeyPath = ("inflate", "parameters")
    indices: list[int] = []
    labels: list[str] = []
    first: dict[int, int] = {}
    if isinstance(raw["parameters"], Mapping):  # {auto: k}: chosen at X*, by inflate
        k = int(raw["parameters"]["auto"])
        free = len(joints) * n_free - len(_fixed_indices(posture, joints, n_free))
        if k > free:
            raise fail((*base, "auto"), f"{k} coefficients asked, {free} can move",
                       f"use 1 .. {free}")
        _check_weights(raw, k, tuple(f"auto[{i}]" for i in range(k)), fail)
        return (), ()

    def add(i: int, label: str, k: int) -> None:
        if i in first:
            raise fail((*base, k), f"{label} is already listed in inflate.parameters"
                       f"[{first[i]}]", "list each joint and index once")
        first[i] = k
        indices.append(i)
        labels.append(label)

    for k, item in enumerate(raw["parameters"]):
        if item.get("duration"):
            if len(item) > 1:
                extra = next(key for key in item if key != "duration")
                raise fail((*base, k, extra), "duration: true takes no other key",
                           "write the duration as its own item: {duration: true}")
            add(0, "T", k)
            continue
        for key in ("joints", "index"):
            if key not in item:
                raise fail((*base, k, key), f"missing required key {key!r}",
                           "give joints and index, e.g. {joints: [legs], index: 2}, "
                           "or {duration: true}")
        names: list[str] = []
        for j, name in enumerate(item["joints"]):
            members = list(groups.get(name, (name,)))
            for member in members:
                if member not in joints:
                    via = f" (in group {name!r})" if name in groups else ""
                    raise fail((*base, k, "joints", j),
                               f"{member!r}{via} is not a planned joint",
                               f"{did_you_mean(member, joints)}planned joints: "
                               f"{listing(joints)}")
            names.extend(members)
        index = item["index"]
        listed = index if isinstance(index, list) else [index]
        for j, i in enumerate(listed):
            if i >= n_free:
                where = (*base, k, "index", j) if isinstance(index, list) else (
                    *base, k, "index")
                raise fail(where, f"index {i} is past the {n_free} free coefficients of "
                           "each joint", f"use 0 .. {n_free - 1} (basis.coefficients)")
        for name in names:
            fixed = {}
            for i, end in ((0, "start"), (n_free - 1, "end")):
                angles = getattr(posture, end, None)
                if angles is not None and name in angles:
                    fixed[i] = end
            for i in listed:
                if i in fixed:
                    raise fail((*base, k, "index"), f"{name}[{i}] is q at the {fixed[i]}, "
                               f"which posture.{fixed[i]} fixes", "move another coefficient")
                add(1 + list(joints).index(name) * n_free + i, f"{name}[{i}]", k)
    _check_weights(raw, len(indices), tuple(labels), fail)
    return tuple(indices), tuple(labels)


def _fixed_indices(posture: PostureSpec | None, joints: Sequence[str], n_free: int) -> set[int]:
    """Entries of X that ``posture:`` fixes (first / last free coefficient of a joint)."""
    out: set[int] = set()
    for i, end in ((0, "start"), (n_free - 1, "end")):
        angles = getattr(posture, end, None) or {}
        out |= {1 + list(joints).index(j) * n_free + i for j in angles if j in joints}
    return out


def _check_weights(raw: Mapping[str, Any], n: int, labels: tuple[str, ...],
                   fail: ErrorAt) -> None:
    """Explicit weights: values, or lower and upper, one per parameter; the backend."""
    indices = range(n)
    weights = raw.get("weights")
    if isinstance(weights, Mapping):
        if "values" in weights and len(weights) > 1:
            raise fail(("inflate", "weights"), "values and lower/upper are given together",
                       "give values, or lower and upper")
        if "values" not in weights and not {"lower", "upper"} <= set(weights):
            missing = "upper" if "lower" in weights else "lower"
            raise fail(("inflate", "weights", missing), f"missing required key {missing!r}",
                       "give values, or lower and upper")
        for key, values in weights.items():
            if len(values) != len(indices):
                raise fail(("inflate", "weights", key), f"has {len(values)} values for "
                           f"{len(indices)} parameters", f"give one per parameter, in order: "
                           f"{listing(labels)}")
    if "backend" in raw:
        check_backend_name(raw["backend"], ("inflate", "backend"), fail, verified=True)
