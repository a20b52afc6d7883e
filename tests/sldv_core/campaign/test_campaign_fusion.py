"""fuse_campaign: a stored campaign to the 3D ODS, streamed in blocks of lines."""

from __future__ import annotations

import numpy as np
import pytest

from sldv_core import Campaign, PoseOptions, SimulatedRig, aim, estimate_pose, fuse, fuse_campaign
from sldv_core.campaign import fusion_inputs
from sldv_core.exceptions import InputError

N_LINES = 7


def _campaign(path, *, n_heads=3, n_lines=N_LINES, seed=2, skip=None, sign=None):
    """A campaign on the simulated rig: registered poses, spectra of n_lines lines, known truth per line."""
    rig = SimulatedRig.default(seed=seed, n_points=40)
    rng = np.random.default_rng(seed)
    freq = 40.0 + np.arange(n_lines)
    scale = rng.standard_normal(n_lines) + 1j * rng.standard_normal(n_lines)  # the ODS times a factor per line
    truth = rig.velocity(rig.measurement_points)[:, :, None] * scale
    Campaign.create(
        path,
        point_ids=rig.point_ids,
        points=rig.measurement_points,
        normals=rig.normals,
        mesh=rig.mesh,
        meta={"ldv_sigma_mm_s": rig.ldv_sigma_mm_s},
    ).close()
    c = Campaign.open(path)
    for k in range(n_heads):
        ts = rig.register(k % len(rig.heads))
        res = estimate_pose(
            rig.scanner, ts.points, ts.inputs, names=ts.names, options=PoseOptions(input_sigma=rig.input_sigma)
        )
        s = 1 if sign is None else sign[k]
        pid = c.add_placement(rig.scanner, targets=ts, pose=res, true_pose=rig.heads[k % len(rig.heads)], ldv_sign=s)
        ar = aim(rig.scanner, res.pose, rig.measurement_points, normals=rig.normals, mesh=rig.mesh)
        head = rig.heads[k % len(rig.heads)]
        for i in np.flatnonzero(ar.ok):
            if skip is not None and (k, i) in skip:
                continue
            x = ar.inputs[i]
            o, d = rig.beams(head, x[None])
            los = -d[0] @ truth[i]  # e . v on every line
            noise = rng.standard_normal(n_lines) + 1j * rng.standard_normal(n_lines)
            c.append_measurement(
                pid, rig.point_ids[i], s * los + rig.ldv_sigma_mm_s * noise, frequency_hz=freq, inputs=x
            )
    return c, rig, truth, freq


def _reference(c, placement_ids=None, ldv_sigma_mm_s=None):
    """fuse() on the whole stack, built by hand from the stored placements."""
    pids = list(c.placements) if placement_ids is None else placement_ids
    values, inputs, freq = c.stack(placement_ids=pids)
    e, e_cov, measured, signs = fusion_inputs(c, pids, inputs)
    values = np.where(measured[:, :, None], values, np.nan)
    return fuse(e, values, ldv_sigma_mm_s=ldv_sigma_mm_s, e_cov=e_cov, sign=signs), freq


@pytest.mark.parametrize("lines_per_block", [1, 3, 256])
def test_blocks_give_exactly_the_fusion_of_the_whole_stack(tmp_path, lines_per_block):
    c, rig, truth, freq = _campaign(tmp_path / "run.sldv", skip={(1, 3), (2, 5)})
    seen = []
    res = fuse_campaign(c, lines_per_block=lines_per_block, progress=lambda k, n: seen.append((k, n)))
    ref, _ = _reference(c, ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    assert res.point_ids == c.point_ids and res.frequency_hz.tolist() == freq.tolist()
    assert res.velocity.shape == (40, 3, N_LINES)
    np.testing.assert_array_equal(res.fused, ref.fused)
    np.testing.assert_allclose(res.velocity, ref.velocity, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.covariance, ref.covariance, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(res.covariance_imag, ref.covariance_imag, rtol=1e-10, atol=1e-14)
    assert seen[-1][0] == N_LINES and len(seen) == -(-N_LINES // lines_per_block)
    # the two points one head missed are seen by 2 of 3 heads
    for i in (3, 5):
        assert not res.fused[i] and res.reason[i] == "seen by 2 of 3 heads (need 3)"
    c.close()


def test_the_fused_ods_matches_the_truth_within_its_uncertainty(tmp_path):
    c, rig, truth, _ = _campaign(tmp_path / "run.sldv", n_heads=3)
    res = fuse_campaign(c)
    ok = res.fused
    assert ok.sum() >= 30
    err = res.velocity[ok] - truth[ok]
    sd = np.sqrt(np.einsum("pii->pi", res.covariance[ok]))
    # real-part errors in units of their standard deviation: about unit spread, no gross outliers
    z = err.real / sd[:, :, None]
    assert 0.5 < np.sqrt(np.mean(z**2)) < 2.0 and np.abs(z).max() < 6.0
    c.close()


def test_ldv_signs_come_from_the_placements(tmp_path):
    c, rig, truth, _ = _campaign(tmp_path / "run.sldv", sign=[1, -1, 1])
    res = fuse_campaign(c, ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    assert res.sign.tolist() == [1.0, -1.0, 1.0]
    ok = res.fused
    assert np.abs(res.velocity[ok] - truth[ok]).max() < 2.0  # mm/s; with a wrong sign errors are ~100
    c.close()


def test_a_subset_of_placements_and_min_heads(tmp_path):
    c, rig, truth, _ = _campaign(tmp_path / "run.sldv", n_heads=4)
    res = fuse_campaign(c, placement_ids=["P1", "P2", "P4"])
    ref, _ = _reference(c, placement_ids=["P1", "P2", "P4"], ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    np.testing.assert_allclose(res.velocity, ref.velocity, rtol=1e-12, atol=1e-12)
    four = fuse_campaign(c, min_heads=4)
    assert four.fused.sum() > 0 and np.all(four.n_heads[four.fused] == 4)
    assert all(r == "seen by 3 of 4 heads (need 4)" for r, n in zip(four.reason, four.n_heads) if n == 3)
    c.close()


def test_bad_requests_say_what_is_wrong(tmp_path):
    c, rig, _, _ = _campaign(tmp_path / "run.sldv", n_heads=2)
    with pytest.raises(InputError, match=r"^fusion needs at least 3 placements; the campaign has 2 \(P1, P2\)$"):
        fuse_campaign(c)
    with pytest.raises(InputError, match=r"^no placement 'P9' in this campaign \(placements: P1, P2\)$"):
        fuse_campaign(c, placement_ids=["P1", "P2", "P9"])
    with pytest.raises(InputError, match=r"^lines_per_block must be a positive integer; got 0$"):
        fuse_campaign(c, lines_per_block=0)
    with pytest.raises(InputError, match=r"^min_heads must be an integer >= 3; got 2$"):
        fuse_campaign(c, min_heads=2)
    c.add_placement(rig.scanner)  # no pose
    with pytest.raises(InputError, match=r"^placement 'P3' has no estimated pose; register it first$"):
        fuse_campaign(c)
    c.close()
    Campaign.create(tmp_path / "empty.sldv", point_ids=["1"], points=[[0, 0, 0]]).close()
    empty = Campaign.open(tmp_path / "empty.sldv")
    for k in range(3):
        empty.add_placement(rig.scanner, pose=rig.heads[k])
    with pytest.raises(InputError, match="no measurements"):
        fuse_campaign(empty)
    empty.close()


def test_stored_result_reads_back_the_same(tmp_path):
    from sldv_core.campaign import load_fusion, ods_csv
    from sldv_core.exceptions import ReadOnlyCampaignError

    path = tmp_path / "run.sldv"
    c, rig, truth, freq = _campaign(path, skip={(0, 7)})
    with pytest.raises(InputError, match=r"^no fused result in .*run\.sldv; run `sldv fuse`"):
        load_fusion(c)
    res = c.store_fusion(fuse_campaign(c, lines_per_block=3))
    c.close()
    with Campaign.open(path, readonly=True) as ro:
        back = load_fusion(ro)
        np.testing.assert_array_equal(back.velocity, res.velocity)
        np.testing.assert_array_equal(back.fused, res.fused)
        np.testing.assert_allclose(back.covariance, res.covariance, rtol=1e-12)
        np.testing.assert_allclose(back.covariance_imag, res.covariance_imag, rtol=1e-12)
        assert back.reason == res.reason and back.sign.tolist() == res.sign.tolist()
        assert back.point_ids == res.point_ids and back.frequency_hz.tolist() == freq.tolist()
        one = load_fusion(ro, lines=slice(2, 3))
        np.testing.assert_array_equal(one.velocity, res.velocity[:, :, 2:3])
        np.testing.assert_allclose(one.covariance, res.line_covariance(2)[0], rtol=1e-12)
        with pytest.raises(ReadOnlyCampaignError, match="read-only"):
            ro.store_fusion(fuse_campaign(ro))  # fusing only reads; storing is refused
        text = ods_csv(ro, back).splitlines()
    assert text[1].startswith("point_id,x_mm,y_mm,z_mm,frequency_hz,vx_re")
    assert len(text) == 2 + 40 * N_LINES
    row = text[2 + 7 * N_LINES].split(",")  # point 7 was not fused: no velocity, fused 0
    assert row[0] == c.point_ids[7] and row[5:11] == [""] * 6 and row[-1] == "0"
    row = text[2].split(",")
    assert float(row[5]) == res.velocity[0, 0, 0].real and float(row[10]) == res.velocity[0, 2, 0].imag


def test_a_streamed_fusion_leaves_the_velocity_in_the_file(tmp_path):
    from sldv_core.campaign import fuse_campaign_blocks, load_fusion

    path = tmp_path / "run.sldv"
    c, rig, truth, _ = _campaign(path)
    lean = c.store_fusion(fuse_campaign_blocks(c, lines_per_block=2))
    assert lean.velocity is None and lean.summary().startswith("fused: ")
    full = load_fusion(c)
    ok = full.fused
    assert np.abs(full.velocity[ok] - truth[ok]).max() < 3.0
    np.testing.assert_allclose(lean.covariance, full.covariance, rtol=1e-12)
    with pytest.raises(InputError, match=r"^this result's velocity is not in memory"):
        c.store_fusion(lean)  # nothing to store: the velocity of a streamed fusion is in the file only
    c.close()


@pytest.mark.parametrize("bound", [True, False])
def test_a_stored_lean_fusion_is_bit_exact_block_by_block(tmp_path, bound):
    # A streamed fusion fuses every block into one of two reused arrays before storing it: each
    # stored block must still be its own lines (none overwritten by a later block).
    from sldv_core.campaign import fuse_campaign_blocks, load_fusion

    c, _, _, _ = _campaign(tmp_path / "run.sldv", n_lines=11)
    if not bound:
        c = Campaign.load(tmp_path / "run.sldv")
    full = fuse_campaign(c, lines_per_block=4)
    c.store_fusion(fuse_campaign_blocks(c, lines_per_block=4))
    back = load_fusion(c)
    assert back.velocity.tobytes() == full.velocity.tobytes()
    assert len(set(back.velocity[0, 0].tolist())) == 11  # every line its own number
    c.close()


def test_a_slow_background_write_still_stores_each_block_s_own_lines(tmp_path, monkeypatch):
    # The lean fusion fuses each block over its readings and stores it on a background thread while
    # the next block is read into a second array. Slowed down, the writer still lags behind the reader:
    # a block whose array were reused too early would be stored with a later block's numbers.
    import time

    from sldv_core.campaign import _store as _campaign_store
    from sldv_core.campaign import fuse_campaign_blocks, load_fusion

    c, _, _, _ = _campaign(tmp_path / "run.sldv", n_lines=11, skip={(1, 3), (2, 5)})
    full = fuse_campaign(c, lines_per_block=2)
    encode = _campaign_store.encode_array_buffer

    def slow(a):
        time.sleep(0.05)
        return encode(a)

    monkeypatch.setattr(_campaign_store, "encode_array_buffer", slow)
    seen = []
    lean = c.store_fusion(fuse_campaign_blocks(c, lines_per_block=2), progress=lambda k, n: seen.append(k))
    assert seen == [2, 4, 6, 8, 10, 11] and lean.velocity is None
    back = load_fusion(c)
    assert back.velocity.tobytes() == full.velocity.tobytes()
    np.testing.assert_array_equal(lean.covariance, full.covariance)
    c.close()


def test_a_stored_fusion_older_than_its_inputs_says_so(tmp_path, capsys):
    from sldv_core.campaign import stale_fusion
    from sldv_core.cli import main as sldv

    path = tmp_path / "run.sldv"
    c, rig, _, freq = _campaign(path, skip={(1, 3)})
    c.store_fusion(fuse_campaign(c))
    assert stale_fusion(c) == ""
    assert stale_fusion(Campaign.load(path)) == ""  # a campaign in memory cannot tell: ""
    n = c.n_measurements
    c.append_measurement("P2", rig.point_ids[3], np.ones(len(freq)) * 1j, frequency_hz=freq)  # the skipped one
    want = (
        f"the stored fusion is out of date: measurements or poses of P1, P2, P3 changed since it was made "
        f"({n + 1} measurements now, {n} then); run `sldv fuse` again"
    )
    assert stale_fusion(c) == want
    assert sldv(["info", str(path)]) == 0 and f"note: {want}\n" in capsys.readouterr().out
    assert sldv(["export", str(path), "--csv", str(tmp_path / "o.csv"), "--quiet"]) == 0
    assert capsys.readouterr().err == f"sldv export: note: {want}\n"  # exported all the same
    c.store_fusion(fuse_campaign(c))
    assert stale_fusion(c) == ""
    c.append_measurement("P2", rig.point_ids[3], np.ones(len(freq)) * 2j, frequency_hz=freq, replace=True)
    assert "(%d measurements now, %d then)" % (n + 1, n + 1) in stale_fusion(c)  # replaced: same count
    c.store_fusion(fuse_campaign(c))
    c.set_pose("P1", c.placements["P1"].pose)  # set again: the poses may differ
    assert stale_fusion(c).startswith("the stored fusion is out of date")
    c.store_fusion(fuse_campaign(c, placement_ids=["P1", "P2", "P3"]))
    assert stale_fusion(c) == ""
    c.close()
