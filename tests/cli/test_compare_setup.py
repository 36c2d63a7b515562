"""`takeapart compare` hands its goal policy, sampler and part variation down to every case's
trial (issue 17: `--goal-ik` was silently ignored for cases I and II), and its reports say
each planner's sampler, goal policy and what the seed varies. Through the installed command,
with the real trial dispatch and each case's own trial replaced by a stand-in
(`fake_trial.dispatch_trial`)."""

from __future__ import annotations

import json

import pytest

from .helpers import takeapart

SPY = ["--trial-function", "fake_trial:dispatch_trial"]


@pytest.mark.parametrize("case", [1, 2, 3])
def test_goal_ik_and_sampler_reach_every_case(case, tmp_path):
    out = tmp_path / "c"
    r = takeapart("compare", "--case", str(case), "--trials", "1", "--goal-ik", "sampled",
                  "--sampler", "region", "--out", str(out), "--json", *SPY)  # fmt: skip
    assert r.rc == 0, r.err
    res = json.loads(r.out)
    for p in ("default", "gmm"):
        t = res["planners"][p]["trials"][0]
        assert t["seen_goal_ik"] == "sampled"
        assert t["seen_sampler"] == "region"
        if case == 3:  # on by default, case III only
            assert json.loads(t["seen_vary_parts"].replace("'", '"')) == {"xy_mm": 3.0,
                                                                            "yaw_deg": 2.0}
        else:
            assert "seen_vary_parts" not in t
        assert res["setup"][p]["goal_policy"] == "sampled"
    assert res["setup"]["default"]["sampler"] == "uniform"
    assert res["setup"]["gmm"]["sampler"] == "region"
    assert any("sampled goal branch" in v for v in res["setup"]["gmm"]["seed_varies"])
    saved = json.loads((out / "compare.json").read_text())
    assert saved["setup"] == res["setup"]
    html = (out / "report.html").read_text()
    assert "goal policy sampled" in html and "sampler region" in html


def test_auto_names_each_planners_policy_in_the_table(tmp_path):
    r = takeapart("compare", "--case", "1", "--trials", "1", "--no-vary-parts", *SPY)
    assert r.rc == 0, r.err
    text = " ".join(r.out.split())
    assert "sampler uniform, goal policy moveit" in text
    assert "sampler efficient, goal policy learned" in text
    assert "order of the goal states" in text  # what the default planner's seed varies


def test_depth_noise_reaches_case_3s_trials_and_the_report_says_it_varies(tmp_path):
    r = takeapart("compare", "--case", "3", "--trials", "1", "--depth-noise", "d435", "--json",
                  *SPY)  # fmt: skip
    assert r.rc == 0, r.err
    res = json.loads(r.out)
    for p in ("default", "gmm"):
        assert res["planners"][p]["trials"][0]["seen_depth_noise_rms"] == "0.08"  # the model
        assert any("depth noise (d435 model" in v for v in res["setup"][p]["seed_varies"])
    assert res["depth_noise"] == "d435"
    assert not any("sensor noise" in v for v in res["not_varied"])
    off = json.loads(takeapart("compare", "--case", "3", "--trials", "1", "--json", *SPY).out)
    assert "seen_depth_noise_rms" not in off["planners"]["gmm"]["trials"][0]
    assert off["depth_noise"] == "off"
    assert any("sensor noise" in v for v in off["not_varied"])


def test_depth_noise_outside_case_3_is_a_mistake(tmp_path):
    r = takeapart("compare", "--case", "2", "--depth-noise", "d435", *SPY)
    assert r.rc == 2
    assert "--depth-noise: only case 3 puts noise on its cameras, not case 2" in r.err
