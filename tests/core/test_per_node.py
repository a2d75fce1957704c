"""Issue 19's lean per-node path: a graph declared one node and one factor at a time.

``M @ node`` shares one validated matrix per distinct value, a factor keeps it as parts, and
compile places ``node ~ N(M @ other)`` factors as stacked blocks without forming
``target - mean``. Each shortcut is checked against the plain path it replaces: the same
factors written so that they take the general route (``M @ x + 0.0`` is a general
expression) must give the same A, B, c, W, mode and covariance, bit for bit. No timing is
asserted; the figures live in benchmarks/scale_declaration.py."""

import gc
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai
from factorgraph_ai.benchmarks.bench_scale import problem
from factorgraph_ai.benchmarks.scale_declaration import per_node


def _chain(seed: int, steps: int, general: bool, shared: bool):
    """A per-node smoother with node, matrix and constant means; ``general`` writes every
    ``M @ x`` as ``M @ x + 0.0`` (a general expression), ``shared`` reuses one F and C."""
    rng = np.random.default_rng(seed)
    d = 3
    mats = [np.eye(d) + 0.2 * rng.normal(size=(d, d)) for _ in range(3)]
    c_mat = rng.normal(size=(2, d))
    a = rng.normal(size=(d, d))
    q = a @ a.T + np.eye(d)
    g, data, prev = fgai.FactorGraph("chain"), {}, None
    u = g.given("u", d)
    data["u"] = rng.normal(size=d)

    def mapped(matrix, node):
        return matrix @ node + 0.0 if general else matrix @ node

    for t in range(steps):
        x, y = g.latent(f"x{t}", d), g.observed(f"y{t}", 2)
        data[f"y{t}"] = rng.normal(size=2)
        f = mats[0] if shared else mats[t % 3].copy()
        if prev is None:
            g.gaussian(x, mean=np.ones(d), covariance=q, name="prior")
        elif t % 4 == 1:
            g.gaussian(x, mean=prev, covariance=q, name=f"walk{t}")
        else:
            g.gaussian(x, mean=mapped(f, prev), covariance=q, name=f"dyn{t}")
        g.gaussian(y, mean=mapped(c_mat, x), variance=0.3, name=f"obs{t}")
        if t % 5 == 0:
            g.gaussian(x, mean=mapped(mats[1], u), variance=2.0, name=f"pull{t}")
        prev = x
    return g, data


def _numbers(g, data, backend: str) -> dict:
    fe = g.compile(backend)
    out = {"mode": np.concatenate([v.ravel() for v in fe.mode(data).values()])}
    out["cov"] = np.concatenate([v.ravel() for v in fe.covariance(data).values()])
    asm = fe.assembly
    out.update({k: getattr(asm, k).toarray() for k in "ABW"})
    out["c"] = asm.c
    out["log_norm"] = np.array([asm.log_norm])
    return out


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 40), st.booleans(), st.sampled_from(["dense", "sparse"]))
def test_node_pairs_give_the_numbers_of_the_general_path_bit_for_bit(seed, steps, shared, backend):
    lean = _numbers(*_chain(seed, steps, general=False, shared=shared), backend)
    plain = _numbers(*_chain(seed, steps, general=True, shared=shared), backend)
    for key, value in plain.items():
        assert np.array_equal(lean[key], value), key


def test_the_per_node_smoother_is_the_family_smoother():
    """An oracle outside the per-node path: the benchmark's family graph of the same model."""
    from factorgraph_ai.benchmarks.bench_scale import declare

    n = 300
    numbers = problem(n)
    ys = numbers[-1]
    node_fe = per_node(n, numbers).compile("sparse")
    family_fe = declare(n, numbers).compile("sparse")
    mode = np.stack(list(node_fe.mode({f"y{t}": ys[t] for t in range(n)}).values()))
    assert np.allclose(mode, family_fe.mode({"y": ys})["x"], atol=1e-9)


def test_refilling_the_matrix_after_declaring_changes_no_factor():
    g = fgai.FactorGraph("memo")
    x, y = g.latent("x", 2), g.latent("y", 2)
    f = np.array([[1.0, 2.0], [3.0, 4.0]])
    first = g.gaussian(y, mean=f @ x, variance=1.0, name="first")
    f[:] = 0.0  # the caller's buffer refilled: a new value, a new matrix
    second = g.gaussian(x, mean=f @ y, variance=1.0, name="second")
    assert np.array_equal(first.mean.terms[("x", 0)], [[1.0, 2.0], [3.0, 4.0]])
    assert np.array_equal(second.mean.terms[("y", 0)], np.zeros((2, 2)))
    assert f.flags.writeable and not np.shares_memory(f, first.mean.terms[("x", 0)])
    assert not first.mean.terms[("x", 0)].flags.writeable  # shared between factors, so frozen


def test_one_value_shares_one_matrix_and_one_noise():
    g = fgai.FactorGraph("memo")
    nodes = [g.latent(f"x{t}", 2) for t in range(4)]
    f = np.array([[1.0, 0.5], [0.0, 1.0]])
    kinds = (0.5, np.float64(0.5), np.array(0.5))
    factors = [g.gaussian(b, mean=f.copy() @ a, variance=v) for a, b, v in zip(nodes, nodes[1:], kinds)]
    matrices = {id(fac.mean.terms[(fac.mean.label.split("@")[1], 0)]) for fac in factors}
    assert len(matrices) == 1
    assert factors[0].noise is factors[1].noise is factors[2].noise


def test_bad_matrices_are_refused_by_name_after_a_good_one():
    g = fgai.FactorGraph("memo")
    x, z = g.latent("x", 2), g.latent("z", 3)
    f = np.eye(2)
    g.gaussian(z[:2], mean=f @ x, variance=1.0)
    with pytest.raises(fgai.DimensionError, match="cannot multiply 'z'"):
        f @ z  # the memoised 2x2 does not fit a node of dim 3
    f[0, 0] = np.nan
    with pytest.raises(fgai.DataError, match="the matrix multiplying 'x'.*NaN"):
        f @ x


def test_the_memo_stays_bounded_for_time_varying_matrices():
    g = fgai.FactorGraph("memo")
    x = g.latent("x", 1)
    mapped = [np.array([[float(k)]]) @ x for k in range(1500)]
    assert [m.terms[("x", 0)][0, 0] for m in mapped] == [float(k) for k in range(1500)]


def test_a_per_node_step_leaves_four_objects_for_the_collector():
    """Node x2 and Factor x2: every object the collector tracks is walked by each full
    collection, which made the per-step cost grow with the graph (issue 19)."""
    numbers = problem(2000)
    gc.collect()
    before = len(gc.get_objects())
    graph = per_node(2000, numbers)
    gc.collect()
    per_step = (len(gc.get_objects()) - before) / 2000
    assert per_step <= 4.01, per_step
    fe = graph.compile("sparse")
    gc.collect()
    assert len(gc.get_objects()) - before - 4 * 2000 < 200  # compile keeps no per-node objects
    assert fe.m == 2000 * 6


def test_the_ranges_behave_as_the_dicts_they_replace():
    g = fgai.FactorGraph("ranges")
    a, b = g.latent("a", 2, orders=2), g.latent("b", 3)
    y = g.observed("y", 2)
    fam = g.latent("f", 2, count=3)
    g.gaussian(y, mean=a[:2] + b[:2], variance=1.0, name="obs")
    g.gaussian(a.d(1), mean=0.0, variance=1.0)
    g.gaussian(fam, mean=0.0, variance=1.0)
    fe = g.compile("sparse")
    lay = fe.layout
    assert dict(lay.z_slices) == {"a": slice(0, 4), "b": slice(4, 7), "f": slice(7, 13)}
    assert dict(lay.w_slices) == {"y": slice(0, 2)}
    expected = {("a", 0): slice(0, 2), ("a", 1): slice(2, 4), ("b", 0): slice(4, 7), ("y", 0): slice(0, 2)}
    assert dict(lay.slot_slices) == expected and len(lay.slot_slices) == 4
    for missing in (("a", 2), ("b", 1), ("f", 0), ("nope", 0), ("y", 1)):
        assert missing not in lay.slot_slices
    assert fe.term_rows("obs") == slice(0, 2) and "obs" in fe.engine.rows
    copied = pickle.loads(pickle.dumps(fe))
    assert dict(copied.layout.z_slices) == dict(lay.z_slices)


def test_a_factor_rebuilds_its_mapped_mean_and_pickles():
    g = fgai.FactorGraph("parts")
    x, y = g.latent("x", 2), g.observed("y", 2)
    factor = g.gaussian(y, mean=np.array([[1.0, 2.0], [0.0, 1.0]]) @ x, variance=1.0, name="obs")
    assert factor.mean.label == "[1, 2; 0, 1]@x" and factor.is_affine
    assert factor.node_names() == ["x", "y"]
    again = pickle.loads(pickle.dumps(g))
    fe, fe2 = g.compile(), again.compile()
    data = {"y": np.array([1.0, 2.0])}
    assert np.array_equal(fe.mode(data)["x"], fe2.mode(data)["x"])


def test_a_per_node_step_allocates_four_tracked_objects():
    """Node x2 and Factor x2 and nothing else the collector tracks, even for a moment: a
    (name, M) tuple per factor was untracked only by the next collection, but counted towards
    triggering it (6 tracked allocations a step made collections 1.5x as frequent)."""
    numbers = problem(2000)
    per_node(5, numbers)
    gc.collect()
    gc.disable()
    try:
        before = gc.get_count()[0]
        per_node(2000, numbers)
        per_step = (gc.get_count()[0] - before) / 2000
    finally:
        gc.enable()
    assert per_step <= 4.05, per_step


@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_packing_float_vectors_in_c_gives_the_per_node_loops_numbers(backend):
    """pack's C-level path (every entry a float64 vector of its node's length) against its
    per-node loop, which lists, big-endian arrays and a batch take; and a NaN is still named."""
    graph, data = _chain(7, 12, general=False, shared=True)
    fe = graph.compile(backend)
    fast = fe.mode(data)
    as_lists = fe.mode({k: v.tolist() for k, v in data.items()})
    big_endian = fe.mode({k: v.astype(">f8") for k, v in data.items()})
    batch = fe.mode({k: v[None] for k, v in data.items()})
    for name, value in fast.items():
        assert np.array_equal(as_lists[name], value) and np.array_equal(big_endian[name], value)
        assert np.array_equal(batch[name][0], value)
    assert list(fast) == [n.name for n in graph.latents]
    fast["x0"][0] = 99.0  # views of one private copy: the next call is not affected
    assert np.array_equal(fe.mode(data)["x1"], as_lists["x1"])
    bad = dict(data, y3=np.array([0.0, np.nan]))
    with pytest.raises(fgai.DataError, match=r"data\['y3'\] contains NaN"):
        fe.mode(bad)
