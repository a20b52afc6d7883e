"""Fusing and storing are two jobs: fuse_campaign only reads; Campaign.store_fusion and load_fusion round-trip."""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest

from sldv_core import Campaign, SimulatedRig, aim, fuse, fuse_campaign, load_fusion, stale_fusion
from sldv_core.campaign import FusionBlocks, fuse_campaign_blocks
from sldv_core.exceptions import InputError, ReadOnlyCampaignError

N_LINES = 5


def _campaign(path, *, n_points=16, seed=3):
    """A bound campaign of the simulated rig: three true poses, N_LINES spectral lines, noise, one point unseen."""
    rig = SimulatedRig.default(seed=seed, n_points=n_points)
    rng = np.random.default_rng(seed)
    freq = 30.0 + np.arange(N_LINES)
    scale = rng.standard_normal(N_LINES) + 1j * rng.standard_normal(N_LINES)
    c = Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    for k, head in enumerate(rig.heads):
        pid = c.add_placement(rig.scanner, pose=head)
        x = aim(rig.scanner, head, rig.measurement_points).inputs
        values = rig.measure_los(k, x)[:, None] * scale + 0.01 * rng.standard_normal((n_points, N_LINES))
        keep = slice(1, None) if k == 0 else slice(None)  # point 0 seen by two heads only: not fused
        c.append_measurements(pid, rig.point_ids[keep], values[keep], frequency_hz=freq, inputs=x[keep])
    return c, rig


def _fingerprint(path) -> tuple:
    st = os.stat(path)
    return hashlib.sha256(path.read_bytes()).hexdigest(), st.st_mtime_ns, st.st_size


def _assert_same(a, b):
    assert a.velocity.tobytes() == b.velocity.tobytes()
    for name in ("condition", "fused", "n_heads", "sign"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-12, equal_nan=True)
    np.testing.assert_allclose(a.covariance_imag, b.covariance_imag, rtol=1e-12, equal_nan=True)
    assert a.reason == b.reason and a.point_ids == b.point_ids and a.placement_ids == b.placement_ids
    assert a.frequency_hz.tolist() == b.frequency_hz.tolist() and a.info == b.info


@pytest.mark.parametrize("bound", [True, False])
def test_store_fusion_then_load_fusion_gives_the_same_result(tmp_path, bound):
    c, _ = _campaign(tmp_path / "run.sldv")
    if not bound:
        c.close()
        c = Campaign.load(tmp_path / "run.sldv")
    res = fuse_campaign(c, ldv_sigma_mm_s=0.01, lines_per_block=2)
    assert res.placement_ids == ["P1", "P2", "P3"] and not res.fused[0] and res.fused[1:].all()
    assert c.store_fusion(res) is res
    back = c.load_fusion()
    _assert_same(back, res)
    _assert_same(load_fusion(c), res)  # the top-level name is the same call
    one = c.load_fusion(lines=slice(3, 4))
    assert one.velocity.tobytes() == res.velocity[:, :, 3:4].tobytes()
    np.testing.assert_allclose(one.covariance, res.line_covariance(3)[0], rtol=1e-12, equal_nan=True)
    where = tmp_path / "copy.sldv"
    c.save(where)  # a stored fusion travels with the file, in memory or bound
    _assert_same(Campaign.load(where).load_fusion(), res)
    c.close()


def test_a_loaded_result_stores_again_unchanged_and_keeps_its_stamp(tmp_path):
    c, rig = _campaign(tmp_path / "run.sldv")
    first = c.store_fusion(fuse_campaign(c))
    assert first.info["inputs_stamp"]["n_measurements"] == 3 * 16 - 1
    c.append_measurement("P1", rig.point_ids[0], np.ones(N_LINES) * 1j, frequency_hz=30.0 + np.arange(N_LINES))
    stale = stale_fusion(c)
    assert stale.startswith("the stored fusion is out of date")
    c.store_fusion(c.load_fusion())  # a copy of the old result is just as old: still stale
    assert stale_fusion(c) == stale
    _assert_same(c.load_fusion(), first)
    c.close()


def test_fusing_writes_nothing(tmp_path):
    path = tmp_path / "run.sldv"
    c, _ = _campaign(path)
    c.store_fusion(fuse_campaign(c))
    c.close()
    before = _fingerprint(path)
    with Campaign.open(path) as rw:  # a campaign that may write still only reads while fusing
        res = fuse_campaign(rw, lines_per_block=2)
        blocks = fuse_campaign_blocks(rw, lines_per_block=2)
        got = [(sl, vel.copy()) for sl, vel in blocks]
        assert [sl for sl, _ in got] == [slice(0, 2), slice(2, 4), slice(4, 5)]
        assert np.concatenate([v for _, v in got], axis=2).tobytes() == res.velocity.tobytes()
    assert _fingerprint(path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.sldv"]  # no journal, no temporary file


def test_a_read_only_campaign_fuses_but_refuses_to_store(tmp_path):
    path = tmp_path / "run.sldv"
    c, _ = _campaign(path)
    stored = c.store_fusion(fuse_campaign(c, max_condition=50.0))
    c.close()
    before = _fingerprint(path)
    with Campaign.open(path, readonly=True) as ro:
        res = fuse_campaign(ro)  # fusing only reads
        assert res.velocity.shape == (16, 3, N_LINES) and res.max_condition == 100.0
        with pytest.raises(ReadOnlyCampaignError, match=r"campaign opened read-only$"):
            ro.store_fusion(res)
        seen = []
        with pytest.raises(ReadOnlyCampaignError, match=r"campaign opened read-only$"):
            ro.store_fusion(fuse_campaign_blocks(ro), progress=lambda k, n: seen.append(k))
        assert seen == []  # refused before any block was fused
        assert ro.load_fusion().max_condition == stored.max_condition == 50.0  # the stored one stays
    assert _fingerprint(path) == before


def test_an_interrupted_streamed_store_keeps_the_earlier_result(tmp_path):
    c, _ = _campaign(tmp_path / "run.sldv")
    earlier = c.store_fusion(fuse_campaign(c, max_condition=50.0))

    def stop(k, n):
        if k >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        c.store_fusion(fuse_campaign_blocks(c, lines_per_block=1), progress=stop)
    _assert_same(c.load_fusion(), earlier)
    streamed = c.store_fusion(fuse_campaign_blocks(c, lines_per_block=2))
    assert streamed.velocity is None and streamed.info["max_condition"] == 100.0
    assert c.load_fusion().velocity.tobytes() == fuse_campaign(c, lines_per_block=2).velocity.tobytes()
    c.close()


def test_store_fusion_refuses_what_is_not_a_campaign_s_fusion(tmp_path):
    c, _ = _campaign(tmp_path / "run.sldv")
    e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]])
    with pytest.raises(InputError, match=r"^store_fusion needs a campaign's fusion"):
        c.store_fusion(fuse(e, [[1.0, 2.0, 3.0]]))
    with pytest.raises(InputError, match=r"^store_fusion needs a FusionResult or FusionBlocks; got dict$"):
        c.store_fusion({"velocity": 1})
    lean = c.store_fusion(fuse_campaign_blocks(c))
    with pytest.raises(InputError, match=r"^this result's velocity is not in memory"):
        c.store_fusion(lean)
    blocks = fuse_campaign_blocks(c)
    assert isinstance(blocks, FusionBlocks) and blocks.n_lines == N_LINES
    with pytest.raises(InputError, match=r"^the fusion has not started"):
        blocks.result()  # nothing fused yet
    c.close()
    with pytest.raises(InputError, match=r"^no fused result; run `sldv fuse` \(or Campaign.store_fusion\) first$"):
        Campaign().load_fusion()
