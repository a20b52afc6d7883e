"""References between rows, old format versions, and crashes in the middle of a bulk append."""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.exceptions import FileFormatError
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]
DATA = Path(__file__).resolve().parents[2] / "data"
SCANNER = SimulatedRig.default(n_points=1).scanner
N_LINES = 300  # more than one stored chunk of 256 lines


def _campaign(path: Path) -> Campaign:
    gen = np.random.default_rng(3)
    c = Campaign.create(path, point_ids=[f"p{k}" for k in range(6)], points=gen.normal(size=(6, 3)))
    freq = np.linspace(1.0, 300.0, N_LINES)
    for _ in range(3):
        pid = c.add_placement(SCANNER)
        c.append_measurements(
            pid, c.point_ids, gen.normal(size=(6, N_LINES)) + 0j, frequency_hz=freq, inputs=gen.normal(size=(6, 2))
        )
    w = c.fusion_writer(
        placement_ids=["P1", "P2", "P3"],
        point_ids=c.point_ids,
        frequency_hz=freq,
        point_arrays={"n": np.arange(6)},
        info={},
    )
    w.write_block(slice(0, N_LINES), {"ods": np.zeros((6, 3, N_LINES), complex)})
    w.commit()
    return c


@pytest.fixture()
def good(tmp_path):
    path = tmp_path / "c.sldv"
    _campaign(path).close()
    return path


def _sql(path, *statements):
    with sqlite3.connect(path) as conn:
        for s in statements:
            conn.execute(s)


@pytest.mark.parametrize(
    "statements, message",
    [
        (
            ["DELETE FROM placements WHERE placement_id = 'P2'"],
            "measurements refer to placement 'P2', which is not in the file",
        ),
        (["DELETE FROM point_batches"], "measurements refer to measurement point 'p0', which is not in the file"),
        (["DELETE FROM axes"], "measurements refer to frequency axis 1, which is not in the file"),
        (
            ["DELETE FROM measurements WHERE seq = 4"],
            "value chunk 1 belongs to measurement 4, which is not in the file",
        ),
        (["DELETE FROM fusion_runs"], "fused array 'n' belongs to fused result 1, which is not in the file"),
        (
            [
                "DELETE FROM measurements WHERE placement_id = 'P3'",
                "DELETE FROM measurement_chunks WHERE seq NOT IN (SELECT seq FROM measurements)",
                "DELETE FROM placements WHERE placement_id = 'P3'",
            ],
            "the stored fusion refers to placement 'P3', which is not in the file",
        ),
    ],
)
def test_a_reference_to_a_missing_row_is_named_by_load_and_open(good, statements, message):
    _sql(good, *statements)
    for how in (Campaign.load, Campaign.open, lambda p: Campaign.open(p, readonly=True)):
        with pytest.raises(FileFormatError, match=f"damaged campaign file: {message}"):
            how(good)


def test_a_missing_value_chunk_is_named_when_read(good):
    _sql(good, "DELETE FROM measurement_chunks WHERE seq = 2")
    with pytest.raises(
        FileFormatError, match="measurement of point 'p1' from placement 'P1' is missing some of its 300 values"
    ):
        Campaign.load(good)
    c = Campaign.open(good)  # opening reads no values...
    with pytest.raises(FileFormatError, match="is missing some of its 300 values"):
        c.measurement("P1", "p1")  # ...reading them finds it
    blocks = c.iter_stack(lines_per_block=128)
    next(blocks), next(blocks)  # lines 0..255 are whole
    with pytest.raises(FileFormatError, match="some of the measurements lack their values for lines from 256"):
        next(blocks)


def test_opening_reads_no_values_and_reading_checks_them(good):
    c = Campaign.open(good)
    target = c.measurement("P2", "p3").value[:4].tobytes()  # within one page of the file
    c.close()
    data = bytearray(good.read_bytes())
    at = bytes(data).find(target)
    assert at > 0
    data[at + 20] ^= 0x08
    good.write_bytes(bytes(data))
    c = Campaign.open(good)
    assert c.measured_points("P2") == set(c.point_ids)
    with pytest.raises(FileFormatError, match="checksum mismatch in measurement of point 'p3' from placement 'P2'"):
        c.measurement("P2", "p3")
    with pytest.raises(FileFormatError, match="checksum mismatch in measurement of point 'p3' from placement 'P2'"):
        c.stack()
    with pytest.raises(FileFormatError, match="checksum mismatch"):
        Campaign.load(good)


# ---------------------------------------------------------------------------- format version 1
def test_version_1_files_load_and_upgrade_by_saving(tmp_path):
    old = tmp_path / "v1.sldv"
    shutil.copy(DATA / "campaign_v1.sldv", old)
    with sqlite3.connect(old) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    c = Campaign.load(old)
    assert c.name == "v1 file" and c.point_ids == ["1", "2", "3"]
    assert c.measurement("P1", "2").value.tolist() == [1 + 2j, 3 - 1j]
    assert c.measurement("P1", "2").inputs.tolist() == [0.1, -0.2]
    assert c.measurement("P1", "3").kind == "time" and c.measurement("P1", "3").sample_rate_hz == 1000.0
    with pytest.raises(
        FileFormatError,
        match=r"format version 1 can only be loaded; upgrade it to version 2 with "
        r"Campaign.load\(path\).save\(path\)",
    ):
        Campaign.open(old)
    c.save(old)
    up = Campaign.open(old)
    assert up.measurement("P1", "2").value.tolist() == [1 + 2j, 3 - 1j]
    assert [m.value.tolist() for m in up.measurements] == [m.value.tolist() for m in c.measurements]
    up.append_measurement("P1", "1", [5j, 5j], frequency_hz=[45.0, 90.0], replace=True)
    assert up.stack(point_ids=["1", "2"])[0][:, 0].tolist() == [[5j, 5j], [1 + 2j, 3 - 1j]]


def test_a_version_1_file_with_a_dangling_reference_is_named(tmp_path):
    old = tmp_path / "v1.sldv"
    shutil.copy(DATA / "campaign_v1.sldv", old)
    _sql(old, "DELETE FROM placements")
    with pytest.raises(FileFormatError, match="a measurement refers to placement 'P1', which is not in the file"):
        Campaign.load(old)


# ---------------------------------------------------------------------------- SIGKILL in a bulk append
_BULK = textwrap.dedent("""
    import sys
    import numpy as np
    from sldv_core.campaign import Campaign
    c = Campaign.open(sys.argv[1])
    n = len(c.point_ids)
    values = (np.arange(n) + 1j)[:, None] * np.ones(3)
    print("start", flush=True)
    c.append_measurements("P2", c.point_ids, values, frequency_hz=[1.0, 2.0, 3.0], inputs=np.zeros((n, 2)))
    print("done", flush=True)
""")


def test_sigkill_in_a_bulk_append_stores_all_of_it_or_none(tmp_path):
    n = 60_000
    path = tmp_path / "bulk.sldv"
    c = Campaign.create(path, point_ids=[str(k) for k in range(n)], points=np.zeros((n, 3)))
    c.add_placement(SCANNER)
    c.append_measurement("P1", "7", [1j, 1j, 1j], frequency_hz=[1.0, 2.0, 3.0])
    c.add_placement(SCANNER)
    c.close()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    outcomes = []
    for delay in (0.0, 0.3, 0.8, 1.5):
        child = subprocess.Popen([sys.executable, "-c", _BULK, str(path)], stdout=subprocess.PIPE, text=True, env=env)
        assert child.stdout.readline().strip() == "start"
        time.sleep(delay)
        child.send_signal(signal.SIGKILL)
        rest = child.stdout.read()
        child.wait()
        child.stdout.close()
        d = Campaign.open(path)
        got = d.measured_points("P2")
        assert len(got) in (0, n), f"a torn bulk append: {len(got)} of {n} stored"
        assert d.measured_points("P1") == {"7"}
        outcomes.append((len(got), "done" in rest))
        if got:
            values, _, _ = d.stack(placement_ids=["P2"], point_ids=["0", "123", str(n - 1)])
            assert values[:, 0, 0].tolist() == [1j, 123 + 1j, n - 1 + 1j]
            break
        d.close()
    assert outcomes[0][0] == 0  # killed in the middle at least once: nothing of it was stored
    Campaign.load(path)  # and the file is whole
