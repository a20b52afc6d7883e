"""The viewers say what `sldv fuse` found: the noise estimated from the residuals, and the beams that miss.

pv.read (its field data ``sldv_notes``, on the whole and on the points), the source of `sldv view` and
`sldv render` (sldv_vtk.campaign_fusion) and the ParaView campaign reader all carry the notes of
sldv_core.campaign.campaign_result.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import sldv_pyvista  # noqa: E402, F401  (pv.read of .sldv)
from sldv_core import Campaign, SimulatedRig, SLDVWarning, aim  # noqa: E402
from sldv_core.cli import main  # noqa: E402
from sldv_core.sim import look_at_pose  # noqa: E402
from sldv_vtk import campaign_fusion  # noqa: E402

PLUGIN_FILE = Path(__file__).resolve().parents[2] / "plugin" / "sldv_paraview" / "plugins" / "SLDVPlugin.py"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """4 heads at their true poses, no LDV noise given; P1's readings taken with P2's scan list; fused."""
    rig = SimulatedRig.default(seed=6, n_points=20)
    c0 = rig.measurement_points.mean(axis=0)
    rig = rig.with_heads(rig.heads + [look_at_pose(c0 + [300, 200, 1500], c0)])
    path = tmp_path_factory.mktemp("notes") / "run.sldv"
    rng = np.random.default_rng(2)
    with Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals) as c:
        for k, head in enumerate(rig.heads):
            pid = c.add_placement(rig.scanner, pose=head)
            src = 1 if k == 0 else k
            x = aim(rig.scanner, rig.heads[src], rig.measurement_points).inputs
            vals = np.stack([rig.measure_los(src, x, rng=rng) for _ in range(2)], axis=1)
            c.append_measurements(pid, rig.point_ids, vals, frequency_hz=[40.0, 41.0], inputs=x)
    assert main(["fuse", str(path), "--quiet"]) == 0
    return path


def _said(notes) -> tuple[bool, bool]:
    notes = list(notes)
    noise = any(n.startswith("LDV noise not given: estimated from the least squares residuals") for n in notes)
    beams = any(n.startswith("the beams of ") and "miss the points they are labelled with" in n for n in notes)
    return noise, beams


def test_pv_read_and_the_viewers_source_say_the_noise_was_estimated_and_name_the_beams(run):
    with pytest.warns(SLDVWarning) as warned:  # each note, at the caller's line
        mb = pv.read(run)
    assert _said(str(w.message).split(": ", 1)[1] for w in warned) == (True, True)
    assert _said(mb.field_data["sldv_notes"]) == (True, True)
    assert _said(mb["points"].field_data["sldv_notes"]) == (True, True)
    assert any("P1 " in n for n in mb.field_data["sldv_notes"])
    with Campaign.open(run, readonly=True) as c:
        shown = campaign_fusion(c)
    assert _said(shown.notes) == (True, True) and shown.ldv_noise == "estimated"


def test_the_paraview_campaign_reader_carries_the_same_notes(run):
    spec = importlib.util.spec_from_file_location("SLDVPlugin", PLUGIN_FILE)
    plugin = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plugin)
    reader = plugin.SLDVCampaignReader()
    reader.SetFileName(str(run))
    reader.Update()
    assert reader.last_error == ""
    points = reader.GetOutputDataObject(1)
    arr = points.GetFieldData().GetAbstractArray("sldv_notes")
    assert arr is not None
    assert _said(arr.GetValue(i) for i in range(arr.GetNumberOfValues())) == (True, True)
