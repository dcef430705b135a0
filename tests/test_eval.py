import json

import numpy as np
import pytest

from ir2swarm.cli import main
from ir2swarm.config import ConfigError, load_config
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import run_eval
from ir2swarm.maps import generate, save_png
from ir2swarm.policy import ModelError

EPISODE_FIELDS = {"map", "success", "steps", "distance", "distance_max", "explored", "map_area_std", "plan_ms",
                  "connected_fraction", "distance_floor", "alone_max", "robots_done"}
SUMMARY_FIELDS = {"success_rate", "steps_mean", "distance_max_mean", "distance_max_std", "plan_ms_median", "episodes"}


@pytest.fixture(scope="module")
def tiny_maps(tmp_path_factory):
    folder = tmp_path_factory.mktemp("maps")
    for i in range(3):
        save_png(generate("hybrid", 40 + i, width=200, height=200), folder / f"img_{i + 1}.png")
    return folder


def tiny_config(folder, **eval_overrides):
    return load_config(overrides={"sim": {"n_robots": 3, "max_steps": 120, "sensor_range": 40},
                                  "comms": {"model": "proximity", "range": 60.0},
                                  "eval": {"planner": "nearest", "maps": str(folder), "episodes": 3, "seed": 5,
                                           **eval_overrides}})


def strip_timing(episodes):
    return [{k: v for k, v in e.items() if k != "plan_ms"} for e in episodes]


def test_nearest_finishes_tiny_maps_and_reports_every_field(tiny_maps):
    result = run_eval(tiny_config(tiny_maps), progress=False)
    assert SUMMARY_FIELDS <= set(result["summary"])
    assert len(result["episodes"]) == 3
    for ep in result["episodes"]:
        assert EPISODE_FIELDS <= set(ep)
        assert ep["success"] and ep["steps"] < 120
        assert len(ep["distance"]) == 3 and ep["distance_max"] == max(ep["distance"]) > 0
        assert 0 < ep["distance_floor"] <= ep["distance_max"]  # nobody beats the physical floor
        assert min(ep["explored"]) >= 99.0 and ep["robots_done"] == 3
        assert 0.0 <= ep["connected_fraction"] <= 1.0 and ep["plan_ms"] > 0
    assert result["summary"]["success_rate"] == 1.0


@pytest.mark.parametrize("link_range, expect", [(1e4, "never"), (0.5, "always"), (60.0, "recount")])
def test_alone_max_is_the_longest_stretch_any_robot_spent_without_a_link(link_range, expect):
    gt = generate("hybrid", 41, width=200, height=200)
    cfg = load_config(overrides={"sim": {"n_robots": 3, "max_steps": 60, "sensor_range": 40},
                                 "comms": {"model": "proximity", "range": link_range}})
    streak, longest = [0, 0, 0], [0]

    def recount(_sim, info):
        for i in range(3):
            streak[i] = streak[i] + 1 if [i] in info.components else 0
        longest[0] = max(longest[0], *streak)

    ep = run_episode(gt, "nearest", cfg, seed=2, on_step=recount)
    want = {"never": 0, "always": ep["steps"], "recount": longest[0]}[expect]
    assert ep["alone_max"] == want
    if expect == "recount":
        assert 0 < want < ep["steps"]  # the case exercises both resets and streaks


def test_a_cut_short_episode_counts_the_robots_whose_own_map_is_complete_and_the_summary_sorts_failures():
    from ir2swarm.eval.compare import comparison_rows
    from ir2swarm.eval.harness import summarize

    gt = generate("hybrid", 41, width=200, height=200)
    cfg = load_config(overrides={"sim": {"n_robots": 3, "max_steps": 8, "sensor_range": 40},
                                 "comms": {"model": "proximity", "range": 0.5}})
    ep = run_episode(gt, "nearest", cfg, seed=2)
    assert not ep["success"] and max(ep["explored"]) < 99.0 and ep["robots_done"] == 0  # % against a fraction
    done = {**ep, "explored": [100.0, 100.0, 60.0], "robots_done": 2}  # the team had the map, one lacked it
    ok = {**ep, "success": True, "robots_done": 3}
    s = summarize([ep, done, done, ok])
    assert (s["failed_unshared"], s["failed_unexplored"]) == (2, 1)
    assert comparison_rows([("n", {"summary": s})])[1][-2] == "2/1"
    old = {k: v for k, v in ep.items() if k != "robots_done"}  # a JSON from before the field
    assert summarize([old, ok])["failed_unshared"] is None and summarize([ok])["failed_unshared"] == 0
    assert comparison_rows([("n", {"summary": summarize([old])})])[1][-2] == "-"


def test_results_do_not_depend_on_the_number_of_workers(tiny_maps):
    one = run_eval(tiny_config(tiny_maps, workers=1, episodes=2), progress=False)
    two = run_eval(tiny_config(tiny_maps, workers=2, episodes=2), progress=False)
    assert strip_timing(one["episodes"]) == strip_timing(two["episodes"])
    other_seed = run_eval(tiny_config(tiny_maps, workers=1, episodes=2, seed=6), progress=False)
    assert strip_timing(other_seed["episodes"]) != strip_timing(one["episodes"])


def test_map_area_std_measures_the_split_of_the_work():
    gt = generate("hybrid", 44, width=200, height=200)
    # 160 steps: the pair finishes in 124 since teammates' cells became graph nodes (was under 120)
    cfg = load_config(overrides={"sim": {"n_robots": 2, "max_steps": 160, "sensor_range": 40},
                                 "comms": {"model": "proximity", "range": 60.0}})
    ep = run_episode(gt, "nearest", cfg, seed=1)
    assert ep["success"] and len(ep["explored_self"]) == 2
    assert sum(ep["explored_self"]) >= 99.0  # together they sensed the map
    assert ep["map_area_std"] == pytest.approx(abs(ep["explored_self"][0] - ep["explored_self"][1]) / 2, abs=1e-6)


def test_cli_eval_and_compare_write_json_table_and_chart(tiny_maps, tmp_path, capsys):
    out = tmp_path / "nearest.json"
    code = main(["eval", "--planner", "nearest", "--maps", str(tiny_maps), "--episodes", "2", "--robots", "2",
                 "--max-steps", "120", "--comms", "proximity", "--comms-range", "60", "--seed", "1",
                 "--no-progress", "--json", str(out)])
    assert code == 0 and json.loads(out.read_text())["summary"]["episodes"] == 2
    png = tmp_path / "cmp.png"
    assert main(["eval", "compare", str(out), str(out), "--png", str(png)]) == 0
    text = capsys.readouterr().out
    assert "S(%)" in text and "D/floor" in text and text.count("nearest") >= 2
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_eval_input_errors_are_clear(tiny_maps, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("eval:\n  episodez: 3\n")
    assert main(["eval", "--config", str(bad), "--kind", "hybrid"]) == 2
    assert "eval.episodez" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="exactly one"):
        run_eval(load_config(overrides={"eval": {"planner": "nearest"}}), progress=False)
    assert main(["eval", "compare", str(bad)]) == 2
    missing = tmp_path / "no-such-model.pt"
    cfg = tiny_config(tiny_maps, planner="ir2", workers=2)
    cfg.planners["ir2"] = {"checkpoint": str(missing)}
    with pytest.raises(ModelError, match="no-such-model.pt"):  # before any worker starts
        run_eval(cfg, progress=False)
    assert main(["eval", "--planner", "ir2", "--checkpoint", str(missing), "--maps", str(tiny_maps),
                 "--episodes", "1"]) == 2
    assert "no-such-model.pt: no model file" in capsys.readouterr().err


def test_paired_comparison_matches_episodes_by_map_and_seed_and_pools_a_label():
    """`eval compare --paired`: differences are taken episode by episode on the maps both ran (an
    episode only one side has is left out), over the runs of one label pooled (two seeds here)."""
    from ir2swarm.eval.compare import paired_rows, pooled_by_label

    def run(label, rows):
        return label, {"episodes": [{"map": m, "seed": s, "distance_max": d, "success": ok} for m, s, d, ok in rows]}

    ref_s0 = run("pursuit", [("a", 0, 100.0, True), ("b", 0, 200.0, True)])
    ref_s1 = run("pursuit", [("c", 1, 300.0, True)])
    new = run("ir2", [("a", 0, 90.0, True), ("b", 0, 230.0, False), ("c", 1, 290.0, True), ("z", 9, 5.0, True)])
    groups = pooled_by_label([ref_s0, new, ref_s1])
    assert [g[0] for g in groups] == ["pursuit", "ir2"] and len(groups[0][1]) == 3
    header, row = paired_rows(groups)
    cells = dict(zip(header, row))
    d = np.array([-10.0, 30.0, -10.0])  # "z" has no partner
    assert cells["Paired"] == "3" and cells["dD mean"] == f"{d.mean():+.1f}"
    assert cells["SE"] == f"{d.std(ddof=1) / np.sqrt(3):.1f}"
    assert (cells["Shorter"], cells["Longer"], cells["Successes"]) == ("2", "1", "2 vs 3")
    assert (cells["Only ok"], cells["McNemar p"]) == ("0 vs 1", "1.000")  # one discordant episode
    assert cells["dD/D"] == f"{100 * (610 / 600 - 1):+.1f} %"
    assert paired_rows(pooled_by_label([ref_s0, run("other", [("q", 0, 1.0, True)])]))[1][2] == "0"  # nothing in common


def test_mcnemar_p_is_the_exact_two_sided_binomial_tail_of_the_discordant_episodes():
    from ir2swarm.eval.compare import mcnemar_p

    assert mcnemar_p(0, 0) == 1.0 and mcnemar_p(5, 5) == 1.0
    assert mcnemar_p(10, 0) == mcnemar_p(0, 10) == 2 / 2 ** 10
    assert abs(mcnemar_p(8, 20) - 0.0357) < 5e-4  # corridor fresh seeds 11-15 of session 37
    assert abs(mcnemar_p(28, 38) - 0.268) < 5e-3  # not significant: 66 discordant of 1500


def test_cli_compare_paired_needs_two_labels(tiny_maps, tmp_path, capsys):
    out = tmp_path / "n.json"
    assert main(["eval", "--planner", "nearest", "--maps", str(tiny_maps), "--episodes", "1", "--robots", "2",
                 "--max-steps", "60", "--comms", "proximity", "--seed", "1", "--no-progress", "--json", str(out)]) == 0
    assert main(["eval", "compare", str(out), str(out), "--paired"]) == 2  # one label: nothing to pair
    assert "two labels" in capsys.readouterr().err
