"""The campaign data model and its SQLite file: round trips, crash safety, damaged files."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sldv_core.campaign import Campaign
from sldv_core.exceptions import FileFormatError, InputError
from sldv_core.pose import PoseOptions, estimate_pose
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]


# ---------------------------------------------------------------------------- helpers
def _rig():
    return SimulatedRig.default(seed=4, n_points=12)


def _full_campaign(rig=None) -> Campaign:
    """A campaign using every field of the data model."""
    rig = rig or _rig()
    c = Campaign(
        name="round trip",
        description="every field",
        mesh=rig.mesh,
        geometry_path="plate.stl",
        point_ids=rig.point_ids,
        points=rig.measurement_points,
        normals=rig.normals,
        meta={"operator": "test", "nested": {"a": [1, 2.5, None]}},
    )
    for k in range(2):
        ts = rig.register(k)
        res = estimate_pose(
            rig.scanner, ts.points, ts.inputs, names=ts.names, options=PoseOptions(input_sigma=rig.input_sigma)
        )
        c.add_placement(rig.scanner, targets=ts, pose=res, true_pose=rig.heads[k], meta={"k": k})
    c.add_placement(rig.scanner.replace(separation_mm=40.0, name="other"), placement_id="bare", ldv_sign=-1)
    gen = np.random.default_rng(1)
    freq = np.linspace(10.0, 200.0, 7)
    for pid in ("P1", "P2"):
        for pt in rig.point_ids[:5]:
            val = gen.standard_normal(7) + 1j * gen.standard_normal(7)
            c.append_measurement(
                pid,
                pt,
                val,
                frequency_hz=freq,
                reference=gen.standard_normal(7) + 0j,
                inputs=gen.uniform(-3, 3, 2),
                meta={"coherence": 0.99},
            )
    c.append_measurement("bare", rig.point_ids[0], gen.standard_normal(64), sample_rate_hz=2048.0)
    return c


def assert_same(a: Campaign, b: Campaign) -> None:
    """Every field equal; arrays bit-exact with the same dtype."""

    def same_array(x, y, what):
        if x is None or y is None:
            assert x is None and y is None, what
            return
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape, what
        assert x.tobytes() == y.tobytes(), what

    def same_pose(p, q, what):
        if p is None or q is None:
            assert p is None and q is None, what
            return
        # Rotation.from_quat renormalises: equal to the last bit or within one ulp.
        np.testing.assert_allclose(p.rotation.as_quat(), q.rotation.as_quat(), rtol=0, atol=2e-16, err_msg=what)
        same_array(p.translation, q.translation, what)
        same_array(p.covariance, q.covariance, what)

    assert (a.name, a.description, a.geometry_path, a.meta, a.created_utc) == (
        b.name,
        b.description,
        b.geometry_path,
        b.meta,
        b.created_utc,
    )
    assert (a.mesh is None) == (b.mesh is None)
    if a.mesh is not None:
        same_array(a.mesh.vertices, b.mesh.vertices, "mesh vertices")
        same_array(a.mesh.faces, b.mesh.faces, "mesh faces")
    assert a.point_ids == b.point_ids
    same_array(a.points, b.points, "points")
    same_array(a.normals, b.normals, "normals")
    assert list(a.placements) == list(b.placements)
    for pid, p in a.placements.items():
        q = b.placements[pid]
        assert p.scanner == q.scanner and p.ldv_sign == q.ldv_sign and p.meta == q.meta
        assert p.diagnostics == q.diagnostics
        same_pose(p.pose, q.pose, f"{pid} pose")
        same_pose(p.true_pose, q.true_pose, f"{pid} true pose")
        if p.targets is None:
            assert q.targets is None
        else:
            assert p.targets.names == q.targets.names
            for f in ("points", "inputs", "initial_ranges"):
                same_array(getattr(p.targets, f), getattr(q.targets, f), f"{pid} targets.{f}")
    assert [(m.placement_id, m.point_id) for m in a.measurements] == [
        (m.placement_id, m.point_id) for m in b.measurements
    ]
    for m, n in zip(a.measurements, b.measurements):
        for f in ("value", "frequency_hz", "reference", "inputs"):
            same_array(getattr(m, f), getattr(n, f), f"{m.placement_id}/{m.point_id} {f}")
        assert (m.sample_rate_hz, m.meta, m.time_utc, m.kind) == (n.sample_rate_hz, n.meta, n.time_utc, n.kind)


# ---------------------------------------------------------------------------- round trips
def test_save_load_round_trip_is_lossless(tmp_path):
    c = _full_campaign()
    c.save(tmp_path / "c.sldv")
    d = Campaign.load(tmp_path / "c.sldv")
    assert_same(c, d)
    assert d.placements["P1"].diagnostics["method"] == "ml"
    assert d.placements["P1"].pose.covariance.shape == (6, 6)
    assert d.measurement("bare", "1").kind == "time"
    # Saving what was loaded gives the same campaign again.
    d.save(tmp_path / "again.sldv")
    assert_same(c, Campaign.load(tmp_path / "again.sldv"))


def test_bound_campaign_writes_through_and_resumes(tmp_path):
    rig = _rig()
    path = tmp_path / "live.sldv"
    with Campaign.create(
        path, name="live", mesh=rig.mesh, point_ids=rig.point_ids[:6], points=rig.measurement_points[:6]
    ) as c:
        pid = c.add_placement(rig.scanner, true_pose=rig.heads[0])
        c.append_measurement(pid, "1", [1j], frequency_hz=[45.0])
        # Reading the file while it is open for appending sees what was appended.
        assert Campaign.load(path).measured_points(pid) == {"1"}
        c.add_points(rig.point_ids[6:], rig.measurement_points[6:])
    c2 = Campaign.open(path)
    assert c2.measured_points(pid) == {"1"} and len(c2.point_ids) == 12
    c2.append_measurement(pid, "12", [2.0 + 0j], frequency_hz=[45.0])
    c2.set_pose(pid, rig.heads[1])
    c2.close()
    d = Campaign.load(path)
    assert d.measured_points(pid) == {"1", "12"}
    np.testing.assert_array_equal(d.placements[pid].pose.translation, rig.heads[1].translation)
    assert_same(c2, d)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    values=hnp.arrays(
        np.complex128, st.integers(1, 40), elements=st.complex_numbers(allow_nan=False, allow_infinity=False)
    ),
    series=hnp.arrays(np.float64, st.integers(1, 40), elements=st.floats(allow_nan=False, allow_infinity=False)),
)
def test_arrays_round_trip_bit_exact(tmp_path_factory, values, series):
    c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [1e-300, -0.0, 5e-324]])
    pid = c.add_placement(_SCANNER)
    freq = np.arange(len(values)) * 0.1 + 1e-3
    c.append_measurement(pid, "a", values, frequency_hz=freq, reference=values[::-1])
    c.append_measurement(pid, "b", series, sample_rate_hz=1e4)
    path = tmp_path_factory.mktemp("rt") / "c.sldv"
    c.save(path)
    assert_same_measurements = Campaign.load(path)
    assert assert_same_measurements.points.tobytes() == c.points.tobytes()
    for m, n in zip(c.measurements, assert_same_measurements.measurements):
        assert m.value.tobytes() == n.value.tobytes() and m.value.dtype == n.value.dtype


_SCANNER = SimulatedRig.default(n_points=1).scanner


def test_stack_arranges_for_fusion():
    c = _full_campaign()
    values, inputs, freq = c.stack(placement_ids=["P1", "P2"])
    assert values.shape == (12, 2, 7) and inputs.shape == (12, 2, 2) and freq.shape == (7,)
    np.testing.assert_array_equal(values[2, 1], c.measurement("P2", "3").value)
    np.testing.assert_array_equal(inputs[4, 0], c.measurement("P1", "5").inputs)
    assert np.isnan(values[5:]).all() and np.isnan(inputs[5:]).all()
    with pytest.raises(InputError, match="time series"):
        c.stack()


# ---------------------------------------------------------------------------- duplicates and input errors
def test_duplicate_measurement_is_rejected_unless_replace(tmp_path):
    c = Campaign.create(tmp_path / "d.sldv", point_ids=["1", "2"], points=[[0, 0, 0], [1, 0, 0]])
    pid = c.add_placement(_SCANNER)
    c.append_measurement(pid, 1, [1 + 1j], frequency_hz=[10.0])  # an int id is the string "1"
    with pytest.raises(InputError, match=r"placement 'P1' already has a measurement of point '1'.*replace=True"):
        c.append_measurement(pid, "1", [2 + 2j], frequency_hz=[10.0])
    c.append_measurement(pid, "1", [3 + 3j], frequency_hz=[10.0], replace=True)
    c.close()
    d = Campaign.load(tmp_path / "d.sldv")
    assert d.measured_points(pid) == {"1"} and d.measurement(pid, "1").value.tolist() == [3 + 3j]
    assert len(d.measurements) == 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(point_id="9", value=[1j], frequency_hz=[1.0]), "no measurement point '9'"),
        (dict(placement_id="P7", value=[1j], frequency_hz=[1.0]), "no placement 'P7'.*placements: P1"),
        (dict(value=[1j]), "exactly one of frequency_hz"),
        (dict(value=[1.0], frequency_hz=[1.0], sample_rate_hz=10.0), "exactly one of frequency_hz"),
        (dict(value=[1j, 2j], frequency_hz=[1.0]), r"frequency_hz has shape \(1,\), value has \(2,\)"),
        (dict(value=[1j], sample_rate_hz=10.0), "time series must be real"),
        (dict(value=[np.nan], frequency_hz=[1.0]), "NaN or infinity"),
        (dict(value=[[1.0, 2.0]], sample_rate_hz=10.0), "1-D numeric array"),
        (dict(value=[1j], frequency_hz=[1.0], reference=[1, 2]), "reference must be numeric with the shape"),
        (dict(value=[1j], frequency_hz=[1.0], inputs=[1, 2, 3]), "inputs must be two numbers"),
        (dict(value=[1j], frequency_hz=[1.0], meta={"x": object()}), "JSON-serialisable"),
    ],
)
def test_bad_measurements_name_the_problem(kwargs, message):
    c = Campaign(point_ids=["1"], points=[[0, 0, 0]])
    c.add_placement(_SCANNER)
    args = dict(placement_id="P1", point_id="1")
    args.update(kwargs)
    with pytest.raises(InputError, match=message):
        c.append_measurement(args.pop("placement_id"), args.pop("point_id"), args.pop("value"), **args)
    assert c.measurements == []


def test_create_does_not_clobber_and_closed_campaign_refuses(tmp_path):
    p = tmp_path / "x.sldv"
    c = Campaign.create(p)
    with pytest.raises(InputError, match="file exists; pass overwrite=True"):
        Campaign.create(p)
    c.add_points(["a"], [[0, 0, 0]])
    pid = c.add_placement(_SCANNER)
    c.close()
    with pytest.raises(InputError, match="is closed"):
        c.append_measurement(pid, "a", [1j], frequency_hz=[1.0])
    with pytest.raises(InputError, match="point ids already used: a"):
        Campaign.open(p).add_points(["a"], [[1, 0, 0]])
    assert Campaign.create(p, overwrite=True).placements == {}


# ---------------------------------------------------------------------------- crash safety
_CHILD = textwrap.dedent("""
    import sys
    from sldv_core.campaign import Campaign
    c = Campaign.open(sys.argv[1])
    done = c.measured_points("P1")
    for k in range(int(sys.argv[2])):
        pt = str(k)
        if pt in done:
            continue
        c.append_measurement("P1", pt, [complex(k, -k), 0.5 * k], frequency_hz=[10.0, 20.0])
        print(pt, flush=True)
""")


def test_sigkill_mid_append_loses_nothing_completed(tmp_path):
    n = 400
    path = tmp_path / "crash.sldv"
    c = Campaign.create(path, point_ids=[str(k) for k in range(n)], points=np.zeros((n, 3)))
    c.add_placement(_SCANNER)
    c.close()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    reported: list[str] = []
    for stop_after in (17, 60, 101):  # kill, reload, resume, kill again...
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(path), str(n)], stdout=subprocess.PIPE, text=True, env=env
        )
        got = 0
        for line in child.stdout:
            reported.append(line.strip())
            got += 1
            if got == stop_after:
                child.send_signal(signal.SIGKILL)  # the child is busy appending the next one
                break
        child.wait()
        child.stdout.close()
        assert child.returncode == -signal.SIGKILL
        d = Campaign.load(path)
        have = d.measured_points("P1")
        assert set(reported) <= have, "a measurement reported as appended was lost"
        assert len(have) <= len(reported) + 1  # at most the one in flight, if its commit completed
        for pt in have:
            k = int(pt)
            np.testing.assert_array_equal(d.measurement("P1", pt).value, [complex(k, -k), 0.5 * k])
    assert len(reported) == len(set(reported)) == 17 + 60 + 101  # resuming never repeats a point


# ---------------------------------------------------------------------------- damaged files
@pytest.fixture()
def good_file(tmp_path):
    c = _full_campaign()
    path = tmp_path / "good.sldv"
    c.save(path)
    return path, c


def test_missing_empty_garbage_files(tmp_path):
    with pytest.raises(FileFormatError, match="no such campaign file"):
        Campaign.load(tmp_path / "nope.sldv")
    (tmp_path / "empty.sldv").write_bytes(b"")
    with pytest.raises(FileFormatError, match=r"empty file \(0 bytes\)"):
        Campaign.load(tmp_path / "empty.sldv")
    (tmp_path / "junk.sldv").write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(FileFormatError, match="not an sldv campaign file \\(not an SQLite database"):
        Campaign.load(tmp_path / "junk.sldv")
    (tmp_path / "text.sldv").write_text("name,x,y,z\n")
    with pytest.raises(FileFormatError, match="not an SQLite database"):
        Campaign.load(tmp_path / "text.sldv")
    with pytest.raises(FileFormatError, match="is a directory"):
        Campaign.load(tmp_path)


def test_foreign_sqlite_database(tmp_path):
    p = tmp_path / "other.sqlite"
    with sqlite3.connect(p) as conn:
        conn.execute("CREATE TABLE t (x)")
    with pytest.raises(FileFormatError, match=r"not an sldv campaign file \(SQLite application_id 0x0"):
        Campaign.load(p)


def test_newer_version(good_file):
    path, _ = good_file
    with sqlite3.connect(path) as conn:
        conn.execute("PRAGMA user_version=3")
    with pytest.raises(FileFormatError, match="format version 3 is newer than this sldv understands \\(2\\)"):
        Campaign.load(path)


@pytest.mark.parametrize("keep", [10, 99, 100, 4096, 0.5, -1])
def test_truncated(good_file, keep):
    path, _ = good_file
    data = path.read_bytes()
    n = keep if isinstance(keep, int) and keep >= 0 else (int(len(data) * keep) if keep > 0 else len(data) - 1)
    path.write_bytes(data[:n])
    with pytest.raises(FileFormatError, match="truncated|damaged"):
        Campaign.load(path)


def test_flipped_bytes_in_a_measurement_are_detected(good_file):
    path, c = good_file
    data = bytearray(path.read_bytes())
    target = c.measurement("P2", "3").value.tobytes()
    at = bytes(data).find(target)
    assert at > 0
    data[at + 5] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(FileFormatError, match="checksum mismatch in measurement of point '3' from placement 'P2'"):
        Campaign.load(path)


def test_a_flipped_byte_anywhere_is_an_error_or_harmless(good_file):
    """Never silently different data: each single-byte flip either raises or changes nothing we read."""
    path, c = good_file
    original = path.read_bytes()
    gen = np.random.default_rng(7)
    positions = np.concatenate([np.arange(0, 100, 7), gen.integers(100, len(original), 150)])
    errors = 0
    for pos in positions:
        data = bytearray(original)
        data[pos] ^= 1 << int(gen.integers(8))
        path.write_bytes(bytes(data))
        try:
            d = Campaign.load(path)
        except FileFormatError as exc:
            assert str(path) in str(exc)
            errors += 1
            continue
        assert_same(c, d)
    assert errors > 10  # the flips did hit data


def test_hot_journal_from_a_torn_transaction_is_rolled_back(tmp_path):
    """A crash between journal write and commit: loading restores the last committed state."""
    path = tmp_path / "torn.sldv"
    c = Campaign.create(path, point_ids=["1", "2"], points=np.zeros((2, 3)))
    pid = c.add_placement(_SCANNER)
    c.append_measurement(pid, "1", [1j], frequency_hz=[1.0])
    c.close()
    script = textwrap.dedent(f"""
        import os, sqlite3
        conn = sqlite3.connect({str(path)!r}, isolation_level=None)
        conn.execute("PRAGMA journal_mode=DELETE")
        conn.execute("PRAGMA cache_size=1")  # a tiny cache spills changed pages into the file mid-transaction
        conn.execute("BEGIN IMMEDIATE")
        conn.execute("DELETE FROM measurements")
        conn.execute("UPDATE meta SET value = 'garbage'")
        conn.execute("INSERT INTO meta VALUES ('big', zeroblob(2000000), 0)")
        os.kill(os.getpid(), 9)
    """)
    size_before = path.stat().st_size
    proc = subprocess.run([sys.executable, "-c", script])
    assert proc.returncode == -signal.SIGKILL
    assert Path(str(path) + "-journal").exists() and path.stat().st_size > size_before  # really torn
    d = Campaign.load(path)
    assert d.measured_points(pid) == {"1"} and d.measurement(pid, "1").value.tolist() == [1j]
    assert not Path(str(path) + "-journal").exists()
    assert_same(d, Campaign.load(path))


def test_frequency_axes_are_stored_once_and_shared(tmp_path):
    c = _full_campaign()  # ten spectra on one axis
    c.save(tmp_path / "a.sldv")
    with sqlite3.connect(tmp_path / "a.sldv") as conn:
        assert conn.execute("SELECT COUNT(*) FROM axes").fetchone()[0] == 1
    d = Campaign.open(tmp_path / "a.sldv")
    spectra = [m for m in d.measurements if m.kind == "spectrum"]
    assert len(spectra) == 10 and all(m.frequency_hz is spectra[0].frequency_hz for m in spectra)
    assert not spectra[0].frequency_hz.flags.writeable
    mine = np.array([1.0, 2.0])
    d.add_points(["n1", "n2"], [[0, 0, 0], [1, 1, 1]], normals=[[0, 0, 1.0], [0, 1.0, 0]])
    d.append_measurement("P1", "n1", [1j, 2j], frequency_hz=mine)
    d.append_measurement("P1", "n2", [3j, 4j], frequency_hz=[1.0, 2.0])
    assert mine.flags.writeable  # the caller's array is not touched
    d.close()
    e = Campaign.load(tmp_path / "a.sldv")
    assert e.measurement("P1", "n1").frequency_hz is e.measurement("P1", "n2").frequency_hz
    np.testing.assert_array_equal(e.measurement("P1", "n2").frequency_hz, [1.0, 2.0])
    with sqlite3.connect(tmp_path / "a.sldv") as conn:
        assert conn.execute("SELECT COUNT(*) FROM axes").fetchone()[0] == 2
    assert_same(d, e)
