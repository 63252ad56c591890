"""``frame_inside`` and ``frame_outside``: points of a frame inside a box, outside a box or a
sphere, certified for all t and checked against pinocchio's forward kinematics.

The kick's motion (planned once per session) is the fixed X. The expected outcomes come
from the sole corner's path computed with pinocchio on the URDF, not from the code under
test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_windows import _sole_point, _task

from motionspec.backends.taylor import TaylorBackend
from motionspec.certification import certify
from motionspec.sip.nlp import lift_matrix
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task

CORNER = np.array([0.054, 0.0365, 0.0])  # the left sole's front outer corner, in L_SOLE


def _corner_path(doc: dict, s: np.ndarray) -> np.ndarray:
    """The corner in the R_SOLE frame at normalised instants, by pinocchio FK."""
    return _sole_point(doc, s, CORNER)


def _yaml_box(box: dict[str, tuple[float, float]]) -> str:
    return "{" + ", ".join(f"{a}: [{lo!r}, {hi!r}]" for a, (lo, hi) in box.items()) + "}"


def _certified(tmp_path, term: str, x: np.ndarray, name: str) -> bool:
    problem = compile_task(load_task(_task(tmp_path, term, name=name)))
    return certify(problem, x, x, TaylorBackend(problem)).certified


POINT = "points: [[5.4 cm, 3.65 cm, 0]]"


def test_a_box_on_the_path_is_refused_and_one_beside_it_certified(kick_plan, tmp_path) -> None:
    doc = kick_plan.doc
    x = np.asarray(doc["decision"]["x"])
    path = _corner_path(doc, np.linspace(0, 1, 4001))
    top = path[np.argmax(path[:, 2])]
    # A 1 cm cube centred on the corner's highest point: the path goes through it.
    through = {a: (float(v) - 0.005, float(v) + 0.005) for a, v in zip("xyz", top, strict=True)}
    term = f"{{type: frame_outside, frame: L_SOLE, {POINT}, box: {_yaml_box(through)}}}"
    assert not _certified(tmp_path, term, x, "through.yaml")
    # The same cube raised until it clears the path by 5 mm everywhere.
    inside = np.all([(path[:, k] >= lo) & (path[:, k] <= hi)
                     for k, (lo, hi) in enumerate(through.values())], axis=0)
    assert inside.any()
    lift = float(path[:, 2].max()) + 0.005 - through["z"][0]
    above = {**through, "z": (through["z"][0] + lift, through["z"][1] + lift)}
    term = f"{{type: frame_outside, frame: L_SOLE, {POINT}, box: {_yaml_box(above)}}}"
    assert _certified(tmp_path, term, x, "above.yaml")


def test_a_sphere_and_a_workspace_box_against_the_sampled_path(kick_plan, tmp_path) -> None:
    doc = kick_plan.doc
    x = np.asarray(doc["decision"]["x"])
    path = _corner_path(doc, np.linspace(0, 1, 4001))
    centre = path[len(path) // 2] + np.array([0.0, 0.0, 0.03])
    gap = float(np.linalg.norm(path - centre, axis=1).min())
    for radius, expected in ((gap - 0.003, True), (gap + 0.003, False)):
        term = (f"{{type: frame_outside, frame: L_SOLE, {POINT}, sphere: {{center: "
                f"{[float(c) for c in centre]}, radius: {radius!r}}}}}")
        assert _certified(tmp_path, term, x, f"sphere_{expected}.yaml") is expected
    lo, hi = path.min(axis=0), path.max(axis=0)
    for pad, expected in ((0.002, True), (-0.002, False)):
        box = {a: (float(lo[k] - pad), float(hi[k] + pad)) for k, a in enumerate("xyz")}
        term = f"{{type: frame_inside, frame: L_SOLE, {POINT}, box: {_yaml_box(box)}}}"
        assert _certified(tmp_path, term, x, f"inside_{expected}.yaml") is expected


@pytest.fixture(scope="module")
def regions(kick_plan, tmp_path_factory):
    folder = tmp_path_factory.mktemp("regions")
    path = _task(
        folder,
        "{type: frame_outside, frame: L_SOLE, points: [[5.4 cm, 3.65 cm, 0], [0, 0, 0]], "
        "box: {x: [-1 cm, 2 cm], z: [0, 2 cm]}}",
        "{type: frame_outside, frame: L_SOLE, margin: 5 mm, points: [[-5.4 cm, 0, 0]], "
        "sphere: {center: [0, 11 cm, 4 cm], radius: 2 cm}}",
        "{type: frame_inside, frame: L_SOLE, during: [0.2, 0.9], box: {x: [-2 cm, 3 cm]}}")
    # No ground terms: the enclosures under test are the kinematic rows alone (the contact
    # wrench's dynamics would make every example cost seconds).
    path.write_text(path.read_text(encoding="utf-8") + "ground: none\n", encoding="utf-8")
    problem = compile_task(load_task(path))
    return problem, TaylorBackend(problem), np.asarray(kick_plan.doc["decision"]["x"])


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.0, 0.98), width=st.floats(1e-4, 0.05), seed=st.integers(0, 2**31),
       radius=st.floats(0.0, 0.02))
def test_region_enclosures_hold_sampled_values(regions, a, width, seed, radius) -> None:
    """Soundness: the bounds over (time interval x box of X) contain every sampled value,
    across the box term's kinks (a maximum of face distances) too."""
    problem, backend, x = regions
    b = min(a + width, 1.0)
    for k in [lo for lo, _ in problem.basis.spans][1:]:  # stay inside one knot span
        if a < k < b:
            b = k
    rng = np.random.default_rng(seed)
    moving = rng.choice(np.arange(1, len(x)), size=6, replace=False)
    lo, hi = x.copy(), x.copy()
    lo[moving] -= radius
    hi[moving] += radius
    enc = backend.enclose(lo, hi, np.array([[a, b]]))
    s = np.concatenate([[a, b], rng.uniform(a, b, 30)])
    for _ in range(4):
        xs = lo + rng.uniform(size=len(x)) * (hi - lo)
        z = np.column_stack([lift_matrix(problem, si) @ xs for si in s])
        g = np.asarray(problem.certificate_function[0].map(len(s))(z)).T
        assert np.all(g <= enc.upper[0]), (g.max(axis=0), enc.upper[0])
        assert np.all(g >= enc.lower[0]), (g.min(axis=0), enc.lower[0])


def test_certificates_carry_each_familys_unit(kick_plan, regions) -> None:
    """Every family's bound has its unit (a plugin's or a new term's too), the ZMP's rows in
    N m and N (moments and the normal force), not the term's m."""
    problem, backend, x = regions
    cert = certify(problem, x, x, backend)
    assert {k: cert.units[k] for k in ("position", "velocity", "region")} == {
        "position": "rad", "velocity": "rad/s", "region": "m"}
    assert set(cert.units) == set(cert.by_family()) and all(cert.units.values())
    assert cert.as_dict()["units"] == cert.units
    kick = kick_plan.result.problem
    units = kick.certificate_function[1].family_units(kick.linear)
    assert units["zmp"] == "N m" and units["contact"] == "N" and units["torque"] == "N m"
    assert units["floor"] == "m"
