"""The contract fields of a result, rebuilt from its task and compared field by field.

A result file is read by other tools (a controller, ``export``, ``show``, ``verify``'s
independent dynamics): they take the robot (URDF, locked joints, extra frames, support
frame), the trajectory (joints, basis) and the limits (with their windows) from the file,
not from the task. A certificate proven for the task's problem says nothing about a file
whose fields describe another robot or other limits, so every command that trusts a result
first rebuilds these fields from the task (:func:`expected_contract`) and compares them with
the file's (:func:`contract_mismatch`): the first field that differs is named in one line.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from motionspec.spec.packaged import sha256_of

__all__ = ["contract_mismatch", "limit_terms", "locked_of", "urdf_digest"]

#: The families whose bounds the ``limits`` block states (the contract other tools read).
LIMIT_FAMILIES = ("position", "velocity", "torque", "zmp")


def locked_of(problem: Any) -> dict[str, float]:
    """The angle of every joint the task does not plan (the robot file's posture, else 0):
    the ``robot.locked`` block of a result of this problem."""
    planned = set(problem.joints)
    posture = problem.robot.neutral_posture()
    return {j: float(posture.get(j, 0.0)) for j in problem.robot.joint_names
            if j not in planned}


def limit_terms(problem: Any) -> list[dict[str, Any]]:
    """``limits.terms``: each term of a ``limits`` family with its window and its bounds
    (per joint, or per ZMP axis), in task order: the per-family tables merge terms and drop
    windows, so a reader that applies bounds needs these."""
    out: list[dict[str, Any]] = []
    for k, term in enumerate(problem.inequalities):
        if term.family not in LIMIT_FAMILIES:
            continue
        keys = term.axes if term.family == "zmp" else term.joints
        entry: dict[str, Any] = {
            "term": term.spec.name or f"{term.type} (inequalities[{k}])",
            "family": term.family, "during": list(term.window),
            "bounds": {key: [float(term.lower[c]), float(term.upper[c])]
                       for c, key in enumerate(keys)}}
        if term.family == "zmp":
            entry["min_normal_force"] = float(term.spec.params.get("min_normal_force", 1.0))
        out.append(entry)
    return out


def urdf_digest(problem: Any) -> str:
    """SHA-256 of the bytes of the URDF the task's robot file names."""
    return sha256_of(Path(problem.robot.urdf_path))


def _plain(value: Any) -> Any:
    """``value`` as it reads back from a JSON file (tuples as lists, floats exact)."""
    return json.loads(json.dumps(value))


def _differs(field: str, have: Any, want: Any) -> str:
    return f"{field}: the file says {have!r}, the task gives {want!r}"


def _robot(doc: dict[str, Any], path: str | Path, problem: Any) -> str | None:
    from motionspec.result import urdf_of

    robot = doc["robot"]
    want = urdf_digest(problem)
    urdf = urdf_of(doc, path)
    if not urdf.is_file():
        return f"robot.urdf: {urdf} not found (the task's URDF has sha256 {want})"
    have = sha256_of(urdf)
    if have != want:
        return (f"robot.urdf: {urdf} is another file than the task's URDF "
                f"{problem.robot.urdf_path} (sha256 {have[:12]}... vs {want[:12]}...)")
    recorded = robot.get("urdf_sha256")
    if recorded is None and doc["format"] != "motionspec.result/1":
        return "robot.urdf_sha256: missing (a file of format 2 records it)"
    if recorded is not None and recorded != want:
        return _differs("robot.urdf_sha256", recorded, want)
    if "name" in robot and robot["name"] != problem.robot.spec.name:
        return _differs("robot.name", robot["name"], problem.robot.spec.name)
    if robot["support_frame"] != problem.ctx.support_foot.frame:
        return _differs("robot.support_frame", robot["support_frame"],
                        problem.ctx.support_foot.frame)
    locked, expected = robot["locked"], _plain(locked_of(problem))
    for joint in sorted(set(locked) | set(expected)):
        if locked.get(joint) != expected.get(joint):
            return _differs(f"robot.locked.{joint}", locked.get(joint), expected.get(joint))
    frames = _plain([{"name": f.name, "parent": f.parent, "xyz": list(f.xyz),
                      "rpy": list(f.rpy)} for f in problem.robot.spec.frames])
    have_frames = robot.get("extra_frames", [])
    for i in range(max(len(frames), len(have_frames))):
        a = have_frames[i] if i < len(have_frames) else None
        b = frames[i] if i < len(frames) else None
        if a != b:
            return _differs(f"robot.extra_frames[{i}]", a, b)
    return None


def _trajectory(doc: dict[str, Any], problem: Any) -> str | None:
    traj, dec = doc["trajectory"], doc.get("decision") or {}
    if list(traj["joints"]) != list(problem.joints):
        return _differs("trajectory.joints", traj["joints"], list(problem.joints))
    b = problem.basis
    if traj["degree"] != b.degree:
        return _differs("trajectory.degree", traj["degree"], b.degree)
    if len(traj["knots"]) != len(b.knots) or not np.allclose(traj["knots"], b.knots,
                                                             rtol=0, atol=1e-12):
        return _differs("trajectory.knots", traj["knots"], b.knots.tolist())
    for key, want in (("n_free", b.n_free), ("start_zero", list(b.start_zero)),
                      ("end_zero", list(b.end_zero))):
        have = dec.get(key, want if key != "n_free" else None)
        if have != want:
            return _differs(f"decision.{key}", have, want)
    return None


def _limits(doc: dict[str, Any], problem: Any) -> str | None:
    from motionspec.verification import limits_disagreement

    tables = limits_disagreement(doc, problem)
    if tables:
        return tables[0]
    have = doc["limits"].get("terms")
    if have is None and doc["format"] != "motionspec.result/1":
        return "limits.terms: missing (a file of format 2 records each term's window)"
    if have is None:
        # A file of format 1 has no per-term record: its tables (checked above) are all
        # it says; readers of the windows take them from the task.
        return None
    want = _plain(limit_terms(problem))
    for i in range(max(len(have), len(want))):
        a = have[i] if i < len(have) else None
        b = want[i] if i < len(want) else None
        if a != b:
            return _differs(f"limits.terms[{i}]", a, b)
    return None


def contract_mismatch(doc: dict[str, Any], path: str | Path, problem: Any,
                      limits: bool = True) -> str | None:
    """The first contract field of the result ``doc`` (file ``path``) that is not what
    ``problem`` (its task, compiled) gives, as ``field: the file says ..., the task gives
    ...``; None when they all agree. ``limits=False`` leaves out the ``limits`` block (a
    result checked against another task of the same robot)."""
    for check in (lambda: _robot(doc, path, problem), lambda: _trajectory(doc, problem),
                  (lambda: _limits(doc, problem)) if limits else (lambda: None)):
        found = check()
        if found is not None:
            return found
    return None
