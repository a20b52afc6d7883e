"""The campaign commands (add-placement, aim, fuse, export --csv, info, report): outcomes and one-line errors."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from sldv_core import Campaign, SimulatedRig, read_scan_list
from sldv_core.cli import main

SEED = 3


def sldv(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def error_of(capsys, *args) -> str:
    """The one-line error of a failing command (exit status 1, nothing else on stderr)."""
    code, out, err = sldv(capsys, *args)
    assert code == 1, (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


@pytest.fixture
def plate(tmp_path):
    """A new campaign on the simulated plate (as `sldv campaign new` leaves it), its rig and target files."""
    rig = SimulatedRig.default(seed=SEED, n_points=30)
    path = tmp_path / "run.sldv"
    Campaign.create(
        path, name="plate", mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals
    ).close()
    rig.scanner.save(tmp_path / "head.toml")
    for k in range(3):
        (tmp_path / f"P{k + 1}_targets.csv").write_text(rig.register(k).to_csv())
    return path, rig


def register(capsys, path, rig, k, *extra):
    t = path.parent / f"P{k + 1}_targets.csv"
    return sldv(
        capsys,
        "campaign",
        "add-placement",
        path,
        "--id",
        f"P{k + 1}",
        "--targets",
        t,
        "--scanner",
        path.parent / "head.toml",
        "--input-sigma",
        rig.input_sigma,
        *extra,
    )


def simulate_scan(path, rig, k):
    """What `sldv scan` appends (the Modbus scan itself is tested in tests/sldv_core/modbus)."""
    sl = read_scan_list(path.parent / f"P{k + 1}.scan.csv")
    with Campaign.open(path) as c:
        for pt, x in zip(sl.point_ids, sl.inputs):
            c.append_measurement(
                f"P{k + 1}", pt, rig.measure_los(k, x[None]), frequency_hz=[rig.frequency_hz], inputs=x
            )


def test_the_chain_on_a_campaign_file(plate, capsys):
    path, rig = plate
    for k in range(3):
        code, out, _ = register(capsys, path, rig, k)
        assert code == 0 and f"stored placement P{k + 1} in {path}" in out and "method: ml" in out
        code, out, _ = sldv(
            capsys, "aim", path, "--placement", f"P{k + 1}", "--out", path.parent / f"P{k + 1}.scan.csv"
        )
        assert code == 0 and re.search(rf"P{k + 1}: \d+ of 30 points ok", out)
        simulate_scan(path, rig, k)
    code, out, _ = sldv(capsys, "info", path, "--format", "json")
    st = json.loads(out)
    assert [p["id"] for p in st["placements"]] == ["P1", "P2", "P3"] and st["fusion"] is None
    assert st["n_measurements"] == sum(p["measured"] for p in st["placements"]) >= 80
    code, out, _ = sldv(capsys, "fuse", path, "--ldv-sigma", rig.ldv_sigma_mm_s)
    assert code == 0 and "stored the fused ODS" in out
    n_fused = int(re.search(r"fused: (\d+) of 30 points", out).group(1))
    assert n_fused >= 25
    code, out, _ = sldv(capsys, "info", path)
    assert f"fused ODS: {n_fused} of 30 points from P1, P2, P3; {rig.frequency_hz:g} Hz" in out
    code, out, err = sldv(capsys, "export", path, "--csv", path.parent / "ods.csv")
    assert code == 0 and f"30 points x 1 line ({n_fused} fused)" in out
    assert err.splitlines()[-1] == "  points written: 30/30"  # progress on stderr (a log: no counter)
    code, _, err = sldv(capsys, "export", path, "--csv", path.parent / "ods.csv", "--quiet")
    assert code == 0 and err == ""
    rows = list(csv.DictReader(s for s in open(path.parent / "ods.csv") if not s.startswith("#")))
    done = [r for r in rows if r["fused"] == "1"]
    est = np.array([[complex(float(r[f"v{c}_re"]), float(r[f"v{c}_im"])) for c in "xyz"] for r in done])
    truth = rig.velocity(np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in done]))
    assert len(done) == n_fused and np.sqrt((np.abs(est - truth) ** 2).sum(axis=1).mean()) < 2.0
    code, out, _ = sldv(capsys, "report", path, "--out", path.parent / "report.txt")
    assert code == 0 and out == (path.parent / "report.txt").read_text()
    for needle in (
        "Head placements",
        "P1 ",
        "condition number of E",
        "1-sigma uncertainty",
        f"fused: {n_fused} of 30 points",
    ):
        assert needle in out, needle
    assert "truth" not in out


def test_an_implausible_fit_is_refused_unless_forced(plate, capsys):
    path, rig = plate
    # Claim a 100 times smaller input noise than the targets have: the chi-square test fails.
    code, out, err = register(capsys, path, rig, 0)
    assert code == 0
    t = path.parent / "P2_targets.csv"
    args = [
        "campaign",
        "add-placement",
        path,
        "--id",
        "P2",
        "--targets",
        t,
        "--scanner",
        path.parent / "head.toml",
        "--input-sigma",
        rig.input_sigma / 100,
    ]
    code, out, err = sldv(capsys, *args)
    assert code == 1 and "method: ml" in out  # the refused fit is shown
    assert re.fullmatch(
        r"sldv campaign: error: implausible pose fit: residuals too large for the input noise: "
        r"rms residual \S+ V is \S+ times the input sigma \(chi-square \S+ on \d+ dof\); check the "
        r"targets \(or store it anyway with --force\)\n",
        err,
    ), err
    with Campaign.open(path, readonly=True) as c:
        assert list(c.placements) == ["P1"]
    code, out, err = sldv(capsys, *args, "--force")
    assert code == 0 and "stored placement P2" in out and "warning: implausible fit stored because of --force" in err
    with Campaign.open(path, readonly=True) as c:
        assert list(c.placements) == ["P1", "P2"] and "forced_despite" in c.placements["P2"].meta
    # Without a stated noise: the targets' distance from their beams. Every target's coordinates wrong by
    # several mm: no pose puts them near their beams; by tens of mm: the beams miss them altogether.
    lines = t.read_text().splitlines()
    for spread, expected in (
        (8.0, r"targets lie \S+ mm \(rms\) from their beams, more than 2 mm \(rms residual "),
        (60.0, r"the beams miss their targets by \S+ mrad rms"),
    ):
        rows = [r.split(",") for r in lines[1:]]
        jolt = np.random.default_rng(0).normal(0.0, spread, (len(rows), 3))  # mm: a wrong survey of every target
        for r, d in zip(rows, jolt):
            r[1:4] = [repr(float(x) + float(dx)) for x, dx in zip(r[1:4], d)]
        bad = path.parent / "bad.csv"
        bad.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
        msg = error_of(
            capsys,
            "campaign",
            "add-placement",
            path,
            "--id",
            "P3",
            "--targets",
            bad,
            "--scanner",
            path.parent / "head.toml",
        )
        assert re.match(r"sldv campaign: error: implausible pose fit: " + expected, msg), msg


def test_bad_inputs_give_one_line_errors(plate, capsys, tmp_path):
    path, rig = plate
    text = tmp_path / "notes.txt"
    text.write_text("not a campaign\n")
    for cmd in (
        ["info"],
        ["fuse"],
        ["report"],
        ["export", "--csv", tmp_path / "o.csv"],
        ["aim", "--placement", "P1", "--out", tmp_path / "s.csv"],
    ):
        name = cmd[0]
        msg = error_of(capsys, name, tmp_path / "missing.sldv", *cmd[1:])
        assert (
            msg == f"sldv {name}: error: {tmp_path / 'missing.sldv'}: no such campaign file (create one with "
            "`sldv campaign new`)"
        )
        assert error_of(capsys, name, tmp_path, *cmd[1:]).endswith(f"{tmp_path}: is a directory, not a campaign file")
        assert "not an sldv campaign file" in error_of(capsys, name, text, *cmd[1:])
    assert (
        error_of(capsys, "aim", path, "--placement", "P1", "--out", tmp_path / "s.csv")
        == "sldv aim: error: no placement 'P1' in this campaign (placements: none)"
    )
    register(capsys, path, rig, 0)
    register(capsys, path, rig, 1)
    assert (
        error_of(capsys, "aim", path, "--placement", "P7", "--out", tmp_path / "s.csv")
        == "sldv aim: error: no placement 'P7' in this campaign (placements: P1, P2)"
    )
    assert (
        error_of(capsys, "fuse", path)
        == "sldv fuse: error: fusion needs at least 3 placements; the campaign has 2 (P1, P2)"
    )
    assert (
        error_of(capsys, "fuse", path, "--placements", "P1,P2,P9")
        == "sldv fuse: error: no placement 'P9' in this campaign (placements: P1, P2)"
    )
    with pytest.raises(SystemExit) as exc:  # argparse's usage error, before the campaign is opened
        main(["fuse", str(path), "--min-heads", "2"])
    assert exc.value.code == 2
    assert capsys.readouterr().err == (
        "sldv fuse: error: argument --min-heads: must be an integer >= 3; got 2 (see sldv fuse --help)\n"
    )
    assert (
        error_of(capsys, "export", path, "--csv", tmp_path / "o.csv")
        == f"sldv export: error: no fused result in {path}; run `sldv fuse` (or Campaign.store_fusion) first"
    )
    assert error_of(capsys, "report", path).startswith(f"sldv report: error: no fused result in {path}")
    assert (
        error_of(capsys, "export", path, "--csv", tmp_path)
        == f"sldv export: error: {tmp_path}: is a folder; give the CSV file's name"
    )
    assert (
        error_of(
            capsys,
            "campaign",
            "add-placement",
            path,
            "--id",
            "P1",
            "--targets",
            path.parent / "P1_targets.csv",
            "--scanner",
            path.parent / "head.toml",
        )
        == "sldv campaign: error: placement id 'P1' already exists"
    )
    assert "no such" in error_of(
        capsys,
        "campaign",
        "add-placement",
        path,
        "--id",
        "P3",
        "--targets",
        tmp_path / "none.csv",
        "--scanner",
        path.parent / "head.toml",
    )
    assert (
        error_of(
            capsys,
            "campaign",
            "add-placement",
            path,
            "--id",
            "P3",
            "--targets",
            path.parent / "P3_targets.csv",
            "--scanner",
            path.parent / "head.toml",
            "--separation",
            "30",
        )
        == "sldv campaign: error: --separation goes with --preset; a scanner file carries its own separation"
    )
    assert (
        error_of(capsys, "campaign", "new", path, "--geometry", tmp_path / "g.unv", "--points-from-nodes")
        == f"sldv campaign: error: {path}: file exists; pass --overwrite to replace it"
    )
    assert (
        error_of(
            capsys, "campaign", "new", tmp_path / "new.sldv", "--geometry", tmp_path / "g.unv", "--points-from-nodes"
        )
        == f"sldv campaign: error: {tmp_path / 'g.unv'}: no such file"
    )
    assert not (tmp_path / "new.sldv").exists()


@pytest.mark.parametrize("command", ["campaign", "aim", "fuse", "export", "info", "report"])
def test_each_help_has_an_example(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "Examples:" in out and f"sldv {command} " in out.split("Examples:")[1]
