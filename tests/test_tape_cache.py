"""The disk cache of interval tapes (``IntervalFunction.cached``) and the buffered sampling.

A tape read back from the cache must be exactly the tape ``IntervalFunction`` builds (same
VM program, bit-identical enclosures), its enclosures must contain the function's float
values, and an entry that is missing, truncated, corrupt, malformed or unwritable must mean
building again, never a wrong tape.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionspec import cache
from motionspec.interval import IntervalFunction, native
from motionspec.interval.tape import _entry_key

pytestmark = pytest.mark.skipif(native.library() is None, reason="no C compiler")


def _function(name: str = "g") -> ca.Function:
    """A small graph with shared sub-expressions, transcendental operations, a constant
    multiplier, a sparse output and a matrix input."""
    x = ca.SX.sym("x", 3)
    m = ca.SX.sym("m", 2, 2)
    a = ca.sin(x[0] * x[1]) + 2.5 * x[2]
    b = ca.exp(0.3 * a) - ca.cos(x[2]) * m[0, 1] + m[1, 0] ** 2
    out = ca.vertcat(a * b, ca.sqrt(x[0] ** 2 + 1.0), ca.SX(0), a / 3.0 + m[1, 1])
    return ca.Function(name, [x, m], [ca.cse(out), ca.jacobian(b, x)])


def _boxes(rng: np.random.Generator, n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    lo = [rng.uniform(-2, 2, (n, 3)), rng.uniform(-2, 2, (n, 4))]
    hi = [v + rng.uniform(0, 0.5, v.shape) for v in lo]
    return lo, hi


def _entry(folder: Path, key: str) -> Path:
    return folder / f"{_entry_key(key)}.npz"


def _same_program(a: native.Program, b: native.Program) -> None:
    for name in native.Program._fields:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), name
        else:
            assert x == y, name


def test_round_trip_is_the_built_tape(tmp_path: Path) -> None:
    built = IntervalFunction.cached("k1", _function, folder=tmp_path)
    assert built._compiled and _entry(tmp_path, "k1").is_file()
    calls = []

    def never() -> ca.Function:
        calls.append(1)
        return _function()

    loaded = IntervalFunction.cached("k1", never, folder=tmp_path)
    assert not calls and not loaded._compiled  # read from the cache, nothing rebuilt
    fresh = IntervalFunction(_function())
    _same_program(loaded._native.program, fresh._native.program)
    lo, hi = _boxes(np.random.default_rng(3), 500)
    for got, want in zip(loaded(lo, hi), fresh(lo, hi), strict=True):
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g, w)
    # the numpy engine, trace and the function itself come back on demand, the same
    assert loaded.n_batches == fresh.n_batches and loaded.op_counts == fresh.op_counts
    assert loaded.function.serialize() == fresh.function.serialize()
    n_lo, n_hi = loaded._evaluate_numpy(*loaded._prepare(lo, hi, dense=False))
    f_lo, f_hi = fresh._evaluate_numpy(*fresh._prepare(lo, hi, dense=False))
    for a, b in zip(n_lo + n_hi, f_lo + f_hi, strict=True):
        assert np.array_equal(a, b)
    assert len(loaded.trace([v[:2] for v in lo], [v[:2] for v in hi])) > 0


def test_keys_separate_functions(tmp_path: Path) -> None:
    IntervalFunction.cached("a", _function, folder=tmp_path)
    other = IntervalFunction.cached("b", lambda: _function("h"), folder=tmp_path)
    assert other._compiled  # another key is another entry, built
    assert len(list(tmp_path.glob("*.npz"))) == 2


@pytest.mark.parametrize("damage", ["flip", "truncate", "empty", "no_digest", "bad_digest"])
def test_damaged_entry_is_rebuilt(tmp_path: Path, damage: str) -> None:
    IntervalFunction.cached("k", _function, folder=tmp_path)
    path = _entry(tmp_path, "k")
    digest = cache.signature_file(path)
    data = bytearray(path.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0x01
        path.write_bytes(bytes(data))
    elif damage == "truncate":
        path.write_bytes(bytes(data[: len(data) // 3]))
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "no_digest":
        digest.unlink()
    else:
        digest.write_text("12 abc\n")
    again = IntervalFunction.cached("k", _function, folder=tmp_path)
    assert again._compiled  # rebuilt, not read
    lo, hi = _boxes(np.random.default_rng(0), 50)
    want = IntervalFunction(_function())(lo, hi)
    for got, ref in zip(again(lo, hi), want, strict=True):
        for g, w in zip(got, ref, strict=True):
            assert np.array_equal(g, w)
    # and the entry was published again, intact: the next process reads it
    assert not IntervalFunction.cached("k", _function, folder=tmp_path)._compiled


def test_a_tape_of_another_graph_copied_under_this_key_is_rebuilt(tmp_path: Path) -> None:
    """Issue 22 §6: a well-formed entry of a looser graph (here: the function scaled down
    by 1000, whose enclosures a certificate would pass), copied with its signature under
    this graph's key, is not this key's tape: rebuilt, not used."""
    def loose() -> ca.Function:
        f = _function()
        ins = [ca.SX.sym("x", 3), ca.SX.sym("m", 2, 2)]
        return ca.Function("g", ins, [o / 1000.0 for o in f.call(ins)])

    IntervalFunction.cached("loose", loose, folder=tmp_path)
    IntervalFunction.cached("tight", _function, folder=tmp_path)
    src, dst = _entry(tmp_path, "loose"), _entry(tmp_path, "tight")
    for a, b in ((src, dst), (cache.signature_file(src), cache.signature_file(dst))):
        b.write_bytes(a.read_bytes())
    again = IntervalFunction.cached("tight", _function, folder=tmp_path)
    assert again._compiled  # rebuilt, not read
    lo, hi = _boxes(np.random.default_rng(4), 50)
    for got, ref in zip(again(lo, hi), IntervalFunction(_function())(lo, hi), strict=True):
        for g, w in zip(got, ref, strict=True):
            assert np.array_equal(g, w)


def test_tapes_signed_with_another_users_key_are_rebuilt(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "them" / "key"))
    IntervalFunction.cached("k", _function, folder=tmp_path / "tapes")
    assert not IntervalFunction.cached("k", _function, folder=tmp_path / "tapes")._compiled
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "me" / "key"))
    assert IntervalFunction.cached("k", _function, folder=tmp_path / "tapes")._compiled


@pytest.mark.parametrize("field", ["row", "store", "alias", "input", "format"])
def test_malformed_entry_with_valid_checksum_is_rebuilt(tmp_path: Path, field: str) -> None:
    """An entry whose checksum matches but whose program is unsafe (written by a buggy or
    foreign writer) is refused by the structural checks, not run."""
    import io

    fun = IntervalFunction.cached("k", _function, folder=tmp_path)
    path = _entry(tmp_path, "k")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k].copy() for k in npz.files}
    code = arrays["program_code"]
    compute = np.flatnonzero(code[:, 0] != native._STORE)
    if field == "row":
        code[compute[0], 2] = fun._native.program.n_rows + 5
    elif field == "store":
        store = np.flatnonzero(code[:, 0] == native._STORE)
        code[store[0], 1] = fun._native.program.n_out_rows
    elif field == "alias":
        code[compute[-1], 1] = code[compute[-1], 2]
    elif field == "input":
        arrays["program_load_nz"][0] = 99
    else:
        arrays["format"][0] = 999
    out = io.BytesIO()
    np.savez(out, **arrays)
    data = out.getvalue()
    path.write_bytes(data)
    cache.store(data, path)  # signed with this user's key: only the structure checks remain
    assert IntervalFunction.cached("k", _function, folder=tmp_path)._compiled


def test_unwritable_cache_builds_in_memory(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    fun = IntervalFunction.cached("k", _function, folder=blocker / "tapes")
    lo, hi = _boxes(np.random.default_rng(1), 20)
    fun(lo, hi)
    assert blocker.read_text() == "not a folder"


def test_pickled_loaded_tape(tmp_path: Path) -> None:
    import pickle

    IntervalFunction.cached("k", _function, folder=tmp_path)
    loaded = IntervalFunction.cached("k", _function, folder=tmp_path)
    clone = pickle.loads(pickle.dumps(loaded))
    lo, hi = _boxes(np.random.default_rng(2), 30)
    for got, want in zip(clone(lo, hi), loaded(lo, hi), strict=True):
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g, w)


@pytest.fixture(scope="module")
def cached_tape(tmp_path_factory: pytest.TempPathFactory) -> IntervalFunction:
    folder = tmp_path_factory.mktemp("tapes")
    IntervalFunction.cached("h", _function, folder=folder)
    loaded = IntervalFunction.cached("h", _function, folder=folder)
    assert not loaded._compiled
    return loaded


_FLOATS = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(centre=st.lists(_FLOATS, min_size=7, max_size=7),
       radius=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
       where=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_round_tripped_enclosures_contain_float_values(
        cached_tape: IntervalFunction, centre: list[float], radius: list[float],
        where: list[float]) -> None:
    c, r, t = np.array(centre), np.array(radius), np.array(where)
    lo, hi = c - r, c + r
    point = lo + t * (hi - lo)
    point = np.clip(point, lo, hi)
    (o_lo, j_lo), (o_hi, j_hi) = cached_tape([lo[None, :3], lo[None, 3:]],
                                             [hi[None, :3], hi[None, 3:]])
    f = cached_tape.function
    value, jac = (np.asarray(v).ravel(order="F") for v in f(point[:3],
                                                           point[3:].reshape(2, 2, order="F")))
    for v, a, b in ((value, o_lo[0], o_hi[0]), (jac, j_lo[0], j_hi[0])):
        ok = np.isfinite(v)
        assert np.all(a[ok] <= v[ok]) and np.all(v[ok] <= b[ok])


def test_span_tapes_are_cached_per_graph_and_moving(kick_plan, tmp_path, monkeypatch) -> None:
    """The backends' tapes of the kick come back from the cache with identical
    enclosures; another moving tuple is another entry."""
    from motionspec.backends.spans import SpanFunctions, span_coefficients

    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path))
    _, doc, result = kick_plan
    problem = result.problem
    first = SpanFunctions(problem)
    built = first.jac_subset((1, 2))
    assert built._compiled
    again = SpanFunctions(problem)
    loaded = again.jac_subset((1, 2))
    assert not loaded._compiled
    assert again.jac_subset((1, 3))._compiled  # another tuple: another tape
    x = np.asarray(doc["decision"]["x"], dtype=float)
    rng = np.random.default_rng(5)
    n = 64
    poly = np.broadcast_to(span_coefficients(problem, 0), (n, len(span_coefficients(problem,
                                                                                    0))))
    u_lo = rng.uniform(0, 0.9, (n, 1))
    x_lo = x + 0.01 * rng.standard_normal((n, len(x)))
    lo, hi = [u_lo, x_lo, poly], [u_lo + 0.05, x_lo + 0.002, poly]
    for got, want in zip(loaded(lo, hi), built(lo, hi), strict=True):
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g, w)
    assert len(list((tmp_path / "tapes").glob("*.npz"))) == 2


def test_buffered_sampling_is_the_dm_call(kick_plan) -> None:
    """margins / state_values through ``map_call`` give CasADi's own mapped call's values,
    and a batch of motions gives each motion's margins."""
    from motionspec.evaluate import margins, margins_batch, state_values, state_values_batch

    _, doc, result = kick_plan
    problem = result.problem
    x = np.asarray(doc["decision"]["x"], dtype=float)
    s = np.linspace(0.0, 1.0, 57)
    xs = x + 0.03 * np.random.default_rng(0).standard_normal((5, len(x)))
    b = [problem.basis.basis_matrix(s, k) for k in range(3)]
    batch = state_values_batch(problem, xs, s)
    for k, xk in enumerate(xs):
        duration, p_free = problem.split(xk)
        z = np.hstack([b[0] @ p_free.T, b[1] @ p_free.T, b[2] @ p_free.T,
                       np.full((len(s), 1), duration)]).T
        ref = np.asarray(problem.sampling_function.map(len(s)).call([z])[0]).T
        one = state_values(problem, xk, s)
        got = np.hstack([one[t.label] for t in problem.pointwise])
        assert np.array_equal(got, ref[:, :got.shape[1]])
        for label, v in one.items():
            assert np.array_equal(v, batch[label][k])
        assert margins(problem, xk, s, pointwise_only=True) == margins_batch(
            problem, xs, s, pointwise_only=True)[k]
    assert state_values_batch(problem, xs, np.zeros(0))[problem.pointwise[0].label].shape[:2] \
        == (5, 0)
