"""read_modes on FE files written with pyuff from an analytic plate model (datasets 15, 164, 55, 2414)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from uffwriter import complex_mode_55, nodes_15, normal_mode_55, normal_mode_2414, units_164, write_uff  # noqa: E402

from sldv_core import FileFormatError, InputError, correlate, mac, read_modes  # noqa: E402

# the analytic plate model of tests/sldv_core/geometry/test_modes.py (tests are not a package: load it by path)
_spec = importlib.util.spec_from_file_location(
    "_plate_modes", Path(__file__).resolve().parents[2] / "sldv_core" / "geometry" / "test_modes.py"
)
_plate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_plate)
plate_modes = _plate.plate_modes


def write_plate_unv(path, *, dataset=55, units_m=True, ids=None, complex_shapes=False):
    """The plate's nodes (in metres when units_m, with dataset 164) and its modes as datasets 55 or 2414."""
    xyz_mm, freq, shapes = plate_modes()
    ids = np.arange(1001, 1001 + len(xyz_mm)) if ids is None else ids
    xyz = xyz_mm / 1000.0 if units_m else xyz_mm
    sets = [units_164(1.0, "SI: Meter (newton)", temp_mode=2)] if units_m else []
    sets.append(nodes_15(ids, xyz))
    # modes written in shuffled node order, one permutation per mode: the reader must put them back
    rng = np.random.default_rng(11)
    for k, (f, shape) in enumerate(zip(freq, shapes)):
        perm = rng.permutation(len(ids))
        s = shape[perm] * (1 + 1j if complex_shapes else 1)
        if dataset == 55:
            sets.append(normal_mode_55(k + 1, f, ids[perm], s, id1="plate"))
        else:
            sets.append(normal_mode_2414(k + 1, f, ids[perm], s, id1="plate"))
    write_uff(path, sets)
    return xyz_mm, freq, shapes, ids


@pytest.mark.parametrize("dataset", [55, 2414])
def test_plate_modes_read_back(tmp_path, dataset):
    xyz, freq, shapes, ids = write_plate_unv(tmp_path / "plate.unv", dataset=dataset)
    modes = read_modes(tmp_path / "plate.unv")
    assert modes.n_modes == 5 and modes.n_nodes == len(ids)
    np.testing.assert_allclose(modes.frequencies_hz, freq, rtol=1e-5)  # the files hold 6 significant digits
    assert modes.mode_numbers.tolist() == [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(np.sort(modes.node_ids), ids)
    order = modes.node_index(ids)
    np.testing.assert_allclose(modes.shapes[:, order], shapes, atol=1e-5)
    m = mac(modes.shapes, modes.shapes)
    np.testing.assert_allclose(np.diag(m), 1.0, rtol=1e-12)
    assert np.abs(m - np.eye(5)).max() < 1e-8  # orthogonal modes, to the files' rounding
    # the file's nodes: metres in dataset 164, mm in the geometry
    g = modes.geometry
    assert g.units == "m" and g.length_factor_to_mm == 1000.0
    np.testing.assert_allclose(g.nodes[g.node_index(ids)], xyz, rtol=1e-6, atol=1e-6)
    assert "5 modes at 63 nodes" in modes.summary()


def test_complex_2414_modes(tmp_path):
    _, freq, shapes, ids = write_plate_unv(tmp_path / "c.unv", dataset=2414, complex_shapes=True)
    modes = read_modes(tmp_path / "c.unv")
    assert np.iscomplexobj(modes.shapes)
    np.testing.assert_allclose(modes.shapes[:, modes.node_index(ids)], shapes * (1 + 1j), atol=1e-5)


def test_correlate_measured_points_in_mm_against_a_model_in_metres(tmp_path):
    xyz, freq, shapes, ids = write_plate_unv(tmp_path / "plate.unv")
    modes = read_modes(tmp_path / "plate.unv")
    rng = np.random.default_rng(5)
    pick = rng.choice(len(ids), 30, replace=False)
    pts = xyz[pick] + rng.uniform(-0.5, 0.5, (30, 3))  # measured points, mm, near the nodes
    ods = 1j * 7.0 * shapes[2, pick] + 0.02 * rng.normal(size=(30, 3))
    res = correlate(ods, pts, modes, tolerance_mm=1.0, frequency_hz=freq[2])
    assert res.best_mode_number == 3 and res.best_mac > 0.99
    np.testing.assert_array_equal(res.node_ids, ids[pick])
    # the same file read as if its numbers were mm: every point is ~1000x too far from the nodes
    wrong = read_modes(tmp_path / "plate.unv", units="mm")
    with pytest.raises(InputError, match="farther than 1 mm from every node"):
        correlate(ods, pts, wrong, tolerance_mm=1.0)


def test_mode_file_errors(tmp_path):
    with pytest.raises(FileFormatError, match=r"nothing\.unv: no such file"):
        read_modes(tmp_path / "nothing.unv")
    geometry_only = Path(__file__).resolve().parents[2] / "data" / "uff" / "oros_modal_cylinder_15_2412.uff"
    with pytest.raises(
        FileFormatError, match=r"no normal-mode results \(UFF dataset 55 or 2414 with analysis type 2\)"
    ):
        read_modes(geometry_only)
    (tmp_path / "g.unv").write_bytes(np.random.default_rng(2).bytes(3000))
    with pytest.raises(FileFormatError, match=r"g\.unv: "):
        read_modes(tmp_path / "g.unv")
    # a mode at fewer nodes than the first
    write_plate_unv(tmp_path / "p.unv")
    text = (tmp_path / "p.unv").read_text().split("    -1\n")
    body = [b for b in text if b.startswith("    55")]
    cut = body[1].splitlines()
    (tmp_path / "short.unv").write_text("    -1\n".join(text).replace(body[1], "\n".join(cut[:-2]) + "\n"))
    with pytest.raises(FileFormatError, match=r"mode 2 is given at other nodes than mode 1 \(62 nodes against 63\)"):
        read_modes(tmp_path / "short.unv")


def test_complex_eigenvalue_modes_55(tmp_path):
    xyz, freq, shapes = plate_modes()
    ids = np.arange(1, len(xyz) + 1)
    sets = []
    for k in range(2):
        w = 2 * np.pi * freq[k]
        eig = complex(-0.02 * w, w * np.sqrt(1 - 0.02**2))  # 2 % damping: s = -zeta w + i w_d
        s = shapes[k] * np.exp(0.3j)
        sets.append(complex_mode_55(k + 1, eig, ids, s, id1="c"))
    write_uff(tmp_path / "cplx.unv", sets)
    modes = read_modes(tmp_path / "cplx.unv")
    assert np.iscomplexobj(modes.shapes) and modes.geometry is None
    np.testing.assert_allclose(modes.frequencies_hz, freq[:2] * np.sqrt(1 - 0.02**2), rtol=1e-5)
    assert mac(modes.shapes[0], shapes[0]) == pytest.approx(1.0, abs=1e-9)
    assert mac(modes.shapes[0], shapes[1]) < 1e-9


def test_matching_by_position_refuses_points_far_from_every_node(tmp_path):
    # the right units: every point on a node, MAC 1 for its own mode; points in metres read as mm: all of
    # them within a millimetre of one corner node, which must be refused, not correlated at MAC 0.25
    xyz, freq, shapes, ids = write_plate_unv(tmp_path / "plate.unv")
    modes = read_modes(tmp_path / "plate.unv")
    ods = shapes[2] * 1j
    res = correlate(ods, xyz, modes, by="position")
    assert res.best == 2 and res.mac[2] == pytest.approx(1.0, abs=1e-6) and res.distance_mm.max() < 1e-6
    with pytest.raises(InputError, match=r"matching by position: .* more than 1.5 times the FE mesh spacing"):
        correlate(ods, xyz / 1000.0, modes, by="position")
    # the user may accept larger distances on purpose
    far = correlate(ods, xyz + [0.0, 0.0, 40.0], modes, by="position", tolerance_mm=50.0)
    assert far.distance_mm.min() == pytest.approx(40.0)
