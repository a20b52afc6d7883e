import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core import FileFormatError, InputError, InputOutOfRangeError, Scanner


def scanner_strategy():
    return st.builds(
        lambda preset, d, gx, gy, ox, oy: Scanner.from_preset(
            preset, separation_mm=d, gain_deg_per_unit=(gx, gy), offset_deg=(ox, oy)
        ),
        st.sampled_from(["zeng-1996", "chen-zhu-2016"]),
        st.floats(0, 100),
        st.floats(0.3, 2.0),
        st.floats(-2.0, -0.3) | st.floats(0.3, 2.0),
        st.floats(-2, 2),
        st.floats(-2, 2),
    )


@settings(max_examples=60, deadline=None)
@given(sc=scanner_strategy(), seed=st.integers(0, 2**32 - 1))
def test_forward_inverse_round_trip_is_exact(sc, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-8, 8, (200, 2))
    L = rng.uniform(300, 20000, 200)
    q = sc.points(x, L)
    x2, L2 = sc.inverse(q)
    np.testing.assert_allclose(x2, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(L2, L, rtol=1e-12, atol=0)


@pytest.mark.parametrize("preset", ["zeng-1996", "chen-zhu-2016"])
def test_rays_are_unit_and_pass_through_the_points(preset, rng):
    sc = Scanner.from_preset(preset)
    x = rng.uniform(-9, 9, (50, 2))
    s, u = sc.rays(x)
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-15)
    q = sc.points(x, 1234.5)
    np.testing.assert_allclose(np.linalg.norm(q - s, axis=1), 1234.5, rtol=1e-13)


def test_zeng_formulas_match_the_spec():
    sc = Scanner.from_preset("zeng-1996", separation_mm=46.0)
    phi_x, phi_y, L = 10.0, -7.0, 2500.0
    tx, ty = np.radians(phi_y), -np.radians(phi_x)
    expect = [L * np.sin(ty), (L * np.cos(ty) - 46) * np.sin(tx), (L * np.cos(ty) - 46) * np.cos(tx)]
    np.testing.assert_allclose(sc.points([[phi_x, phi_y]], [L])[0], expect, atol=1e-12)


def test_chen_zhu_home_beam_leaves_along_minus_x():
    sc = Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    s, u = sc.rays([[0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(u[0], [-1, 0, 0], atol=1e-15)
    # one volt turns the mirror 1 degree, the beam 2 degrees; origin on the Y mirror
    assert np.degrees(np.arcsin(-u[1, 1])) == pytest.approx(2.0)
    assert s[1, 1] == pytest.approx(-34.5 * np.tan(np.radians(2.0)))


@pytest.mark.parametrize("preset", ["zeng-1996", "chen-zhu-2016"])
def test_inverse_jacobian_matches_finite_differences(preset, rng):
    sc = Scanner.from_preset(preset, gain_deg_per_unit=(0.9, 1.1))
    q = sc.points(rng.uniform(-8, 8, (20, 2)), rng.uniform(500, 5000, 20))
    J = sc.inverse_jacobian(q)
    h = 1e-4
    num = np.stack([(sc.inverse(q + h * e)[0] - sc.inverse(q - h * e)[0]) / (2 * h) for e in np.eye(3)], axis=-1)
    np.testing.assert_allclose(J, num, rtol=1e-6, atol=1e-12)


def test_toml_round_trip(tmp_path):
    sc = Scanner.from_preset(
        "chen-zhu-2016",
        separation_mm=33.25,
        gain_deg_per_unit=(1.01, 0.995),
        offset_deg=(0.01, -0.02),
        input_limits=((-9, 9), (-8, 7.5)),
        name='head "A"',
    )
    path = tmp_path / "head.toml"
    sc.save(path)
    assert Scanner.load(path) == sc


def test_scanner_file_errors_name_the_problem(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("preset = [")
    with pytest.raises(FileFormatError, match="not valid TOML"):
        Scanner.load(p)
    p.write_text('format = "sldv-scanner"\nversion = 99\npreset = "zeng-1996"\n')
    with pytest.raises(FileFormatError, match="version 99 is newer"):
        Scanner.load(p)
    p.write_text('preset = "galvo-9000"\n')
    with pytest.raises(FileFormatError, match="unknown scanner preset 'galvo-9000'"):
        Scanner.load(p)
    p.write_text("separation_mm = 3\n")
    with pytest.raises(FileFormatError, match="missing required key 'preset'"):
        Scanner.load(p)
    with pytest.raises(FileFormatError, match="no such scanner file"):
        Scanner.load(tmp_path / "none.toml")


def test_bad_scanner_parameters():
    with pytest.raises(InputError, match="separation_mm must be non-negative"):
        Scanner.from_preset("zeng-1996", separation_mm=-1)
    with pytest.raises(InputError, match="gain_deg_per_unit must be non-zero"):
        Scanner.from_preset("zeng-1996", gain_deg_per_unit=(0.0, 1.0))
    with pytest.raises(InputError, match="input_limits"):
        Scanner.from_preset("zeng-1996", input_limits=((1, -1), (0, 1)))


def test_limits():
    sc = Scanner.from_preset("chen-zhu-2016")
    assert sc.within_limits([[0, 0], [10.5, 0], [0, -10]]).tolist() == [True, False, True]
    with pytest.raises(InputOutOfRangeError, match=r"target 'B': inputs \(10.5, 0\) V are outside"):
        sc.check_limits([[0, 0], [10.5, 0]], names=["A", "B"])
