"""The node numbering and the trace lines of a UFF export (no pyuff needed): properties over random cases."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from sldv_core.geometry._uff_structure import MAX_LABEL, TRACE_NODES, numbering, traces
from sldv_core.geometry._uff_write import node_numbers


def segments(trace_list):
    """The segments (sorted pairs) that trace lines draw: consecutive nodes, -1 lifting the pen."""
    out = set()
    for t in trace_list:
        for a, b in zip(t[:-1], t[1:]):
            if a >= 0 and b >= 0:
                out.add((min(a, b), max(a, b)))
    return out


@settings(max_examples=100, deadline=None)
@given(
    st.integers(2, 40).flatmap(
        lambda n: st.tuples(st.just(n), st.sets(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=120))
    )
)
def test_trace_lines_draw_each_segment_and_nothing_else(case):
    n, pairs = case
    lines = sorted({(min(a, b), max(a, b)) for a, b in pairs if a != b})
    got = traces(np.array(lines, dtype=np.int64).reshape(-1, 2), n)
    assert segments(got) == set(lines)
    for t in got:
        assert 2 <= len(t) <= TRACE_NODES and t[0] >= 0 and t[-1] >= 0
        assert all(not (a < 0 and b < 0) for a, b in zip(t[:-1], t[1:]))  # never two pen lifts in a row


def test_a_polyline_is_one_stroke_and_a_long_one_goes_on():
    chain = traces(np.c_[np.arange(9), np.arange(1, 10)], 10)
    assert chain == [list(range(10))]
    long = traces(np.c_[np.arange(599), np.arange(1, 600)], 600)
    assert [len(t) for t in long] == [250, 250, 102] and long[1][0] == long[0][-1]  # the next starts where it ended


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.integers(1, 10**6), min_size=1, max_size=30, unique=True),
    st.lists(st.one_of(st.integers(1, 10**6).map(str), st.sampled_from(["a", "b7", "01"])), min_size=1, max_size=30),
    st.integers(0, 2**32 - 1),
)
@example(node_ids=[2], point_ids=["2", "a"], seed=1)  # point "2" is node 2 though "a" makes the labels 1, 2
def test_no_two_nodes_share_a_label(node_ids, point_ids, seed):
    gen = np.random.default_rng(seed)
    nodes = gen.uniform(-100, 100, (len(node_ids), 3))
    point_ids = list(dict.fromkeys(point_ids))
    points = gen.uniform(-100, 100, (len(point_ids), 3))
    where = {str(n): k for k, n in enumerate(node_ids)}
    for i, p in enumerate(point_ids):  # about half the points that name a node stand on it
        if p in where and gen.random() < 0.5:
            points[i] = nodes[where[p]]
    for ids in (node_ids, None):  # with node ids, and a mesh alone
        num = numbering(ids, nodes, point_ids, points, node_numbers(point_ids))
        written = np.r_[num.structure, num.points[~num.is_node]]
        assert len(set(written.tolist())) == len(written) and written.max() <= MAX_LABEL
        if ids is not None:
            np.testing.assert_array_equal(num.structure, node_ids)  # the structure keeps its ids
            for i, p in enumerate(point_ids):  # a point is its node exactly when it is that node
                assert num.is_node[i] == (p in where and np.array_equal(points[i], nodes[where[p]]))
        else:
            np.testing.assert_array_equal(num.points, node_numbers(point_ids))  # the labels exports always gave
        # a point that is a node is written once, as that node, at its place
        k = {int(n): j for j, n in enumerate(num.structure)}
        for i in np.flatnonzero(num.is_node):
            np.testing.assert_array_equal(nodes[k[int(num.points[i])]], points[i])
        beams = {num.beam(j, i) for j in (1, 2, 3) for i in range(len(point_ids))}
        assert len(beams) == 3 * len(point_ids) and not beams & set(written.tolist())
