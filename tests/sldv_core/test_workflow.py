"""The campaign steps' own inputs: the points CSV that `sldv campaign new` and `sldv plan` both read."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.campaign import Campaign
from sldv_core.cli import main
from sldv_core.exceptions import FileFormatError
from sldv_core.workflow import read_points_csv, read_points_table

PLATE = "v 0 0 0\nv 300 0 0\nv 300 200 0\nv 0 200 0\nf 1 2 3\nf 1 3 4\n"  # an OBJ plate in z = 0, normal +z


@pytest.mark.parametrize(
    "text, ids, normals",
    [
        ("id,x,y,z\nA,1,2,3\nB,4,5,6\n", ["A", "B"], None),
        ("x,y,z\n1,2,3\n4,5,6\n", ["1", "2"], None),
        ("z,name,y,x\n3,A,2,1\n6,B,5,4\n", ["A", "B"], None),  # columns by name, any order
        ("point_id,x,y,z,nx,ny,nz\nA,1,2,3,0,0,5\nB,4,5,6,3,4,0\n", ["A", "B"], [[0, 0, 1], [0.6, 0.8, 0]]),
        ("1,2,3\n4,5,6\n", ["1", "2"], None),
        ("A,1,2,3\nB,4,5,6\n", ["A", "B"], None),
        ("1,2,3,0,0,2\n4,5,6,0,3,4\n", ["1", "2"], [[0, 0, 1], [0, 0.6, 0.8]]),
        ("# exported\n\nA,1,2,3,0,0,1\n  # a note\nB,4,5,6,1,0,0\n", ["A", "B"], [[0, 0, 1], [1, 0, 0]]),
    ],
)
def test_every_layout_reads_the_same_points(tmp_path, text, ids, normals):
    p = tmp_path / "pts.csv"
    p.write_text(text)
    t = read_points_table(p)
    assert t.ids == ids and t.xyz.tolist() == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    if normals is None:
        assert t.normals is None
    else:
        np.testing.assert_allclose(t.normals, normals, atol=1e-15)
    assert read_points_csv(p)[0] == ids


@settings(max_examples=30, deadline=None)
@given(
    xyz=st.lists(st.tuples(*[st.floats(-1e6, 1e6, allow_nan=False)] * 3), min_size=1, max_size=20),
    with_ids=st.booleans(),
    with_header=st.booleans(),
)
def test_written_points_read_back_exactly(tmp_path_factory, xyz, with_ids, with_header):
    p = tmp_path_factory.mktemp("pts") / "pts.csv"
    rows = [([f"P{k}"] if with_ids else []) + [repr(c) for c in row] for k, row in enumerate(xyz)]
    head = (["id"] if with_ids else []) + ["x", "y", "z"]
    p.write_text("\n".join(",".join(r) for r in ([head] if with_header else []) + rows) + "\n")
    t = read_points_table(p)
    assert t.xyz.tolist() == [list(r) for r in xyz]
    assert t.ids == ([f"P{k}" for k in range(len(xyz))] if with_ids else [str(k + 1) for k in range(len(xyz))])


@pytest.mark.parametrize(
    "text, message",
    [
        ("", r": empty points file \(need rows of \[id,\]x,y,z\[,nx,ny,nz\]\)"),
        ("# only a comment\n", r": empty points file"),
        ("id,x,y,z\n", r": no points after the header"),
        ("name,x,y\nA,1,2\n", r": the header has no column 'z' \(need x, y, z; id and nx, ny, nz are optional\)"),
        ("id,x,y,z\nA,1,two,3\n", r", row 2: expected \[id,\]x,y,z\[,nx,ny,nz\] numbers \(mm\); got 'A,1,two,3'"),
        ("1,2,3\n4,5\n", r", row 2: expected .* numbers \(mm\); got '4,5'"),
        ("1,2\n", r", row 1: expected \[id,\]x,y,z\[,nx,ny,nz\]; got 2 columns"),
        ("A,1,2,3,4\n", r", row 1: expected .*; got 5 columns"),
        ("1,2,nan\n", r": the points contain NaN or infinity"),
        ("A,1,2,3,0,0,inf\n", r": the points contain NaN or infinity"),
        ("A,1,2,3,0,0,1\nB,1,2,3,0,0,0\n", r": point 'B' has a zero normal"),
    ],
)
def test_bad_points_files_say_what_is_wrong(tmp_path, text, message):
    p = tmp_path / "pts.csv"
    p.write_text(text)
    with pytest.raises(FileFormatError, match="^" + re.escape(str(p)) + message):
        read_points_table(p)


def test_a_folder_a_missing_file_and_bytes_that_are_not_text(tmp_path):
    with pytest.raises(FileFormatError, match=r"is a directory, not a points file$"):
        read_points_table(tmp_path)
    with pytest.raises(FileFormatError, match=r"nope\.csv: no such points file$"):
        read_points_table(tmp_path / "nope.csv")
    junk = tmp_path / "junk.csv"
    junk.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(FileFormatError, match="^" + re.escape(str(junk))):
        read_points_table(junk)


def test_campaign_new_takes_the_file_s_normals_else_the_surface_s(tmp_path, capsys):
    (tmp_path / "plate.obj").write_text(PLATE)
    given_normals = tmp_path / "with.csv"
    given_normals.write_text("id,x,y,z,nx,ny,nz\nA,10,10,0,0,1,1\nB,20,10,0,0,0,-3\n")
    bare = tmp_path / "bare.csv"
    bare.write_text("10,10,0\n20,10,0\n")  # no header, no ids
    for points, ids, normals in (
        (given_normals, ["A", "B"], [[0, 2**-0.5, 2**-0.5], [0, 0, -1]]),
        (bare, ["1", "2"], [[0, 0, 1], [0, 0, 1]]),
    ):
        out = tmp_path / f"{points.stem}.sldv"
        assert (
            main(["campaign", "new", str(out), "--geometry", str(tmp_path / "plate.obj"), "--points", str(points)]) == 0
        )
        assert f"created {out}: 2 measurement points from {points}" in capsys.readouterr().out
        with Campaign.open(out, readonly=True) as c:
            assert c.point_ids == ids
            np.testing.assert_allclose(c.normals, normals, atol=1e-12)
