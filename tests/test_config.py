import dataclasses
import re
from pathlib import Path

import pytest

from akhcfs_sumo.config import Config, load_config
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.paths import CONTROLLERS_DIR, EXPERIMENTS_DIR, SUMO_NET_DIR


def test_defaults_are_the_paper_values():
    c = Config()
    assert (c.idm.accel, c.idm.decel, c.idm.min_gap, c.idm.tau, c.idm.v_desired) == (3.79, 3.5, 1.08, 1.22, 39.48)
    assert (c.cacc.kp, c.cacc.kd, c.cacc.t_hw) == (0.45, 0.25, 0.6)
    assert (c.av.lag_tau, c.av.a_bound, c.sim.dt, c.sim.initial_time_headway) == (0.4, 3.0, 0.1, 0.6)


def test_shipped_yaml_equals_dataclass_defaults():
    assert load_config(EXPERIMENTS_DIR / "default.yaml") == Config()
    assert load_config(CONTROLLERS_DIR / "cacc.yaml") == Config()


def test_vtypes_xml_matches_config():
    xml = (SUMO_NET_DIR / "vtypes.add.xml").read_text()
    human = re.search(r'<vType id="human"[^>]*>', xml, re.S).group(0)
    attrs = dict(re.findall(r'(\w+)="([^"]*)"', human))
    c = Config()
    assert float(attrs["accel"]) == c.idm.accel and float(attrs["decel"]) == c.idm.decel
    assert float(attrs["minGap"]) == c.idm.min_gap and float(attrs["tau"]) == c.idm.tau
    assert float(attrs["maxSpeed"]) == c.idm.v_desired and float(attrs["delta"]) == c.idm.delta
    assert attrs["carFollowModel"] == "IDM" and attrs["sigma"] == "0" and attrs["speedDev"] == "0"
    assert attrs["speedFactor"] == "1"
    for vt in re.findall(r'<vType id="(\w+)"[^>]*length="([0-9.]+)"', xml):
        assert float(vt[1]) == c.vehicle.length


def test_unknown_key_is_named(tmp_path: Path):
    p = tmp_path / "c.yaml"
    p.write_text("reward:\n  x_maxx: 3\n")
    with pytest.raises(ConfigError, match=r"'reward\.x_maxx'"):
        load_config(p)
    p.write_text("rewards: {}\n")
    with pytest.raises(ConfigError, match="'rewards'"):
        load_config(p)


@pytest.mark.parametrize("text,match", [
    ("sim:\n  dt: fast\n", "'sim.dt': expected a number"),
    ("sim:\n  dt: -0.1\n", "'sim.dt': must be > 0"),
    ("av:\n  lag_discretisation: rk4\n", "'av.lag_discretisation'"),
    ("sim: 3\n", "section 'sim'"),
    ("- a\n- b\n", "mapping at top level"),
    ("sim: [unclosed\n", "not valid YAML"),
    ("reward:\n  x_max: .nan\n", "must be finite"),
    ("sim:\n  dt: true\n", "expected a number"),
])
def test_wrong_types_and_values(tmp_path: Path, text, match):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_overrides_and_frozen():
    c = load_config(None, ["reward.x_max=80", "cacc.e_dot=difference"])
    assert c.reward.x_max == 80.0 and c.cacc.e_dot == "difference"
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.reward.x_max = 1.0  # type: ignore[misc]
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_config(None, ["reward.x_max"])
    with pytest.raises(ConfigError, match=r"'reward\.nope'"):
        load_config(None, ["reward.nope=1"])


def test_missing_file():
    with pytest.raises(ConfigError, match="does not exist"):
        load_config("/nonexistent/config.yaml")


def test_digest_changes_with_config():
    assert Config().digest() == Config().digest()
    assert load_config(None, ["reward.x_max=80"]).digest() != Config().digest()


def test_build_config_merges_the_controller_sections():
    from akhcfs_sumo.config import AKHCFSConfig, PolicyConfig, build_config

    ak = build_config("akhcfs")
    assert ak.akhcfs == AKHCFSConfig()  # controllers/akhcfs.yaml's `akhcfs:` section holds the defaults
    assert ak.policy == PolicyConfig(path="", actor_hidden=(32, 16))  # the actor size declared by td3.yaml
    assert build_config("cacc") == build_config(None) == build_config("td3")
    assert dataclasses.replace(ak, akhcfs=AKHCFSConfig()) == build_config(None)
    c = build_config("akhcfs", None, ["akhcfs.horizon=4", "akhcfs.r_actions=[0.5, 2]", "policy.path=x.pt"])
    assert c.akhcfs.horizon == 4 and c.akhcfs.r_actions == (0.5, 2.0) and c.policy.path == "x.pt"


def test_akhcfs_keys_are_named(tmp_path: Path):
    for overrides, match in ((["akhcfs.horizon=0"], r"'akhcfs\.horizon': must be >= 1"),
                             (["akhcfs.mcts_iterations=0"], r"'akhcfs\.mcts_iterations'"),
                             (["akhcfs.r_actions=[0.1, -1]"], r"'akhcfs\.r_actions'"),
                             (["akhcfs.gamma=1.5"], r"'akhcfs\.gamma'"),
                             (["akhcfs.mcts_random=2"], r"'akhcfs\.mcts_random'"),
                             (["akhcfs.mcts_depth=K"], r"'akhcfs\.mcts_depth'"),
                             (["akhcfs.horizonn=3"], r"'akhcfs\.horizonn'"),
                             (["policy.actor_hidden=32"], r"'policy\.actor_hidden'")):
        with pytest.raises(ConfigError, match=match):
            load_config(None, overrides)
    p = tmp_path / "c.yaml"
    p.write_text("akhcfs:\n  kalman_iterations: twice\n")
    with pytest.raises(ConfigError, match=r"'akhcfs\.kalman_iterations'"):
        load_config(p)


def test_exponent_numbers_without_a_dot_are_numbers(tmp_path: Path):
    """PyYAML (YAML 1.1) reads ``1e-05`` as a string; a float key takes it as the number a user means."""
    c = load_config(None, ["akhcfs.r_actions=[1e-05, 1E-3, 0.1]", "reward.x_max=8e1", "akhcfs.mcts_c=-7e0"])
    assert c.akhcfs.r_actions == (1e-05, 1e-3, 0.1) and c.reward.x_max == 80.0 and c.akhcfs.mcts_c == -7.0
    p = tmp_path / "c.yaml"
    p.write_text("akhcfs:\n  r_actions: [1e-4, 1e-3]\n")
    assert load_config(p).akhcfs.r_actions == (1e-4, 1e-3)
    with pytest.raises(ConfigError, match=r"'reward\.x_max'.*expected a number"):
        load_config(None, ["reward.x_max=1e"])
    with pytest.raises(ConfigError, match=r"'akhcfs\.r_actions'"):
        load_config(None, ["akhcfs.r_actions=[0, 1e-3]"])  # the range check still applies
