"""Another instrument's readings from a CSV of spectra: what is read, and each refusal by the user's ids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.campaign import read_readings_csv
from sldv_core.exceptions import FileFormatError, InputError


def write(tmp_path, text, name="P1.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def spectra_csv(ids, freqs, values, beams, cols=("vx", "vy")):
    lines = ["point_id,frequency_hz,re,im," + ",".join(cols)]
    for i, pid in enumerate(ids):
        for k, f in enumerate(freqs):
            v = values[i, k]
            lines.append(
                f"{pid},{float(f)!r},{float(v.real)!r},{float(v.imag)!r}," + ",".join(repr(float(b)) for b in beams[i])
            )
    return "\n".join(lines) + "\n"


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 12), n_lines=st.integers(1, 6), directions=st.booleans())
def test_a_file_round_trips_to_the_same_numbers(tmp_path_factory, seed, n, n_lines, directions):
    rng = np.random.default_rng(seed)
    ids = [f"N{1000 + i}" for i in rng.permutation(n)]
    freqs = np.sort(rng.choice(np.arange(1, 500), n_lines, replace=False)).astype(float) * 0.5
    values = rng.normal(size=(n, n_lines)) + 1j * rng.normal(size=(n, n_lines))
    if directions:
        beams = rng.normal(size=(n, 3))
        beams /= np.linalg.norm(beams, axis=1)[:, None]
        cols = ("ex", "ey", "ez")
    else:
        beams, cols = rng.uniform(-0.3, 0.3, (n, 2)), ("vx", "vy")
    p = write(tmp_path_factory.mktemp("csv"), spectra_csv(ids, freqs, values, beams, cols))
    r = read_readings_csv(p, velocity_unit="in/s")
    assert r.point_ids == ids
    np.testing.assert_array_equal(r.frequency_hz, freqs)
    np.testing.assert_allclose(r.values, values * 25.4, rtol=1e-15)  # repr() round-trips floats exactly
    got = r.directions if directions else r.inputs
    assert (r.inputs is None) == directions and (r.directions is None) != directions
    np.testing.assert_allclose(got, beams, rtol=1e-15)
    assert r.refused == {} and r.describe_refused() == ""
    assert "in/s" in r.source


def test_rows_in_any_order_and_extra_columns_are_read(tmp_path):
    p = write(
        tmp_path,
        "VY,note,im,re,frequency_hz,point_id,vx\n"
        "0.2,x,0.5,1.0,50,b,0.1\n"
        "0.4,y,0,2,45,a,0.3\n"
        "0.2,z,0,3,45,b,0.1\n"
        "\n"
        "0.4,y,1,0,50,a,0.3\n",
    )
    r = read_readings_csv(p)
    assert r.point_ids == ["b", "a"]
    assert r.frequency_hz.tolist() == [45.0, 50.0]
    assert r.values.tolist() == [[3, 1 + 0.5j], [2, 1j]]
    assert r.inputs.tolist() == [[0.1, 0.2], [0.3, 0.4]]


HEAD = "point_id,frequency_hz,re,im,vx,vy\n"


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty readings file"),
        ("point_id,re,im,vx,vy\na,1,2,0,0\n", "the header lacks frequency_hz"),
        ("point_id,frequency_hz,re,im\na,45,1,2\n", "needs either the scanner inputs vx,vy or the beam direction"),
        (
            "point_id,frequency_hz,re,im,vx,vy,ex,ey,ez\na,45,1,2,0,0,0,0,1\n",
            "the file has both",
        ),
        (
            HEAD + "a,45,1,2,0,0\na,45,1,2,0,0\n",
            "duplicate rows (the same point and frequency twice): point a at 45 Hz",
        ),
        (HEAD + "a,45,1,x,0,0\n", "rows that are not numbers: point a (line 2)"),
        (HEAD + "a,45,nan,0,0,0\n", "rows with NaN, infinity or a negative frequency: point a (line 2)"),
        (HEAD + "a,45,1,0\n", "rows with fewer fields than the header: line 2"),
        (HEAD + ",45,1,0,0,0\n", "rows without a point id: line 2"),
        (
            HEAD + "a,45,1,0,0,0\na,50,1,0,0.1,0\n",
            "points whose scanner inputs change between their rows: point a (line 3)",
        ),
        (
            HEAD + "a,45,1,0,0,0\na,50,1,0,0,0\nb,45,1,0,0,0\nc,45,1,0,0,0\nc,50,1,0,0,0\n",
            "points whose frequency lines differ from the others' (2 lines, 45-50 Hz): point b (1 lines)",
        ),
        ("point_id,frequency_hz,re,im,ex,ey,ez\nq7,45,1,0,0,0,0.9\n", "direction is not a unit vector: point q7"),
    ],
)
def test_a_bad_file_is_refused_in_one_line_naming_the_point(tmp_path, text, message):
    with pytest.raises(FileFormatError) as info:
        read_readings_csv(write(tmp_path, text))
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_skip_bad_keeps_the_good_rows_and_counts_and_names_the_refused(tmp_path):
    text = HEAD + "a,45,1,0,0,0\na,50,2,0,0,0\na,50,9,0,0,0\nb,45,x,0,0,0\nb,50,1,0,0,0\nc,45,3,0,0,0\nc,50,4,0,0,0\n"
    r = read_readings_csv(write(tmp_path, text), skip_bad=True)
    assert r.point_ids == ["a", "c"]  # b lost its 45 Hz row, so its axis is short, and it is refused too
    assert r.values.tolist() == [[1, 2], [3, 4]]
    assert r.n_refused == 3
    line = r.describe_refused()
    assert line.startswith("3 refused: 1 duplicate rows")
    assert "point a at 50 Hz (line 4)" in line and "point b (line 5)" in line and "point b (1 lines)" in line


def test_unreadable_paths_and_units(tmp_path):
    with pytest.raises(FileFormatError, match="no such readings file"):
        read_readings_csv(tmp_path / "missing.csv")
    with pytest.raises(FileFormatError, match="is a folder, not a readings file"):
        read_readings_csv(tmp_path)
    with pytest.raises(InputError, match="velocity_unit must be one of mm/s, m/s, in/s; got 'km/h'"):
        read_readings_csv(write(tmp_path, HEAD + "a,45,1,0,0,0\n"), velocity_unit="km/h")
    with pytest.raises(FileFormatError, match="no point is left once the refused rows"):
        read_readings_csv(write(tmp_path, "point_id,frequency_hz,re,im,ex,ey,ez\nq,45,1,0,0,0,2\n"), skip_bad=True)


def test_progress_is_reported_every_100_000_rows_and_at_the_end(tmp_path):
    lines = [HEAD.strip()] + [f"p{k},45,1,0,0,0" for k in range(250_000)]
    p = write(tmp_path, "\n".join(lines) + "\n")
    calls = []
    r = read_readings_csv(p, progress=lambda k, n: calls.append((k, n)))
    assert len(r.point_ids) == 250_000
    assert [k for k, _ in calls] == [100_000, 200_000, 250_001]
    assert all(n == 250_001 for _, n in calls)
