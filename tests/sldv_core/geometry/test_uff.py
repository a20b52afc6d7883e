"""UFF export of a campaign without a structure (164, 2411, 55, 58) read back with pyuff; sldv_core works without it."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.exceptions import InputError, ShapeMismatchError
from sldv_core.geometry import export_uff, node_numbers
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]


def _campaign():
    rig = SimulatedRig.default(seed=2, n_points=9)
    c = Campaign(name="uff test", point_ids=rig.point_ids, points=rig.measurement_points)
    p1 = c.add_placement(rig.scanner)
    p2 = c.add_placement(rig.scanner, ldv_sign=-1)
    gen = np.random.default_rng(0)
    c.append_measurement(
        p1,
        "1",
        gen.standard_normal(5) + 1j * gen.standard_normal(5),
        frequency_hz=np.linspace(10.0, 50.0, 5),
        inputs=[0.25, -1.5],
    )  # even axis
    c.append_measurement(p1, "2", [3.5 - 2.25j], frequency_hz=[rig.frequency_hz])  # one line
    c.append_measurement(p2, "2", [1 + 1j, 2 - 1j, 0.5j], frequency_hz=[10.0, 20.0, 35.0])  # uneven axis
    c.append_measurement(p2, "7", gen.standard_normal(33), sample_rate_hz=1024.0)  # time series
    ods = rig.velocity(rig.measurement_points)
    ods[4] = np.nan  # a point that was not fused
    return c, ods, rig


def test_round_trip_with_pyuff(tmp_path):
    pyuff = pytest.importorskip("pyuff")
    c, ods, rig = _campaign()
    counts = export_uff(tmp_path / "out.uff", c, ods=ods, ods_frequency_hz=rig.frequency_hz)
    assert counts == {164: 1, 2420: 0, 2411: 1, 2412: 0, 82: 0, 55: 1, 58: 4}  # no poses: no beam systems
    sets = pyuff.UFF(str(tmp_path / "out.uff")).read_sets()
    assert [s["type"] for s in sets] == [164, 2411, 55, 58, 58, 58, 58]

    nodes = sets[1]
    np.testing.assert_array_equal(np.asarray(nodes["node_nums"], int), np.arange(1, 10))
    xyz = np.column_stack([nodes["x"], nodes["y"], nodes["z"]])
    np.testing.assert_array_equal(xyz, c.points)  # dataset 2411 is D25.16: every digit

    d55 = sets[2]
    assert d55["freq"] == pytest.approx(rig.frequency_hz, rel=1e-5)
    good = np.isfinite(ods).all(axis=1)
    np.testing.assert_array_equal(np.asarray(d55["node_nums"], int), np.flatnonzero(good) + 1)
    got = np.column_stack([d55["r1"], d55["r2"], d55["r3"]])
    np.testing.assert_allclose(got, ods[good], rtol=1e-5, atol=1e-5 * np.abs(ods[good]).max())

    for s, m in zip(sets[3:], c.measurements):
        assert int(s["rsp_node"]) == int(m.point_id) and s["rsp_dir"] == 0  # no pose: no direction
        assert m.placement_id in s["id1"]
        np.testing.assert_allclose(s["data"], m.value, rtol=1e-10, atol=1e-12)
        if m.kind == "spectrum":
            np.testing.assert_allclose(s["x"], m.frequency_hz, rtol=1e-5)
            assert np.iscomplexobj(s["data"])
        else:
            np.testing.assert_allclose(s["x"], np.arange(33) / 1024.0, rtol=1e-5, atol=1e-9)
            assert s["func_type"] == 1
    assert "inputs (0.25, -1.5) V" in sets[3]["id2"]


def test_ods_with_several_lines_and_bad_shapes(tmp_path):
    pyuff = pytest.importorskip("pyuff")
    c, ods, _ = _campaign()
    lines = np.stack([ods, 2 * ods], axis=-1)
    assert export_uff(tmp_path / "two.uff", c, ods=lines, ods_frequency_hz=[40.0, 45.0], spectra=False) == {
        164: 1,
        2420: 0,
        2411: 1,
        2412: 0,
        82: 0,
        55: 2,
        58: 0,
    }
    sets = pyuff.UFF(str(tmp_path / "two.uff")).read_sets()[1:]
    np.testing.assert_allclose(sets[2]["r3"], 2 * ods[np.isfinite(ods).all(axis=1), 2], rtol=1e-5)
    with pytest.raises(ShapeMismatchError, match=r"ods must have shape \(9, 3\)"):
        export_uff(tmp_path / "bad.uff", c, ods=ods[:5], ods_frequency_hz=40.0)
    with pytest.raises(InputError, match="needs ods_frequency_hz"):
        export_uff(tmp_path / "bad.uff", c, ods=ods)
    assert not (tmp_path / "bad.uff").exists()


def test_node_numbers():
    assert node_numbers(["10", "2", "33"]).tolist() == [10, 2, 33]
    assert node_numbers(["1", "01"]).tolist() == [1, 2]  # "01" is not the label 1
    assert node_numbers(["0", "1"]).tolist() == [1, 2]
    assert node_numbers(["a", "b", "c"]).tolist() == [1, 2, 3]


def test_sldv_core_imports_and_explains_without_pyuff(tmp_path):
    code = (
        "import sys; sys.modules['pyuff'] = None\n"
        "import sldv_core, sldv_core.geometry, sldv_core.campaign\n"
        "from sldv_core.campaign import Campaign\n"
        "c = Campaign(point_ids=['1'], points=[[0, 0, 0]])\n"
        "try:\n"
        "    sldv_core.geometry.export_uff('x.uff', c)\n"
        "except sldv_core.MissingDependencyError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "UFF export needs pyuff: pip install 'sldv[uff]'"


def test_export_to_a_folder_or_under_a_file_is_a_clear_error(tmp_path):
    c, ods, _ = _campaign()
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError) as exc:
        export_uff(tmp_path, c, ods=ods)
    assert str(exc.value) == f"{tmp_path}: is a folder; give the UFF file's name"
    with pytest.raises(InputError) as exc:
        export_uff(tmp_path / "f" / "out.uff", c, ods=ods)
    assert (
        str(exc.value) == f"{tmp_path / 'f' / 'out.uff'}: cannot write the UFF file: {tmp_path / 'f'} is not a folder"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]  # no leftovers


@pytest.fixture(scope="module")
def demo_campaign(tmp_path_factory):
    from sldv_core.cli import main

    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--points", "12", "--quiet", "--no-picture"]) == 0
    return out


# Reading a file's modes needs pyuff (Debian's python3, ParaView's, has none: the error says so there).
NEEDS_PYUFF = pytest.mark.skipif(importlib.util.find_spec("pyuff") is None, reason="reading modes needs pyuff")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["export", "{C}", "--uff", "d"], "sldv export: error: d: is a folder; give the UFF file's name"),
        (
            ["export", "{C}", "--csv", "f/x.csv"],
            "sldv export: error: f/x.csv: cannot write the CSV file: f is not a folder",
        ),
        (["export", "d", "--uff", "x.uff"], "sldv export: error: d: is a directory, not a campaign file"),
        (["correlate", "{C}", "d"], "sldv correlate: error: d: is a directory, not a UFF file"),
        pytest.param(["correlate", "{C}", "f"], "sldv correlate: error: f: ", marks=NEEDS_PYUFF),
        pytest.param(
            ["correlate", "{C}", "{U}"], "sldv correlate: error: {U}: no normal-mode results", marks=NEEDS_PYUFF
        ),
    ],
)
def test_uff_command_error_paths_are_one_line(capsys, tmp_path, demo_campaign, argv, message):
    import os

    from sldv_core.cli import main

    (tmp_path / "d").mkdir()
    (tmp_path / "f").write_text("x\n")
    subst = {"{C}": str(demo_campaign / "campaign.sldv"), "{U}": str(demo_campaign / "campaign.uff")}
    argv = [subst.get(a, a) for a in argv]
    old = os.getcwd()
    os.chdir(tmp_path)
    try:
        code = main(argv)
    finally:
        os.chdir(old)
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(message.replace("{U}", subst["{U}"])), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "f"]


def test_a_campaign_file_exports_the_same_dataset_by_dataset_with_progress(tmp_path):
    pytest.importorskip("pyuff")
    c, ods, _ = _campaign()
    lines = np.stack([ods, np.full_like(ods, np.nan), 2 * ods], axis=-1)  # no point fused at the middle line
    c.save(tmp_path / "c.sldv")
    seen = []
    with Campaign.open(tmp_path / "c.sldv", readonly=True) as bound:  # its measurements read a batch at a time
        counts = export_uff(
            tmp_path / "file.uff",
            bound,
            ods=lines,
            ods_frequency_hz=[40.0, 45.0, 50.0],
            progress=lambda k, n: seen.append((k, n)),
        )
    assert counts == {164: 1, 2420: 0, 2411: 1, 2412: 0, 82: 0, 55: 2, 58: 4}
    assert seen == [(k, 8) for k in range(1, 9)]
    export_uff(tmp_path / "memory.uff", c, ods=lines, ods_frequency_hz=[40.0, 45.0, 50.0])
    assert (tmp_path / "file.uff").read_bytes() == (tmp_path / "memory.uff").read_bytes()
