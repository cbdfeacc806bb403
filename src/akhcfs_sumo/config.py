"""Typed, frozen configuration: every parameter with its unit, loaded from YAML with strict checking.

Every section is a frozen dataclass whose fields carry a one-line docstring (unit in brackets). YAML files in
``experiments/`` and ``controllers/`` are loaded with :func:`load_config`; unknown keys and wrong types raise
:class:`~akhcfs_sumo.errors.ConfigError` naming the key. Command-line overrides use dotted keys
(``--set reward.x_max=80``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar, cast, get_args, get_origin, get_type_hints

import yaml

from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.paths import CONTROLLERS_DIR, EXPERIMENTS_DIR

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


@dataclass(frozen=True)
class VehicleConfig:
    """Geometry shared by every vehicle of the platoon."""

    length: float = 5.0
    """vehicle length L of every vehicle (leader, humans, AVs) [m]; paper_readings R3"""


@dataclass(frozen=True)
class IDMConfig:
    """Human driver: SUMO's IDM with the paper's Table 1 (also written into sumo_net/vtypes.add.xml)."""

    accel: float = 3.79
    """maximum acceleration a_max [m/s^2] (Table 1)"""
    decel: float = 3.5
    """comfortable deceleration b [m/s^2] (Table 1)"""
    emergency_decel: float = 9.0
    """SUMO emergencyDecel, the physical braking limit [m/s^2] (SUMO passenger default)"""
    min_gap: float = 1.08
    """minimum gap d_0 [m] (Table 1)"""
    tau: float = 1.22
    """desired time headway T [s] (Table 1)"""
    v_desired: float = 39.48
    """desired speed v_desire [m/s] (Table 1), the vType maxSpeed"""
    delta: float = 4.0
    """acceleration exponent (Eq. 23 uses 4)"""


@dataclass(frozen=True)
class AVConfig:
    """Autonomous vehicle actuation: the first-order lag of Eq. (22) and the action bound of Eq. (7)."""

    lag_tau: float = 0.4
    """time constant tau of the lag a_cmd = a + tau * da/dt [s] (Eq. 22)"""
    a_bound: float = 3.0
    """bound of the commanded acceleration, a in [-a_bound, a_bound] [m/s^2] (Eq. 7)"""
    lag_discretisation: Literal["euler", "exact"] = "euler"
    """discrete form of Eq. (22): explicit Euler or the exact zero-order-hold solution; paper_readings R6"""


@dataclass(frozen=True)
class SimConfig:
    """Co-simulation settings."""

    dt: float = 0.1
    """simulation step = NGSIM frame interval [s]"""
    initial_time_headway: float = 0.6
    """initial bumper gap / speed of every follower [s] (Section 4.1)"""
    initial_min_gap: float = 2.0
    """floor of the initial bumper gap, for leaders that start (almost) at standstill [m]; paper_readings R4"""
    collision_gap: float = 0.0
    """a bumper gap at or below this is a collision [m]"""
    head_prediction: Literal["constant_speed", "constant_accel", "oracle"] = "constant_speed"
    """how the hybrids' lookahead predicts the platoon head: hold its current speed (R5), hold its current
    acceleration (the speed floored at 0; a CACC vehicle receives it by V2V), or read the recording (ablation)"""
    road_margin: float = 20.0
    """free road kept behind the last follower and ahead of the leader's final position [m]"""
    initial_condition: Literal["paper", "equilibrium"] = "paper"
    """how the followers start: the paper's (every follower at the head's speed and ``initial_time_headway``;
    R4, R33) or at equilibrium (every follower at the head's speed and its own model's steady gap: a human at
    its IDM's, an AV at its controller's; R33), which leaves out the start-up transient"""


@dataclass(frozen=True)
class CACCConfig:
    """The CACC of Eqs. (3)-(5) (Milanes and Shladover 2014)."""

    kp: float = 0.45
    """gain on the spacing error e_k in the speed update v_k = v_{k-1} + kp e_k + kd de_k [1/s] (Eq. 4)"""
    kd: float = 0.25
    """gain on the spacing-error rate de_k/dt in the same update [-] (Eq. 4)"""
    t_hw: float = 0.6
    """desired time headway of the spacing policy [s] (Eq. 5)"""
    standstill_gap: float = 2.0
    """distance kept at standstill, added to L in Eq. (5) [m]; 0 is the literal Eq. (5), paper_readings R7"""
    e_dot: Literal["analytic", "difference"] = "analytic"
    """de/dt as v_front - v_ego - t_hw*a_ego, or as (e_k - e_{k-1})/dt; paper_readings R7"""


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms of Eqs. (8)-(15)."""

    v_max: float = 39.48
    """normaliser of the stability term, the maximum speed [m/s] (Eq. 8); paper_readings R9"""
    x_max: float = 100.0
    """normaliser of the efficiency term, the maximum distance [m] (Eq. 13); paper_readings R9"""
    t_desire: float = 0.6
    """optimal time headway T_desire [s] (Eq. 14)"""
    ttc_threshold: float = 2.7
    """TTC below which the safety term is negative [s] (Eq. 11)"""
    ttc_floor: float = 0.01
    """TTC used inside the log when TTC reaches 0 (contact), so log(TTC/2.7) stays finite [s]"""
    comfort_scale: Literal["max_jerk", "literal"] = "max_jerk"
    """Eq. (9): |J| * dT / (2 a_bound) (jerk over its maximum, in [-1, 0]) or |J| / (2 a_bound dT) as printed"""


@dataclass(frozen=True)
class PolicyConfig:
    """Which trained actor the TD3-based controllers (td3, hcfs, akhcfs) load."""

    path: str = ""
    """policy file; empty: ``AKHCFS_TD3_POLICY`` if set, else the shipped controllers/td3_policy.pt"""
    actor_hidden: tuple[int, ...] = ()
    """hidden layer widths the file must have (from controllers/td3.yaml ``train.td3.actor_hidden``); () = any"""


@dataclass(frozen=True)
class AKHCFSConfig:
    """AK-HCFS parameters (``controllers/akhcfs.yaml``, section ``akhcfs``); paper_readings R20-R23."""

    horizon: int = 10
    """M, the maximum prediction step of Pseudo-code 2 [steps]; paper_readings R21"""
    gamma: float = 0.99
    """discount of the lookahead sums (Eq. 17) and of MCTS back-propagation (Eq. 21) [-]"""
    q_measure: float = 0.01
    """process noise covariance Q_measure (Pseudo-code 3)"""
    r_measure: float = 0.01
    """initial measurement noise covariance R_measure (Pseudo-code 3)"""
    a1: float = 1.0
    """initial accumulated error A_1 (Pseudo-code 3)"""
    kalman_iterations: Literal["n_minus_1", "loop_literal"] = "n_minus_1"
    """P_N = the N-th term (N-1 updates, as the text says) or the literal `while kal_n < N-1` loop; R20"""
    r_actions: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)
    """the MCTS action set: candidate measurement noises R (``r_scale: absolute``) or factors r of
    R = r P_N (``r_scale: p_n``); R22"""
    r_scale: Literal["absolute", "p_n"] = "absolute"
    """``absolute``: R is an entry of ``r_actions`` (the paper's action set; H = P_N/(P_N + R) then depends on
    N and stays >= 0.5 at N = 1); ``p_n``: R = r P_N, so that H = 1/(1 + r) takes the same values at every N
    (e.g. r_actions [0.01, 0.1, 1, 10, 100] -> H 0.990 .. 0.0099); docs/akhcfs_selection.md"""
    mcts_iterations: int = 1000
    """MCTS iterations per decision (Section 3.2 B)"""
    mcts_c: float = 7.0
    """UCB1 exploration constant C (Eq. 21)"""
    mcts_c_decay: float = 0.995
    """C is multiplied by this after every greedy selection (Pseudo-code 4 line 7)"""
    mcts_random: float = 0.1
    """probability of a random child instead of the UCB1 choice (Pseudo-code 4 line 5)"""
    mcts_reward: Literal["full", "jerk"] = "full"
    """node reward: the full Eq. (15) or only the comfort term built on the jerk of Eq. (10); R23"""
    mcts_depth: Literal["N", "M"] = "M"
    """a node is terminal at the Nth predicted step (Pseudo-code 4 'Get state, N') or at the Mth; R21"""
    mcts_kernel: Literal["lazy", "decided", "reference", "fast_tanh", "decided_fast_tanh"] = "decided"
    """how the search runs: ``lazy`` (the reference's result and root visit counts bit for bit, less work),
    ``decided`` (lazy, stopping once the remaining iterations cannot change the chosen R: the same choice, so
    the same runs), ``reference`` (Pseudo-code 4 as written), ``fast_tanh`` (lazy, the actor below the root with
    an approximate tanh: results identical as far as tested), ``decided_fast_tanh`` (both: the stop of ``decided``
    and the tanh of ``fast_tanh``); see "MCTS kernels" in docs/paper_readings.md"""
    trace_decisions: bool = False
    """record N, P_N, R, H, a_TD3, a_CACC and the command of every decision (RunResult.extras['decisions'])"""

    def __post_init__(self) -> None:
        """Range checks (ConfigError naming the key)."""
        if self.horizon < 1:
            raise ConfigError(f"config key 'akhcfs.horizon': must be >= 1, got {self.horizon}")
        if self.mcts_iterations < 1:
            raise ConfigError(f"config key 'akhcfs.mcts_iterations': must be >= 1, got {self.mcts_iterations}")
        if not self.r_actions or any(not (r > 0 and math.isfinite(r)) for r in self.r_actions):
            raise ConfigError(f"config key 'akhcfs.r_actions': positive finite values, got {self.r_actions}")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"config key 'akhcfs.gamma': must be in (0, 1], got {self.gamma}")
        if self.r_scale not in ("absolute", "p_n"):
            raise ConfigError(f"config key 'akhcfs.r_scale': 'absolute' or 'p_n', got {self.r_scale!r}")
        if not 0.0 <= self.mcts_random <= 1.0:
            raise ConfigError(f"config key 'akhcfs.mcts_random': must be in [0, 1], got {self.mcts_random}")


@dataclass(frozen=True)
class Config:
    """Everything a co-simulation run needs besides the event, the scenario and the controller."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    """vehicle geometry"""
    idm: IDMConfig = field(default_factory=IDMConfig)
    """human-driver IDM (Table 1)"""
    av: AVConfig = field(default_factory=AVConfig)
    """AV actuation (Eq. 22)"""
    sim: SimConfig = field(default_factory=SimConfig)
    """co-simulation settings"""
    cacc: CACCConfig = field(default_factory=CACCConfig)
    """CACC gains (Eqs. 3-5)"""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """reward (Eqs. 8-15)"""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """the trained TD3 actor of the td3, hcfs and akhcfs controllers"""
    akhcfs: AKHCFSConfig = field(default_factory=AKHCFSConfig)
    """AK-HCFS (Section 3.2; controllers/akhcfs.yaml)"""

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (for YAML/JSON records)."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Stable hash of the configuration (16 hex digits; settings at their :data:`DIGEST_NEUTRAL` value left out)."""
        return config_hash(digest_dict(self))


DIGEST_NEUTRAL: dict[tuple[str, str], Any] = {("sim", "initial_condition"): "paper"}
"""Settings that were added after runs had been keyed, with the value that reproduces those runs: at that value a
setting is left out of every digest, so a configuration that does what it did before the setting existed keeps its
digest (and its runs stay reusable); any other value enters the digest."""


def digest_dict(cfg: Config) -> dict[str, Any]:
    """The configuration as the plain dict that digests hash: :data:`DIGEST_NEUTRAL` settings at their value omitted."""
    d = cfg.to_dict()
    for (section, name), value in DIGEST_NEUTRAL.items():
        if d.get(section, {}).get(name) == value:
            d[section] = {k: v for k, v in d[section].items() if k != name}
    return d


T = TypeVar("T")


def config_hash(obj: Any) -> str:
    """Stable sha256 (16 hex digits) of a dataclass or plain data, key order independent."""
    data = dataclasses.asdict(cast("DataclassInstance", obj)) if dataclasses.is_dataclass(obj) else obj
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


_EXPONENT_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")
"""a number in exponent notation that PyYAML leaves a string (``1e-05``, ``5E3``: no dot or no exponent sign)"""


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` (with int->float widening); ConfigError naming ``key``."""
    origin = get_origin(tp)
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"config key '{key}': {value!r} is not one of {list(allowed)}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"config key '{key}': invalid value {value!r}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}': expected a list, got {type(value).__name__} {value!r}")
        inner = (get_args(tp) or (Any,))[0]
        return tuple(_coerce(v, inner, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is float:
        if isinstance(value, str) and _EXPONENT_FLOAT.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 (PyYAML) reads 1e-05 as a string; YAML 1.2 and users read a number
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{key}': expected a number, got {type(value).__name__} {value!r}")
        v = float(value)
        if v != v or v in (float("inf"), float("-inf")):
            raise ConfigError(f"config key '{key}': must be finite, got {value!r}")
        return v
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{key}': expected an integer, got {type(value).__name__} {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{key}': expected true/false, got {type(value).__name__} {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{key}': expected a string, got {type(value).__name__} {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        return from_dict(cast("type[DataclassInstance]", tp), value, prefix=key)
    return value


def from_dict(cls: type[T], data: Any, prefix: str = "") -> T:
    """Build dataclass ``cls`` from a (nested) mapping; unknown keys and wrong types raise ConfigError."""
    where = prefix or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"config section '{where}': expected a mapping, got {type(data).__name__}")
    hints = get_type_hints(cls)
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        full = ", ".join(f"'{prefix + '.' if prefix else ''}{k}'" for k in unknown)
        raise ConfigError(f"unknown config key {full} (allowed in '{where}': {sorted(names)})")
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _coerce(value, hints[name], key)
    obj = cls(**kwargs)
    _validate(obj, prefix)
    return obj


_POSITIVE = {
    "length", "accel", "decel", "emergency_decel", "tau", "v_desired", "delta", "lag_tau", "a_bound", "dt",
    "v_max", "x_max", "ttc_threshold", "ttc_floor", "t_hw",
}
_NON_NEGATIVE = {
    "standstill_gap", "min_gap", "initial_time_headway", "initial_min_gap", "road_margin", "kp", "kd", "t_desire",
}


def _validate(obj: Any, prefix: str) -> None:
    """Range checks on well-known physical fields (positive / non-negative)."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        key = f"{prefix}.{f.name}" if prefix else f.name
        if isinstance(v, float):
            if f.name in _POSITIVE and not v > 0:
                raise ConfigError(f"config key '{key}': must be > 0, got {v}")
            if f.name in _NON_NEGATIVE and not v >= 0:
                raise ConfigError(f"config key '{key}': must be >= 0, got {v}")


def _yaml_where(exc: yaml.YAMLError) -> str:
    """Where and why YAML failed, on one line: `` at line L, column C: <problem>`` (plus a hint for tabs)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or (str(exc).splitlines() or ["unknown error"])[0]
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    hint = " (tabs are not allowed in YAML indentation: use spaces)" if "\\t" in repr(problem) else ""
    return f"{where}: {problem}{hint}"


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping with ``yaml.safe_load``; ConfigError naming the file on any problem."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {p}: not valid YAML{_yaml_where(exc)}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {p}: unreadable ({exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {p}: expected a mapping at top level, got {type(data).__name__}")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value`` (value in YAML syntax) into (['a','b','c'], value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE, e.g. reward.x_max=80")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"override {text!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with dotted ``KEY=VALUE`` overrides applied."""
    out: dict[str, Any] = json.loads(json.dumps(data))
    for text in overrides:
        keys, value = parse_override(text)
        node = out
        for k in keys[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {text!r}: '{k}' is not a section")
            node = nxt
        node[keys[-1]] = value
    return out


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Recursively merge mapping ``extra`` into a copy of ``base``."""
    out = dict(base)
    for k, v in extra.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def build_config(controller: str | None, config_path: str | None = None, overrides: Sequence[str] = ()) -> Config:
    """The one run configuration: default.yaml + controllers/<controller>.yaml + ``config_path`` + overrides.

    The controller's YAML contributes every section except ``train`` (read by ``make train``); the trained
    actor's size comes from controllers/td3.yaml.
    """
    data: dict[str, Any] = {}
    default = EXPERIMENTS_DIR / "default.yaml"
    if default.is_file():
        data = read_yaml(default)
    td3_yaml = CONTROLLERS_DIR / "td3.yaml"
    if td3_yaml.is_file():  # the size of the trained actor, declared once by the training configuration
        hidden = ((read_yaml(td3_yaml).get("train") or {}).get("td3") or {}).get("actor_hidden")
        if isinstance(hidden, list):
            data = deep_merge(data, {"policy": {"actor_hidden": hidden}})
    if controller:
        cpath = CONTROLLERS_DIR / f"{controller}.yaml"
        if cpath.is_file():  # Config sections (e.g. `cacc`, `akhcfs`), plus `train` (read by make train)
            cdata = {k: v for k, v in read_yaml(cpath).items() if k != "train"}
            data = deep_merge(data, cdata)
    if config_path:
        data = deep_merge(data, read_yaml(config_path))
    return from_dict(Config, apply_overrides(data, list(overrides)))


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                cls: type[T] = Config) -> T:  # type: ignore[assignment]
    """Load ``cls`` from an optional YAML file plus dotted overrides (defaults where absent)."""
    data = read_yaml(path) if path is not None else {}
    data = apply_overrides(data, overrides or [])
    return from_dict(cls, data)


def dump_yaml(obj: Any) -> str:
    """YAML text of a dataclass (for records next to results)."""
    data = dataclasses.asdict(cast("DataclassInstance", obj)) if dataclasses.is_dataclass(obj) else obj
    return yaml.safe_dump(data, sort_keys=False)
