"""Plugin subcommands through the ``sldv.commands`` entry points; without the plugin they say what to install."""

from importlib.metadata import EntryPoint

import pytest

from sldv_core import cli
from sldv_core import plugins as _plugins


@pytest.fixture
def no_plugins(monkeypatch):
    monkeypatch.setattr(_plugins, "_entry_points", lambda group: [])


@pytest.mark.parametrize("name", ["view", "register", "render"])
def test_missing_plugin_commands_say_what_to_install(no_plugins, capsys, name):
    assert cli.main([name, "run.sldv", "--out", "x"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"sldv {name}: its plugin is not installed") and err.endswith("pip install 'sldv[pyvista]'")


def test_help_lists_the_plugin_commands_without_the_plugin(no_plugins, capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    for name in ("view", "register", "render"):
        assert f"    {name} " in out
    assert "(needs: pip install 'sldv[pyvista]')" in out


def test_an_installed_plugin_command_is_loaded_and_run(monkeypatch, capsys, data_dir):
    # Any module with NAME, HELP, add_arguments and run will do: the pose command's module, under another name.
    ep = EntryPoint(name="pose2", value="sldv_core.cli.pose", group=_plugins.COMMAND_GROUP)
    monkeypatch.setattr(_plugins, "_entry_points", lambda group: [ep] if group == _plugins.COMMAND_GROUP else [])
    code = cli.main(
        ["pose2", str(data_dir / "chen_zhu2016_table1.csv"), "--preset", "chen-zhu-2016", "--separation", "34.5"]
    )
    assert code == 0 and "T (mm):" in capsys.readouterr().out


def test_a_plugin_command_that_fails_to_import(monkeypatch, capsys):
    ep = EntryPoint(name="view", value="sldv_no_such_plugin.cli_view", group=_plugins.COMMAND_GROUP)
    monkeypatch.setattr(_plugins, "_entry_points", lambda group: [ep] if group == _plugins.COMMAND_GROUP else [])
    assert cli.main(["view", "x"]) == 2
    assert "needs the package 'sldv_no_such_plugin', which is not installed" in capsys.readouterr().err
