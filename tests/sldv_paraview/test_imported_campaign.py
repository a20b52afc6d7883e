"""A campaign whose placements were imported with beam directions opens in ParaView like a scanned one."""

from __future__ import annotations

import numpy as np

from sldv_core import Campaign, SimulatedRig
from sldv_core.campaign import ImportedReadings, fuse_campaign

# pvbatch (numpy 1.24) against the venv: a direct 3x3 solve in two builds, as in test_plugin_pvbatch.py.
FUSION_RTOL = 1e-9


def test_the_campaign_reader_shows_the_fused_ods_of_imported_placements(run_checks, tmp_path):
    rig = SimulatedRig.default(seed=7, n_points=30, ldv_sigma_mm_s=0.0)
    path = tmp_path / "imported.sldv"
    x, v = rig.measurement_points, rig.velocity(rig.measurement_points)
    with Campaign.create(
        path, mesh=rig.mesh, point_ids=rig.point_ids, points=x, normals=rig.normals, meta={"ldv_sigma_mm_s": 0.05}
    ) as c:
        for k, head in enumerate(rig.heads):
            d = head.translation - x
            e = d / np.linalg.norm(d, axis=1)[:, None]
            los = np.einsum("ij,ij->i", e, v)[:, None]
            c.import_measurements(f"H{k}", ImportedReadings.from_arrays(rig.point_ids, [45.0], los, directions=e))
        c.store_fusion(fuse_campaign(c))
    out, _ = run_checks("campaign", path)
    pts = out["points"]
    assert pts["sldv_error"] is None and pts["n_points"] == 30
    assert pts["placement_id"] == ["H0", "H1", "H2"]
    tol = dict(rtol=FUSION_RTOL, atol=FUSION_RTOL * np.abs(v).max())
    np.testing.assert_allclose(np.array(pts["arrays"]["velocity_real"]), v.real, **tol)
    np.testing.assert_allclose(np.array(pts["arrays"]["velocity_imag"]), v.imag, **tol)
