"""`sldv fuse`, `report` and `export` name the measurements whose beam misses its point, and say where the
LDV noise of the uncertainty came from (given, estimated from the residuals, or nowhere)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

from sldv_core import Campaign, SimulatedRig, aim, estimate_pose
from sldv_core.cli import main as sldv_main
from sldv_core.sim import look_at_pose

PYUFF = importlib.util.find_spec("pyuff") is not None


def _write(path: Path, *, n_heads: int = 3, n_points: int = 30, inputs_of: dict | None = None) -> SimulatedRig:
    """A campaign file of registered heads (estimated poses); head k measured with head inputs_of[k]'s scan list."""
    rig = SimulatedRig.default(seed=5, n_points=n_points)
    c0 = rig.measurement_points.mean(axis=0)
    rig = rig.with_heads(rig.heads + [look_at_pose(c0 + [300, 200, 1500], c0)][: n_heads - 3])
    rng = np.random.default_rng(3)
    with Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals) as c:
        for k in range(n_heads):
            ts = rig.register(k, rng=rng)
            pid = c.add_placement(rig.scanner, pose=estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names))
            src = (inputs_of or {}).get(k, k)
            x = aim(rig.scanner, rig.heads[src], rig.measurement_points).inputs
            vals = np.stack([rig.measure_los(src, x, rng=rng) for _ in range(4)], axis=1)
            c.append_measurements(pid, rig.point_ids, vals, frequency_hz=[40.0, 41.0, 42.0, 43.0], inputs=x)
    return rig


def _uff_ods(capsys, run: Path, tmp_path: Path) -> list:
    """The datasets 55 of `sldv export --uff`."""
    import pyuff

    code, _, err = _run(capsys, "export", run, "--uff", tmp_path / "ods.uff", "--quiet", "--no-spectra")
    assert code == 0, err
    return [d for d in pyuff.UFF(str(tmp_path / "ods.uff")).read_sets() if d["type"] == 55]


def _run(capsys, *argv) -> tuple[int, str, str]:
    capsys.readouterr()
    code = sldv_main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_placement_stored_with_another_heads_inputs_is_named_by_fuse_report_and_export(tmp_path, capsys):
    run = tmp_path / "wrong.sldv"
    rig = _write(run, inputs_of={0: 1})  # P1's readings were taken with P2's scan list
    code, out, _ = _run(capsys, "fuse", run, "--quiet")
    assert code == 0 and "30 of 30 points" in out  # it fuses, well conditioned: hence the check
    # (a beam of P2's list from P1 may cross its own point by chance: 29 of the 30 miss here)
    got = re.search(
        r"^Beam check \(tolerance 5 sigma of the pose and input uncertainty, at least 2 mm\): the beams of (\d+) of 90 "
        r"measurements miss the points they are labelled with$",
        out,
        re.M,
    )
    assert got and 25 <= int(got.group(1)) <= 30, out
    n = int(got.group(1))
    named = re.findall(r"^  beam misses: (P\d) (\S+): ([\d.e+]+) mm > 2 mm$", out, re.M)
    assert len(named) == 20 and {p for p, _, _ in named} == {"P1"} and f"  ... and {n - 20} more" in out
    assert all(float(m) > 10 for _, _, m in named)
    order = [q for _, q, _ in named]
    assert order == [p for p in rig.point_ids if p in order]  # in point order
    code, out, _ = _run(capsys, "report", run)
    assert code == 0 and f"the beams of {n} of 90 measurements miss the points they are labelled with" in out
    assert re.search(rf"^  beam misses: P1 {re.escape(order[0])}: [\d.]+ mm > 2 mm$", out, re.M)
    assert f"note: the beams of {n} of 90 measurements miss the points they are labelled with" in out
    code, _, err = _run(capsys, "export", run, "--csv", tmp_path / "ods.csv", "--quiet")
    head = [line for line in (tmp_path / "ods.csv").read_text().splitlines()[:5] if line.startswith("# note:")]
    assert code == 0 and any(f"the beams of {n} of 90 measurements miss" in h and "P1 " in h for h in head)
    assert f"sldv export: note: the beams of {n} of 90 measurements miss" in err
    if PYUFF:  # (Debian's python3 has no pyuff)
        ods = _uff_ods(capsys, run, tmp_path)
        assert len(ods) == 4
        # the ODS's notes first; then, within the 80 characters, that the campaign keeps no structure
        want = f"no LDV noise (pose term only); {n} beams miss their points"
        assert all(d["id5"].strip().startswith(want) for d in ods), {d["id5"] for d in ods}
    # a fixed tolerance larger than every miss names none
    code, out, _ = _run(capsys, "fuse", run, "--quiet", "--beam-tolerance", "1e6")
    assert code == 0 and "Beam check (tolerance 1e+06 mm): the beams of all 90 measurements pass" in out
    with pytest.raises(SystemExit) as info:  # argparse's usage error, exit 2
        sldv_main(["fuse", str(run), "--quiet", "--beam-tolerance", "-1"])
    assert info.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "sldv fuse: error: argument --beam-tolerance: must be a number > 0 mm; got -1 (see sldv fuse --help)"
    )


def test_a_correct_campaign_names_no_measurement(tmp_path, capsys):
    run = tmp_path / "right.sldv"
    _write(run)
    code, out, _ = _run(capsys, "fuse", run, "--quiet")
    assert code == 0 and "the beams of all 90 measurements pass through their points" in out
    assert "beam misses" not in out
    code, out, _ = _run(capsys, "report", run)
    assert code == 0 and "the beams of all 90 measurements pass through their points" in out
    assert "miss the points" not in out


def test_four_heads_without_a_noise_report_the_noise_estimated_from_the_residuals(tmp_path, capsys):
    run = tmp_path / "four.sldv"
    rig = _write(run, n_heads=4, n_points=60)
    code, out, _ = _run(capsys, "fuse", run, "--quiet", "--lines-per-block", "3")
    dof = 60 * 1 * 2 * 4
    m = re.search(r"sigma ([\d.]+) mm/s \((\d+) degrees of freedom\)", out)
    assert code == 0 and m and int(m.group(2)) == dof, out
    # the residuals hold the LDV noise and what the estimated poses' direction errors add (small here)
    assert float(m.group(1)) == pytest.approx(rig.ldv_sigma_mm_s, rel=4 / np.sqrt(2 * dof) + 0.05)
    code, out, _ = _run(capsys, "report", run)
    assert code == 0
    assert (
        f"equal weights, uncertainty from the LDV noise estimated from the residuals (sigma {m.group(1)} mm/s, "
        f"{dof} degrees of freedom) and the pose covariances" in out
    )
    assert "weighted least squares, uncertainty from LDV noise" not in out and "no LDV noise given" not in out
    assert "note: LDV noise not given: estimated from the least squares residuals" in out
    code, _, _ = _run(capsys, "export", run, "--csv", tmp_path / "ods.csv", "--quiet")
    head = (tmp_path / "ods.csv").read_text().splitlines()[:3]
    assert head[1].startswith("# note: LDV noise not given: estimated from the least squares residuals")
    assert f"({dof} degrees of freedom)" in head[1] and head[2].startswith("point_id,")
    if PYUFF:
        ods = _uff_ods(capsys, run, tmp_path)
        want = f"LDV noise est. {m.group(1)} mm/s ({dof} dof)"
        assert all(d["id5"].strip().startswith(want) for d in ods), {d["id5"] for d in ods}
    # given, it is used as given and said so
    code, out, _ = _run(capsys, "fuse", run, "--quiet", "--ldv-sigma", "0.2")
    code, out, _ = _run(capsys, "report", run)
    assert "weighted least squares, uncertainty from LDV noise and pose covariances" in out
    assert "estimated from the least squares residuals" not in out
