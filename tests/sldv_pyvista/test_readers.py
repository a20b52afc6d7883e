"""pv.read / pv.get_reader of campaigns and universal files: pyvista reader classes with strict options."""

from __future__ import annotations

import configparser
import warnings
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from sldv_core import Campaign, FileFormatError, InputError, SLDVWarning, read_geometry
from sldv_pyvista.readers import (
    CampaignReader,
    UniversalFileReader,
    UnknownOptionError,
    read_campaign,
    read_universal,
)

ROOT = Path(__file__).resolve().parents[2]
UFF = ROOT / "tests" / "data" / "uff"
BEAM = UFF / "beam_2411_2412_groups.uff"  # its numbers, 0 to 200, declared as metres: 200 m long


@pytest.fixture(scope="module")
def unfused_campaign(tmp_path_factory) -> Path:
    """A campaign of 12 points, 3 heads, measured and never fused (``sldv fuse``): read fuses in memory."""
    from sldv_core import SimulatedRig, aim

    path = tmp_path_factory.mktemp("unfused") / "run.sldv"
    rig = SimulatedRig.default(seed=1, n_points=12)
    c = Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points)
    for k, head in enumerate(rig.heads):
        pid = c.add_placement(rig.scanner, pose=head)
        for point, x in zip(rig.point_ids, aim(rig.scanner, head, rig.measurement_points).inputs):
            c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[45.0], inputs=x)
    c.close()
    return path


# ------------------------------------------------------------------ registration
def test_the_readers_are_registered_as_reader_classes():
    got = {r.extension: r for r in pv.registered_readers() if r.extension in (".sldv", ".unv", ".uff")}
    hint = "the installed metadata predates setup.cfg: reinstall (pip install -e .)"
    assert got[".sldv"].handler is CampaignReader and got[".sldv"].reader_class, hint
    assert got[".unv"].handler is got[".uff"].handler is UniversalFileReader, hint
    assert not any(r.override for r in got.values())


def test_setup_cfg_declares_the_reader_classes():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    lines = {ln.strip() for ln in cfg["options.entry_points"]["pyvista.readers"].splitlines() if ln.strip()}
    assert lines == {
        ".sldv = sldv_pyvista.readers:CampaignReader",
        ".unv = sldv_pyvista.readers:UniversalFileReader",
        ".uff = sldv_pyvista.readers:UniversalFileReader",
    }


# ------------------------------------------------------------------ campaigns
def test_get_reader_gives_a_campaign_reader_whose_options_are_read(unfused_campaign):
    reader = pv.get_reader(unfused_campaign)
    assert isinstance(reader, CampaignReader) and isinstance(reader, pv.BaseReader)
    assert (reader.fuse, reader.line, reader.phase_deg) == (True, 0, 0.0)
    reader.fuse = False
    with warnings.catch_warnings():
        warnings.simplefilter("error", SLDVWarning)  # not fused: no fusion notes to warn about
        mb = reader.read()
    assert mb.keys() == ["structure", "points", "heads", "lines_of_sight"]
    assert "velocity_real" not in mb["points"].point_data
    assert mb.field_data["fusion_note"][0] == "not fused: fuse=False"


def test_the_phase_keyword_turns_the_displacement(unfused_campaign):
    # Re(v exp(i phase)): at 90 degrees the displacement is -Im(v)
    with pytest.warns(SLDVWarning):
        at0 = pv.read(unfused_campaign)["points"]
    with pytest.warns(SLDVWarning):
        at90 = pv.read(unfused_campaign, phase_deg=90.0)["points"]
    fused = at0["fused"] == 1
    assert fused.sum() == 12
    np.testing.assert_allclose(at0["ods_displacement"][fused], at0["velocity_real"][fused], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(at90["ods_displacement"][fused], -at0["velocity_imag"][fused], rtol=1e-9, atol=1e-9)
    assert np.abs(at0["velocity_imag"][fused]).max() > 0  # the check above is not 0 == 0


def test_the_fusion_notes_are_warned_at_the_callers_line(unfused_campaign):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mb = pv.read(unfused_campaign)
    ours = [w for w in caught if issubclass(w.category, SLDVWarning)]
    assert [str(w.message) for w in ours] == [f"{unfused_campaign}: {n}" for n in mb.field_data["sldv_notes"]]
    assert {w.filename for w in ours} == {__file__}  # not a line inside pyvista or the plugin


@pytest.mark.parametrize(
    "keyword, value",
    [("phase", 90.0), ("lin", 0), ("fused", True), ("units", "m")],  # units: a UFF option, not a campaign's
)
def test_an_unknown_keyword_is_a_type_error_that_names_it(unfused_campaign, keyword, value):
    with pytest.raises(
        TypeError, match=rf"CampaignReader has no option '{keyword}'; its options are fuse, line, phase_deg"
    ):
        pv.read(unfused_campaign, **{keyword: value})


def test_a_bad_option_value_is_the_cores_one_line_error(unfused_campaign):
    with pytest.raises(InputError, match="^fuse must be True or False; got 'no'$"):
        pv.read(unfused_campaign, fuse="no")
    with pytest.raises(InputError, match="^line 3 does not exist: the fusion result has 1 lines$"):
        pv.read(unfused_campaign, line=3)
    with pytest.raises(InputError, match="^phase_deg must be a number; got 'x'$"):
        pv.read(unfused_campaign, phase_deg="x")


def test_the_function_takes_the_same_options_and_refuses_others(unfused_campaign):
    with pytest.raises(TypeError, match="phase"):
        read_campaign(unfused_campaign, phase=90.0)
    mb = read_campaign(unfused_campaign, fuse=False)
    assert mb["points"].n_points == 12


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("garbage.sldv", b"garbage", r"garbage\.sldv: not an sldv campaign file \(not an SQLite database"),
        ("empty.sldv", b"", r"empty\.sldv: "),
        ("folder.sldv", None, r"folder\.sldv: is a directory, not a campaign file"),
    ],
)
def test_a_bad_campaign_file_is_a_file_format_error(tmp_path, name, content, message):
    path = tmp_path / name
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(FileFormatError, match=message) as err:
        pv.read(path)
    assert "\n" not in str(err.value)


# ------------------------------------------------------------------ universal files
def test_a_uff_reads_as_the_cores_geometry_and_the_units_keyword_scales_it():
    pytest.importorskip("pyuff")
    g = read_geometry(BEAM)
    poly = pv.read(BEAM)
    assert isinstance(poly, pv.PolyData)
    np.testing.assert_array_equal(poly.points, g.nodes)
    np.testing.assert_array_equal(poly.point_data["node_id"], g.node_ids)
    # read as the file declares (metres): 200 m long, and the notes say it is implausible
    assert poly.bounds.x_max == pytest.approx(200_000.0)
    assert "implausibly large" in poly.field_data["sldv_notes"][0]
    in_mm = pv.read(BEAM, units="mm")
    assert in_mm.bounds.x_max == pytest.approx(200.0)
    np.testing.assert_allclose(pv.read(BEAM, units="in").points, in_mm.points * 25.4)
    assert "sldv_notes" not in in_mm.field_data  # a plausible size: nothing to say


def test_get_reader_gives_a_universal_file_reader():
    pytest.importorskip("pyuff")
    reader = pv.get_reader(BEAM)
    assert isinstance(reader, UniversalFileReader)
    assert (reader.units, reader.node_frames) == (None, "part")
    reader.units = "mm"
    assert reader.read().bounds.x_max == pytest.approx(200.0)


def test_a_misspelt_uff_keyword_is_named_and_a_bad_value_is_the_cores_error():
    pytest.importorskip("pyuff")
    with pytest.raises(TypeError, match="UniversalFileReader has no option 'unit'; its options are units, node_frames"):
        pv.read(BEAM, unit="mm")
    with pytest.raises(InputError, match="^unknown units 'furlong'; choose one of mm, m, in$"):
        pv.read(BEAM, units="furlong")


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("empty.uff", b"", r"empty\.uff: the file is empty"),
        ("notes.unv", b"garbage\n", r"notes\.unv: no UFF datasets found \(empty or not a UFF file\)"),
    ],
)
def test_a_bad_universal_file_is_a_file_format_error(tmp_path, name, content, message):
    pytest.importorskip("pyuff")
    (tmp_path / name).write_bytes(content)
    with pytest.raises(FileFormatError, match=message):
        pv.read(tmp_path / name)


# ------------------------------------------------------------------ the reader objects
@pytest.mark.parametrize(
    "reader, function",
    [(CampaignReader, read_campaign), (UniversalFileReader, read_universal)],
)
def test_a_readers_options_are_its_functions_keywords(reader, function):
    import inspect

    keywords = {n: p.default for n, p in inspect.signature(function).parameters.items() if p.kind is p.KEYWORD_ONLY}
    properties = {n for n, v in vars(reader).items() if isinstance(v, property)}
    assert properties == set(keywords)
    assert reader._class_reader.defaults == keywords
    assert str(inspect.signature(reader)) == "(path: 'str | PathLike[str]')"


def test_an_unknown_attribute_keeps_hasattr_false_and_is_both_errors(unfused_campaign):
    reader = CampaignReader(unfused_campaign)
    assert not hasattr(reader, "phase")
    with pytest.raises(UnknownOptionError) as err:
        reader.phase  # noqa: B018
    assert isinstance(err.value, TypeError) and isinstance(err.value, AttributeError)
    with pytest.raises(AttributeError):  # pyvista's frozen attributes: no new ones by assignment either
        reader.phase = 90.0
