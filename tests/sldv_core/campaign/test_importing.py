"""Importing another instrument's readings: fused like scanned ones, against the simulated rig's truth."""

from __future__ import annotations

import numpy as np
import pytest
from readings_files import spectra_csv

from sldv_core.campaign import (
    BEAM_SCANNER_NAME,
    Campaign,
    ImportedReadings,
    coherence_summary,
    fuse_campaign,
    read_readings_csv,
)
from sldv_core.exceptions import InputError
from sldv_core.fusion import line_of_sight
from sldv_core.sim import SimulatedRig


def rig_campaign(n_points=40, seed=3):
    rig = SimulatedRig.default(seed=seed, n_points=n_points, ldv_sigma_mm_s=0.0)
    c = Campaign(point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    return rig, c


def directions_from(head_origin, points):
    d = head_origin - points
    return d / np.linalg.norm(d, axis=1)[:, None]


def test_three_heads_imported_with_directions_fuse_to_the_true_ods(tmp_path):
    # Beam directions through the true head positions, readings e . v of the rig's true ODS, no
    # noise: the fusion must give the true 3D velocity, which fails unless each direction is kept
    # exactly (the ideal scanner's inputs) and the sign convention is the fusion's.
    rig, c = rig_campaign()
    x = rig.measurement_points
    v = rig.velocity(x)
    for k, head in enumerate(rig.heads):
        e = directions_from(head.translation, x)
        los = np.einsum("ij,ij->i", e, v)
        p = spectra_csv(tmp_path / f"H{k}.csv", rig.point_ids, [rig.frequency_hz], los[:, None], e, ("ex", "ey", "ez"))
        summary = c.import_measurements(f"H{k}", read_readings_csv(p))
        assert summary.created and summary.n_points == len(x) and summary.n_lines == 1
        np.testing.assert_allclose(c.placements[f"H{k}"].pose.translation, head.translation, atol=1e-6)
        assert c.placements[f"H{k}"].scanner.name == BEAM_SCANNER_NAME
        # The stored inputs reproduce the recorded directions (docs/models.md section 4: e = -R u).
        stored = np.array([c.measurement(f"H{k}", pid).inputs for pid in rig.point_ids])
        np.testing.assert_allclose(
            line_of_sight(c.placements[f"H{k}"].scanner, c.placements[f"H{k}"].pose, stored), e, atol=1e-12
        )
        assert "head at" in summary.describe() and "from 40 beams" in summary.describe()
        assert coherence_summary(c, f"H{k}") == ""  # spectra carry no coherence
    result = fuse_campaign(c)
    assert result.fused.all()
    # A direct solve of a 3x3 system with condition < 100 on exact data: 1e-9 relative.
    np.testing.assert_allclose(result.velocity[:, :, 0], v, atol=1e-9 * np.abs(v).max())


def test_mixed_import_scanner_inputs_and_directions(tmp_path):
    rig, c = rig_campaign(n_points=20)
    x = rig.measurement_points
    v = rig.velocity(x)
    # Head 0 as a scan would have it: the rig's scanner, its true pose, the inputs that aim at each point.
    inputs, _ = rig.scanner.inverse(rig.heads[0].structure_to_head(x))
    e0 = line_of_sight(rig.scanner, rig.heads[0], inputs)
    r0 = ImportedReadings.from_arrays(
        rig.point_ids,
        [rig.frequency_hz],
        np.einsum("ij,ij->i", e0, v)[:, None] / 1000.0,
        inputs=inputs,
        velocity_unit="m/s",
    )
    with pytest.raises(
        InputError, match="placement P0 does not exist; readings with scanner inputs join a placement registered"
    ):
        c.import_measurements("P0", r0)
    c.import_measurements("P0", r0, scanner=rig.scanner)
    c.set_pose("P0", rig.heads[0])
    for k in (1, 2):
        e = directions_from(rig.heads[k].translation, x)
        r = ImportedReadings.from_arrays(
            rig.point_ids, [rig.frequency_hz], np.einsum("ij,ij->i", e, v)[:, None], directions=e
        )
        c.import_measurements(f"P{k}", r)
    result = fuse_campaign(c)
    np.testing.assert_allclose(result.velocity[:, :, 0], v, atol=1e-9 * np.abs(v).max())


def test_refusals_name_the_users_ids_and_store_nothing(tmp_path):
    rig, c = rig_campaign(n_points=12)
    x = rig.measurement_points
    e = directions_from(rig.heads[0].translation, x)
    ones = np.ones((len(x), 1))
    bad_ids = ImportedReadings.from_arrays(["nope", *rig.point_ids[1:]], [45.0], ones, directions=e)
    with pytest.raises(InputError, match=r"the campaign has no point nope \(1 of 12 in arrays \(mm/s\)\)"):
        c.import_measurements("H", bad_ids)
    flipped = e.copy()
    flipped[4] *= -1  # a beam from the other side of the plate
    with pytest.raises(InputError) as info:
        c.import_measurements("H", ImportedReadings.from_arrays(rig.point_ids, [45.0], ones, directions=flipped))
    assert f"point {rig.point_ids[4]} points away from the side of the surface" in str(info.value)
    aim = np.tile(rig.heads[0].translation, (len(x), 1))
    aim[7] += [60.0, 0.0, 0.0]  # recorded against another point's beam
    with pytest.raises(InputError) as info:
        c.import_measurements(
            "H", ImportedReadings.from_arrays(rig.point_ids, [45.0], ones, directions=directions_from(aim, x))
        )
    assert f"over it: point {rig.point_ids[7]}" in str(info.value)
    assert "\n" not in str(info.value)
    assert c.placements == {} and c.n_measurements == 0
    # Another frequency axis than an existing placement's is refused, or resampled when asked.
    c.import_measurements(
        "H", ImportedReadings.from_arrays(rig.point_ids, [40.0, 50.0], np.ones((12, 2)), directions=e)
    )
    e1 = directions_from(rig.heads[1].translation, x)
    lines = np.array([[40.0, 45.0, 50.0]]).repeat(12, 0) * (1 + 1j)
    other = ImportedReadings.from_arrays(rig.point_ids, [40.0, 45.0, 50.0], lines, directions=e1)
    with pytest.raises(InputError, match=r"frequency lines \(3, 40-50 Hz\) differ from placement H's \(2, 40-50 Hz\)"):
        c.import_measurements("H1", other)
    s = c.import_measurements("H1", other, resample=True)
    assert s.notes == ("resampled from 3 lines onto placement H's 2",)
    assert c.measurement("H1", rig.point_ids[0]).value.tolist() == [40 + 40j, 50 + 50j]


def test_noisy_beam_directions_give_each_head_within_1_mm_and_inside_its_stated_uncertainty():
    # A three-head simultaneous data set with beam directions only: every beam's direction is off
    # by 0.2 mrad per axis (0.3 mm across at 1.6 m, a calibrated 3D SLDV's order), and the LDV has
    # noise. The heads must come out within 1 mm of the truth, within 3.4 sigma of their stated covariance (chi2, 3 dof,
    # p = 0.999 is 16.3 on the squared Mahalanobis distance), and the fusion must work.
    rng = np.random.default_rng(21)
    rig = SimulatedRig.default(seed=6, n_points=150, ldv_sigma_mm_s=0.0)
    c = Campaign(point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    x, v = rig.measurement_points, rig.velocity(rig.measurement_points)
    for k, head in enumerate(rig.heads):
        e = directions_from(head.translation, x) + rng.normal(0, 2e-4, x.shape)
        e /= np.linalg.norm(e, axis=1)[:, None]
        los = np.einsum("ij,ij->i", directions_from(head.translation, x), v) + 0.05 * (
            rng.standard_normal(len(x)) + 1j * rng.standard_normal(len(x))
        )
        s = c.import_measurements(
            f"H{k}", ImportedReadings.from_arrays(rig.point_ids, [45.0], los[:, None], directions=e)
        )
        err = s.meeting.position - head.translation
        assert np.linalg.norm(err) < 1.0, err
        assert err @ np.linalg.solve(s.meeting.covariance, err) < 16.3
        assert s.meeting.over_tolerance == []
    result = fuse_campaign(c, ldv_sigma_mm_s=0.05)
    assert result.fused.all()
    # The fused ODS against the truth, point by point, in units of its own stated 1-sigma
    # (real parts): the normalised errors must look like standard normals (|z| < 4.5 everywhere).
    z = (result.velocity[:, :, 0].real - v.real) / np.sqrt(np.einsum("nii->ni", result.covariance))
    assert np.abs(z).max() < 4.5
