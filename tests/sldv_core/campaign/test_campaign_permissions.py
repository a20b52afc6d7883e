"""File permissions: new files follow the umask, replaced ones keep their mode, read-only campaigns.

The read-only cases run as a user who really lacks write permission: as root
(who ignores file modes) the check runs as ``nobody`` through ``setpriv``, on
Debian's python3 with a world-readable copy of ``sldv_core``.
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sldv_core import atomic as _atomic
from sldv_core.aiming import ScanList
from sldv_core.campaign import Campaign
from sldv_core.exceptions import CampaignWriteError, InputError
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]
SCANNER = SimulatedRig.default(n_points=1).scanner


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture()
def umask():
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_follow_the_umask(tmp_path, umask, mask, expected):
    umask(mask)
    assert _atomic.current_umask() == mask
    Campaign.create(tmp_path / "c.sldv").close()
    Campaign(name="x").save(tmp_path / "saved.sldv")
    SCANNER.save(tmp_path / "head.toml")
    ScanList(["a"], [[0.0, 0.0]]).save(tmp_path / "a.scan.csv")
    _atomic.atomic_write_text(tmp_path / "t.txt", "x")
    for name in ("c.sldv", "saved.sldv", "head.toml", "a.scan.csv", "t.txt"):
        assert _mode(tmp_path / name) == expected, name
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "a.scan.csv",
        "c.sldv",
        "head.toml",
        "saved.sldv",
        "t.txt",
    ]  # no temporary file left


def test_a_replaced_file_keeps_its_mode(tmp_path, umask):
    umask(0o077)
    for name, mode in (("c.sldv", 0o640), ("head.toml", 0o604), ("t.txt", 0o444)):
        (tmp_path / name).write_text("old")
        os.chmod(tmp_path / name, mode)
    Campaign(name="new").save(tmp_path / "c.sldv")
    SCANNER.save(tmp_path / "head.toml")
    _atomic.atomic_write_text(tmp_path / "t.txt", "new")
    assert (_mode(tmp_path / "c.sldv"), _mode(tmp_path / "head.toml"), _mode(tmp_path / "t.txt")) == (
        0o640,
        0o604,
        0o444,
    )
    assert Campaign.load(tmp_path / "c.sldv").name == "new" and (tmp_path / "t.txt").read_text() == "new"
    Campaign.create(tmp_path / "c.sldv", overwrite=True, name="again").close()
    assert _mode(tmp_path / "c.sldv") == 0o640
    # A bound campaign saved to another file: a copy with the same rules.
    with Campaign.open(tmp_path / "c.sldv") as c:
        c.save(tmp_path / "copy.sldv")
    assert _mode(tmp_path / "copy.sldv") == 0o600 and Campaign.load(tmp_path / "copy.sldv").name == "again"


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "keep.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with _atomic.atomic_file(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


# ---------------------------------------------------------------------------- read-only, really
@pytest.fixture()
def shared_dir():
    """A folder another user can read but not write, holding a copy of sldv_core for them."""
    d = Path(tempfile.mkdtemp(prefix="sldv-ro-test-"))
    os.chmod(d, 0o755)
    shutil.copytree(REPO / "sldv_core", d / "sldv_core", ignore=shutil.ignore_patterns("__pycache__"))
    for root, dirs, files in os.walk(d):
        for name in dirs:
            os.chmod(Path(root) / name, 0o755)
        for name in files:
            os.chmod(Path(root) / name, 0o644)
    yield d
    os.chmod(d, 0o755)
    shutil.rmtree(d)


def _as_reader(folder: Path, script: str) -> subprocess.CompletedProcess:
    """Run ``script`` in ``folder`` as a user who may read but not write it."""
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        assert setpriv, "setpriv (util-linux) is needed to run the read-only checks as an unprivileged user"
        assert Path("/usr/bin/python3").exists(), "Debian's /usr/bin/python3 is needed for the read-only checks"
        cmd = [setpriv, "--reuid=nobody", "--regid=nogroup", "--clear-groups", "/usr/bin/python3", "-c", script]
    else:
        os.chmod(folder, 0o555)
        for p in folder.glob("*.sldv*"):
            os.chmod(p, 0o444)
        cmd = [sys.executable, "-c", script]
    try:
        return subprocess.run(
            cmd,
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=120,
            env={"PYTHONPATH": str(folder), "PATH": os.environ.get("PATH", ""), "HOME": str(folder)},
        )
    finally:
        os.chmod(folder, 0o755)
        for p in folder.glob("*.sldv*"):
            os.chmod(p, 0o644)  # the owner writes again (root ignores modes anyway)


def _small_campaign(path: Path) -> None:
    c = Campaign.create(path, point_ids=["1", "2"], points=np.zeros((2, 3)))
    pid = c.add_placement(SCANNER)
    c.append_measurement(pid, "1", [1j, 2j], frequency_hz=[1.0, 2.0], inputs=[0.5, 0.5])
    c.close()
    os.chmod(path, 0o644)


_READER = textwrap.dedent("""
    import os
    from sldv_core.campaign import Campaign
    from sldv_core.exceptions import ReadOnlyCampaignError
    assert not os.access("c.sldv", os.W_OK)  # really no permission
    print("load", sorted(Campaign.load("c.sldv").measured_points("P1")))
    c = Campaign.open("c.sldv")
    print("open", c.readonly, c.stack()[0].shape, c.measurement("P1", "1").value.tolist())
    for what, call in [("check", c.check_writable),
                       ("append", lambda: c.append_measurement("P1", "2", [1j, 1j], frequency_hz=[1.0, 2.0])),
                       ("bulk", lambda: c.append_measurements("P1", ["2"], [[1j, 1j]], frequency_hz=[1.0, 2.0])),
                       ("placement", lambda: c.add_placement(c.placements["P1"].scanner)),
                       ("points", lambda: c.add_points(["3"], [[0, 0, 0]])),
                       ("fusion", lambda: c.fusion_writer(placement_ids=["P1"], point_ids=["1"],
                                                          frequency_hz=[1.0, 2.0], point_arrays={}, info={}))]:
        try:
            call()
            print(what, "accepted")
        except ReadOnlyCampaignError as exc:
            print(what, "refused:", exc)
    print("after", sorted(c.measured_points("P1")), len(c.point_ids), list(c.placements))
""")


def test_a_campaign_the_user_may_only_read_opens_loads_and_refuses_writes_up_front(shared_dir):
    path = shared_dir / "c.sldv"
    _small_campaign(path)
    proc = _as_reader(shared_dir, _READER)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "load ['1']"
    assert lines[1] == "open True (2, 1, 2) [1j, 2j]"
    for line, what in zip(lines[2:8], ("check", "append", "bulk", "placement", "points", "fusion")):
        assert line == (
            f"{what} refused: c.sldv: read-only: this user may not write the campaign file (or its folder)"
        ), line
    assert lines[8] == "after ['1'] 2 ['P1']"
    assert Campaign.load(path).n_measurements == 1  # and the file was not touched


def test_opened_readonly_on_purpose(tmp_path):
    path = tmp_path / "c.sldv"
    _small_campaign(path)
    c = Campaign.open(path, readonly=True)
    assert c.readonly
    with pytest.raises(Exception, match="campaign opened read-only") as info:
        c.append_measurement("P1", "2", [1j, 1j], frequency_hz=[1.0, 2.0])
    assert type(info.value).__name__ == "ReadOnlyCampaignError" and isinstance(info.value, PermissionError)
    with pytest.raises(type(info.value), match="campaign opened read-only"):
        c.check_writable()
    Campaign.open(path).check_writable()  # the owner may write


_TORN = textwrap.dedent("""
    import os, sqlite3, sys
    conn = sqlite3.connect(sys.argv[1], isolation_level=None)
    conn.execute("PRAGMA cache_size=1")  # changed pages spill into the file mid-transaction
    conn.execute("BEGIN IMMEDIATE")
    conn.execute("DELETE FROM measurements")
    conn.execute("INSERT INTO meta VALUES ('big', zeroblob(2000000), 0)")
    os.kill(os.getpid(), 9)
""")

_RECOVERY_READER = textwrap.dedent("""
    from sldv_core.campaign import Campaign
    from sldv_core.exceptions import ReadOnlyCampaignError
    for how, call in [("load", Campaign.load), ("open", Campaign.open),
                      ("open-ro", lambda p: Campaign.open(p, readonly=True))]:
        try:
            call("c.sldv")
            print(how, "opened")
        except ReadOnlyCampaignError as exc:
            print(how, exc)
""")


def test_a_hot_journal_a_reader_cannot_roll_back_asks_for_recovery_not_damage(shared_dir):
    path = shared_dir / "c.sldv"
    _small_campaign(path)
    proc = subprocess.run([sys.executable, "-c", _TORN, str(path)])
    assert proc.returncode == -signal.SIGKILL
    journal = Path(str(path) + "-journal")
    assert journal.stat().st_size > 0
    os.chmod(journal, 0o644)
    reader = _as_reader(shared_dir, _RECOVERY_READER)
    assert reader.returncode == 0, reader.stderr
    expected = (
        "c.sldv: an interrupted write left its journal (c.sldv-journal) to be rolled back; this needs "
        "recovery by someone who can write the file (open it once with write access); the file is not "
        "damaged"
    )
    assert reader.stdout.splitlines() == [f"{how} {expected}" for how in ("load", "open", "open-ro")]
    assert journal.exists()  # the reader changed nothing
    # The owner opens it: SQLite rolls the torn transaction back and the data is whole again.
    d = Campaign.load(path)
    assert d.measurement("P1", "1").value.tolist() == [1j, 2j] and not journal.exists()


def test_a_campaign_that_cannot_be_written_there_says_so(tmp_path):
    (tmp_path / "file").write_text("x")
    for target in (tmp_path / "file" / "c.sldv", tmp_path / "file" / "deeper" / "c.sldv"):
        with pytest.raises(
            CampaignWriteError,
            match=rf"{target}: cannot write the campaign file \((File exists|Not a "
            "directory)",
        ):
            Campaign(name="x").save(target)
        with pytest.raises(CampaignWriteError, match="cannot write the campaign file"):
            Campaign.create(target)
    with pytest.raises(InputError, match="is a directory, not a campaign file"):
        Campaign.create(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


_WRITER_OF_OUTPUTS = textwrap.dedent("""
    import contextlib, io, os
    from sldv_core.cli import main
    from sldv_core import atomic_file
    assert not os.access(".", os.W_OK)  # really no permission here
    for argv in (["export", "c.sldv", "--csv", "out.csv"], ["aim", "c.sldv", "--placement", "P1", "--out", "P1.csv"],
                 ["report", "c.sldv", "--out", "r.txt"], ["fuse", "c.sldv"]):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(argv)
        print(code, err.getvalue(), end="")
    try:
        with atomic_file("x.txt") as tmp:
            tmp.write_text("x")
    except PermissionError as exc:
        print("library", exc.filename, exc.strerror)
""")


def test_outputs_into_a_folder_the_user_may_not_write_fail_up_front_in_one_line(shared_dir):
    _fused_campaign(shared_dir / "c.sldv")
    here = str(shared_dir)
    proc = _as_reader(shared_dir, _WRITER_OF_OUTPUTS)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        f"1 sldv export: error: out.csv: cannot write the CSV file: this user may not create files in {here}",
        f"1 sldv aim: error: P1.csv: cannot write the scan list: this user may not create files in {here}",
        f"1 sldv report: error: r.txt: cannot write the report: this user may not create files in {here}",
        "1 sldv fuse: error: c.sldv: read-only: this user may not write the campaign file (or its folder)",
        f"library x.txt permission denied: this user may not create files in {here}",
    ]
    assert sorted(p.name for p in shared_dir.iterdir()) == ["c.sldv", "sldv_core"]  # nothing left behind


def _fused_campaign(path: Path) -> None:
    from sldv_core import aim, fuse_campaign

    rig = SimulatedRig.default(seed=1, n_points=12)
    c = Campaign.create(
        path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals, mesh=rig.mesh
    )
    for k, head in enumerate(rig.heads):
        pid = c.add_placement(rig.scanner, pose=head)
        inputs = aim(rig.scanner, head, rig.measurement_points).inputs
        for point, x in zip(rig.point_ids, inputs):
            c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[rig.frequency_hz], inputs=x)
    c.store_fusion(fuse_campaign(c))
    c.close()
    os.chmod(path, 0o644)
