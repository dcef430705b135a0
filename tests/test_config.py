from pathlib import Path

import pytest

from ir2swarm.config import Config, ConfigError, load_config


def test_default_preset_file_matches_the_code_defaults(tmp_path):
    from pathlib import Path

    cfg = load_config(Path(__file__).parent.parent / "configs" / "default.yaml")
    assert cfg == Config()
    assert cfg.comms.p_t == -20.0 and cfg.sim.sensor_range == 80


@pytest.mark.parametrize(
    "text, key",
    [
        ("sim:\n  sensor_rnage: 40\n", "sim.sensor_rnage"),
        ("sim:\n  sensor_range: forty\n", "sim.sensor_range"),
        ("sim:\n  sensor_range: 4.5\n", "sim.sensor_range"),
        ("comms:\n  model: telepathy\n", "comms.model"),
        ("comms:\n  loss: true\n", "comms.loss"),
        ("simulation: {}\n", "simulation"),
        ("- a\n- b\n", "top level"),
    ],
)
def test_bad_keys_and_types_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(path)


def test_overrides_and_optional_values(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("comms:\n  model: proximity\n  range: 30\n  bandwidth_bytes_per_tick: 512\n")
    cfg = load_config(path, overrides={"sim": {"n_robots": 5}})
    assert cfg.comms.model == "proximity" and cfg.comms.range == 30.0
    assert cfg.comms.bandwidth_bytes_per_tick == 512 and cfg.sim.n_robots == 5


def test_eval_checkpoint_flag_keeps_the_preset_s_other_ir2_knobs(tmp_path):
    """`ir2swarm eval --config P --checkpoint F` once replaced P's whole planners section, so a
    preset's planners.ir2 knobs (and every other planner's) silently fell back to defaults."""
    import argparse

    from ir2swarm.eval.cli import _overrides

    path = tmp_path / "p.yaml"
    path.write_text("planners:\n  ir2: {stay_with_utility: false}\n  preplanned: {budget: 150}\n")
    args = argparse.Namespace(robots=None, max_steps=None, comms=None, comms_range=None, planner="ir2",
                              episodes=None, seed=None, workers=None, maps=None, kind="hybrid", checkpoint="m.pt")
    cfg = load_config(path, _overrides(args))
    assert cfg.planners == {"ir2": {"stay_with_utility": False, "checkpoint": "m.pt"}, "preplanned": {"budget": 150}}


def test_unreadable_and_invalid_yaml_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)


def test_planners_section_overrides_the_shared_planner_knobs_for_that_planner_only(tmp_path):
    from ir2swarm.config import planner_params

    path = tmp_path / "p.yaml"
    path.write_text("planner:\n  split_radius: 70\n  max_hop_spacings: 2.0\n"
                    "planners:\n  preplanned:\n    budget: 120\n    split_radius: 0\n")
    cfg = load_config(path)
    assert planner_params(cfg, "preplanned") == {"split_radius": 0.0, "max_hop_spacings": 2.0, "budget": 120}
    assert planner_params(cfg, "nearest") == {"split_radius": 70.0, "max_hop_spacings": 2.0}


def test_planners_section_reaches_the_planner_an_episode_builds():
    from ir2swarm.eval.episode import team_planner

    cfg = load_config(overrides={"planners": {"preplanned": {"budget": 33}}})
    assert team_planner("preplanned", 0, 2, (100, 100), cfg, seed=0).knobs["budget"] == 33
    assert "budget" not in team_planner("nearest", 0, 2, (100, 100), cfg, seed=0).knobs


@pytest.mark.parametrize(
    "text, key",
    [
        ("planners:\n  prepalnned:\n    budget: 120\n", "planners.prepalnned"),
        ("planners:\n  preplanned:\n    rendezvous_budget: 120\n", "planners.preplanned.rendezvous_budget"),
        ("planners:\n  preplanned:\n    budget: soon\n", "planners.preplanned.budget"),
        ("planners:\n  nearest: 3\n", "planners.nearest"),
    ],
)
def test_bad_planners_sections_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(path)


def test_every_shipped_config_loads_and_names_real_planner_knobs():
    """A typo in a shipped preset (a key, a planner knob) fails here, not in the middle of a run."""
    from ir2swarm.planners import make_planner
    from ir2swarm.train.config import load_train_config

    root = Path(__file__).parent.parent / "configs"
    names = sorted(p.name for p in root.glob("*.yaml"))
    assert {"default.yaml", "paper-hybrid.yaml", "diag-hybrid-noposts.yaml", "train-smoke.yaml"} <= set(names)
    for name in names:
        if name == "robot.yaml":
            continue  # a robot agent's file (robot_agent.hardware), not a simulation preset
        if name.startswith("train-"):
            load_train_config(root / name)
            continue
        cfg = load_config(root / name)
        for planner, knobs in cfg.planners.items():
            make_planner(planner, 0, 2, (64, 64), dict(knobs))
