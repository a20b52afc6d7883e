"""`sldv plan` on real mesh files (read through VTK), and the planner with VTK's locator against numpy's."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sldv_core import PlanOptions, SimulatedRig, plan_placements
from sldv_core.cli import main
from sldv_core.sim import plate_mesh

ROOM = ["-2500", "-2500", "300", "2800", "2700", "3000"]


def _write_obj(path, mesh, scale=1.0):
    lines = [f"v {x * scale:.9g} {y * scale:.9g} {z * scale:.9g}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    mesh = plate_mesh(nx=6, ny=4)
    rig = SimulatedRig.default(seed=0, n_points=40)
    obj = _write_obj(d / "plate.obj", mesh)
    obj_m = _write_obj(d / "plate_m.obj", mesh, scale=1e-3)
    pts = d / "points.csv"
    pts.write_text(
        "id,x,y,z,nx,ny,nz\n"
        + "".join(f"P{k},{x},{y},{z},0,0,1\n" for k, (x, y, z) in enumerate(rig.measurement_points)),
        encoding="utf-8",
    )
    tgt = d / "targets.csv"
    tgt.write_text(
        "name,x,y,z\n" + "".join(f"{n},{x},{y},{z}\n" for n, (x, y, z) in zip(rig.targets.names, rig.targets.points)),
        encoding="utf-8",
    )
    return dict(obj=obj, obj_m=obj_m, points=pts, targets=tgt, rig=rig, mesh=mesh)


def _run(capsys, *argv):
    code = main(["plan", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_keys_and_figures(capsys, files):
    code, out, err = _run(
        capsys,
        "--geometry",
        files["obj"],
        "--points",
        files["points"],
        "--targets",
        files["targets"],
        "--room",
        *ROOM,
        "--format",
        "json",
    )
    assert code == 0, err
    d = json.loads(out)
    assert {"heads", "coverage", "condition_median", "condition_max"} <= set(d)
    assert len(d["heads"]) == 3
    for h in d["heads"]:
        assert len(h["position_mm"]) == 3 and len(h["aim_mm"]) == 3 and len(h["targets"]) >= 4
        assert -2500 <= h["position_mm"][0] <= 2800 and 300 <= h["position_mm"][2] <= 3000
    assert d["coverage"] == 1.0 and d["points"] == 40
    assert 1.0 <= d["condition_median"] < 1.25 and d["condition_median"] <= d["condition_max"]


def test_text_table_and_plain_words(capsys, files):
    code, out, _ = _run(
        capsys,
        "--geometry",
        files["obj"],
        "--points",
        files["points"],
        "--room",
        *ROOM,
        "--heads",
        "4",
        "--max-incidence",
        "65",
    )
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("placement plan: 4 heads, 40/40 points covered (100.0 %), condition median ")
    assert lines[1].split()[:4] == ["head", "x", "mm", "y"]
    assert [ln.split()[0] for ln in lines[2:6]] == ["H1", "H2", "H3", "H4"]
    words = [ln for ln in lines if ln.startswith(("H1:", "H2:", "H3:", "H4:"))]
    assert len(words) == 4
    assert all(" m in front of the " in w and " face, " in w and "above the top" in w for w in words)


def test_units_and_points_from_nodes(capsys, files):
    # The same plate in metres: --units m brings it back to mm; the nodes are the points.
    code, out, err = _run(
        capsys,
        "--geometry",
        files["obj_m"],
        "--units",
        "m",
        "--points-from-nodes",
        "--room",
        *ROOM,
        "--standoff",
        "1200",
        "2500",
        "--format",
        "json",
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["points"] == len(files["mesh"].vertices)
    for h in d["heads"]:
        assert (
            1200 - 1e-6
            <= np.linalg.norm(np.array(h["position_mm"]) - files["mesh"].vertices.mean(axis=0))
            <= 2500 + 1e-6
        )


def test_cli_errors_are_one_line(capsys, files, tmp_path):
    with pytest.raises(SystemExit) as info:  # out of its range: argparse's usage error, exit 2
        _run(capsys, "--geometry", files["obj"], "--points", files["points"], "--heads", "2")
    assert info.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "sldv plan: error: argument --heads: must be an integer in 3..100; got 2 (see sldv plan --help)"
    )
    code, _, err = _run(capsys, "--geometry", files["obj"], "--points", tmp_path / "nope.csv")
    assert code == 1 and err.strip().endswith("nope.csv: no such points file")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n1,2,3\n4,five,6\n", encoding="utf-8")
    code, _, err = _run(capsys, "--geometry", files["obj"], "--points", bad)
    assert code == 1 and "bad.csv, row 3: expected [id,]x,y,z[,nx,ny,nz] numbers (mm); got '4,five,6'" in err
    code, _, err = _run(capsys, "--geometry", files["obj"], "--points", files["points"], "--standoff", "100", "200")
    assert code == 1 and "is outside the scanner's range" in err and len(err.strip().splitlines()) == 1
    code, _, err = _run(
        capsys,
        "--geometry",
        files["obj"],
        "--points",
        files["points"],
        "--room",
        "-500",
        "-500",
        "-3000",
        "800",
        "700",
        "-800",
    )
    assert code == 1 and "sldv plan: error: the room cannot see the points" in err
    code, _, err = _run(capsys, "--geometry", tmp_path, "--points", files["points"])
    assert code == 1 and err.startswith("sldv plan: error: ") and len(err.strip().splitlines()) == 1


def test_help_has_an_example():
    out = subprocess.run([sys.executable, "-m", "sldv_core.cli", "plan", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "sldv plan --geometry plate.obj --points points.csv" in out.stdout


def test_vtk_and_numpy_engines_give_the_same_plan(files):
    rig = files["rig"]
    opt = dict(n_directions=150, max_candidates=120, n_starts=2)
    plans = [
        plan_placements(
            files["mesh"],
            rig.measurement_points,
            rig.normals,
            room=np.array(ROOM, float).reshape(2, 3),
            targets=rig.targets,
            options=PlanOptions(engine=e, **opt),
        )
        for e in ("vtk", "numpy")
    ]
    assert plans[0].diagnostics["engine"] == "vtk" and plans[1].diagnostics["engine"] == "numpy"
    for a, b in zip(plans[0].heads, plans[1].heads):
        assert np.array_equal(a.position_mm, b.position_mm)
    assert np.array_equal(plans[0].seen, plans[1].seen)
