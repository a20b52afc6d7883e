"""Pose estimation tried as a hostile user would: each class of bad input or bad fit, by type and message."""

from __future__ import annotations

import json
import re
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sldv_core as sldv
from sldv_core import validation as v
from sldv_core.cli import main
from sldv_core.exceptions import (
    CalibrationWarning,
    ConvergenceError,
    DuplicateTargetsError,
    FileFormatError,
    InputError,
    ShapeMismatchError,
    SLDVError,
)

DATA = Path(__file__).resolve().parents[2] / "data"
README = Path(__file__).resolve().parents[3] / "docs" / "guide.md"  # the pose walkthrough


@pytest.fixture(scope="module")
def chen():
    return sldv.read_targets(DATA / "chen_zhu2016_table1.csv"), sldv.Scanner.from_preset(
        "chen-zhu-2016", separation_mm=34.5
    )


@pytest.fixture(scope="module")
def zeng():
    return sldv.read_targets(DATA / "zeng1996_table2_simulated.csv"), sldv.Scanner.from_preset("zeng-1996")


# -- self-calibration ------------------------------------------------------------------------------
def test_undetermined_parameters_warn_and_stay_nominal(chen):
    t, sc = chen
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        res = sldv.estimate_pose(
            sc,
            t.points,
            t.inputs,
            names=t.names,
            options=sldv.PoseOptions(calibrate=["separation", "gain_x", "gain_y", "offset_x"]),
        )
    msgs = sorted(str(x.message) for x in w if issubclass(x.category, CalibrationWarning))
    assert [m.split(" (")[0] for m in msgs] == [
        "the registration data cannot determine the scanner's gain_y",
        "the registration data cannot determine the scanner's offset_x",
        "the registration data cannot determine the scanner's separation",
    ]
    assert list(res.calibration) == ["separation", "gain_x", "gain_y", "offset_x"]
    assert res.calibration["separation"]["value"] == 34.5 and not res.calibration["separation"]["determined"]
    assert res.calibration["gain_y"]["value"] == 1.0 and res.calibration["offset_x"]["value"] == 0.0
    # the one the data do determine is the published gain error (README: 0.990 +- 0.0008), all 12 kept
    assert res.calibration["gain_x"]["determined"]
    assert res.calibration["gain_x"]["value"] == pytest.approx(0.990, abs=5e-4)
    assert res.excluded == [] and res.plausible
    assert res.scanner.separation_mm == 34.5 and res.scanner.gain_deg_per_unit[1] == 1.0


def test_all_five_parameters_never_raise_convergence_error(chen):
    t, sc = chen
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        res = sldv.estimate_pose(
            sc,
            t.points,
            t.inputs,
            names=t.names,
            options=sldv.PoseOptions(calibrate=("separation", "gain_x", "gain_y", "offset_x", "offset_y")),
        )
    assert [c for c, d in res.calibration.items() if d["determined"]] == ["gain_x"]
    assert len(res.warnings) == 4


def test_a_string_names_one_parameter(chen):
    t, sc = chen
    one = sldv.estimate_pose(sc, t.points, t.inputs, options=sldv.PoseOptions(calibrate="gain_x"))
    listed = sldv.estimate_pose(sc, t.points, t.inputs, options=sldv.PoseOptions(calibrate=["gain_x"]))
    assert list(one.calibration) == ["gain_x"]
    assert one.calibration["gain_x"]["value"] == pytest.approx(listed.calibration["gain_x"]["value"], rel=1e-12)


@pytest.mark.parametrize(
    "calibrate, message",
    [
        (["gain_x", "gain_x"], "calibration parameter gain_x is named twice"),
        (("separation", "gain_y", "separation"), "calibration parameter separation is named twice"),
        ("gain", "unknown calibration parameter 'gain'; choose one of separation, gain_x, gain_y, offset_x, offset_y"),
        ("gain_x,gain_y", "unknown calibration parameter 'gain_x,gain_y'"),
    ],
)
def test_bad_calibration_names(chen, calibrate, message):
    t, sc = chen
    with pytest.raises(InputError) as exc:
        sldv.estimate_pose(sc, t.points, t.inputs, options=sldv.PoseOptions(calibrate=calibrate))
    assert str(exc.value).startswith(f"PoseOptions.calibrate: {message}")
    with pytest.raises(InputError) as exc:
        sldv.calibrate_scanner(sc, [(t.points, t.inputs)], parameters=calibrate)
    assert str(exc.value).startswith(message)


def test_cli_calibrate_four_parameters_warns_not_fails(capsys):
    code = main(
        [
            "pose",
            str(DATA / "chen_zhu2016_table1.csv"),
            "--preset",
            "chen-zhu-2016",
            "--separation",
            "34.5",
            "--calibrate",
            "separation,gain_x,gain_y,offset_x",
            "--format",
            "json",
        ]
    )
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert code == 0 and err == ""
    assert d["calibration"]["gain_x"]["determined"] and not d["calibration"]["offset_x"]["determined"]
    assert d["calibration"]["gain_x"]["std"] == pytest.approx(0.00084, abs=2e-5)
    assert len(d["warnings"]) == 3 and all("cannot determine" in w for w in d["warnings"])


# -- implausible poses -----------------------------------------------------------------------------
def test_the_papers_data_are_plausible(chen, zeng):
    t, sc = chen
    for kw in (
        {},
        {"options": sldv.PoseOptions(calibrate="gain_x")},
        {"method": "chen-zhu-2016", "initial_ranges": t.initial_ranges},
        {"method": "zeng-1996", "initial_ranges": t.initial_ranges},
    ):
        res = sldv.estimate_pose(sc, t.points, t.inputs, names=t.names, **kw)
        assert res.plausible and res.implausible_reason == "", kw
    z, zs = zeng
    res = sldv.estimate_pose(zs, z.points, z.inputs, names=z.names)
    assert res.excluded == ["5"] and res.plausible
    for m in ("zeng-1996", "chen-zhu-2016"):  # the reference methods keep the inconsistent row: still plausible
        res = sldv.estimate_pose(zs, z.points, z.inputs, names=z.names, method=m, initial_ranges=3000.0)
        assert res.plausible and res.rms_miss_rad < sldv.pose.PLAUSIBLE_MISS_RAD / 3


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_simulated_rigs_are_plausible_across_seeds(seed):
    for rig in (sldv.SimulatedRig.default(seed=seed, n_points=4), sldv.SimulatedRig.stepped_reference(seed=seed)):
        for h in range(len(rig.heads)):
            ts = rig.register(h)
            res = sldv.estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names)
            assert res.plausible, res.implausible_reason
            assert res.rms_miss_rad < sldv.pose.PLAUSIBLE_MISS_RAD / 50


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_real_coordinates_with_random_inputs_are_implausible(chen, seed):
    t, sc = chen
    x = np.random.default_rng(seed).uniform(-10, 10, t.inputs.shape)
    try:
        res = sldv.estimate_pose(sc, t.points, x, names=t.names)
    except ConvergenceError:
        return  # no pose at all is also not accepted silently
    assert not res.plausible
    assert re.fullmatch(
        r"the beams miss their targets by [0-9.]+ mrad rms \(a registration misses by under 20 mrad\)"
        r": the inputs may not belong to these coordinates or to this scanner|"
        r"\d+ of the 12 targets disagree with the fit of the others: .*",
        res.implausible_reason,
    )


def test_cli_implausible_pose_warns_and_exits_2(capsys, tmp_path, chen):
    t, _ = chen
    x = np.random.default_rng(7).uniform(-10, 10, t.inputs.shape)
    bad = sldv.TargetSet(t.names, t.points, x)
    path = tmp_path / "random.csv"
    path.write_text(bad.to_csv())
    for fmt in ("text", "json"):
        code = main(["pose", str(path), "--preset", "chen-zhu-2016", "--separation", "34.5", "--format", fmt])
        out, err = capsys.readouterr()
        assert code == 2
        assert err.startswith("sldv pose: warning: implausible pose: the beams miss their targets by ")
        assert err.count("\n") == 1
        if fmt == "json":
            d = json.loads(out)
            assert d["plausible"] is False and d["implausible_reason"] == err.split("implausible pose: ")[1].strip()
            assert d["rms_residual_input"] > 3.0
        else:
            assert "warning: implausible pose: the beams miss" in out


# -- misleading messages ---------------------------------------------------------------------------
def test_a_huge_coordinate_is_not_called_a_duplicate(chen):
    t, sc = chen
    p = t.points.copy()
    p[3] = [1e15, 0.0, 0.0]
    with pytest.raises(InputError) as exc:
        sldv.estimate_pose(sc, p, t.inputs, names=t.names)
    assert type(exc.value) is InputError
    assert str(exc.value) == (
        "target '4': coordinates [1000000000000000.0, 0.0, 0.0] mm are more than 100 km from "
        "the other targets; check the units and the row"
    )


def test_true_duplicates_are_still_named(chen):
    t, sc = chen
    p = t.points.copy()
    p[7] = p[2]
    with pytest.raises(DuplicateTargetsError) as exc:
        sldv.estimate_pose(sc, p, t.inputs, names=t.names)
    assert str(exc.value) == f"target '3' and target '8' have the same coordinates {p[2].tolist()}"


@pytest.mark.parametrize(
    "text, message",
    [
        ("name,x,y,z,vx,vy,x\nA,0,0,0,1,1,5\n", "column 'x' appears twice in the header"),
        ("name,x,y,z,vx,vy,VX\nA,0,0,0,1,1,5\n", "column 'vx' appears twice in the header"),
        ("name,name,x,y,z,vx,vy\nA,B,0,0,0,1,1\n", "column 'name' appears twice in the header"),
    ],
)
def test_repeated_target_columns(tmp_path, text, message):
    p = tmp_path / "t.csv"
    p.write_text("# c\n" + text)
    with pytest.raises(FileFormatError) as exc:
        sldv.read_targets(p)
    assert str(exc.value) == f"{p}:2: {message}"


@pytest.mark.parametrize(
    "text, message",
    [
        ("order,point_id,vx,vx\n0,a,1,1\n", "line 1: column 'vx' appears twice in the header"),
        ("order,point_id,vx,vy\n0,a,1,1\n0,b,2,2\n", "line 3: order 0 appears twice (also line 2)"),
    ],
)
def test_repeated_scan_list_columns_and_orders(tmp_path, text, message):
    from sldv_core.aiming import read_scan_list

    p = tmp_path / "s.csv"
    p.write_text(text)
    with pytest.raises(FileFormatError) as exc:
        read_scan_list(p)
    assert str(exc.value) == f"{p}, {message}"


@pytest.mark.parametrize(
    "kw, message",
    [
        (
            dict(method="chen-zhu-2016", initial_ranges=[2000.0] * 5),
            "initial_ranges must be one number or one per target (12); got shape (5,)",
        ),
        (
            dict(method="zeng-1996", initial_ranges=np.full((12, 2), 2000.0)),
            "initial_ranges must be one number or one per target (12); got shape (12, 2)",
        ),
        (
            dict(options=dict(input_sigma=[0.01, 0.01, 0.01])),
            "PoseOptions.input_sigma must be one number or one per axis (X, Y); got shape (3,)",
        ),
        (
            dict(options=dict(input_sigma=np.full((12, 2), 0.01))),
            "PoseOptions.input_sigma must be one number or one per axis (X, Y); got shape (12, 2)",
        ),
        (
            dict(options=dict(input_sigma=0.01), target_sigma_mm=[1.0] * 5),
            "target_sigma_mm must be a number, (n,) or (n, 3) with n = 12 targets; got shape (5,)",
        ),
    ],
)
def test_wrongly_shaped_options_are_shape_mismatches(chen, kw, message):
    t, sc = chen
    with pytest.raises(ShapeMismatchError) as exc:
        if "options" in kw:  # the options are checked when made: make them inside the raises
            kw = {**kw, "options": sldv.PoseOptions(**kw["options"])}
        sldv.estimate_pose(sc, t.points, t.inputs, **kw)
    assert str(exc.value) == message


def test_the_guide_and_hierarchy_agree_on_convergence_error():
    text = README.read_text()
    assert issubclass(sldv.exceptions.ConvergenceError, SLDVError)
    assert issubclass(sldv.exceptions.ConvergenceError, RuntimeError)
    assert not issubclass(sldv.exceptions.ConvergenceError, ValueError)
    assert (
        "a fit that does not converge raises `ConvergenceError`, an `SLDVError` that is a `RuntimeError`"
        in " ".join(text.split())
    )


# -- JSON carries what the text shows --------------------------------------------------------------
def test_json_carries_everything_the_text_shows(capsys, zeng):
    argv = ["pose", str(DATA / "zeng1996_table2_simulated.csv"), "--preset", "zeng-1996"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert main(argv + ["--format", "json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert f"condition number: {d['condition_number']:.3g}" in text
    assert f"rms residual: {d['rms_residual_input']:.4g} deg" in text
    five = next(t for t in d["targets"] if t["name"] == "5")
    assert five["outlier_sigma"] > 1e5 and f"{five['outlier_sigma']:7.2f}".strip() in text
    assert d["std"]["translation_mm"] and all(s > 0 for s in d["std"]["translation_mm"])
    assert d["scanner"] == {
        "preset": "zeng-1996",
        "separation_mm": pytest.approx(sldv.Scanner.from_preset("zeng-1996").separation_mm),
        "input_unit": "deg",
    }
    assert d["input_sigma"] > 0 and d["plausible"] is True


def test_json_of_reference_method_is_strict_json(capsys):
    assert (
        main(
            [
                "pose",
                str(DATA / "chen_zhu2016_table1.csv"),
                "--preset",
                "chen-zhu-2016",
                "--method",
                "chen-zhu-2016",
                "--format",
                "json",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "NaN" not in out and "Infinity" not in out
    d = json.loads(out)
    assert all(t["outlier_sigma"] is None for t in d["targets"]) and d["condition_number"] is None


# -- memory of the input checks --------------------------------------------------------------------
def test_input_checks_of_200000_targets_stay_small():
    rng = np.random.default_rng(8)
    n = 200_000
    p = rng.uniform(-1000, 1000, (n, 3))
    x = rng.uniform(-10, 10, (n, 2))
    tracemalloc.start()
    try:
        v.check_targets(p, x, None)
        peak = tracemalloc.get_traced_memory()[1]
        p[n - 1] = p[123]
        with pytest.raises(DuplicateTargetsError) as exc:
            v.check_targets(p, x, None)
        x[n - 2] = x[77]
        p[n - 1] = rng.uniform(-1000, 1000, 3)
        with pytest.raises(DuplicateTargetsError) as exc2:
            v.check_targets(p, x, None)
    finally:
        tracemalloc.stop()
    # the points alone are 4.8 MB; an n x n matrix would be 320 GB
    assert peak < 40e6, peak
    assert str(exc.value) == f"row 123 and row {n - 1} have the same coordinates {p[123].tolist()}"
    assert str(exc2.value).startswith(f"row 77 and row {n - 2} have the same scanner inputs")


# -- public names for plugins and between modules --------------------------------------------------
def test_public_validation_module_reexports_the_helpers():
    import sldv_core.validation as pub

    assert set(pub.__all__) >= {
        "as_points",
        "as_inputs",
        "as_array",
        "positive",
        "non_negative",
        "choice",
        "read_text",
        "output_file",
        "output_folder",
        "input_sigma",
    }
    for name in pub.__all__:
        assert getattr(pub, name) is getattr(v, name)
    with pytest.raises(ShapeMismatchError) as exc:
        pub.as_points(np.zeros((4, 2)), "vertices")
    assert str(exc.value) == "vertices must have shape (n, 3); got (4, 2)"


def test_unchecked_rays_are_rays_without_the_checks():
    sc = sldv.Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    x = np.random.default_rng(3).uniform(-10, 10, (50, 2))
    checked = sc.rays(x)
    for got in (sc.rays(x, check=False), sc.unchecked_rays(x)):
        np.testing.assert_array_equal(got[0], checked[0])
        np.testing.assert_array_equal(got[1], checked[1])
    with pytest.raises(sldv.exceptions.NonFiniteError):
        sc.rays([[np.nan, 0.0]])
    q = sc.points(x, np.full(50, 2000.0))
    np.testing.assert_allclose(sc.unchecked_inverse(q)[0], x, atol=1e-9)
    np.testing.assert_array_equal(sc.unchecked_inverse_jacobian(q), sc.inverse_jacobian(q))


def test_no_module_imports_another_modules_underscore_names():
    # house rule: inside sldv_core (and from the plugins) only public names cross module boundaries
    root = Path(__file__).resolve().parents[3]
    offenders = []
    for path in list((root / "sldv_core").rglob("*.py")) + list((root / "plugin").rglob("*.py")):
        text = path.read_text()
        for m in re.finditer(r"^from\s+(\.+[\w.]*|sldv_core[\w.]*)\s+import\s+\(?([\w\s,]+)\)?", text, re.M):
            names = [n.strip().split(" as ")[0] for n in m.group(2).replace("\n", " ").split(",") if n.strip()]
            if m.group(1).strip(".") == "" or m.group(1) == "sldv_core":
                continue  # `from . import _module`: a private module of the package, not a private name
            if "plugin" in path.parts and not m.group(1).startswith("sldv_core"):
                continue  # a plugin's own private names are its business; sldv_core's are not
            offenders += [
                f"{path.name}: {n} from {m.group(1)}" for n in names if n.startswith("_") and not n.startswith("__")
            ]
        for m in re.finditer(r"\b(scanner|sc|sc2|rig)\.(_[a-z]\w*)\(", text):
            if path.name != "scanner.py":
                offenders.append(f"{path.name}: {m.group(0)}")
    assert offenders == []


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 300), twins=st.integers(0, 3))
def test_tree_and_dense_duplicate_checks_agree(seed, n, twins):
    rng = np.random.default_rng(seed)
    p = np.round(rng.uniform(-1000, 1000, (n, 3)), 1)
    for _ in range(twins):
        i, j = rng.integers(0, n, 2)
        p[j] = p[i]
    got = []
    for dense_max in (0, 10**9):  # the KD-tree, then the n x n check
        old, v._DENSE_MAX = v._DENSE_MAX, dense_max
        try:
            got.append(v._first_close_pair(p, 1e-6, 2))
        finally:
            v._DENSE_MAX = old
    assert got[0] == got[1]
    if got[0] is not None:
        i, j = got[0]
        assert i < j and np.array_equal(p[i], p[j])


def test_a_whole_ml_pose_of_10000_targets_stays_small():
    from scipy.spatial.transform import Rotation

    n = 10_000
    sc = sldv.Scanner.from_preset("chen-zhu-2016")
    rng = np.random.default_rng(0)
    x = rng.uniform(-8, 8, (n, 2))
    R = Rotation.from_euler("zyx", [20, 5, -3], degrees=True)
    T = np.array([100.0, 200.0, 300.0])
    p = R.apply(sc.points(x, rng.uniform(1500, 3000, n))) + T
    x += 1e-4 * rng.standard_normal(x.shape)
    tracemalloc.start()
    try:
        res = sldv.estimate_pose(sc, p, x)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 150e6, peak  # measured 33 MB; the old input checks alone took 6.3 GB
    assert res.excluded == [] and res.plausible
    np.testing.assert_allclose(res.translation, T, atol=0.05)
