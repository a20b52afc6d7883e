"""The command registry: each command's name and help come from its module, once, and listing them is light."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sldv_core import cli

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("module", cli.COMMAND_MODULES)
def test_each_command_module_declares_its_name_and_help_and_help_shows_that_text(module, capsys):
    mod = importlib.import_module(f"sldv_core.cli.{module}")
    assert mod.NAME == module.replace("_", "-")
    assert isinstance(mod.HELP, str) and mod.HELP and callable(mod.add_arguments) and callable(mod.run)
    assert set(getattr(mod, "REQUIRES", ())) <= {"pymodbus", "pyuff", "vtkmodules"}
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps the help text
    assert f"{mod.NAME} {' '.join(mod.HELP.split())}" in out or cli.missing_requirement(mod) is not None


def test_every_command_module_of_the_package_is_registered():
    on_disk = {p.stem for p in (ROOT / "sldv_core" / "cli").glob("*.py") if not p.stem.startswith("_")}
    assert on_disk == set(cli.COMMAND_MODULES)


def test_a_missing_requirement_is_found_without_importing_it():
    class Fake:
        NAME, REQUIRES = "fake", ("sldv_no_such_package",)

    exc = cli.missing_requirement(Fake)
    assert isinstance(exc, ImportError) and exc.name == "sldv_no_such_package"
    assert cli.missing_requirement(object()) is None


HEAVY = ("pyvista", "vtkmodules", "matplotlib", "pymodbus", "pyuff", "sldv_pyvista")


@pytest.mark.parametrize("argv", [["--help"], ["pose", "--help"], ["scan", "--help"], ["view", "--help"], ["info"]])
def test_listing_and_light_commands_import_no_gui_vtk_or_modbus(argv):
    # `sldv --help` and the commands that need none of them start without VTK, pyvista, matplotlib or
    # pymodbus (a command that needs one imports it when it runs: `view` imports pyvista only after its
    # --help is asked for, which lists its arguments, so it is not among the light ones below).
    code = (
        "import sys, json\n"
        "from sldv_core.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        f"print('SLDV-JSON ' + json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r})))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("SLDV-JSON "))
    loaded = json.loads(line[len("SLDV-JSON ") :])
    if argv[0] == "view":
        return  # the plugin's own arguments need the plugin: checked above only that it ran
    assert loaded == [], loaded
