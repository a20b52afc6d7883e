"""Readings from UFF 58 records written with pyuff: spectra, time series over a reference, beams from frames."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyuff")

from uffwriter import nodes_2411, systems_2420, write_uff  # noqa: E402

from sldv_core.campaign import Campaign, coherence_summary, fuse_campaign, read_readings_uff  # noqa: E402
from sldv_core.exceptions import FileFormatError, InputError  # noqa: E402
from sldv_core.sim import SimulatedRig  # noqa: E402


def record(node, x, data, *, func_type, ent="LDV", unit="mm/s"):
    complex_ = np.iscomplexobj(data)
    return dict(
        type=58,
        binary=0,
        func_type=func_type,
        rsp_node=int(node),
        rsp_dir=0,
        ref_node=0,
        ref_dir=0,
        id1="test",
        id2="NONE",
        id3="NONE",
        id4="NONE",
        id5="NONE",
        rsp_ent_name=ent,
        ref_ent_name="REF",
        ordinate_spec_data_type=11,
        ordinate_len_unit_exp=1,
        orddenom_spec_data_type=0,
        ordinate_axis_lab="velocity",
        ordinate_axis_units_lab=unit,
        abscissa_spec_data_type=18 if complex_ else 17,
        abscissa_axis_lab="frequency" if complex_ else "time",
        abscissa_axis_units_lab="Hz" if complex_ else "s",
        abscissa_spacing=1,
        data=data,
        x=np.asarray(x, dtype=float),
    )


def beams_csv(path, ids, e):
    path.write_text(
        "point_id,ex,ey,ez\n" + "".join(f"{p},{a!r},{b!r},{c!r}\n" for p, (a, b, c) in zip(ids, e.tolist()))
    )
    return path


@pytest.fixture(scope="module")
def rig():
    return SimulatedRig.default(seed=4, n_points=16, ldv_sigma_mm_s=0.0)


def truth(rig, k):
    x = rig.measurement_points
    d = rig.heads[k].translation - x
    e = d / np.linalg.norm(d, axis=1)[:, None]
    return e, np.einsum("ij,ij->i", e, rig.velocity(x))


def campaign_of(rig):
    return Campaign(point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)


def test_spectra_in_metres_per_second_with_beams_beside_fuse_to_the_true_ods(tmp_path, rig):
    c = campaign_of(rig)
    freq = np.array([rig.frequency_hz, rig.frequency_hz + 1.0])
    for k in range(3):
        e, los = truth(rig, k)
        data = np.outer(los, [1.0, 0.5]) / 1000.0  # m/s, as the records say
        recs = [record(int(p), freq, data[i], func_type=0, unit="m/s") for i, p in enumerate(rig.point_ids)]
        uff = write_uff(tmp_path / f"H{k}.uff", recs)
        r = read_readings_uff(uff, beams=beams_csv(tmp_path / f"H{k}.beams.csv", rig.point_ids, e))
        assert r.notes == () and "m/s" in r.source and r.coherence is None
        np.testing.assert_allclose(r.values[:, 0], los, rtol=1e-11)  # pyuff writes 58 with 12+ digits
        c.import_measurements(f"H{k}", r)
    result = fuse_campaign(c)
    v = rig.velocity(rig.measurement_points)
    np.testing.assert_allclose(result.velocity[:, :, 0], v, atol=1e-9 * np.abs(v).max())
    np.testing.assert_allclose(result.velocity[:, :, 1], 0.5 * v, atol=1e-9 * np.abs(v).max())


def test_beams_from_each_nodes_displacement_system(tmp_path, rig):
    # Each response node's displacement system (2411 field 3, defined by 2420) has +Z along its beam.
    e, los = truth(rig, 1)
    ids = [int(p) for p in rig.point_ids]
    systems = []
    for i, ez in enumerate(e):
        ex = np.cross([0.0, 1.0, 0.0], ez)
        ex /= np.linalg.norm(ex)
        systems.append((100 + i, 0, np.column_stack([ex, np.cross(ez, ex), ez]), [0.0, 0.0, 0.0]))
    uff = write_uff(
        tmp_path / "frames.unv",
        [
            systems_2420(systems),
            nodes_2411(ids, rig.measurement_points, disp_cs=[100 + i for i in range(len(ids))]),
            *[
                record(n, [rig.frequency_hz, rig.frequency_hz + 1], np.repeat(los[i], 2), func_type=0, unit="")
                for i, n in enumerate(ids)
            ],
        ],
    )
    r = read_readings_uff(uff)
    np.testing.assert_allclose(r.directions, e, atol=1e-12)
    assert r.notes == (f"{uff} states no velocity unit; mm/s was assumed (give the unit to say otherwise)",)
    c = campaign_of(rig)
    s = c.import_measurements("H1", r)
    assert "states no velocity unit" in s.describe()
    np.testing.assert_allclose(c.placements["H1"].pose.translation, rig.heads[1].translation, atol=1e-6)


def test_a_noisy_steady_sine_over_a_reference_gives_the_reading_within_its_uncertainty(tmp_path, rig):
    rng = np.random.default_rng(8)
    fs, n, sigma = 5000.0, 5000, 0.5
    t = np.arange(n) / fs
    e, los = truth(rig, 0)
    recs = []
    for i, p in enumerate(rig.point_ids):
        phase0 = rng.uniform(0, 2 * np.pi)  # each acquisition starts at another phase of the excitation
        ref = np.cos(2 * np.pi * rig.frequency_hz * t + phase0)
        resp = np.real(los[i] * np.exp(1j * (2 * np.pi * rig.frequency_hz * t + phase0))) + sigma * rng.standard_normal(
            n
        )
        recs += [record(999, t, ref, func_type=1, ent="REF"), record(int(p), t, resp, func_type=1)]
    uff = write_uff(tmp_path / "sine.uff", recs)
    r = read_readings_uff(
        uff, reference="REF", sine_hz=rig.frequency_hz, beams=beams_csv(tmp_path / "b.csv", rig.point_ids, e)
    )
    # The fit's standard error per quadrature is sigma * sqrt(2 / n): 4 of those on the modulus.
    assert np.all(np.abs(r.values[:, 0] - los) < 4 * sigma * np.sqrt(2 / n) * np.sqrt(2))
    assert "sine fit" in r.source and "relative to the reference" in r.source


def test_broadband_time_series_with_a_reference_give_h1_and_coherence(tmp_path, rig):
    # Each point answers a white-noise reference through a 2-tap filter a + b z^-1 whose response at
    # the line f0 is the point's true line-of-sight reading: H(f0) = a + b exp(-i theta) = los with
    # theta = 2 pi f0 / fs. Every record has its own reference (a roving test), so only H1 over it
    # makes the readings consistent.
    rng = np.random.default_rng(9)
    fs, n, f0, noise = 1024.0, 2**15, 64.0, 0.05
    t = np.arange(n) / fs
    e, los = truth(rig, 2)
    theta = 2 * np.pi * f0 / fs
    recs = []
    for i, p in enumerate(rig.point_ids):
        b = -los[i].imag / np.sin(theta)
        a = los[i].real - b * np.cos(theta)
        ref = rng.standard_normal(n)
        resp = a * ref + b * np.concatenate([[0.0], ref[:-1]]) + noise * rng.standard_normal(n)
        recs += [record(999, t, ref, func_type=1, ent="REF"), record(int(p), t, resp, func_type=1)]
    uff = write_uff(tmp_path / "h1.uff", recs)
    r = read_readings_uff(
        uff, reference="999", frequencies_hz=[f0], segment=1024, beams=beams_csv(tmp_path / "b.csv", rig.point_ids, e)
    )
    # H1's random error: |H| sqrt((1 - coh) / (2 coh n_avg)), here with 63 averages; 5 of those.
    coh = r.coherence[:, 0]
    bound = 5 * np.abs(los) * np.sqrt((1 - coh) / (2 * coh * 63)) + 1e-3
    assert np.all(np.abs(r.values[:, 0] - los) < bound)
    assert np.all(coh > 0.9)
    assert "H1 over the reference (per unit of it), Welch" in r.source
    c = campaign_of(rig)
    s = c.import_measurements("H2", r)
    assert "coherence with the reference: median" in s.describe()
    # Each reading keeps its coherence, line by line (rounded to 6 digits), and the summary reads them back.
    for i, p in enumerate(rig.point_ids):
        np.testing.assert_allclose(c.measurement("H2", p).meta["coherence"], r.coherence[i], atol=1e-6)
        assert c.measurement("H2", p).meta["import"] == "directions"
    assert coherence_summary(c, "H2") == s.notes[-1]


@pytest.mark.parametrize(
    "recs, kwargs, error, message",
    [
        ([], {}, FileFormatError, "no UFF dataset 58"),
        ("ref-missing", {"reference": "R9"}, InputError, "no reference channel 'R9'"),
        ("time", {"reference": "REF"}, InputError, "time series need the lines to estimate"),
        ("time", {"frequencies_hz": [10.0]}, InputError, "H1 of node 5 needs a reference channel"),
        ("real", {}, FileFormatError, "the record of node 5 is real and not a time series (function type 2)"),
        ("twice", {}, FileFormatError, "node 5 has more than one response record"),
        ("nobeam", {}, FileFormatError, "no beams: give a CSV of them"),
        ("ref-missing", {"velocity_unit": "in/s"}, InputError, "the records say their unit is mm/s, not in/s"),
    ],
)
def test_bad_uff_readings_are_refused_by_node(tmp_path, recs, kwargs, error, message):
    t = np.arange(64) / 64.0
    spec = record(5, [45.0, 46.0], np.array([1 + 1j, 1j]), func_type=0)
    files = {
        "ref-missing": [spec],
        "time": [
            record(5, t, np.sin(2 * np.pi * 10 * t), func_type=1),
            record(6, t, np.cos(t), func_type=1, ent="REF"),
        ],
        "real": [record(5, [45.0, 46.0], np.array([1.0, 2.0]), func_type=2)],
        "twice": [spec, spec],
        "nobeam": [spec],
    }
    if recs == []:
        uff = write_uff(tmp_path / "x.uff", [nodes_2411([1], [[0.0, 0, 0]])])
    else:
        uff = write_uff(tmp_path / "x.uff", files[recs])
    with pytest.raises(error) as info:
        read_readings_uff(uff, **kwargs)
    assert message in str(info.value)
    assert "\n" not in str(info.value)
