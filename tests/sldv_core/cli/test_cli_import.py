"""`sldv campaign import`: readings from files, fused like scanned ones; refusals in one line by the user's ids."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from readings_files import spectra_csv

from sldv_core import Campaign, SimulatedRig
from sldv_core.campaign import fuse_campaign
from sldv_core.cli import main
from sldv_core.fusion import line_of_sight


def sldv(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def plate(tmp_path):
    rig = SimulatedRig.default(seed=5, n_points=24, ldv_sigma_mm_s=0.0)
    path = tmp_path / "run.sldv"
    Campaign.create(
        path, name="plate", mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals
    ).close()
    return path, rig


def test_three_heads_of_beam_directions_import_and_fuse_to_the_true_ods(plate, capsys):
    path, rig = plate
    x, v = rig.measurement_points, rig.velocity(rig.measurement_points)
    for k, head in enumerate(rig.heads):
        d = head.translation - x
        e = d / np.linalg.norm(d, axis=1)[:, None]
        los = np.einsum("ij,ij->i", e, v) / 25.4  # in/s
        f = spectra_csv(
            path.parent / f"H{k}.csv", rig.point_ids, [rig.frequency_hz], los[:, None], e, ("ex", "ey", "ez")
        )
        code, out, err = sldv(capsys, "campaign", "import", path, "--placement", f"H{k}", f, "--velocity-unit", "in/s")
        assert code == 0, err
        assert f"imported 24 readings x 1 lines into placement H{k} (new)" in out
        assert "head at" in out and "from 24 beams" in out
        assert err == ""  # a small file: no progress (a large one: tests/sldv_core/campaign/test_readings_csv.py)
    code, out, err = sldv(capsys, "fuse", path)
    assert code == 0, err
    code, out, err = sldv(capsys, "report", path)
    assert code == 0, err
    assert "placements imported with beam directions: where their beams meet" in out
    assert (
        f"H0: 24 of 24 points measured; readings imported from {path.parent / 'H0.csv'} (CSV of spectra, in/s)" in out
    )
    with Campaign.open(path, readonly=True) as c:
        result = c.load_fusion()
    np.testing.assert_allclose(result.velocity[:, :, 0], v, atol=1e-9 * np.abs(v).max())


def test_readings_with_scanner_inputs_join_a_registered_placement_and_fuse_as_a_scan_would(plate, capsys):
    # The same readings stored the way `sldv scan` stores them (append with inputs) and imported
    # from a CSV must fuse to the same ODS, bit for bit up to the CSV's exact float round trip.
    path, rig = plate
    rig.scanner.save(path.parent / "head.toml")
    scanned = path.parent / "scanned.sldv"
    Campaign.create(
        scanned, mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals
    ).close()
    v = rig.velocity(rig.measurement_points)
    for k in range(3):
        targets = path.parent / f"P{k}_targets.csv"
        targets.write_text(rig.register(k, rng=k).to_csv())
        for camp in (path, scanned):
            code, out, err = sldv(
                capsys, "campaign", "add-placement", camp, "--id", f"P{k}", "--targets", targets,
                "--scanner", path.parent / "head.toml", "--input-sigma", rig.input_sigma,
            )  # fmt: skip
            assert code == 0, err
        inputs, _ = rig.scanner.inverse(rig.heads[k].structure_to_head(rig.measurement_points))
        los = np.einsum("ij,ij->i", line_of_sight(rig.scanner, rig.heads[k], inputs), v)
        f = spectra_csv(
            path.parent / f"P{k}.csv", rig.point_ids, [rig.frequency_hz], los[:, None], inputs, ("vx", "vy")
        )
        code, out, err = sldv(capsys, "campaign", "import", path, "--placement", f"P{k}", f)
        assert code == 0, err
        assert f"into placement P{k} from" in out and "(new)" not in out
        with Campaign.open(scanned) as c:
            c.append_measurements(f"P{k}", rig.point_ids, los[:, None], frequency_hz=[rig.frequency_hz], inputs=inputs)
    with Campaign.open(path, readonly=True) as a, Campaign.open(scanned, readonly=True) as b:
        fa, fb = fuse_campaign(a), fuse_campaign(b)
    np.testing.assert_array_equal(fa.velocity, fb.velocity)
    np.testing.assert_array_equal(fa.covariance, fb.covariance)


def error_of(capsys, *args):
    code, out, err = sldv(capsys, *args)
    assert code == 1, (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


def test_refusals_are_one_line_and_store_nothing(plate, capsys):
    path, rig = plate
    before = path.read_bytes()
    e = np.tile([0.0, 0.0, 1.0], (2, 1))
    bad = spectra_csv(
        path.parent / "bad.csv", ["9999", rig.point_ids[0]], [45.0], np.ones((2, 1)), e, ("ex", "ey", "ez")
    )
    assert "the campaign has no point 9999" in error_of(capsys, "campaign", "import", path, "--placement", "H", bad)
    vx = spectra_csv(path.parent / "vx.csv", rig.point_ids[:2], [45.0], np.ones((2, 1)), np.zeros((2, 2)), ("vx", "vy"))
    assert "placement P1 does not exist; readings with scanner inputs join a placement registered first" in error_of(
        capsys, "campaign", "import", path, "--placement", "P1", vx
    )
    assert "--reference goes with UFF readings, not a CSV" in error_of(
        capsys, "campaign", "import", path, "--placement", "H", vx, "--reference", "R"
    )
    assert "no such readings file" in error_of(
        capsys, "campaign", "import", path, "--placement", "H", path.parent / "no.csv"
    )
    assert "not a text file" in error_of(capsys, "campaign", "import", path, "--placement", "H", path)
    assert "placement id" in error_of(
        capsys,
        "campaign",
        "import",
        path,
        "--placement",
        "A,B",
        spectra_csv(
            path.parent / "ok.csv",
            rig.point_ids[:3],
            [45.0],
            np.ones((3, 1)),
            np.tile([0.0, 0, 1], (3, 1)),
            ("ex", "ey", "ez"),
        ),
    )
    assert path.read_bytes() == before


def test_a_campaign_this_user_may_not_write_is_named_and_left_as_it_was(plate, capsys):
    # Really unwritable: root ignores modes, so the file is made immutable with chattr +i.
    path, rig = plate
    e = np.tile([0.0, 0.0, 1.0], (3, 1))
    f = spectra_csv(path.parent / "h.csv", rig.point_ids[:3], [45.0], np.ones((3, 1)), e, ("ex", "ey", "ez"))
    before = path.read_bytes()
    chattr = shutil.which("chattr")
    if os.geteuid() == 0:
        assert chattr, "chattr (e2fsprogs) is needed to make a file unwritable for root"
        subprocess.run([chattr, "+i", str(path)], check=True)
    else:
        path.chmod(0o444)
    try:
        msg = error_of(capsys, "campaign", "import", path, "--placement", "H", f)
    finally:
        if os.geteuid() == 0:
            subprocess.run([chattr, "-i", str(path)], check=True)
    assert "read-only" in msg or "may not" in msg or "permission denied" in msg, msg
    assert path.read_bytes() == before


def test_skip_bad_counts_and_names_the_refused_rows(plate, capsys):
    path, rig = plate
    x = rig.measurement_points
    d = rig.heads[0].translation - x
    e = d / np.linalg.norm(d, axis=1)[:, None]
    f = spectra_csv(path.parent / "h.csv", rig.point_ids, [45.0], np.ones((24, 1)), e, ("ex", "ey", "ez"))
    f.write_text(f.read_text() + f"{rig.point_ids[0]},45.0,1,0," + ",".join(repr(float(c)) for c in e[0]) + "\n")
    msg = error_of(capsys, "campaign", "import", path, "--placement", "H", f)
    assert f"duplicate rows (the same point and frequency twice): point {rig.point_ids[0]} at 45 Hz (line 26)" in msg
    code, out, err = sldv(capsys, "campaign", "import", path, "--placement", "H", f, "--skip-bad", "--quiet")
    assert code == 0, err
    assert err == ""  # --quiet: no progress
    assert "imported 24 readings" in out
    assert "note: 1 refused: 1 duplicate rows" in out


def test_a_large_file_shows_its_progress_on_stderr(tmp_path, capsys):
    n, n_lines = 2000, 60  # 120 000 rows: past the 100 000 rows of one progress step
    g = np.stack(np.meshgrid(np.arange(50), np.arange(40)), -1).reshape(-1, 2) * 10.0
    pts = np.column_stack([g, np.zeros(n)])
    ids = [str(k + 1) for k in range(n)]
    path = tmp_path / "big.sldv"
    Campaign.create(path, point_ids=ids, points=pts).close()
    d = np.array([250.0, 200.0, 1500.0]) - pts
    e = d / np.linalg.norm(d, axis=1)[:, None]
    f = spectra_csv(
        tmp_path / "big.csv", ids, np.arange(1, n_lines + 1) * 2.0, np.ones((n, n_lines)), e, ("ex", "ey", "ez")
    )
    code, out, err = sldv(capsys, "campaign", "import", path, "--placement", "H", f)
    assert code == 0, err
    assert "rows read: 100000/120001" in err and "rows read: 120001/120001" in err
    assert "appending 2000 readings to placement H (one transaction)" in err
    assert "imported 2000 readings x 60 lines" in out
