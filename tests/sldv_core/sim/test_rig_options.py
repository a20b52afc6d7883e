"""RigOptions: how rig_from_geometry sets the rig up, checked when made (by type and message) and frozen."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sldv_core import InputError
from sldv_core.geometry import Geometry, TriangleMesh
from sldv_core.sim import RigOptions, SimulatedRig, rig_from_geometry


def _plate() -> Geometry:
    x, y = np.meshgrid(np.linspace(0, 300, 7), np.linspace(0, 200, 5), indexing="ij")
    nodes = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange(35).reshape(7, 5)
    quads = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    faces = np.r_[quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]
    return Geometry(
        node_ids=np.arange(1, 36),
        nodes=nodes,
        mesh=TriangleMesh(nodes, faces),
        lines=[],
        units="mm",
        length_factor_to_mm=1.0,
        source="plate",
    )


def _ods(p):
    return np.c_[0 * p[:, :2], 1j * np.sin(np.pi * p[:, 0] / 300)]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(n_heads=2), "RigOptions.n_heads must be an integer >= 3 (for 3D fusion); got 2"),
        (dict(n_heads=3.0), "RigOptions.n_heads must be an integer >= 3 (for 3D fusion); got 3.0"),
        (dict(n_targets=3), "RigOptions.n_targets must be an integer >= 4 (for pose estimation); got 3"),
        (dict(cone_deg=90), "RigOptions.cone_deg must be below 90; got 90"),
        (dict(cone_deg=-5), "RigOptions.cone_deg must be non-negative and finite; got -5"),
        (dict(amplitude_mm_s=0), "RigOptions.amplitude_mm_s must be positive and finite; got 0"),
        (dict(distance_mm=-1), "RigOptions.distance_mm must be positive and finite; got -1"),
        (dict(axis=(0, 0, 0)), "RigOptions.axis must be a non-zero 3-vector; got [0, 0, 0]"),
        (dict(axis=(0, 1)), "RigOptions.axis must be a non-zero 3-vector; got [0, 1]"),
        (dict(input_sigma=float("nan")), "RigOptions.input_sigma must be non-negative and finite; got nan"),
        (dict(ldv_sigma_mm_s="low"), "RigOptions.ldv_sigma_mm_s must be a number; got 'low'"),
    ],
)
def test_bad_values_are_refused_by_name(kwargs, message):
    with pytest.raises(InputError) as err:
        RigOptions(**kwargs)
    assert str(err.value) == message


def test_frozen_and_normalised():
    opt = RigOptions(n_heads=np.int64(4), axis=[0, 0, 2])
    assert type(opt.n_heads) is int and opt.axis == (0.0, 0.0, 2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.n_heads = 5
    with pytest.raises(InputError, match=r"^RigOptions.n_targets must be an integer >= 4"):
        dataclasses.replace(opt, n_targets=1)


def test_options_reach_the_rig():
    g = _plate()
    rig = rig_from_geometry(g, ods=_ods, options=RigOptions(n_heads=4, n_targets=5, distance_mm=1500.0))
    assert len(rig.heads) == 4 and len(rig.targets) == 5
    centre = np.array([150.0, 100.0, 0.0])
    assert np.allclose([np.linalg.norm(h.translation - centre) for h in rig.heads], 1500.0)
    same = SimulatedRig.from_geometry(g, ods=_ods, frequency_hz=50.0, options=RigOptions(ldv_sigma_mm_s=0.0))
    assert same.frequency_hz == 50.0 and same.ldv_sigma_mm_s == 0.0
    with pytest.raises(InputError, match=r"^options must be a RigOptions; got dict$"):
        rig_from_geometry(g, ods=_ods, options={"n_heads": 4})
