"""Mode shapes and ODS given in each node's displacement coordinate system come out in the part frame.

The file holds nodes in a rotated Cartesian system, a cylindrical and a spherical one (2420, and 18 for
a variant), each node's results along its own system's local unit vectors at the node. The global shapes
are known without those unit vectors: a rigid translation, a breathing (unit radial motion, from the
node's position about each system's axis or origin) and a torsion (rigid rotation about each system's
z axis). Every number written is exact to the six digits of datasets 55/2414 (checked), so the modes
read must be the global ones to rounding of double precision.
"""

from __future__ import annotations

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from uffwriter import (  # noqa: E402
    complex_mode_55,
    nodes_15,
    nodes_2411,
    normal_mode_55,
    normal_mode_2414,
    ods_55,
    systems_18,
    systems_2420,
    write_uff,
)

from sldv_core import FileFormatError, mac, read_modes, read_ods  # noqa: E402

# rotations with cosines 0.6 / 0.8: their products stay short decimals
RZ = np.array([[0.6, -0.8, 0.0], [0.8, 0.6, 0.0], [0.0, 0.0, 1.0]])
RX = np.array([[1.0, 0.0, 0.0], [0.0, 0.8, -0.6], [0.0, 0.6, 0.8]])
CART = (3, 0, RZ @ RX, np.array([10.0, -5.0, 2.0]))
CYL = (4, 1, RX, np.array([1.0, 2.0, 3.0]))
SPH = (5, 2, RZ.T, np.array([-2.0, 0.0, 1.0]))
G = np.array([1.0, 2.0, 3.0])  # the rigid translation


def _short(x) -> bool:
    """Whether the numbers survive the 13.5E fields of datasets 55, 2414 and 15 unchanged."""
    x = np.ravel(np.asarray(x, dtype=float))
    return bool(np.all([float(f"{v:.5e}") == v for v in x]))


def model():
    """(ids, part positions, displacement systems, local vectors (3 modes, n, 3), global truth (3, n, 3))."""
    rows = [(1, 0, np.array([0.5, 0.25, -1.0])), (2, 3, np.array([1.5, -2.0, 0.5]))]
    for k, (c, s) in enumerate([(1, 0), (0.6, 0.8), (0, 1), (-0.8, 0.6), (-1, 0), (0, -1)]):
        rows += [(10 + 2 * k + j, 4, np.array([5 * c, 5 * s, 2.0 * j])) for j in (0, 1)]
    for k, ((st, ct), (cp, sp)) in enumerate(
        [((0.8, 0.6), (0.6, 0.8)), ((1, 0), (1, 0)), ((0.6, -0.8), (0, -1)), ((0.8, 0.6), (-0.8, 0.6))]
    ):
        rows.append((30 + k, 5, 5 * np.array([st * cp, st * sp, ct])))
    systems = {c[0]: c for c in (CART, CYL, SPH)}
    ids, pos, cs, local, truth = [], [], [], [], []
    for nid, sys_no, at in rows:
        if sys_no == 0:
            p, basis = at, np.eye(3)
            breathe, twist = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
        else:
            _, kind, rot, origin = systems[sys_no]
            p = np.round(origin + rot @ at, 12)  # exact decimals, without float noise
            x, y, z = at
            if kind == 0:
                basis = rot
                breathe, twist = rot[:, 0], rot[:, 1]
            else:  # the truth from the node's position: radial unit vector, and axis x (node - origin)
                axis = rot[:, 2]
                d = p - origin
                radial = d - (d @ axis) * axis if kind == 1 else d
                breathe, twist = radial / np.linalg.norm(radial), np.cross(axis, d)
                t = np.arctan2(y, x)
                er, et = np.array([np.cos(t), np.sin(t), 0.0]), np.array([-np.sin(t), np.cos(t), 0.0])
                if kind == 1:
                    basis = rot @ np.column_stack([er, et, [0, 0, 1]])
                else:
                    th = np.arctan2(np.hypot(x, y), z)
                    e_r = np.array([np.sin(th) * np.cos(t), np.sin(th) * np.sin(t), np.cos(th)])
                    e_t = np.array([np.cos(th) * np.cos(t), np.cos(th) * np.sin(t), -np.sin(th)])
                    basis = rot @ np.column_stack([e_r, e_t, et])
        g3 = np.stack([G, breathe, twist])
        ids.append(nid)
        pos.append(p)
        cs.append(sys_no)
        truth.append(np.round(g3, 12))
        local.append(np.round(g3 @ basis, 12))  # basis^T g: exact decimals, up to float noise
    truth = np.transpose(np.array(truth), (1, 0, 2))
    local = np.transpose(np.array(local), (1, 0, 2))
    assert _short(local) and _short(pos) and _short(truth), "the test's numbers must be exact in six digits"
    return np.array(ids), np.array(pos), np.array(cs), local, truth


def _write(path, vectors, *, cs=None, dataset=55, systems="2420", complex_=False, extra=()):
    ids, pos, disp, _, _ = model()
    disp = disp if cs is None else cs
    sph = disp == 5 if cs is None else np.zeros(len(ids), bool)
    sets = [nodes_2411(ids[~sph], pos[~sph], disp_cs=disp[~sph])]
    if sph.any():
        sets.append(nodes_15(ids[sph], pos[sph], disp_cs=disp[sph]))  # 15 carries field 3 too
    if systems == "2420":
        sets.append(systems_2420([CART, CYL, SPH]))
    elif systems == "18":  # the cylindrical one by origin, +x point and +xz point
        sets.append(systems_2420([CART, SPH]))
        sets.append(systems_18([(4, 1, CYL[3], CYL[3] + CYL[2][:, 0], CYL[3] + CYL[2][:, 2])]))
    for k, v in enumerate(vectors):
        if complex_:
            sets.append(complex_mode_55(k + 1, complex(-1.0, 2 * np.pi * 10 * (k + 1)), ids, v * (1 + 2j)))
        elif dataset == 55:
            sets.append(normal_mode_55(k + 1, 10.0 * (k + 1), ids, v))
        else:
            sets.append(normal_mode_2414(k + 1, 10.0 * (k + 1), ids, v))
    write_uff(path, [*sets, *extra])
    return path


def _global_shapes(modes, ids):
    return modes.shapes[:, modes.node_index(ids)]


@pytest.mark.parametrize("dataset", [55, 2414])
@pytest.mark.parametrize("systems", ["2420", "18"])
def test_modes_in_local_systems_come_out_global(tmp_path, dataset, systems):
    ids, _, _, local, truth = model()
    modes = read_modes(_write(tmp_path / "local.unv", local, dataset=dataset, systems=systems))
    got = _global_shapes(modes, ids)
    np.testing.assert_allclose(got, truth, rtol=1e-12, atol=1e-12 * np.abs(truth).max())
    for k in range(3):
        assert mac(got[k], truth[k]) == pytest.approx(1.0, abs=1e-12)
    # the same modes written in the global system, as the truth, read the same
    plain = read_modes(_write(tmp_path / "global.unv", truth, cs=np.zeros(len(ids), int), dataset=dataset))
    np.testing.assert_allclose(_global_shapes(plain, ids), got, rtol=1e-12, atol=1e-12)
    assert not [n for n in modes.geometry.notes if n.kind == "result-frames"]


def test_the_local_numbers_are_not_the_global_ones():
    # guard: without the turn, the file's numbers would be far from the truth
    _, _, cs, local, truth = model()
    moved = cs != 0
    assert np.abs(local[:, moved] - truth[:, moved]).max() > 0.5


def test_complex_modes_turn_real_and_imaginary_parts_alike(tmp_path):
    ids, _, _, local, truth = model()
    modes = read_modes(_write(tmp_path / "c.unv", local, complex_=True))
    got = _global_shapes(modes, ids)
    assert np.iscomplexobj(got)
    np.testing.assert_allclose(got, truth * (1 + 2j), rtol=1e-12, atol=1e-11)


def test_ods_in_local_systems_comes_out_global(tmp_path):
    ids, pos, disp, local, truth = model()
    path = _write(tmp_path / "ods.unv", [], extra=[ods_55(42.0, ids, local[2] * (0.5 - 1j))])
    got_ids, vals, freq = read_ods(path)
    order = np.argsort(got_ids)[np.argsort(np.argsort(ids))]
    np.testing.assert_allclose(vals[order], truth[2] * (0.5 - 1j), rtol=1e-12, atol=1e-11)
    assert freq == pytest.approx(42.0)


def test_an_undefined_displacement_system_is_refused_naming_node_and_system(tmp_path):
    ids, _, disp, local, _ = model()
    disp = disp.copy()
    disp[ids == 11] = 9
    path = _write(tmp_path / "bad.unv", local, cs=disp)
    with pytest.raises(FileFormatError, match=r"node 11 names displacement coordinate system 9, which the file") as e:
        read_modes(path)
    assert "\n" not in str(e.value)
    with pytest.raises(FileFormatError, match=r"node 11 .* system 9"):
        read_ods(_write(tmp_path / "bad_ods.unv", [], cs=disp, extra=[ods_55(5.0, ids, local[0])]))


def test_result_nodes_the_file_does_not_define_are_global_and_noted_only_with_local_systems(tmp_path):
    ids, pos, disp, local, truth = model()
    more = np.vstack([local[0], [[1.0, 2.0, 3.0]]])
    extra_ids = np.append(ids, 999)
    path = tmp_path / "extra.unv"
    write_uff(
        path,
        [
            nodes_2411(ids, pos, disp_cs=disp),
            systems_2420([CART, CYL, SPH]),
            normal_mode_55(1, 10.0, extra_ids, more),
        ],
    )
    modes = read_modes(path)
    np.testing.assert_allclose(modes.shapes[0, modes.node_index([999])], [[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(modes.shapes[0, modes.node_index(ids)], truth[0], rtol=1e-12, atol=1e-12)
    notes = [n.text for n in modes.geometry.notes if n.kind == "result-frames"]
    assert len(notes) == 1 and "1 of 19 result nodes (first 999)" in notes[0]
    # the same without other systems: nothing to say
    write_uff(path, [nodes_2411(ids, pos), normal_mode_55(1, 10.0, extra_ids, more)])
    assert not [n for n in read_modes(path).geometry.notes if n.kind == "result-frames"]
