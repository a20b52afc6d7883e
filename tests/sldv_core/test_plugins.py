"""Renderer discovery through entry points, and how ``sldv demo`` copes without or with a broken renderer.

The lookup logic is tested against a substituted list of real
``importlib.metadata.EntryPoint`` objects (the installed metadata is whatever
this interpreter has); the real plugin through the real entry point is tested
in tests/sldv_pyvista.
"""

from __future__ import annotations

import importlib.metadata
import json
import os

import pytest

from sldv_core import plugins as _plugins
from sldv_core.cli import demo
from sldv_core.plugins import RENDERER_GROUP, load_renderer, renderer_names


def _ep(name: str, value: str) -> importlib.metadata.EntryPoint:
    return importlib.metadata.EntryPoint(name=name, value=value, group=RENDERER_GROUP)


@pytest.fixture
def installed(monkeypatch):
    """Make ``importlib.metadata.entry_points(group=...)`` answer with the given entry points."""
    seen = []

    def use(*eps):
        def entry_points(**kw):
            seen.append(kw)
            return [ep for ep in eps if ep.group == kw.get("group")]

        monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
        return seen

    return use


def test_load_renderer_finds_by_name_in_the_group(installed):
    seen = installed(
        _ep("json", "json:dumps"),
        _ep("pyvista", "os.path:join"),
        importlib.metadata.EntryPoint(name="pyvista", value="json:loads", group="other.group"),
    )
    assert load_renderer("pyvista") is os.path.join
    assert load_renderer("json") is json.dumps
    assert load_renderer("missing") is None
    assert renderer_names() == ["json", "pyvista"]
    assert seen and all(kw == {"group": "sldv.renderers"} for kw in seen)


def test_unimportable_plugin_counts_as_not_installed(installed):
    installed(_ep("pyvista", "sldv_no_such_plugin_module.render:render_ods"))
    assert load_renderer("pyvista") is None
    # A second registration that imports is used.
    installed(_ep("pyvista", "sldv_no_such_plugin_module.render:render_ods"), _ep("pyvista", "json:dumps"))
    assert load_renderer("pyvista") is json.dumps


def test_broken_plugin_raises_its_error(installed):
    installed(_ep("pyvista", "json:no_such_function"))
    with pytest.raises(AttributeError, match="no_such_function"):
        load_renderer("pyvista")


def test_no_renderers_installed(installed):
    installed()
    assert load_renderer() is None and renderer_names() == []


def _run_demo(tmp_path, capsys):
    import argparse

    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    assert demo.run(parser.parse_args(["--out", str(tmp_path), "--points", "12"])) == 0
    return capsys.readouterr()


def test_demo_without_renderer_says_what_to_install(tmp_path, capsys, installed):
    installed()
    captured = _run_demo(tmp_path, capsys)
    line = "ODS picture: not rendered (no ODS renderer installed; pip install 'sldv[pyvista]')"
    assert f"\n{line}\n" in captured.out
    assert any(s.startswith("[6/6] UFF export") and s.endswith(line) for s in captured.err.splitlines())
    assert not (tmp_path / "ods.png").exists() and (tmp_path / "report.txt").exists()


def test_demo_survives_a_failing_renderer(tmp_path, capsys, monkeypatch):
    calls = []

    def failing(path, **kw):
        calls.append((path, sorted(kw)))
        raise RuntimeError("no OpenGL context\n(details on a second line)")

    monkeypatch.setattr(_plugins, "load_renderer", lambda name="pyvista": failing)
    captured = _run_demo(tmp_path, capsys)
    assert (
        "ODS picture: not rendered (renderer 'pyvista' failed: RuntimeError: no OpenGL context "
        "(details on a second line))\n"
    ) in captured.out
    # The renderer got the documented keywords.
    assert calls == [
        (
            tmp_path / "ods.png",
            ["frequency_hz", "head_labels", "heads", "mesh", "phase_deg", "points", "title", "velocity"],
        )
    ]


def test_demo_survives_a_plugin_that_fails_to_load(tmp_path, capsys, installed):
    installed(_ep("pyvista", "json:no_such_function"))
    captured = _run_demo(tmp_path, capsys)
    assert "ODS picture: not rendered (renderer 'pyvista' failed to load: AttributeError: " in captured.out


def test_core_never_imports_the_plugin():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    code = (
        "import sys, sldv_core, sldv_core.cli.demo, sldv_core.plugins; print(sorted(m for m in sys.modules "
        "if m.split('.')[0] in ('sldv_pyvista', 'pyvista', 'vtk', 'vtkmodules')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=root,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    for path in (root / "sldv_core").rglob("*.py"):
        assert "import sldv_pyvista" not in path.read_text() and "from sldv_pyvista" not in path.read_text(), path
