"""`sldv plan` on a closed structure: the suggestion of more heads, and --max-condition."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sldv_core.cli import main

CYLINDER = Path(__file__).resolve().parents[2] / "data" / "uff" / "oros_modal_cylinder_15_2412.uff"
pytest.importorskip("pyuff", reason="reading the UFF cylinder needs the uff extra")


def _plan(capsys, *args):
    code = main(["plan", "--geometry", str(CYLINDER), "--points-from-nodes", *map(str, args)])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_a_closed_structure_gets_a_plan_with_more_heads_suggested(capsys):
    # Three heads cannot see a cylinder's 96 nodes three times each; the plan says how many can.
    plan = json.loads(_plan(capsys, "--format", "json"))
    assert plan["points_covered"] < plan["points"] == 96
    more = plan["more_heads"]
    assert more is not None and more["heads"] in (4, 5, 6) and more["points_covered"] > plan["points_covered"]
    assert more["condition_median"] < plan["condition_median"]
    text = _plan(capsys).splitlines()
    assert text[-1] == (
        f"more heads: 3 heads leave {96 - plan['points_covered']} points uncovered; {more['heads']} "
        f"heads cover {more['points_covered']}/96 (condition median {more['condition_median']:.3f}): "
        f"rerun with --heads {more['heads']}"
    )
    assert json.loads(_plan(capsys, "--format", "json", "--no-more-heads"))["more_heads"] is None


def test_max_condition_asks_for_better_spread_lines_of_sight(capsys):
    loose = json.loads(_plan(capsys, "--format", "json", "--no-more-heads"))
    strict = json.loads(_plan(capsys, "--format", "json", "--no-more-heads", "--max-condition", 10))
    assert strict["condition_max"] <= 10 < loose["condition_max"]
    assert strict["condition_median"] < loose["condition_median"] / 2


@pytest.mark.parametrize("value", ["0.5", "nan"])
def test_max_condition_below_one_is_refused(capsys, value):
    with pytest.raises(SystemExit) as exc:  # argparse's usage error, before the geometry is read
        main(["plan", "--geometry", str(CYLINDER), "--points-from-nodes", "--max-condition", value])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert (
        err
        == f"sldv plan: error: argument --max-condition: must be a number >= 1; got {value} (see sldv plan --help)\n"
    )
