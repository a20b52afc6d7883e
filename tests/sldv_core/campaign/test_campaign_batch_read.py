"""Rows read a batch at a time give the measurements that were written, and damage anywhere in a batch is named."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sldv_core.campaign import Campaign
from sldv_core.campaign import _bulk as bulk
from sldv_core.campaign import _store as store
from sldv_core.exceptions import FileFormatError
from sldv_core.pose import Scanner

SCANNER = Scanner.from_preset("chen-zhu-2016")
LENGTHS = [1, 2, 255, 256, 257, 512, 513, 600]  # across the 256-line chunks


def _written(gen, n_points: int):
    """(point id, kwargs of append_measurement) of varied measurements: kinds, types, lengths, options."""
    out = []
    for k in range(n_points):
        n = LENGTHS[k % len(LENGTHS)]
        spectrum = k % 3 != 2
        kw: dict = {}
        if spectrum:
            kw["value"] = gen.normal(size=n) + 1j * gen.normal(size=n) if k % 4 else gen.normal(size=n)
            kw["frequency_hz"] = np.arange(1.0, n + 1) * (1 + k % 2)  # two axes of each length
        else:
            kw["value"] = gen.normal(size=n)
            kw["sample_rate_hz"] = 1000.0 + k
        if k % 2:
            kw["inputs"] = gen.uniform(-5, 5, 2)
        if k % 5 == 1:
            kw["reference"] = gen.normal(size=n) + 1j * gen.normal(size=n)
        if k % 3 == 1:
            kw["meta"] = {"k": k, "nested": {"list": [1, 2.5, "x"]}}
        out.append((f"p{k}", kw))
    return out


def _campaign(path, n_points=40, seed=0):
    gen = np.random.default_rng(seed)
    written = _written(gen, n_points)
    c = Campaign.create(path, overwrite=True, point_ids=[p for p, _ in written], points=gen.normal(size=(n_points, 3)))
    pids = [c.add_placement(SCANNER, placement_id=f"P{j}") for j in (1, 2)]
    want = {}
    for pid in pids:
        for p, kw in written:
            c.append_measurement(pid, p, **kw)
            want[(pid, p)] = kw
    # and a bulk append: many rows sharing everything but their id, inputs and values
    vals = gen.normal(size=(n_points, 300)) + 1j * gen.normal(size=(n_points, 300))
    pid = c.add_placement(SCANNER, placement_id="P3")
    inputs = gen.uniform(-5, 5, (n_points, 2))
    c.append_measurements(pid, [p for p, _ in written], vals, frequency_hz=np.linspace(1, 300, 300), inputs=inputs)
    for i, (p, _) in enumerate(written):
        want[(pid, p)] = {"value": vals[i], "frequency_hz": np.linspace(1, 300, 300), "inputs": inputs[i]}
    return c, want


def _same(m, kw) -> None:
    value = np.asarray(kw["value"])
    assert m.value.dtype == (complex if value.dtype.kind == "c" else float)
    assert m.value.tobytes() == value.astype(m.value.dtype).tobytes()  # bit for bit
    assert m.value.flags.writeable and m.value.flags.c_contiguous
    if "frequency_hz" in kw:
        assert m.kind == "spectrum" and m.sample_rate_hz is None
        assert m.frequency_hz.tobytes() == np.asarray(kw["frequency_hz"], float).tobytes()
    else:
        assert m.kind == "time" and m.frequency_hz is None and m.sample_rate_hz == kw["sample_rate_hz"]
    if "inputs" in kw:
        assert m.inputs.dtype == float and m.inputs.tobytes() == np.asarray(kw["inputs"], float).tobytes()
    else:
        assert m.inputs is None
    if "reference" in kw:
        assert m.reference.tobytes() == np.asarray(kw["reference"]).tobytes()
    else:
        assert m.reference is None
    assert m.meta == kw.get("meta", {}) and m.time_utc


@pytest.fixture
def written(tmp_path):
    c, want = _campaign(tmp_path / "run.sldv")
    c.close()
    return tmp_path / "run.sldv", want


@pytest.mark.parametrize("rows_per_read", [1, 7, 1024])
def test_load_gives_what_was_written_in_any_batch_size(written, monkeypatch, rows_per_read):
    path, want = written
    monkeypatch.setattr(bulk, "_ROWS_PER_READ", rows_per_read)  # batches that start and end anywhere
    c = Campaign.load(path)
    assert [(m.placement_id, m.point_id) for m in c.measurements] == list(want)
    for m in c.measurements:
        _same(m, want[(m.placement_id, m.point_id)])
    # each measurement's arrays are its own: writing one changes no other
    a, b = c.measurements[-2:]
    before = b.value.copy()
    a.value[:] = 0
    a.inputs[:] = 0
    assert b.value.tobytes() == before.tobytes() and not np.all(b.inputs == 0)


@pytest.mark.parametrize("batch", [1, 3, 256])
def test_iter_measurements_and_measurement_give_what_was_written(written, batch):
    path, want = written
    with Campaign.open(path, readonly=True) as c:
        got = list(c.iter_measurements(batch=batch))
        assert [(m.placement_id, m.point_id) for m in got] == list(want)
        for m in got:
            _same(m, want[(m.placement_id, m.point_id)])
        for key in [("P1", "p0"), ("P2", "p12"), ("P3", "p39")]:
            _same(c.measurement(*key), want[key])
        # measurements on one axis share the one read-only array
        axes = {id(m.frequency_hz) for m in got if m.placement_id == "P3"}
        assert len(axes) == 1 and not got[-1].frequency_hz.flags.writeable


def test_iter_stack_gives_what_was_written(written):
    path, want = written
    with Campaign.open(path, readonly=True) as c:
        (block,) = c.iter_stack(placement_ids=["P3"], lines_per_block=None)
    assert block.values.shape == (40, 1, 300)
    for i in range(40):
        assert block.values[i, 0].tobytes() == want[("P3", f"p{i}")]["value"].tobytes()
        assert block.inputs[i, 0].tobytes() == want[("P3", f"p{i}")]["inputs"].tobytes()


def _seq_of(path, pid: str, ptid: str) -> int:
    with sqlite3.connect(path) as conn:
        return conn.execute(
            "SELECT seq FROM measurements WHERE placement_id = ? AND point_id = ?", (pid, ptid)
        ).fetchone()[0]


def _damage(path, seq: int, how: str) -> None:
    conn = sqlite3.connect(path)
    if how == "head":
        (head,) = conn.execute("SELECT head FROM measurements WHERE seq = ?", (seq,)).fetchone()
        b = bytearray(head)
        b[len(b) // 2] ^= 0x10
        conn.execute("UPDATE measurements SET head = ? WHERE seq = ?", (bytes(b), seq))
    elif how == "doc":
        conn.execute("UPDATE measurements SET doc = doc || ' ' WHERE seq = ?", (seq,))
    elif how == "chunk":
        (data,) = conn.execute("SELECT data FROM measurement_chunks WHERE seq = ? AND chunk = 1", (seq,)).fetchone()
        b = bytearray(data)
        b[3] ^= 0x01
        conn.execute("UPDATE measurement_chunks SET data = ? WHERE seq = ? AND chunk = 1", (bytes(b), seq))
    elif how == "lost chunk":
        conn.execute("DELETE FROM measurement_chunks WHERE seq = ? AND chunk = 1", (seq,))
    conn.commit()
    conn.close()


MESSAGES = {
    "head": "checksum mismatch in measurement of point {pt!r} from placement {pid!r}$",
    "doc": "checksum mismatch in measurement of point {pt!r} from placement {pid!r}$",
    "chunk": r"checksum mismatch in measurement of point {pt!r} from placement {pid!r} \(lines from 256\)$",
    "lost chunk": "measurement of point {pt!r} from placement {pid!r} is missing some of its 300 values$",
}


@pytest.mark.parametrize("how", list(MESSAGES))
@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_a_damaged_row_anywhere_in_a_batch_is_refused_and_named(written, monkeypatch, how, where):
    path, want = written
    # Batches of 8 rows of placement P3 (bulk-appended, 300 lines: two chunks each): rows 8..15 of it
    monkeypatch.setattr(bulk, "_ROWS_PER_READ", 8)
    first = _seq_of(path, "P3", "p0")
    assert (first - 1) % 8 == 0  # P3's rows start a batch
    at = {"first": 8, "middle": 12, "last": 15}[where]
    _damage(path, first + at, how)
    message = "^" + str(path).replace("\\", "\\\\") + ": damaged campaign file: "
    message += MESSAGES[how].format(pt=f"p{at}", pid="P3")
    with pytest.raises(FileFormatError, match=message):
        Campaign.load(path)
    with Campaign.open(path, readonly=True) as c:
        for batch in (1, 5, 256):
            with pytest.raises(FileFormatError, match=message):
                list(c.iter_measurements(batch=batch))
        with pytest.raises(FileFormatError, match=message):
            c.measurement("P3", f"p{at}")
        neighbour = f"p{at + 1 if at < 15 else at - 1}"  # undamaged rows of the batch still read as written
        _same(c.measurement("P3", neighbour), want[("P3", neighbour)])


def test_the_first_damaged_row_of_a_batch_is_the_one_named(written, monkeypatch):
    path, _ = written
    monkeypatch.setattr(bulk, "_ROWS_PER_READ", 1024)  # all of the file in one batch
    first = _seq_of(path, "P3", "p0")
    _damage(path, first + 20, "head")  # a checksum error late in the batch...
    _damage(path, first + 5, "lost chunk")  # ...after a missing chunk earlier in it
    with pytest.raises(FileFormatError, match=r"'p5' from placement 'P3' is missing some of its 300 values$"):
        Campaign.load(path)


@pytest.mark.parametrize(
    "column, value, message",
    [
        ("dtype", "i4", "has unknown value type 'i4'"),
        ("kind", "time", r"is of kind 'time' with axis \d+"),
        ("n_lines", 601, "is missing some of its 601 values"),
        ("inputs", b"\x00" * 8, "has malformed scanner inputs"),
        ("doc", "[1]", "has a malformed record"),
    ],
)
def test_damage_with_its_crcs_made_good_is_named_by_the_later_checks(written, column, value, message):
    path, _ = written
    seq = _seq_of(path, "P2", "p7")  # a spectrum of 600 complex lines, with inputs
    names = [c.strip() for c in store.MEASUREMENT_COLUMNS.split(",")]
    conn = sqlite3.connect(path)
    f = dict(
        zip(
            names,
            conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements WHERE seq = ?", (seq,)).fetchone(),
        )
    )
    f[column] = value
    vc = store.value_crc(
        seq, f["placement_id"], f["point_id"], f["kind"], f["dtype"], f["n_lines"], f["axis_id"], f["inputs"], f["head"]
    )
    rc = store.row_crc(seq, vc, f["doc"], f["reference"])
    conn.execute(f"UPDATE measurements SET {column} = ?, value_crc = ?, crc = ? WHERE seq = ?", (value, vc, rc, seq))
    conn.commit()
    conn.close()
    with pytest.raises(FileFormatError, match=f"measurement of point 'p7' from placement 'P2' {message}$"):
        Campaign.load(path)
    with Campaign.open(path, readonly=True) as c, pytest.raises(FileFormatError, match=message):
        list(c.iter_measurements(batch=3))


# ---------------------------------------------------------------------------- properties
texts = st.text(st.characters(blacklist_categories=("Cs",)), min_size=0, max_size=8)


@settings(max_examples=200, deadline=None)
@given(
    seq=st.integers(1, 2**40),
    pid=texts,
    ptid=texts,
    kind=st.sampled_from(["spectrum", "time", "", "spec\x00trum"]),
    code=st.sampled_from(["c16", "f8", "x"]),
    n=st.integers(-3, 10**6),
    axis_id=st.one_of(st.none(), st.integers(0, 10**6)),
    ib=st.one_of(st.none(), st.binary(max_size=20)),
    head=st.binary(max_size=40),
    doc=texts,
    rb=st.one_of(st.none(), st.binary(max_size=20)),
)
def test_the_shared_crc_texts_give_the_crcs_of_the_definitions(
    seq, pid, ptid, kind, code, n, axis_id, ib, head, doc, rb
):
    crcs = store.RowCrcs()
    for _ in range(2):  # formatted, then from the cache
        vc = crcs.value_crc(seq, pid, ptid, kind, code, n, axis_id, ib, head)
        assert vc == store.value_crc(seq, pid, ptid, kind, code, n, axis_id, ib, head)
        assert crcs.row_crc(seq, vc, doc, rb) == store.row_crc(seq, vc, doc, rb)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    shapes=st.lists(
        st.tuples(st.sampled_from(LENGTHS), st.booleans(), st.booleans(), st.booleans()), min_size=1, max_size=12
    ),
    rows_per_read=st.integers(1, 6),
    seed=st.integers(0, 99),
)
def test_any_mix_of_measurements_loads_as_written(tmp_path_factory, monkeypatch, shapes, rows_per_read, seed):
    gen = np.random.default_rng(seed)
    path = tmp_path_factory.mktemp("mix") / "run.sldv"
    ids = [f"p{k}" for k in range(len(shapes))]
    c = Campaign.create(path, point_ids=ids, points=gen.normal(size=(len(ids), 3)))
    pid = c.add_placement(SCANNER)
    want = {}
    for p, (n, spectrum, with_inputs, with_ref) in zip(ids, shapes):
        kw: dict = {"value": gen.normal(size=n) + (1j * gen.normal(size=n) if spectrum else 0)}
        kw.update({"frequency_hz": np.arange(float(n))} if spectrum else {"sample_rate_hz": 10.0})
        if with_inputs:
            kw["inputs"] = gen.normal(size=2)
        if with_ref:
            kw["reference"] = gen.normal(size=n)
        c.append_measurement(pid, p, **kw)
        want[p] = kw
    c.close()
    monkeypatch.setattr(bulk, "_ROWS_PER_READ", rows_per_read)
    loaded = Campaign.load(path)
    assert [m.point_id for m in loaded.measurements] == ids
    for m in loaded.measurements:
        _same(m, want[m.point_id])
    with Campaign.open(path, readonly=True) as c:
        for m in c.iter_measurements(batch=rows_per_read):
            _same(m, want[m.point_id])
