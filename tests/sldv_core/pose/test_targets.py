import numpy as np
import pytest

from sldv_core import FileFormatError, read_targets


def test_reads_the_published_tables(data_dir):
    t = read_targets(data_dir / "chen_zhu2016_table1.csv")
    assert len(t) == 12 and t.names[0] == "1"
    np.testing.assert_array_equal(t.points[0], [150, 150, 0])
    np.testing.assert_array_equal(t.inputs[0], [-7.395, 1.690])
    assert t.initial_ranges[0] == 1900
    z = read_targets(data_dir / "zeng1996_table2_simulated.csv")
    assert z.initial_ranges is None and len(z) == 9


def test_round_trip(tmp_path, data_dir):
    t = read_targets(data_dir / "chen_zhu2016_table1.csv")
    p = tmp_path / "copy.csv"
    p.write_text(t.to_csv())
    u = read_targets(p)
    assert u.names == t.names
    np.testing.assert_array_equal(u.points, t.points)
    np.testing.assert_array_equal(u.inputs, t.inputs)
    np.testing.assert_array_equal(u.initial_ranges, t.initial_ranges)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty targets file"),
        ("# only a comment\n", "empty targets file"),
        ("name,x,y,z\nA,1,2,3\n", "missing vx, vy"),
        ("name,x,y,z,vx,vy\n", "no targets after the header"),
        ("name,x,y,z,vx,vy\nA,1,2,3,4\n", ":2: expected 6 columns, found 5"),
        ("name,x,y,z,vx,vy\nA,1,2,3,4,nan\n", "column 'vy' is not finite"),
        ("name,x,y,z,vx,vy\nA,1,2,3,4,5\nA,2,2,3,4,5\n", "target names repeat: A"),
    ],
)
def test_bad_files_name_the_problem(tmp_path, text, message):
    p = tmp_path / "t.csv"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=message):
        read_targets(p)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(FileFormatError, match="no such targets file"):
        read_targets(tmp_path / "none.csv")
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(FileFormatError, match="not a text file"):
        read_targets(p)
