"""The store's fast paths keep the format: same rows and CRCs, same .npy blobs, same CSV; damage still caught."""

from __future__ import annotations

import io
import os
import sqlite3

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core import fuse_campaign
from sldv_core.campaign import Campaign, fuse_campaign_blocks, iter_ods_csv, load_fusion, ods_csv
from sldv_core.campaign import _store as store
from sldv_core.exceptions import FileFormatError, InputError
from sldv_core.pose import Pose
from sldv_core.sim import SimulatedRig

ids = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(
    pid=ids,
    pts=st.lists(ids, min_size=1, max_size=4, unique=True),
    n=st.sampled_from([1, 3, 256, 257, 600]),
    code=st.sampled_from(["c16", "f8"]),
    with_inputs=st.booleans(),
    with_refs=st.booleans(),
    axis_id=st.sampled_from([None, 1, 12]),
    seq0=st.integers(1, 10**6),
    seed=st.integers(0, 99),
)
def test_bulk_rows_are_the_single_rows_with_the_same_crcs(
    pid, pts, n, code, with_inputs, with_refs, axis_id, seq0, seed
):
    gen = np.random.default_rng(seed)
    vals = gen.normal(size=(len(pts), n)) + (1j * gen.normal(size=(len(pts), n)) if code == "c16" else 0)
    raw = np.ascontiguousarray(vals, dtype=store.DTYPES[code]).tobytes()
    ib = gen.normal(size=(len(pts), 2)).astype("<f8").tobytes() if with_inputs else None
    refs = [store.encode_array(gen.normal(size=n)) for _ in pts] if with_refs else None
    doc = '{"meta":{"k":"v%d"},"time_utc":"x"}' % seed
    width = n * store.DTYPES[code].itemsize
    want_rows, want_chunks = [], []
    for i, p in enumerate(pts):
        r, ch = store.measurement_rows(
            store.MeasurementRow(
                seq=seq0 + i,
                pid=pid,
                ptid=p,
                kind="spectrum",
                code=code,
                n=n,
                axis_id=axis_id,
                ib=None if ib is None else ib[16 * i : 16 * i + 16],
                doc=doc,
                raw=raw[width * i : width * (i + 1)],
                rb=None if refs is None else refs[i],
            )
        )
        want_rows.append(r)
        want_chunks.extend(ch)
    start = len(pts) // 2
    batch = store.RowBatch(
        seq0=seq0,
        pid=pid,
        pts=pts,
        kind="spectrum",
        code=code,
        n=n,
        axis_id=axis_id,
        ib=ib,
        doc=doc,
        raw=raw,
        refs=None if refs is None else refs[start:],
    )
    got_rows, got_chunks = store.bulk_measurement_rows(batch, start, len(pts))
    assert got_rows == want_rows[start:]
    assert got_chunks == sorted([c for c in want_chunks if c[0] >= seq0 + start], key=lambda c: c[1])
    for r in got_rows:  # and they pass the checks the readers make
        assert store.check_measurement_row(r, "f")


@pytest.mark.parametrize(
    "arr",
    [
        np.arange(6.0).reshape(2, 3),
        np.zeros((2, 3, 5), complex)[:, :, 1:3],
        np.arange(5, dtype=">i4"),
        np.array(2.5),
        np.zeros((0, 3)),
        np.array([True, False]),
        np.arange(12.0).reshape(3, 4).T,
        np.array(["a", "bc"]),
    ],
)
def test_encoded_arrays_are_npy_blobs_and_read_back_exactly(arr):
    ref = io.BytesIO()
    np.save(ref, arr.copy(order="C"), allow_pickle=False)
    for blob in (store.encode_array(arr), store.encode_array_buffer(arr)):
        assert bytes(blob) == ref.getvalue()  # what np.save writes for the C-ordered array
        back = store.decode_array(blob, "x", "f")
        assert back.dtype == arr.dtype and back.shape == arr.shape and np.array_equal(back, arr)
    assert isinstance(store.encode_array(arr), bytes)  # hashable: axes are looked up by their blob
    view = store.decode_array_view(store.encode_array_buffer(arr), "x", "f")  # no copy where it can
    assert view.dtype == arr.dtype and view.shape == arr.shape and np.array_equal(view, arr)


def test_a_viewed_array_shares_its_blob_and_a_short_one_is_named():
    blob = store.encode_array_buffer(np.arange(12.0).reshape(3, 4))
    view = store.decode_array_view(blob, "x", "f")
    assert not view.flags.writeable and np.shares_memory(view, np.frombuffer(blob, np.uint8))
    fortran = io.BytesIO()
    np.save(fortran, np.asfortranarray(np.arange(12.0).reshape(3, 4)), allow_pickle=False)
    np.testing.assert_array_equal(store.decode_array_view(fortran.getvalue(), "x", "f"), np.arange(12.0).reshape(3, 4))
    with pytest.raises(
        FileFormatError,
        match=r"^f: damaged campaign file: fused array 'v' is not a readable array "
        r"\(it holds 88 bytes of data for shape \(3, 4\) of float64\)$",
    ):
        store.decode_array_view(bytes(blob)[:-8], "fused array 'v'", "f")
    with pytest.raises(FileFormatError, match=r"^f: damaged campaign file: x is not a readable array"):
        store.decode_array_view(b"not an npy blob", "x", "f")


def _fused_campaign(path, n=40, lines=300, seed=0):
    rig = SimulatedRig.default(seed=seed, n_points=n)
    gen = np.random.default_rng(seed)
    c = Campaign.create(
        path, overwrite=True, point_ids=rig.point_ids, points=rig.measurement_points, meta={"ldv_sigma_mm_s": 0.2}
    )
    from sldv_core import aim

    for h in rig.heads:
        pid = c.add_placement(rig.scanner, pose=Pose(h.rotation, h.translation, np.diag([1e-8] * 3 + [0.25] * 3)))
        c.append_measurements(
            pid,
            rig.point_ids,
            gen.normal(size=(n, lines)) + 1j * gen.normal(size=(n, lines)),
            frequency_hz=np.linspace(1, 300, lines),
            inputs=aim(rig.scanner, h, rig.measurement_points).inputs,
        )
    return c


def test_new_files_use_64k_pages_and_4k_page_files_still_stream(tmp_path):
    path = tmp_path / "run.sldv"
    c = _fused_campaign(path)
    want = [b.values.copy() for b in c.iter_stack(lines_per_block=100)]
    c.close()
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA page_size").fetchone()[0] == 65536
    conn.execute("PRAGMA page_size=4096")
    conn.execute("VACUUM")  # the page size of files made before this change
    assert conn.execute("PRAGMA page_size").fetchone()[0] == 4096
    conn.close()
    with Campaign.open(path) as c:
        got = [b.values for b in c.iter_stack(lines_per_block=100)]
    assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want)) and len(got) == 3


def test_ids_with_a_nul_character_still_stream(tmp_path):
    # SQLite's length() stops at a NUL: the streamed check falls back to the Python definition. (A
    # point id may hold one; a placement id follows validation.ID_PATTERN, so only the point's does.)
    c = Campaign.create(tmp_path / "nul.sldv", point_ids=["a\x00b", "c"], points=np.zeros((2, 3)))
    pid = c.add_placement(SimulatedRig.default(n_points=1).scanner, placement_id="P1")
    c.append_measurements(
        pid,
        ["a\x00b", "c"],
        np.arange(600.0).reshape(2, 300) * 1j,
        frequency_hz=np.arange(300.0),
        inputs=[[0, 0], [1, 1]],
    )
    (b,) = list(c.iter_stack(lines_per_block=None))
    assert b.values[:, 0].tolist() == (np.arange(600.0).reshape(2, 300) * 1j).tolist()
    c.close()


@pytest.mark.parametrize(
    "table, column, what",
    [
        ("measurements", "head", "checksum mismatch in measurement of point"),
        ("measurements", "kind", "checksum mismatch in measurement of point"),
        ("measurements", "inputs", "checksum mismatch in measurement of point"),
        ("measurement_chunks", "data", "checksum mismatch in a value chunk of measurement"),
    ],
)
def test_one_damaged_byte_is_caught_by_the_streamed_checks(tmp_path, table, column, what):
    path = tmp_path / "run.sldv"
    _fused_campaign(path, n=6).close()
    conn = sqlite3.connect(path)
    key = "seq" if table == "measurements" else "seq, chunk"
    row = conn.execute(f"SELECT {key}, {column} FROM {table} ORDER BY seq LIMIT 1 OFFSET 7").fetchone()
    value = row[-1]
    if isinstance(value, str):
        bad = value + "x"
    else:
        b = bytearray(value)
        b[len(b) // 2] ^= 0x10
        bad = bytes(b)
    where = " AND ".join(f"{k.strip()} = ?" for k in key.split(","))
    conn.execute(f"UPDATE {table} SET {column} = ? WHERE {where}", (bad, *row[:-1]))
    conn.commit()
    conn.close()
    with Campaign.open(path, readonly=True) as c, pytest.raises(FileFormatError, match=what):
        list(c.iter_stack())


def test_repeated_fusions_keep_the_file_size_bounded(tmp_path):
    path = tmp_path / "run.sldv"
    c = _fused_campaign(path, n=60, lines=600)
    c.close()
    sizes = [os.path.getsize(path)]
    results = []
    for _ in range(5):
        with Campaign.open(path) as c:
            c.store_fusion(fuse_campaign_blocks(c, lines_per_block=128))
            results.append(load_fusion(c).velocity)
        sizes.append(os.path.getsize(path))
    result_bytes = 60 * 3 * 600 * 16
    # The old result's pages are reused by the next one: at most the input and two results, ever.
    assert sizes[2] > sizes[1] > sizes[0]
    assert sizes[5] == sizes[4] == sizes[3] == sizes[2]
    assert sizes[5] < sizes[0] + 2 * result_bytes + 64 * 65536
    assert all(r.tobytes() == results[0].tobytes() for r in results)


def test_the_csv_export_is_what_savetxt_wrote(tmp_path):
    c = _fused_campaign(tmp_path / "run.sldv", n=8, lines=3)
    cut = float(np.median(fuse_campaign(c).condition))
    res = c.store_fusion(fuse_campaign(c, max_condition=cut))  # half the points left unfused: empty fields
    assert 0 < int(res.fused.sum()) < 8
    f = load_fusion(c)
    text = ods_csv(c, f)
    assert ",,,,,," in text  # the unfused rows' empty velocity fields
    # The former implementation (np.savetxt), row for row
    vel = f.velocity
    n, _, n_lines = vel.shape
    per = np.c_[np.sqrt(np.einsum("pii->pi", f.covariance)), f.condition, f.n_heads, f.fused]
    comps = np.full((n, n_lines, 6), np.nan)
    v = np.moveaxis(vel, 2, 1)
    comps[f.fused, :, 0::2] = v[f.fused].real
    comps[f.fused, :, 1::2] = v[f.fused].imag
    table = np.concatenate(
        [
            np.repeat(c.points, n_lines, axis=0),
            np.tile(f.frequency_hz, n)[:, None],
            comps.reshape(n * n_lines, 6),
            np.repeat(per, n_lines, axis=0),
        ],
        axis=1,
    )
    buf = io.StringIO()
    np.savetxt(buf, table, fmt=["%.17g"] * 14 + ["%d", "%d"], delimiter=",")
    body = buf.getvalue().replace("nan", "").splitlines()
    assert text.splitlines()[2:] == [f"{p},{r}" for p, r in zip([p for p in c.point_ids for _ in range(3)], body)]
    c.close()


@pytest.mark.parametrize("rows", [1, 3, 7, 10_000])
def test_the_csv_in_pieces_is_the_same_text_in_whole_points(tmp_path, rows):
    c = _fused_campaign(tmp_path / "run.sldv", n=8, lines=3)
    cut = float(np.median(fuse_campaign(c).condition))
    c.store_fusion(fuse_campaign(c, max_condition=cut))
    f = load_fusion(c)
    seen = []
    pieces = list(iter_ods_csv(c, f, rows_per_piece=rows, progress=lambda k, n: seen.append((k, n))))
    per = max(1, rows // 3)  # whole points (3 lines each) a piece
    assert "".join(pieces) == ods_csv(c, f)
    assert [p.count("\n") for p in pieces[1:]] == [3 * min(per, 8 - a) for a in range(0, 8, per)]
    assert seen == [(min(a + per, 8), 8) for a in range(0, 8, per)]
    c.close()


def test_measurements_are_read_a_batch_at_a_time_and_a_writer_is_not_kept_waiting(tmp_path):
    c = _fused_campaign(tmp_path / "run.sldv", n=5, lines=3)
    whole = [(m.placement_id, m.point_id, m.value.tobytes()) for m in c.measurements]
    it = c.iter_measurements(batch=4)
    first = [next(it) for _ in range(4)]
    other = Campaign.open(tmp_path / "run.sldv")  # a second writer, mid-pass: no read is in progress
    pid = other.add_placement(SimulatedRig.default(n_points=1).scanner)
    other.append_measurements(pid, ["1"], np.ones((1, 3)) * 1j, frequency_hz=np.linspace(1, 300, 3))
    other.close()
    got = [(m.placement_id, m.point_id, m.value.tobytes()) for m in first + list(it)]
    assert got[:-1] == whole and got[-1][:2] == (pid, "1")  # what was appended meanwhile comes last
    with pytest.raises(InputError, match=r"^batch must be a positive whole number; got 0$"):
        c.iter_measurements(batch=0)
    with pytest.raises(InputError, match=r"^batch must be a positive whole number; got 2.5$"):
        c.iter_measurements(batch=2.5)
    c.close()
