"""`takeapart cell --random SEED --write FILE` through the installed command: a cell file that
passes every self-check, and bad --random/--write input as one line and status 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from .helpers import takeapart


def test_random_cell_written_and_checked(tmp_path):
    f = tmp_path / "random.yaml"
    r = takeapart("cell", "--random", "2", "--write", str(f), "--json", cwd=tmp_path)
    assert r.rc == 0, r.err
    out = json.loads(r.out)
    assert out["random"] == {"seed": 2, "draws": out["random"]["draws"], "file": str(f)}
    assert out["source"] == str(f) and all(out["checks"].values())
    assert "detector_sees_every_component" in out["checks"]
    data = yaml.safe_load(f.read_text())
    assert data["pack"]["pose"] and 2 <= len(data["robots"]) <= 3
    # the file alone gives the same cell and the same verdicts
    again = takeapart("cell", "--config", str(f), "--json", cwd=tmp_path)
    assert again.rc == 0, again.err
    assert json.loads(again.out)["checks"] == out["checks"]
    assert [p.name for p in tmp_path.iterdir()] == ["random.yaml"]  # no temporary left


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--random", "-1"], "expected a seed >= 0, got -1"),
        (["--random", "abc"], "Invalid value for '--random'"),
        (["--write", "{tmp}/c.yaml"], "--write FILE needs --random SEED"),
        (["--random", "1", "--config", "{tmp}/c.yaml"], "--random and --config: give one"),
        (["--random", "1", "--write", "{tmp}"], "is a folder, expected a file name"),
        (["--random", "1", "--write", "{tmp}/no/such/c.yaml"], "no folder"),
        (["--random"], "requires an argument"),
    ],
)
def test_bad_random_input_is_one_line_status_2(args, words, tmp_path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = takeapart("cell", *args, cwd=tmp_path)
    assert r.rc == 2, (r.out, r.err)
    assert len(r.err_lines) == 1 and r.err_lines[0].startswith("takeapart: error: ")
    assert words in r.err_lines[0]
    assert "Traceback" not in r.err and r.out == ""
    assert list(Path(tmp_path).rglob("*.yaml")) == []
