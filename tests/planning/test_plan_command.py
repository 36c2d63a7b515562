"""`takeapart plan`: the JSON contract of shared/DESIGN.md and clear errors for bad input."""

import json

import pytest

from takeapart import cli

KEYS = {
    "success", "reason", "planning_s", "simplify_s", "path_length_m", "joint_length_rad",
    "duration_s", "min_clearance_m",
}  # fmt: skip


@pytest.fixture
def run(monkeypatch):
    if "takeapart.commands.plan" not in cli.COMMAND_MODULES:  # until the lead registers it
        monkeypatch.setattr(cli, "COMMAND_MODULES", (*cli.COMMAND_MODULES,
                                                     "takeapart.commands.plan"))  # fmt: skip
    return cli.run


def test_plan_json(run, capsys):
    code = run(["plan", "--robot", "r1", "--target", "busbar_1", "--stage", "pick",
                "--planner", "gmm", "--seed", "4", "--json"])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out.get("reason")
    assert KEYS <= set(out)
    assert out["success"] and out["reason"] is None
    assert out["target"] == "busbar_1" and out["planner"] == "gmm"
    assert out["path_length_m"] > 0 and out["duration_s"] > 0
    assert out["min_clearance_m"] > 0 and out["clearance_source"] == "exact"
    assert len(out["path"]) == out["n_waypoints"] >= 2


def test_plan_default_place_human_output(run, capsys):
    code = run(["plan", "--robot", "r2", "--target", "leaf_cell_3", "--stage", "place",
                "--planner", "default", "--seed", "1"])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0
    assert "TCP path length" in text and "default" in text


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--robot", "r9", "--target", "cable_1"], "--robot 'r9'"),
        (["--robot", "r1", "--target", "nothing"], "no such component"),
        (["--robot", "r1", "--target", "screw_1"], "disabled"),
        (["--robot", "r1", "--target", "cable_1", "--stage", "carry"], "--stage 'carry'"),
        (["--robot", "r1", "--target", "cable_1", "--planner", "prm"], "--planner 'prm'"),
    ],
)
def test_bad_arguments_are_user_errors(run, capsys, args, needle):
    assert run(["plan", *args, "--json"]) == 2
    captured = capsys.readouterr()
    assert needle in captured.err and "Traceback" not in captured.err
    assert captured.out == ""
