"""MAC and test-FE correlation against known shapes (numpy only)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core import Geometry, InputError, ModeSet, ShapeMismatchError, correlate, mac


def plate_modes(nx=9, ny=7, a=450.0, b=300.0, orders=((1, 1), (2, 1), (1, 2), (3, 1), (2, 2))):
    """Simply supported plate: w_mn = sin(m pi x / a) sin(n pi y / b) on interior grid nodes, f ~ m^2/a^2 + n^2/b^2."""
    x = np.arange(1, nx + 1) * a / (nx + 1)
    y = np.arange(1, ny + 1) * b / (ny + 1)
    X, Y = np.meshgrid(x, y, indexing="ij")
    xyz = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    shapes = np.zeros((len(orders), len(xyz), 3))
    freq = []
    for k, (m, n) in enumerate(orders):
        shapes[k, :, 2] = np.sin(m * np.pi * xyz[:, 0] / a) * np.sin(n * np.pi * xyz[:, 1] / b)
        freq.append(40.0 * ((m / a) ** 2 + (n / b) ** 2) / ((1 / a) ** 2 + (1 / b) ** 2))
    return xyz, np.array(freq), shapes


def test_mac_of_plate_modes_is_identity():
    _, _, shapes = plate_modes()
    m = mac(shapes, shapes)
    # sines on a uniform interior grid are exactly (discretely) orthogonal
    np.testing.assert_allclose(m, np.eye(len(shapes)), atol=1e-24)
    assert mac(shapes[2], shapes[2]) == pytest.approx(1.0, abs=1e-15)
    assert mac(shapes[0], shapes).shape == (len(shapes),)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.complex_numbers(min_magnitude=1e-6, max_magnitude=1e6))
def test_mac_ignores_scale_and_phase_and_is_symmetric(seed, scale):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(20, 3)) + 1j * rng.normal(size=(20, 3))
    b = rng.normal(size=(20, 3))
    assert mac(a, a * scale) == pytest.approx(1.0, rel=1e-9)
    assert mac(a, b) == pytest.approx(mac(b, a), rel=1e-12)
    assert 0.0 <= mac(a, b) <= 1.0
    # Cauchy-Schwarz: equality only for parallel shapes; a value computed by hand
    expected = abs(np.vdot(a.ravel(), b.ravel())) ** 2 / (np.vdot(a.ravel(), a.ravel()).real * (b**2).sum())
    assert mac(a, b) == pytest.approx(expected, rel=1e-12)


def test_mac_errors():
    with pytest.raises(ShapeMismatchError, match="shapes have 6 and 9 values: not the same points"):
        mac(np.ones((2, 3)), np.ones((3, 3)))
    with pytest.raises(InputError, match="a shape of all zeros has no MAC"):
        mac(np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(InputError, match="a contains NaN or infinity"):
        mac(np.full((2, 3), np.nan), np.ones((2, 3)))


def _modeset(with_geometry=True):
    xyz, freq, shapes = plate_modes()
    ids = np.arange(101, 101 + len(xyz))
    geom = (
        Geometry(node_ids=ids, nodes=xyz, mesh=None, lines=[], units="mm", length_factor_to_mm=1.0, source="plate")
        if with_geometry
        else None
    )
    return (
        ModeSet(
            frequencies_hz=freq,
            node_ids=ids,
            shapes=shapes,
            mode_numbers=np.arange(1, 6),
            source="plate",
            geometry=geom,
        ),
        xyz,
        ids,
    )


def test_correlate_by_id_finds_the_mode_in_a_noisy_subset():
    modes, xyz, ids = _modeset()
    rng = np.random.default_rng(7)
    pick = rng.choice(len(ids), 40, replace=False)
    ods = (3.0 - 4.0j) * modes.shapes[3, pick] + 0.01 * rng.normal(size=(40, 3))
    ods[5] = np.nan  # a point that was not fused
    res = correlate(ods, [str(i) for i in ids[pick]], modes, frequency_hz=101.5)
    assert res.best == 3 and res.best_mode_number == 4
    assert res.best_mac > 0.99
    assert (np.delete(res.mac, 3) < 0.2).all()
    assert len(res.point_index) == 39 and res.n_points == 40 and res.matched_by == "id"
    np.testing.assert_array_equal(res.node_ids, ids[pick][np.arange(40) != 5])
    text = res.summary()
    assert "ODS at 101.5 Hz: 39 of 40 points used (matched by id)" in text and "<- best" in text
    d = res.to_dict()
    assert d["best"]["mode"] == 4 and len(d["modes"]) == 5


def test_correlate_by_position_with_tolerance():
    modes, xyz, ids = _modeset()
    rng = np.random.default_rng(8)
    pts = xyz + rng.uniform(-0.4, 0.4, xyz.shape)
    res = correlate(modes.shapes[1], pts, modes, tolerance_mm=1.0)
    assert res.matched_by == "position" and res.best_mode_number == 2
    assert res.best_mac == pytest.approx(1.0, abs=1e-12)
    assert res.distance_mm.max() <= 0.4 * np.sqrt(3)
    with pytest.raises(InputError, match=r"farther than 0\.1 mm from every node"):
        correlate(modes.shapes[1], pts, modes, tolerance_mm=0.1)


def test_correlate_errors():
    modes, xyz, ids = _modeset(with_geometry=False)
    with pytest.raises(InputError, match=r"node ids not in the geometry \(plate\): 5"):
        correlate(modes.shapes[0][:2], [101, 5], modes)
    with pytest.raises(InputError, match="matching by position needs the FE nodes' coordinates; plate has none"):
        correlate(modes.shapes[0], xyz, modes)
    with pytest.raises(ShapeMismatchError, match="ods has 63 points but 2 point ids"):
        correlate(modes.shapes[0], [101, 102], modes)
    with pytest.raises(InputError, match=r"the ODS has no fused point \(every row is NaN\)"):
        correlate(np.full((2, 3), np.nan), [101, 102], modes)
    with pytest.raises(InputError, match="modes must be a ModeSet"):
        correlate(modes.shapes[0], ids, "modes.unv")
    with pytest.raises(ShapeMismatchError, match=r"shapes must have shape \(2, 3, 3\)"):
        ModeSet(frequencies_hz=[1.0, 2.0], node_ids=[1, 2, 3], shapes=np.ones((2, 2, 3)))
