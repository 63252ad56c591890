"""Result files: JSON documents that hold everything needed to re-check a motion.

Contract fields (read by other tools; names fixed):

- ``robot: {urdf, support_frame, locked: {joint: rad}, extra_frames: [{name, parent, xyz,
  rpy}]}``: ``urdf`` is relative to the result file's folder when it can be, else absolute;
  a URDF found in an installed distribution is written absolute, with ``urdf_package:
  {distribution, version, path, sha256}`` to find it again elsewhere (see :func:`urdf_of`).
  ``extra_frames`` are the fixed frames the robot file adds to the URDF (``frames:``), so
  the model, sole frames included, can be rebuilt from the URDF alone.
- ``trajectory: {joints, degree, knots, control_points, duration}``: a clamped B-spline on
  normalised time s = t / T; ``control_points[j]`` (rad) after the boundary conditions.
- ``limits: {position, velocity, torque: {joint: [lo, hi]}, zmp: {x, y, frame, rpy},
  terms: [{term, family, during, bounds, min_normal_force}]}``: the tables merge the terms
  of a family and hold over the whole motion; ``terms`` (format 2) is each term with its
  window ``during`` (normalised time), which is how the bounds apply.
- ``robot.urdf_sha256`` (format 2): SHA-256 of the URDF's bytes.

Files are validated against ``schemas/result.schema.json`` when written and when read, and
are written atomically (temporary file in the same folder, then rename).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from motionspec import __version__
from motionspec.contract import limit_terms, locked_of
from motionspec.errors import Origin, SpecError
from motionspec.result_checks import check_document
from motionspec.spec.model import FrameSpec
from motionspec.spec.packaged import PackagedFile, PackagedFileError, sha256_of
from motionspec.spec.schema_errors import rephrase_schema_error
from motionspec.spec.schemas import load_schema
from motionspec.spec.yaml_io import decode_utf8, format_path, read_regular_file

FORMAT = "motionspec.result/2"
#: Formats read: 2 adds ``robot.urdf_sha256`` and ``limits.terms`` to 1 (whose files are
#: still read, their URDF compared by its bytes and their windows taken from the task).
FORMATS = ("motionspec.result/1", FORMAT)


def _finite(obj: Any) -> Any:
    """JSON has no NaN or inf: refuse them rather than write an unreadable file."""
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError("result holds a non-finite number")
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.generic):
        return _finite(obj.item())
    return obj


def relative_path(path: Path, folder: Path) -> str:
    """``path`` as written in a file of ``folder``: relative to it (absolute on another
    drive)."""
    try:
        return os.path.relpath(path.resolve(), folder.resolve())
    except ValueError:  # another drive on Windows
        return str(path.resolve())


def robot_of(robot, support_frame: str, locked: dict[str, float],
             folder: Path) -> dict[str, Any]:
    """The ``robot`` contract block of a :class:`~motionspec.robot.RobotModel`.

    ``folder`` is the result file's folder, which a relative ``urdf`` is relative to.
    """
    spec = robot.spec
    out: dict[str, Any] = {"name": spec.name, "urdf": relative_path(robot.urdf_path, folder),
                           "urdf_sha256": sha256_of(robot.urdf_path)}
    if spec.urdf_package is not None:
        # The file lives in site-packages: a path relative to the result would break as soon
        # as either moves, so write it absolute and say which distribution file it is.
        package = spec.urdf_package
        out["urdf"] = str(robot.urdf_path.resolve())
        out["urdf_package"] = {"distribution": package.distribution,
                               "version": package.version() or "",
                               "path": package.path, "sha256": sha256_of(robot.urdf_path)}
    out["support_frame"] = support_frame
    out["locked"] = locked
    out["extra_frames"] = [{"name": f.name, "parent": f.parent, "xyz": list(f.xyz),
                            "rpy": list(f.rpy)} for f in spec.frames]
    return out


def _reanchor(doc: dict[str, Any], source: dict[str, Any], source_path: Path,
              out_path: Path) -> None:
    """Paths in ``source`` (a result at ``source_path``) re-written for a result at ``out_path``."""
    for section, key in (("robot", "urdf"), ("task", "file")):
        p = Path(source[section][key])
        p = p if p.is_absolute() else source_path.resolve().parent / p
        packaged = section == "robot" and "urdf_package" in source["robot"]
        doc[section][key] = str(p.resolve()) if packaged else relative_path(p, out_path.parent)


def extra_frames_of(doc: dict[str, Any]) -> tuple[FrameSpec, ...]:
    """The frames a result says its robot file added to the URDF (none in older files)."""
    return tuple(
        FrameSpec(f["name"], f["parent"], tuple(f["xyz"]), tuple(f["rpy"]))
        for f in doc["robot"].get("extra_frames", [])
    )


def limits_of(problem) -> dict[str, Any]:
    """The ``limits`` contract block from the task's inequality terms."""
    out: dict[str, Any] = {"position": {}, "velocity": {}, "torque": {}}
    foot = problem.ctx.support_foot
    zmp: dict[str, Any] = {"x": list(foot.x), "y": list(foot.y), "frame": foot.frame,
                           "rpy": [0.0, 0.0, 0.0]}
    for term in problem.inequalities:
        if term.family in out:
            for c, joint in enumerate(term.joints):
                out[term.family][joint] = [float(term.lower[c]), float(term.upper[c])]
        elif term.family == "zmp":
            for c, axis in enumerate(term.axes):
                zmp[axis] = [float(term.lower[c]), float(term.upper[c])]
    out["zmp"] = zmp
    return out


#: The entry point group each task section's term types are registered under.
_TERM_GROUPS = (("cost", "costs", "motionspec.costs"),
                ("equalities", "constraints", "motionspec.constraints"),
                ("inequalities", "constraints", "motionspec.constraints"))


def term_sources(task) -> list[dict[str, Any]]:
    """Each term type of the task, once, with the distribution that provides it and its
    version (from the entry point; None for a term registered by hand): what to install to
    re-check the result elsewhere."""
    from importlib.metadata import entry_points

    out: list[dict[str, Any]] = []
    seen: set[tuple[str, str]] = set()
    for section, _, group in _TERM_GROUPS:
        points = {ep.name: ep for ep in entry_points(group=group)}
        for term in getattr(task, "costs" if section == "cost" else section):
            if (group, term.type) in seen:
                continue
            seen.add((group, term.type))
            dist = getattr(points.get(term.type), "dist", None)
            out.append({"section": section, "type": term.type,
                        "distribution": dist.name if dist is not None else None,
                        "version": dist.version if dist is not None else None})
    return out


def require_plugins(doc: dict[str, Any], path: str | Path) -> None:
    """A one-line error naming the distribution to install when a term type the result was
    planned with (``task.terms``) is not installed here; results without the record pass."""
    from motionspec import registry

    registries = {"constraints": registry.constraints(), "costs": registry.costs()}
    by_section = {section: kind for section, kind, _ in _TERM_GROUPS}
    for k, term in enumerate(doc["task"].get("terms", [])):
        if term["type"] in registries[by_section[term["section"]]]:
            continue
        dist, version = term["distribution"], term["version"]
        fix = (f"install the plugin that provides it: pip install '{dist}=={version}'"
               if dist else "register the term before loading the result (it was registered "
               "by hand, not installed)")
        raise SpecError(Origin(str(path), None, f"task.terms[{k}]"),
                        f"{term['section']} type {term['type']!r} is not installed", fix)


def plan_document(result, out_path: Path) -> dict[str, Any]:
    """The JSON document of a :class:`motionspec.planning.PlanResult`."""
    problem = result.problem
    task = problem.task
    folder = out_path.parent
    basis = problem.basis
    _, p_free = problem.split(result.x)
    locked = locked_of(problem)
    stats = result.stats
    doc = {
        "format": FORMAT,
        "kind": "plan",
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "motionspec_version": __version__,
        "robot": robot_of(problem.robot, problem.ctx.support_foot.frame, locked, folder),
        "trajectory": {
            "joints": list(problem.joints),
            "degree": basis.degree,
            "knots": basis.knots.tolist(),
            "control_points": basis.to_control_points(p_free).tolist(),
            "duration": result.duration,
        },
        "limits": {**limits_of(problem), "terms": limit_terms(problem)},
        "task": {
            "name": task.name,
            "file": relative_path(task.file, folder),
            "sha256": task.sha256,
            "targets": dict(task.targets),
            "spec": task.raw,
            "terms": term_sources(task),
        },
        "decision": {
            "x": result.x.tolist(),
            "layout": "[T, P] with P[j * n_free + i] the i-th free coefficient of joint j",
            "n_free": basis.n_free,
            "start_zero": list(basis.start_zero),
            "end_zero": list(basis.end_zero),
        },
        "solver": {
            "name": "ipopt",
            "status": stats.status,
            "ipopt_status": stats.ipopt_status,
            "iterations": stats.iterations,
            "cost": result.cost,
            "compiled": bool(result.kernels and result.kernels.compiled),
            "times": {k: round(v, 4) for k, v in result.times.items()},
        },
        "backend": {"name": task.backend.name, "samples": result.samples.tolist()},
        "margins": {"grid": result.grid_margins.as_dict(),
                    "dense": result.dense_margins.as_dict()},
        "equalities": result.residuals,
        "certified": result.certified,
    }
    if result.certificate is not None:
        doc["certificate"] = result.certificate
    return doc


def box_document(plan_doc: dict[str, Any], box, problem, out_path: Path,
                 plan_path: Path) -> dict[str, Any]:
    """The plan document plus ``box`` (contract) and the inflation's certificate."""
    doc = json.loads(json.dumps(plan_doc))  # deep copy of plain JSON
    doc["kind"] = "box"
    doc["created"] = datetime.now(UTC).isoformat(timespec="seconds")
    # Paths in the plan were relative to the plan's folder: re-anchor them on the box's.
    _reanchor(doc, plan_doc, plan_path, out_path)
    basis = problem.basis
    lo, hi = box.bounds()
    params = []
    for tie, i in enumerate(box.spec.indices):
        if i == 0:
            continue  # the duration is not a control point; it is in inflate.parameters
        j, k = divmod(i - 1, basis.n_free)
        for c in np.flatnonzero(basis.expand[:, k]):
            params.append({"joint": problem.joints[j], "index": int(c),
                           "lower": float(lo[i]), "upper": float(hi[i]), "tie": tie})
    doc["box"] = {"parameters": params}
    check = box.check
    doc["inflate"] = {
        "delta": box.delta,
        "weights": {"kind": box.spec.weights if isinstance(box.spec.weights, str)
                    else "explicit", "lower": box.w_lower.tolist(),
                    "upper": box.w_upper.tolist()},
        "parameters": [{"label": lab, "x_index": int(i), "optimal": float(box.x_star[i]),
                        "lower": float(lo[i]), "upper": float(hi[i])}
                       for lab, i in zip(box.spec.labels, box.spec.indices, strict=True)],
        "certificate": {"status": check.status, "backend": box.spec.backend,
                        "pieces": check.pieces, "smallest_proven_margin": check.min_margin,
                        "intervals": box.spec.intervals,
                        # What replan and verify replay before trusting the box.
                        **({"tree": check.tree.as_dict()} if check.tree is not None else {})},
        "counterexamples": box.counterexamples,
        "larger_box": box.larger,
        "history": box.history,
        "seconds": round(box.seconds, 3),
        "plan": relative_path(plan_path, out_path.parent),
    }
    # No claim without the certificate that a later command replays.
    doc["certified"] = check.status == "certified" and check.tree is not None
    return doc


def validate_document(doc: dict[str, Any], where: str) -> None:
    """Check a document against the result schema; a SpecError names the bad field."""
    schema = load_schema("result")
    error = jsonschema.exceptions.best_match(
        jsonschema.Draft202012Validator(schema).iter_errors(doc))
    if error is not None:
        path, problem, _ = rephrase_schema_error(error, "result")
        raise SpecError(Origin(where, None, format_path(path) or "(top level)"), problem,
                        "regenerate the file with motionspec")


def _new_file_mode() -> int:
    """The mode ``open()`` gives a new file (0o666 less the umask): ``mkstemp`` uses 0o600."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and those of its ancestors that do not exist yet, outermost first."""
    missing: list[Path] = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing[::-1]


def atomic_write_files(files: Mapping[Path, bytes], what: str = "file") -> None:
    """Write every file of ``files`` or none: each goes to a temporary file in its folder,
    and only once all are on disk are they renamed over their targets.

    Readers never see half a file, and a failure (folder not writable, disk full, a target
    that is a folder) leaves nothing behind: no temporary file, no new folder, existing
    files as they were. Files get the usual permissions of a new file. A failure of the
    file system is a :class:`SpecError` naming the file.
    """
    staged: list[tuple[str, Path]] = []
    made: list[Path] = []
    current = Path()
    try:
        for current in files:
            if current.exists() and not current.is_file():
                raise SpecError(str(current), f"cannot write the {what}: it exists and is not "
                                "a regular file", "remove it or write elsewhere")
        for current, data in files.items():
            missing = _missing_folders(current.parent)
            current.parent.mkdir(parents=True, exist_ok=True)
            made += missing
            fd, tmp = tempfile.mkstemp(prefix=f".{current.name}.", dir=current.parent)
            staged.append((tmp, current))
            with os.fdopen(fd, "wb") as fh:
                if hasattr(os, "fchmod"):
                    os.fchmod(fh.fileno(), _new_file_mode())
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        for tmp, current in staged:
            os.replace(tmp, current)
        staged, made = [], []
    except OSError as exc:
        raise SpecError(str(current), f"cannot write the {what}: {exc.strerror or exc}",
                        "check that the folder exists and is writable") from None
    finally:
        for tmp, _ in staged:
            Path(tmp).unlink(missing_ok=True)
        for folder in reversed(made):
            with contextlib.suppress(OSError):  # only empty folders go; others stay
                folder.rmdir()


def atomic_write_text(path: str | Path, text: str, what: str = "file") -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`atomic_write_files`."""
    atomic_write_files({Path(path): text.encode("utf-8")}, what)


def write_json(doc: dict[str, Any], path: Path) -> None:
    """Validate, then write atomically: readers never see half a file."""
    doc = _finite(doc)
    validate_document(doc, str(path))
    text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    atomic_write_text(path, text, "result file")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ValueError(f"duplicate key {dup!r}")
    return dict(pairs)


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # 1e999 reads as inf
        raise ValueError(f"number {text[:24]} is out of range")
    return value


def _finite_int(text: str) -> int:
    value = int(text)
    try:
        float(value)
    except OverflowError:
        raise ValueError(f"integer of {len(text)} digits is out of range") from None
    return value


def _constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def load_json_file(path: str | Path, what: str, fix: str) -> Any:
    """A JSON file parsed strictly: a regular file of at most 64 MiB, UTF-8, no duplicate
    keys, no NaN or infinity, no number out of the float range. A SpecError otherwise."""
    raw = read_regular_file(path, what=what, max_bytes=64 << 20)
    try:
        return json.loads(decode_utf8(raw, str(path), what), object_pairs_hook=_no_duplicates,
                          parse_float=_finite_float, parse_int=_finite_int,
                          parse_constant=_constant)
    except (ValueError, RecursionError) as exc:
        raise SpecError(str(path), f"not a valid {what}: {exc}", fix) from None


def read_json(path: str | Path) -> dict[str, Any]:
    """Read and validate a result file (type and size checked before opening): the schema,
    then the cross-field checks of :func:`motionspec.result_checks.check_document`, so a
    caller may index and allocate from any field the schema describes."""
    data = load_json_file(path, "result file", "pass a JSON file written by motionspec")
    if not isinstance(data, dict):
        raise SpecError(str(path), "a result file holds a JSON object", "pass a result file")
    validate_document(data, str(path))
    check_document(data, str(path))
    return data


def urdf_of(doc: dict[str, Any], path: str | Path) -> Path:
    """The URDF a result names, resolved against the result file's folder.

    For a URDF of an installed distribution (``robot.urdf_package``) the recorded path is
    used when it still exists, else the file is looked up in the distribution installed
    here; either way its SHA-256 must be the recorded one, since the certificate holds for
    that URDF only. A result whose URDF cannot be found names the missing path (callers
    report it); a packaged URDF that differs, or cannot be found, is a SpecError.
    """
    robot = doc["robot"]
    urdf = Path(robot["urdf"])
    urdf = urdf if urdf.is_absolute() else (Path(path).resolve().parent / urdf)
    packaged = robot.get("urdf_package")
    if packaged is None:
        return urdf
    if not urdf.is_file():
        ref = PackagedFile(packaged["distribution"], packaged["path"])
        try:
            urdf = ref.locate()
        except PackagedFileError as exc:
            raise SpecError(Origin(str(path), None, "robot.urdf_package"),
                            f"{urdf} is gone and {exc.problem}",
                            f"{ref.install_command} (version {packaged['version']})") from None
    if sha256_of(urdf) != packaged["sha256"]:
        raise SpecError(Origin(str(path), None, "robot.urdf_package"),
                        f"{urdf} differs from the URDF the result was planned with (sha256)",
                        f"install {packaged['distribution']}=={packaged['version']}")
    return urdf


def task_of(doc: dict[str, Any], path: str | Path):
    """The task a result was planned from (``task.file``, relative to the result's folder),
    checked against the sha256 the result recorded: a changed task would silently give
    another problem than the one the result (and its certificate) describes."""
    import hashlib

    from motionspec.spec import load_task

    require_plugins(doc, path)
    path = Path(path)
    task_file = Path(doc["task"]["file"])
    if not task_file.is_absolute():
        task_file = path.resolve().parent / task_file
    if not task_file.is_file():
        raise SpecError(str(path), f"task.file: {task_file} not found",
                        "keep the task file where it was planned")
    digest = hashlib.sha256(task_file.read_bytes()).hexdigest()
    if digest != doc["task"]["sha256"]:
        raise SpecError(str(path), f"task.file: {task_file} changed since it was planned",
                        "re-run motionspec plan")
    return load_task(task_file)


def replan_document(box_doc: dict[str, Any], replanner, solution, out_path: Path,
                    box_path: Path) -> dict[str, Any]:
    """The result of re-planning inside a certified box (``kind: "replan"``).

    Same contract fields as a plan (robot, trajectory, limits) for the new motion, the new
    targets in ``task.targets``, ``box`` copied from the box file, and ``certified: true``
    by the box's certificate: every motion of the box was proven safe for all t, and the
    new X lies in it (checked here again, not only by the solver).
    """
    from motionspec.evaluate import equality_residuals, margins

    problem = replanner.problem
    if replanner.recheck is None:
        raise ValueError("the box's certificate was not re-checked (build the Replanner "
                         "with Replanner.from_file)")
    if not replanner.in_box(solution.x):
        raise ValueError("the re-planned motion is outside the certified box")
    doc = json.loads(json.dumps(box_doc))  # deep copy of plain JSON
    doc["kind"] = "replan"
    doc["created"] = datetime.now(UTC).isoformat(timespec="seconds")
    doc["motionspec_version"] = __version__
    _reanchor(doc, box_doc, box_path, out_path)
    x = np.asarray(solution.x, dtype=float)
    duration, p_free = problem.split(x)
    doc["trajectory"]["control_points"] = problem.basis.to_control_points(p_free).tolist()
    doc["trajectory"]["duration"] = duration
    doc["decision"]["x"] = x.tolist()
    doc["task"]["targets"] = dict(solution.targets)
    samples = np.asarray(box_doc["backend"].get("samples", np.linspace(0.0, 1.0, 50)),
                         dtype=float)
    doc["margins"] = {"grid": margins(problem, x, samples).as_dict(),
                      "dense": margins(problem, x, np.linspace(0.0, 1.0, 2001)).as_dict()}
    doc["equalities"] = equality_residuals(problem, x, solution.targets)
    doc["solver"] = {
        "name": "sqpmethod" if solution.method == "sqpmethod" else solution.method,
        "qpsol": "qrqp",
        "status": solution.status,
        "return_status": solution.solver_status,
        "iterations": solution.iterations,
        "seconds": solution.seconds,
        "cost": solution.cost,
        "cost_meaning": "J' = sum ((X_i - X*_i) / w_i)^2 over the moving parameters",
        "max_residual": solution.residual,
    }
    inflate = box_doc["inflate"]
    doc["replan"] = {
        "box_file": relative_path(box_path, out_path.parent),
        "plan_targets": dict(box_doc["task"]["targets"]),
        "weights": replanner.weights.tolist(),
        "parameters": [{"label": p.label, "x_index": p.x_index, "optimal": p.optimal,
                        "value": float(x[p.x_index]), "lower": p.lower, "upper": p.upper}
                       for p in replanner.parameters],
    }
    doc.pop("inflate", None)
    doc["certified"] = True
    rc = replanner.recheck
    doc["certificate"] = {"by": "box", "box_file": doc["replan"]["box_file"],
                          "delta": inflate["delta"],
                          "box_certificate": inflate["certificate"],
                          "box_recheck": {"backend": rc.backend, "pieces": rc.pieces,
                                          "largest_upper_bound": rc.largest_bound,
                                          "cached": rc.cached}}
    return doc
