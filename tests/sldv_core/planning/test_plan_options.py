"""PlanOptions: every number that tunes a plan, checked when made (by type and message) and frozen."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sldv_core import InputError, PlanOptions, plan_placements
from sldv_core.sim import plate_mesh


def test_defaults_and_normalised_values():
    opt = PlanOptions()
    assert (opt.n_heads, opt.standoff_mm, opt.max_incidence_deg, opt.seed) == (3, (1000.0, 3000.0), 70.0, 0)
    assert (opt.ldv_sigma_mm_s, opt.input_sigma) == (0.2, 2e-3)
    # numpy scalars and lists are taken, stored as plain int / tuple of float
    opt = PlanOptions(n_heads=np.int64(4), standoff_mm=[800, 2500], seed=np.int32(7))
    assert type(opt.n_heads) is int and opt.n_heads == 4
    assert opt.standoff_mm == (800.0, 2500.0) and type(opt.seed) is int


def test_frozen_and_replace_checks_again():
    opt = PlanOptions(n_starts=2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.n_starts = 3
    assert dataclasses.replace(opt, seed=5).seed == 5
    with pytest.raises(InputError, match=r"^PlanOptions.seed must be a non-negative integer; got -1$"):
        dataclasses.replace(opt, seed=-1)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            dict(n_heads=2),
            "PlanOptions.n_heads must be an integer >= 3 (fusion needs three lines of sight per point); got 2",
        ),
        (
            dict(n_heads=3.0),
            "PlanOptions.n_heads must be an integer >= 3 (fusion needs three lines of sight per point); got 3.0",
        ),
        (
            dict(n_heads=True),
            "PlanOptions.n_heads must be an integer >= 3 (fusion needs three lines of sight per point); got True",
        ),
        (
            dict(standoff_mm=(2000, 1000)),
            "PlanOptions.standoff_mm must be (min, max) with 0 < min <= max, mm; got (2000, 1000)",
        ),
        (
            dict(standoff_mm=(0, 1000)),
            "PlanOptions.standoff_mm must be (min, max) with 0 < min <= max, mm; got (0, 1000)",
        ),
        (dict(standoff_mm=1500), "PlanOptions.standoff_mm must be (min, max) with 0 < min <= max, mm; got 1500"),
        (
            dict(standoff_mm=("a", "b")),
            "PlanOptions.standoff_mm must be (min, max) with 0 < min <= max, mm; got ('a', 'b')",
        ),
        (
            dict(standoff_mm=(1000, float("inf"))),
            "PlanOptions.standoff_mm must be (min, max) with 0 < min <= max, mm; got (1000, inf)",
        ),
        (dict(max_incidence_deg=90), "PlanOptions.max_incidence_deg must be below 90; got 90"),
        (dict(max_incidence_deg=-1), "PlanOptions.max_incidence_deg must be non-negative and finite; got -1"),
        (dict(max_incidence_deg="steep"), "PlanOptions.max_incidence_deg must be a number; got 'steep'"),
        (dict(ldv_sigma_mm_s=0), "PlanOptions.ldv_sigma_mm_s must be positive and finite; got 0"),
        (dict(input_sigma=float("nan")), "PlanOptions.input_sigma must be positive and finite; got nan"),
        (dict(seed=0.5), "PlanOptions.seed must be a non-negative integer; got 0.5"),
        (dict(max_candidates=0), "PlanOptions.max_candidates must be an integer >= 1; got 0"),
        (dict(max_search_points=2), "PlanOptions.max_search_points must be an integer >= 3; got 2"),
        (dict(max_condition=-1), "PlanOptions.max_condition must be positive and finite; got -1"),
        (dict(velocity_rms_mm_s=-5), "PlanOptions.velocity_rms_mm_s must be non-negative and finite; got -5"),
        (dict(tolerance_mm=-0.1), "PlanOptions.tolerance_mm must be non-negative and finite; got -0.1"),
        (dict(on_mesh_tolerance_mm="x"), "PlanOptions.on_mesh_tolerance_mm must be a number; got 'x'"),
        (dict(engine="gpu"), "unknown ray-casting engine 'gpu'; choose one of auto, vtk, numpy"),
    ],
)
def test_bad_values_are_refused_by_name(kwargs, message):
    with pytest.raises(InputError) as err:
        PlanOptions(**kwargs)
    assert str(err.value) == message


def test_the_planner_takes_options_only_as_a_plan_options():
    pts = [[x, y, 0.0] for x in (60.0, 150.0, 240.0) for y in (50.0, 150.0)]
    with pytest.raises(InputError, match=r"^options must be a PlanOptions; got dict$"):
        plan_placements(None, pts, options={"n_heads": 3})
    # the settings are options now, not keywords of the planner
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_heads'"):
        plan_placements(None, pts, n_heads=3)


def test_options_reach_the_plan():
    mesh = plate_mesh(nx=4, ny=2, clamp_mm=None)
    pts = [[x, y, 0.0] for x in (60.0, 150.0, 240.0) for y in (50.0, 150.0)]
    opt = PlanOptions(n_heads=4, max_incidence_deg=60.0, n_directions=80, max_candidates=80, n_starts=1)
    plan = plan_placements(mesh, pts, room=[[-2000, -2000, 500], [2300, 2200, 2500]], options=opt)
    assert len(plan.heads) == 4 and plan.max_incidence_deg == 60.0
    centre = np.mean(pts, axis=0)
    for h in plan.heads:  # every head inside the standoff of the options
        assert 1000.0 - 1e-6 <= np.linalg.norm(h.position_mm - centre) <= 3000.0 + 1e-6
