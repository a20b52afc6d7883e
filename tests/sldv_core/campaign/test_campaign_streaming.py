"""Bulk appends and streamed stacks: the same numbers as one measurement at a time and one big stack."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sldv_core.campaign import Campaign
from sldv_core.exceptions import DuplicateMeasurementError, InputError, ShapeMismatchError
from sldv_core.sim import SimulatedRig

SCANNER = SimulatedRig.default(n_points=1).scanner


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n_pts=st.integers(1, 9),
    n_pl=st.integers(1, 3),
    n_lines=st.sampled_from([1, 2, 255, 256, 257, 600]),
    block=st.sampled_from([1, 7, 128, 256, 300, 1000]),
    seed=st.integers(0, 2**32 - 1),
    bulk=st.booleans(),
)
def test_streamed_blocks_are_the_stack_and_the_truth(tmp_path_factory, n_pts, n_pl, n_lines, block, seed, bulk):
    gen = np.random.default_rng(seed)
    truth = gen.normal(size=(n_pts, n_pl, n_lines)) + 1j * gen.normal(size=(n_pts, n_pl, n_lines))
    inputs = gen.uniform(-5, 5, size=(n_pts, n_pl, 2))
    have = gen.random((n_pts, n_pl)) < 0.7
    have[0, :] = True  # every placement measured something
    freq = np.linspace(1.0, 1000.0, n_lines)
    path = tmp_path_factory.mktemp("stream") / "c.sldv"
    ids = [f"pt{k}" for k in range(n_pts)]
    c = Campaign.create(path, point_ids=ids, points=gen.normal(size=(n_pts, 3)))
    memory = Campaign(point_ids=ids, points=c.points)
    for j in range(n_pl):
        for camp in (c, memory):
            camp.add_placement(SCANNER)
        rows = np.flatnonzero(have[:, j])
        if bulk:
            for camp in (c, memory):
                camp.append_measurements(
                    f"P{j + 1}", [ids[i] for i in rows], truth[rows, j], frequency_hz=freq, inputs=inputs[rows, j]
                )
        else:
            for i in rows:
                for camp in (c, memory):
                    camp.append_measurement(f"P{j + 1}", ids[i], truth[i, j], frequency_hz=freq, inputs=inputs[i, j])
    expected = np.where(have[..., None], truth, np.nan + 0j)
    for camp in (c, Campaign.open(path, readonly=True), Campaign.load(path), memory):
        blocks = list(camp.iter_stack(lines_per_block=block))
        assert [(b.lines.start, b.lines.stop) for b in blocks] == [
            (a, min(a + block, n_lines)) for a in range(0, n_lines, block)
        ]
        values = np.concatenate([b.values for b in blocks], axis=-1)
        assert values.tobytes() == expected.tobytes()  # bit-exact, NaN where missing
        np.testing.assert_array_equal(np.concatenate([b.frequency_hz for b in blocks]), freq)
        np.testing.assert_array_equal(blocks[0].inputs, np.where(have[..., None], inputs, np.nan))
        v, i, f = camp.stack()
        assert v.tobytes() == expected.tobytes() and f.tobytes() == freq.tobytes()
        # reuse=True: the same numbers, each block of one width read into one array.
        arrays, copies = [], []
        for b in camp.iter_stack(lines_per_block=block, reuse=True):
            arrays.append(b.values)
            copies.append(b.values.copy())
        assert np.concatenate(copies, axis=-1).tobytes() == expected.tobytes()
        assert all(x is arrays[0] for x in arrays[:-1]) and (len(arrays) == 1 or arrays[-1] is arrays[0]) == (
            arrays[-1].shape == arrays[0].shape
        )
        # reuse=2: two arrays in turn, so a block stays intact while the next one is read.
        arrays, copies = [], []
        for b in camp.iter_stack(lines_per_block=block, reuse=2):
            if arrays:
                assert arrays[-1].tobytes() == copies[-1].tobytes()  # the previous block untouched
            arrays.append(b.values)
            copies.append(b.values.copy())
        assert np.concatenate(copies, axis=-1).tobytes() == expected.tobytes()
        same = [b for b in arrays if b.shape == arrays[0].shape]
        assert all(x is same[k % 2] for k, x in enumerate(same)) and (len(same) < 2 or same[0] is not same[1])
    # A subset, in another order.
    sub = c.stack(placement_ids=[f"P{n_pl}"], point_ids=ids[::-1])[0]
    assert sub.tobytes() == expected[::-1, n_pl - 1 :].tobytes()


def test_bulk_append_equals_single_appends_and_replaces_in_one_go(tmp_path):
    ids = [str(k) for k in range(5)]
    a = Campaign.create(tmp_path / "a.sldv", point_ids=ids, points=np.zeros((5, 3)))
    b = Campaign.create(tmp_path / "b.sldv", point_ids=ids, points=np.zeros((5, 3)))
    vals = np.arange(10.0).reshape(5, 2) * (1 - 1j)
    ref = np.ones((5, 2))
    for c in (a, b):
        c.add_placement(SCANNER)
    a.append_measurements(
        "P1", ids, vals, frequency_hz=[1.0, 2.0], reference=ref, inputs=np.ones((5, 2)), meta={"src": "import"}
    )
    for k in range(5):
        b.append_measurement(
            "P1", ids[k], vals[k], frequency_hz=[1.0, 2.0], reference=ref[k], inputs=[1, 1], meta={"src": "import"}
        )
    for m, n in zip(a.measurements, b.measurements):
        assert (m.point_id, m.value.tobytes(), m.reference.tobytes(), m.inputs.tolist(), m.meta, m.kind) == (
            n.point_id,
            n.value.tobytes(),
            n.reference.tobytes(),
            n.inputs.tolist(),
            n.meta,
            n.kind,
        )
    ms = a.measurements
    ms[0].meta["changed"] = True  # one JSON record read for many rows: each measurement has its own meta
    assert ms[1].meta == {"src": "import"} and a.measurement("P1", "0").meta == {"src": "import"}
    with pytest.raises(DuplicateMeasurementError, match=r"already has a measurement of point '3' \(and 1 more\)"):
        a.append_measurements("P1", ["3", "4"], np.zeros((2, 2)), frequency_hz=[1.0, 2.0])
    assert a.measurement("P1", "4").value.tolist() == vals[4].tolist()  # nothing of the refused call stored
    a.append_measurements("P1", ["4", "3"], np.zeros((2, 2)), frequency_hz=[1.0, 2.0], replace=True)
    assert [m.point_id for m in a.measurements] == ["0", "1", "2", "4", "3"] and a.n_measurements == 5
    assert a.measurement("P1", "3").value.tolist() == [0, 0]
    series = np.arange(12.0).reshape(2, 6)
    a.add_placement(SCANNER)
    a.append_measurements("P2", ["0", "1"], series, sample_rate_hz=100.0)
    assert Campaign.load(tmp_path / "a.sldv").measurement("P2", "1").value.tolist() == series[1].tolist()
    assert a.measurement("P2", "1").sample_rate_hz == 100.0 and a.measurement("P2", "1").kind == "time"


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(point_ids=["0", "9"]), InputError, r"no measurement point '9' in this campaign \(1 unknown\)"),
        (dict(point_ids=["0", "0"]), InputError, "point '0' is given twice in one bulk append"),
        (dict(values=np.zeros((3, 2))), ShapeMismatchError, r"values must have shape \(n_points, n_lines\) = \(2, "),
        (dict(values=np.zeros(2)), ShapeMismatchError, r"values must have shape"),
        (dict(values=[["a", "b"], ["c", "d"]]), InputError, "values must be numeric"),
        (dict(values=[[1, np.nan], [1, 2]]), InputError, "values of point '0' contain NaN or infinity"),
        (dict(frequency_hz=[1.0]), ShapeMismatchError, r"frequency_hz has shape \(1,\); values have 2 lines"),
        (dict(frequency_hz=None), InputError, "give exactly one of frequency_hz"),
        (dict(sample_rate_hz=10.0), InputError, "give exactly one of frequency_hz"),
        (dict(frequency_hz=None, sample_rate_hz=10.0, values=np.ones((2, 2)) * 1j), InputError, "must be real"),
        (dict(inputs=np.zeros((2, 3))), ShapeMismatchError, r"inputs must have shape \(2, 2\)"),
        (dict(reference=np.zeros((2, 3))), ShapeMismatchError, "reference must be numeric with the shape"),
        (dict(meta={"x": {1, 2}}), InputError, "meta must be JSON-serialisable"),
        (dict(placement_id="P5"), InputError, r"no placement 'P5' in this campaign \(placements: P1\)"),
    ],
)
@pytest.mark.parametrize("bound", [True, False])
def test_bad_bulk_appends_name_the_problem_and_store_nothing(tmp_path, bound, kwargs, error, message):
    c = (
        Campaign.create(tmp_path / "c.sldv", point_ids=["0", "1"], points=np.zeros((2, 3)))
        if bound
        else Campaign(point_ids=["0", "1"], points=np.zeros((2, 3)))
    )
    c.add_placement(SCANNER)
    args = dict(placement_id="P1", point_ids=["0", "1"], values=np.ones((2, 2)) * 1j, frequency_hz=[1.0, 2.0])
    args.update(kwargs)
    with pytest.raises(error, match=message):
        c.append_measurements(args.pop("placement_id"), args.pop("point_ids"), args.pop("values"), **args)
    assert c.n_measurements == 0


def test_add_points_checks_duplicates_in_linear_time_and_names_them(tmp_path):
    n = 100_000
    c = Campaign.create(tmp_path / "c.sldv")
    c.add_points([f"p{k}" for k in range(n)], np.zeros((n, 3)))
    with pytest.raises(InputError, match="point ids already used: p5, p77"):
        c.add_points(["new", "p77", "p5"], np.zeros((3, 3)))
    with pytest.raises(InputError, match="point ids already used: twice"):
        c.add_points(["twice", "x", "twice"], np.zeros((3, 3)))
    c.add_points(["last"], [[1.0, 2.0, 3.0]])
    d = Campaign.open(tmp_path / "c.sldv")
    assert len(d.point_ids) == n + 1 and d.point_ids[-1] == "last" and d.points[-1].tolist() == [1, 2, 3]


@pytest.mark.parametrize("reuse", [0, -1, 1.5, "2", None])
def test_a_bad_reuse_says_what_it_takes(tmp_path, reuse):
    ids = ["a", "b"]
    file = Campaign.create(tmp_path / "r.sldv", point_ids=ids, points=np.zeros((2, 3)))
    memory = Campaign(point_ids=ids, points=np.zeros((2, 3)))
    for c in (file, memory):
        pid = c.add_placement(SimulatedRig.default(n_points=1).scanner)
        c.append_measurement(pid, "a", [1j, 2j], frequency_hz=[1.0, 2.0])
        with pytest.raises(InputError, match=r"^reuse must be True, False or a positive number of arrays; got "):
            next(c.iter_stack(reuse=reuse))
    file.close()
