"""Hostile inputs at the library's edges: each one is an SLDVError whose message names the problem."""

from __future__ import annotations

import numpy as np
import pytest

from sldv_core import InputError, SimulatedRig


@pytest.mark.parametrize(
    "seed, shown", [(-1, "-1"), (1.5, "1.5"), ("3", "'3'"), (None, "None"), (True, "True"), (np.int64(-7), "-7")]
)
def test_simulated_rig_refuses_a_bad_seed_by_name(seed, shown):
    with pytest.raises(InputError) as err:
        SimulatedRig.default(seed=seed, n_points=4)
    assert str(err.value).startswith("seed must be a non-negative integer; got ")
    assert str(err.value).endswith(shown)


def test_simulated_rig_takes_numpy_integer_seeds():
    a = SimulatedRig.default(seed=np.int64(5), n_points=4, ldv_sigma_mm_s=1.0)
    b = SimulatedRig.default(seed=5, n_points=4, ldv_sigma_mm_s=1.0)
    assert a.seed == 5
    np.testing.assert_array_equal(a.rng.normal(size=3), b.rng.normal(size=3))


@pytest.mark.parametrize("seed, shown", [(-1, "-1"), (0.5, "0.5"), ("1", "'1'")])
def test_plan_placements_refuses_a_bad_seed_by_name(seed, shown):
    from sldv_core import PlanOptions

    with pytest.raises(InputError) as err:
        PlanOptions(seed=seed)
    assert str(err.value) == f"PlanOptions.seed must be a non-negative integer; got {shown}"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["pose", "a\nb.csv", "--preset", "zeng-1996"], "sldv pose: error: a\\nb.csv: no such targets file\n"),
        (
            ["info", "x\r\ny.sldv"],
            "sldv info: error: x\\r\\ny.sldv: no such campaign file (create one with `sldv campaign new`)\n",
        ),
    ],
)
def test_an_error_naming_a_file_with_a_line_break_stays_one_line(tmp_path, monkeypatch, capsys, argv, message):
    from sldv_core.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    assert capsys.readouterr().err == message


@pytest.mark.parametrize("value", ["", ",", " , ,"])
def test_fuse_with_an_empty_placement_list_says_so(tmp_path, monkeypatch, capsys, value):
    from sldv_core.cli import main
    from sldv_core.demo import run_demo

    run_demo(tmp_path, n_points=6, picture=False)
    before = (tmp_path / "campaign.sldv").read_bytes()
    assert main(["fuse", str(tmp_path / "campaign.sldv"), "--placements", value]) == 1
    assert capsys.readouterr().err == (
        f"sldv fuse: error: --placements names no placement; got {value!r} (give e.g. P1,P2,P3)\n"
    )
    assert (tmp_path / "campaign.sldv").read_bytes() == before
