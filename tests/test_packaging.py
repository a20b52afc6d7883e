"""setup.cfg lists its packages by hand (the plugin lives under plugin/): none may be forgotten."""

import configparser
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    listed = set(cfg["options"]["packages"].split())
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "sldv_core").rglob("__init__.py")}
    on_disk |= {".".join(p.parent.relative_to(ROOT / "plugin").parts) for p in (ROOT / "plugin").rglob("__init__.py")}
    assert on_disk == listed


def test_renderer_entry_point_is_declared():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert "pyvista = sldv_pyvista.render:render_ods" in cfg["options.entry_points"]["sldv.renderers"]


def test_each_plugin_command_has_one_help_text():
    # the entry points sldv declares for its own plugins; each module's HELP is the registry's text
    import importlib

    from sldv_core.cli import KNOWN_PLUGIN_COMMANDS

    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    declared = dict(
        (name.strip(), value.strip())
        for name, value in (
            line.split("=") for line in cfg["options.entry_points"]["sldv.commands"].split("\n") if line
        )
    )
    assert set(declared) == set(KNOWN_PLUGIN_COMMANDS)
    for name, module in declared.items():
        mod = importlib.import_module(module)
        assert mod.NAME == name and mod.HELP == KNOWN_PLUGIN_COMMANDS[name].help


def test_the_test_folders_never_shadow_the_packages():
    # tests/sldv_vtk and friends mirror the packages by name; were tests/ on sys.path, `import sldv_vtk`
    # would give an empty namespace package (no __file__) instead of plugin/sldv_vtk.
    import importlib

    tests = str(Path(__file__).resolve().parent)
    assert tests not in [str(Path(p).resolve()) for p in sys.path if p]
    for name in ("sldv_core", "sldv_vtk"):
        module = importlib.import_module(name)
        assert module.__file__ is not None and "tests" not in Path(module.__file__).parts, module
