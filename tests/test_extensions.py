"""Extending mapp in one place (docs/architecture.md, 'Where to add'): a transport is one module
in coordinator/transports/, a disturbance one entry of disturbances.MODES; the command line
offers them without any other change. (A constraint: test_constraints.py.)"""
import json

import pytest

from coordinator import cli, transports

ECHO = '''"""A transport for the test: the in-process driver, marked in the report."""
HELP = "the in-process driver, marked"


def run(scenario, args, progress, started, out, track, ros2):
    from coordinator.transports import inprocess
    result = inprocess.run(scenario, args, progress, started, out, track, ros2)
    progress.note("echo transport ran")
    return result
'''


def test_the_transports_are_zenoh_first_then_inprocess():
    assert transports.names() == ["zenoh", "inprocess"]
    for name in transports.names():
        module = transports.transport(name)
        assert module.HELP and callable(module.run)


def test_a_new_transport_is_one_module(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "more"
    folder.mkdir()
    (folder / "echo.py").write_text(ECHO)
    monkeypatch.setattr(transports, "__path__", [*transports.__path__, str(folder)])
    assert "echo" in transports.names()
    out = tmp_path / "out"
    code = cli.main(["run", "scenario1-2", "--transport", "echo", "--epochs", "2",
                     "--evaluations", "200", "--no-track", "--no-figures", "--out", str(out)])
    assert code == cli.EXIT_OK
    assert "echo transport ran" in capsys.readouterr().err
    assert json.loads((out / "plan.json").read_text())["feasible"] is True
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    assert "echo: the in-process driver, marked" in " ".join(capsys.readouterr().out.split())


def test_a_new_disturbance_is_one_entry_in_modes(tmp_path, monkeypatch):
    """A disturbance registered in disturbances.MODES is offered by --disturbance-mode, built
    for every robot and named in the report."""
    from common.tracking import disturbances
    built, pushes = [], []

    class Gust:   # a steady push along +x
        def __init__(self, du):
            self.du = du

        def __call__(self, ctx):
            pushes.append(ctx.t)
            return (self.du, 0.0)

    def gust(du, seed, index):
        built.append(index)
        return Gust(du)

    monkeypatch.setitem(disturbances.MODES, "gust", gust)
    out = tmp_path / "out"
    code = cli.main(["run", "scenario1-2", "--transport", "inprocess", "--epochs", "2",
                     "--evaluations", "200", "--disturbance", "0.005", "--disturbance-mode",
                     "gust", "--no-figures", "--out", str(out)])
    assert code == cli.EXIT_OK
    assert sorted(built) == [0, 1] and len(pushes) > 100   # built, then applied every step
    execution = json.loads((out / "report.json").read_text())["execution"]
    assert execution["disturbance_mode"] == "gust" and execution["collisions"] == 0
