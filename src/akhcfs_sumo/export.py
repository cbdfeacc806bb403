"""Bring your own agent: export an actor trained elsewhere into the policy file of the TD3-based controllers.

:func:`export_sb3` (a Stable-Baselines3 model or its ``.zip``, read without unpickling), :func:`export_torch` (a
torch MLP), :func:`export_mlp` (plain weights) and :func:`export_td3_agent` (this package's agent) write a policy
file, folding the observation normalisation the agent saw into the first layer. What each accepts and how the
input map is folded: docs/gymnasium.md, section "The exporters (`akhcfs_sumo.export`)".
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import re
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from akhcfs_sumo.errors import UserError
from akhcfs_sumo.mdp import OBS_SCALE
from akhcfs_sumo.policy import Policy, save_policy
from akhcfs_sumo.provenance import code_version, now_iso

N_OBS = 5
"""inputs of a car-following actor (Eq. 6)"""
N_ACT = 1
"""outputs of a car-following actor (Eq. 7)"""
OBS_MODES = ("normalised", "raw")
"""what the source network saw: the env's default observation (state / OBS_SCALE) or the raw Eq. (6) state"""


class ExportError(UserError):
    """The source cannot be exported: wrong shape, an unsupported layer or algorithm, an unreadable file."""


# ------------------------------------------------------------------------------------------------ plain MLPs


def input_scale(obs: str | Sequence[float]) -> np.ndarray:
    """The per-component divisor of the raw state in what the source network saw (``obs`` of the exporters)."""
    if isinstance(obs, str):
        if obs not in OBS_MODES:
            raise ExportError(f"obs {obs!r}: expected one of {', '.join(OBS_MODES)} or 5 scales")
        return np.asarray(OBS_SCALE if obs == "normalised" else np.ones(N_OBS), dtype=np.float64)
    scale = np.asarray(obs, dtype=np.float64).ravel()
    if scale.shape != (N_OBS,) or not np.all(np.isfinite(scale)) or np.any(scale == 0):
        raise ExportError(f"obs scales {list(scale)}: expected {N_OBS} finite non-zero numbers")
    return scale


def fold_input(w0: np.ndarray, b0: np.ndarray, obs: str | Sequence[float] = "normalised",
               obs_offset: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The first layer ``(W0 (5, h), b0 (h,))`` of a network fed ``state / OBS_SCALE``.

    ``w0``, ``b0`` were trained on ``(state - offset) / scale``; they come back unchanged, bit for bit, for
    ``obs="normalised"`` without offset.
    """
    scale = input_scale(obs)
    w = np.asarray(w0, dtype=np.float64)
    b = np.asarray(b0, dtype=np.float64).ravel()
    ratio = np.asarray(OBS_SCALE, dtype=np.float64) / scale
    if not np.array_equal(ratio, np.ones(N_OBS)):
        w = w * ratio[:, None]
    if obs_offset is not None:
        off = np.asarray(obs_offset, dtype=np.float64).ravel()
        if off.shape != (N_OBS,) or not np.all(np.isfinite(off)):
            raise ExportError(f"obs offset {list(off)}: expected {N_OBS} finite numbers")
        b = b - (off / scale) @ np.asarray(w0, dtype=np.float64)
    return w, b


def check_shapes(weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], what: str = "actor") -> None:
    """ExportError unless the layers chain ``5 -> ... -> 1`` with one bias per layer."""
    dims = [tuple(np.shape(w)) for w in weights]
    if not dims or len(weights) != len(biases) or any(len(d) != 2 for d in dims):
        raise ExportError(f"{what}: expected Linear layers with biases, got weight shapes {dims} and "
                          f"{len(biases)} biases")
    chain = all(dims[i][1] == dims[i + 1][0] for i in range(len(dims) - 1))
    if not chain or any(np.shape(b) != (d[1],) for d, b in zip(dims, biases, strict=True)):
        raise ExportError(f"{what}: layer shapes (in, out) {dims} do not chain")
    if dims[0][0] != N_OBS or dims[-1][1] != N_ACT:
        raise ExportError(f"{what}: {dims[0][0]} inputs and {dims[-1][1]} outputs; a car-following actor has "
                          f"{N_OBS} (Eq. 6) and {N_ACT} (the acceleration)")
    if not all(np.all(np.isfinite(a)) for a in (*weights, *biases)):
        raise ExportError(f"{what}: non-finite weights")


def export_mlp(path: str | Path, weights: Sequence[Any], biases: Sequence[Any], activation: str, act_low: float,
               act_high: float, *, obs: str | Sequence[float] = "normalised", obs_offset: Sequence[float] | None = None,
               meta: dict[str, Any] | None = None) -> Path:
    """Write a policy file from layers ``weights[i] (in, out)``, ``biases[i] (out,)``, hidden ``activation``.

    The output unit is ``act_low + (act_high - act_low) (tanh(z) + 1) / 2``; ``obs`` / ``obs_offset`` say what
    the network saw (module docstring). The file is read back and checked (:class:`~akhcfs_sumo.policy.Policy`).
    """
    ws = [np.asarray(w, dtype=np.float64) for w in weights]
    bs = [np.asarray(b, dtype=np.float64).ravel() for b in biases]
    check_shapes(ws, bs)
    if activation not in ("tanh", "relu"):
        raise ExportError(f"hidden activation {activation!r}: the policy format has tanh or relu")
    lo, hi = float(act_low), float(act_high)
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise ExportError(f"action bounds [{lo}, {hi}]: must be finite with high > low")
    ws[0], bs[0] = fold_input(ws[0], bs[0], obs, obs_offset)
    record = {"obs": obs if isinstance(obs, str) else list(map(float, obs)),
              "obs_offset": None if obs_offset is None else list(map(float, obs_offset)),
              "exported": now_iso(), "export_code_version": code_version(), **(meta or {})}
    p = save_policy(path, ws, bs, activation, lo, hi, record)
    Policy(p)  # the controllers' own checks (shapes, finiteness) on what was written
    return p


def export_td3_agent(path: str | Path, agent: Any, *, obs: str | Sequence[float] = "normalised",
                     meta: dict[str, Any] | None = None) -> Path:
    """Write a :class:`~akhcfs_sumo.agents.td3.TD3Agent`'s actor (trained on observations ``obs``) as a policy."""
    actor = agent.export_actor_numpy()
    if actor.act_low.shape != (N_ACT,):
        raise ExportError(f"agent: {actor.act_low.shape[0]} actions; a car-following actor has {N_ACT}")
    m = {"source": "akhcfs_sumo.agents.TD3Agent", "env_steps": int(agent.env_steps), "seed": int(agent.cfg.seed),
         "td3": agent.cfg.to_dict(), **(meta or {})}
    return export_mlp(path, actor.weights, actor.biases, actor.activation, float(actor.act_low[0]),
                      float(actor.act_high[0]), obs=obs, meta=m)


# ------------------------------------------------------------------------------------------------ torch modules

_SKIP = (nn.Flatten, nn.Identity, nn.Dropout)
_ACTS: dict[type[nn.Module], str] = {nn.Tanh: "tanh", nn.ReLU: "relu"}


def _leaves(module: nn.Module) -> list[nn.Module]:
    """The module's leaf modules in registration order (a Sequential's order is its forward order)."""
    kids = list(module.children())
    if not kids:
        return [] if isinstance(module, nn.Sequential | nn.ModuleList) else [module]
    return [leaf for k in kids for leaf in _leaves(k)]


def mlp_layers(module: nn.Module | Sequence[nn.Module], activation: str | None = None,
               output: str = "tanh") -> tuple[list[np.ndarray], list[np.ndarray], str]:
    """``(weights (in, out), biases, hidden activation)`` of a torch MLP whose leaves run in order.

    With Tanh / ReLU modules between the Linear layers, the hidden activation is read from them (and must be
    one kind) and an ``output="tanh"`` module must end with Tanh. A module of Linear layers only (activations
    applied in its forward) needs ``activation``; its output is then taken as tanh as ``output`` says.
    """
    if output not in ("tanh", "action"):
        raise ExportError(f"output {output!r}: 'tanh' (the module outputs tanh in [-1, 1]) or 'action'")
    leaves = [m for sub in ([module] if isinstance(module, nn.Module) else module) for m in _leaves(sub)]
    linears: list[nn.Linear] = []
    acts: list[str] = []
    for leaf in leaves:
        if isinstance(leaf, nn.Linear):
            if len(acts) < len(linears):  # two Linear layers in a row: no activation module in between
                acts.append("")
            linears.append(leaf)
        elif type(leaf) in _ACTS and linears and len(acts) < len(linears):
            acts.append(_ACTS[type(leaf)])
        elif isinstance(leaf, _SKIP):
            continue
        elif type(leaf) in _ACTS:
            where = "before the first" if not linears else "twice after a"
            raise ExportError(f"torch module: {type(leaf).__name__} {where} Linear layer")
        else:
            raise ExportError(f"torch module: layer {type(leaf).__name__} is not supported (Linear layers with "
                              "Tanh or ReLU only)")
    if not linears:
        raise ExportError("torch module: no Linear layer")
    if any(lin.bias is None for lin in linears):
        raise ExportError("torch module: a Linear layer without bias (the policy format has biases)")
    acts += [""] * (len(linears) - len(acts))
    hidden, last = acts[:-1], acts[-1]
    if all(a == "" for a in acts):  # functional activations: the caller says which
        if activation is None and len(linears) > 1:
            raise ExportError("torch module: no activation module between its Linear layers; pass "
                              "activation='tanh' or 'relu' (what its forward applies)")
        hidden_act = activation or "tanh"
    else:
        kinds = set(hidden)
        if "" in kinds or len(kinds) > 1:
            raise ExportError(f"torch module: hidden activations {hidden}; the policy format has one kind "
                              "(tanh or relu) after every hidden layer")
        hidden_act = kinds.pop() if kinds else (activation or "tanh")
        if activation is not None and activation != hidden_act:
            raise ExportError(f"torch module: its hidden activation is {hidden_act}, not {activation}")
        if last != ("tanh" if output == "tanh" else ""):
            raise ExportError(f"torch module: ends with {last or 'a Linear layer'}; "
                              + ("its output must be a Tanh module (tanh in [-1, 1]), or give output='action'"
                                 if output == "tanh" else "output='action' takes a module ending in a Linear layer "
                                 "(tanh applied in its forward)"))
    ws = [lin.weight.detach().cpu().double().numpy().T.copy() for lin in linears]
    bs = [lin.bias.detach().cpu().double().numpy().copy() for lin in linears]
    return ws, bs, hidden_act


def random_states(n: int = 1000, seed: int = 0) -> np.ndarray:
    """Raw Eq. (6) states ``(n, 5)`` over the ranges car following visits (and beyond), for checks."""
    rng = np.random.default_rng(seed)
    lo = np.array([0.0, -8.0, 0.0, 0.0, -12.0])
    hi = np.array([80.0, 8.0, 35.0, 300.0, 12.0])
    states: np.ndarray = lo + (hi - lo) * rng.random((n, N_OBS))
    return states


def policy_actions(path: str | Path, states: np.ndarray) -> np.ndarray:
    """Actions [m/s^2] of a policy file for raw states ``(n, 5)``, as the td3 controller computes them."""
    return np.asarray(Policy(path)(np.asarray(states, dtype=np.float64)), dtype=np.float64).reshape(-1)


def check_export(path: str | Path, reference: Callable[[np.ndarray], Any], states: np.ndarray | None = None,
                 tol: float = 1e-5, what: str = "source") -> float:
    """The largest |action difference| [m/s^2] between a policy file and ``reference(raw states)``.

    ExportError above ``tol``. The default allows a float32 source (SB3's ``predict``: differences of order
    1e-6 m/s^2, its rounding; the file computes in float64); a float64 reference agrees to ~1e-12.
    """
    s = random_states() if states is None else np.asarray(states, dtype=np.float64)
    ref = np.asarray(reference(s), dtype=np.float64).reshape(-1)
    err = float(np.max(np.abs(policy_actions(path, s) - ref)))
    if not err <= tol:
        raise ExportError(f"the exported policy differs from the {what} by up to {err:.3g} m/s^2 (> {tol:g}): its "
                          "forward is not the chain of its Linear layers and activations, or `obs` is not what "
                          "it was trained on")
    return err


def export_torch(path: str | Path, module: nn.Module | Sequence[nn.Module], act_low: float, act_high: float, *,
                 activation: str | None = None, output: str = "tanh", obs: str | Sequence[float] = "normalised",
                 obs_offset: Sequence[float] | None = None, meta: dict[str, Any] | None = None,
                 check: bool = True) -> Path:
    """Write a torch MLP actor as a policy file (:func:`mlp_layers`).

    ``output="action"``: the module's output is already ``center + half * tanh`` in ``[act_low, act_high]``.

    ``check``: run a float64 copy of the module on :func:`random_states` (as it saw them, per ``obs``) and
    require the file to agree to 1e-9 m/s^2 (catches a forward that is not the chain of its layers).
    """
    ws, bs, hidden = mlp_layers(module, activation, output)
    p = export_mlp(path, ws, bs, hidden, act_low, act_high, obs=obs, obs_offset=obs_offset,
                   meta={"source": "torch", **(meta or {})})
    if check and isinstance(module, nn.Module):
        ref = copy.deepcopy(module).double().eval()
        scale, off = input_scale(obs), np.zeros(N_OBS) if obs_offset is None else np.asarray(obs_offset, float)
        center, half = (float(act_high) + float(act_low)) / 2.0, (float(act_high) - float(act_low)) / 2.0

        def reference(states: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                y: np.ndarray = ref(torch.from_numpy((states - off) / scale)).numpy().reshape(-1)
            return center + half * y if output == "tanh" else y

        check_export(p, reference, tol=1e-9, what="torch module")
    return p


# ------------------------------------------------------------------------------------------------ Stable-Baselines3

SB3_LAYOUTS = {"td3": "TD3 / DDPG (actor.mu: Linear, act, ..., Linear, Tanh)",
               "sac": "SAC / TQC (actor.latent_pi: Linear, act, ...; actor.mu: Linear; deterministic tanh(mu))"}
"""the SB3 actor layouts the exporter reads"""

_SB3_MODULES = {"stable_baselines3.td3.policies": "td3", "stable_baselines3.sac.policies": "sac",
                "sb3_contrib.tqc.policies": "sac"}


def _floats(text: Any, what: str) -> np.ndarray:
    """A numpy repr such as ``'[-3.]'`` or ``'[-3. -3.]'`` (SB3's plain-JSON copy of a Box bound) -> floats."""
    try:
        return np.array([float(t) for t in re.sub(r"[\[\],]", " ", str(text)).split()], dtype=np.float64)
    except ValueError:
        raise ExportError(f"{what}: unreadable bound {text!r}") from None


def _activation_name(kwargs: Any, where: str) -> str:
    """The hidden activation of an SB3 policy from its policy_kwargs (ReLU, SB3's default, when not given)."""
    text = str(kwargs.get("activation_fn", "")) if isinstance(kwargs, dict) else ""
    if not text:
        return "relu"
    for name in ("Tanh", "ReLU"):
        if re.search(rf"\b{name}'", text):
            return name.lower()
    raise ExportError(f"{where}: activation_fn {text}: the policy format has tanh or relu")


def read_sb3_zip(path: str | Path) -> dict[str, Any]:
    """The actor of a saved SB3 model, read without SB3 and without unpickling.

    Returns ``weights`` (in, out), ``biases``, ``activation``, ``act_low``, ``act_high``, ``layout`` and ``meta``
    (algorithm, SB3 version, steps, seed, file hash).
    """
    p = Path(path)
    if not p.is_file():
        raise ExportError(f"SB3 model {p} does not exist")
    raw = p.read_bytes()
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as z:
            data = json.loads(z.read("data"))
            state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)
            version = z.read("_stable_baselines3_version").decode().strip() if "_stable_baselines3_version" in \
                z.namelist() else "?"
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError, RuntimeError, OSError,
            EOFError) as exc:
        raise ExportError(f"SB3 model {p}: not a saved Stable-Baselines3 model ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0][:160] if str(exc) else ''})") from None
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    layout = _SB3_MODULES.get(module)
    if layout is None:
        raise ExportError(f"SB3 model {p}: policy of {module or 'unknown module'}; the exporter reads "
                          + "; ".join(SB3_LAYOUTS.values()))
    kwargs = data.get("policy_kwargs") or {}
    if data.get("use_sde") or (isinstance(kwargs, dict) and kwargs.get("use_sde")):
        raise ExportError(f"SB3 model {p}: trained with gSDE (use_sde); its clipped mean is not an MLP of the "
                          "policy format")
    if isinstance(kwargs, dict) and any(k.startswith("features_extractor") for k in kwargs):
        raise ExportError(f"SB3 model {p}: a custom features extractor; the exporter reads MlpPolicy with the "
                          "default flatten extractor")
    if any(k.startswith("actor.features_extractor.") for k in state):
        raise ExportError(f"SB3 model {p}: its features extractor has parameters (not a plain flatten)")
    prefix = "actor.mu." if layout == "td3" else "actor.latent_pi."
    idx = sorted({int(m.group(1)) for k in state if (m := re.match(re.escape(prefix) + r"(\d+)\.weight$", k))})
    ws = [state[f"{prefix}{i}.weight"] for i in idx]
    bs = [state[f"{prefix}{i}.bias"] for i in idx]
    if layout == "sac":
        if "actor.mu.weight" not in state:
            raise ExportError(f"SB3 model {p}: no actor.mu layer")
        ws.append(state["actor.mu.weight"])
        bs.append(state["actor.mu.bias"])
    spaces = {k: data.get(k) or {} for k in ("observation_space", "action_space")}
    obs_shape, act_shape = spaces["observation_space"].get("_shape"), spaces["action_space"].get("_shape")
    if obs_shape != [N_OBS] or act_shape != [N_ACT]:
        raise ExportError(f"SB3 model {p}: observation shape {obs_shape} and action shape {act_shape}; a "
                          f"car-following actor has [{N_OBS}] and [{N_ACT}]")
    low = _floats(spaces["action_space"].get("low"), f"SB3 model {p}")
    high = _floats(spaces["action_space"].get("high"), f"SB3 model {p}")
    if low.shape != (N_ACT,) or high.shape != (N_ACT,):
        raise ExportError(f"SB3 model {p}: action bounds {low}, {high} unreadable")
    algo = {"td3": "TD3/DDPG", "sac": "SAC" if module.startswith("stable_baselines3") else "TQC"}[layout]
    return {"weights": [w.double().numpy().T.copy() for w in ws], "biases": [b.double().numpy().copy() for b in bs],
            "activation": _activation_name(kwargs, f"SB3 model {p}"), "act_low": float(low[0]),
            "act_high": float(high[0]), "layout": layout,
            "meta": {"source": "stable-baselines3", "algorithm": algo, "sb3_version": version,
                     "sb3_file": p.name, "sb3_sha256": hashlib.sha256(raw).hexdigest(),
                     "env_steps": data.get("num_timesteps"), "seed": data.get("seed")}}


def sb3_actor_modules(model: Any) -> list[nn.Module]:
    """The deterministic actor of an in-memory SB3 model as modules in forward order (tanh output)."""
    actor = getattr(model, "actor", None)
    if actor is None or not hasattr(actor, "mu"):
        raise ExportError(f"{type(model).__name__}: no SB3 actor (model.actor.mu); the exporter reads "
                          + "; ".join(SB3_LAYOUTS.values()))
    if getattr(actor, "use_sde", False):
        raise ExportError(f"{type(model).__name__}: trained with gSDE (use_sde); not an MLP of the policy format")
    fe = getattr(actor, "features_extractor", None)
    if fe is not None and list(fe.parameters()):
        raise ExportError(f"{type(model).__name__}: its features extractor has parameters (not a plain flatten)")
    if hasattr(actor, "latent_pi"):  # SAC / TQC: tanh(mu(latent_pi(obs)))
        return [actor.latent_pi, actor.mu, nn.Tanh()]
    return [actor.mu]


def export_sb3(path: str | Path, model: Any, *, obs: str | Sequence[float] = "normalised",
               obs_offset: Sequence[float] | None = None, meta: dict[str, Any] | None = None) -> Path:
    """Write the actor of an SB3 model (a saved ``.zip`` path, or the model object) as a policy file.

    The file's action for a raw state ``s`` is SB3's ``predict(obs(s), deterministic=True)``, with ``obs(s)``
    what the env gave the model (``obs``, ``obs_offset``: module docstring).
    """
    if isinstance(model, str | Path):
        r = read_sb3_zip(model)
        return export_mlp(path, r["weights"], r["biases"], r["activation"], r["act_low"], r["act_high"], obs=obs,
                          obs_offset=obs_offset, meta={**r["meta"], **(meta or {})})
    space = getattr(model, "action_space", None)
    low, high = np.ravel(getattr(space, "low", [np.nan])), np.ravel(getattr(space, "high", [np.nan]))
    if low.shape != (N_ACT,):
        raise ExportError(f"{type(model).__name__}: action space {space}; a car-following actor has {N_ACT} action")
    m = {"source": "stable-baselines3", "algorithm": type(model).__name__,
         "env_steps": getattr(model, "num_timesteps", None), "seed": getattr(model, "seed", None), **(meta or {})}
    return export_torch(path, nn.Sequential(*sb3_actor_modules(model)), float(low[0]), float(high[0]), obs=obs,
                        obs_offset=obs_offset, meta=m)


# ------------------------------------------------------------------------------------------------ files


def read_state_dict_mlp(path: str | Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Weights (in, out) and biases of a torch ``state_dict`` file of an MLP.

    The layers are the ``<prefix><i>.weight`` / ``.bias`` pairs of 2-D / 1-D tensors, in the order of ``i``.
    """
    p = Path(path)
    try:
        sd = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for foreign files
        raise ExportError(f"{p}: not a readable torch file ({type(exc).__name__})") from None
    if isinstance(sd, dict) and isinstance(sd.get("state_dict"), dict):
        sd = sd["state_dict"]
    if not isinstance(sd, dict) or not sd or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise ExportError(f"{p}: expected a state_dict of tensors (torch.save(module.state_dict(), ...)), an SB3 "
                          ".zip or a TD3 checkpoint")
    keys = [k for k in sd if k.endswith(".weight") and sd[k].dim() == 2]

    def order(k: str) -> tuple[Any, ...]:
        return tuple(int(t) if t.isdigit() else t for t in k.split("."))

    keys.sort(key=order)
    missing = [k for k in keys if k[: -len("weight")] + "bias" not in sd]
    if not keys or missing:
        raise ExportError(f"{p}: no Linear layers with biases found ({', '.join(missing) or 'no 2-D weight'})")
    return ([sd[k].double().numpy().T.copy() for k in keys],
            [sd[k[: -len("weight")] + "bias"].double().numpy().copy() for k in keys])


def file_kind(path: str | Path) -> str:
    """``sb3`` (a zip), ``td3`` (this package's agent checkpoint), ``policy`` (already a policy file) or ``torch``."""
    p = Path(path)
    if not p.is_file():
        raise ExportError(f"{p} does not exist")
    if zipfile.is_zipfile(p):
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
        if {"data", "policy.pth"} <= names:
            return "sb3"
    try:
        d = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for foreign files
        raise ExportError(f"{p}: neither an SB3 .zip nor a readable torch file ({type(exc).__name__})") from None
    fmt = d.get("format") if isinstance(d, dict) else None
    return {"akhcfs_sumo.td3": "td3", "akhcfs_sumo.td3_policy": "policy"}.get(str(fmt), "torch")


def policy_summary(path: str | Path) -> str:
    """One line: the network of a policy file and its bounds."""
    pol = Policy(path)
    dims = [5, *pol.hidden, 1]
    return (f"{'-'.join(map(str, dims))} {pol.activation} MLP, actions in [{pol.act_low:g}, {pol.act_high:g}] m/s^2"
            f" ({pol.meta.get('source', 'akhcfs_sumo')})")


def sb3_predict_reference(model: Any, obs: str | Sequence[float] = "normalised",
                          obs_offset: Sequence[float] | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """``raw states (n, 5) -> SB3 predict(obs, deterministic=True)`` in m/s^2 (the reference of the tests)."""
    scale, off = input_scale(obs), np.zeros(N_OBS) if obs_offset is None else np.asarray(obs_offset, float)

    def reference(states: np.ndarray) -> np.ndarray:
        o = ((np.asarray(states, dtype=np.float64) - off) / scale).astype(np.float32)
        a, _ = model.predict(o, deterministic=True)
        return np.asarray(a, dtype=np.float64).reshape(-1)

    return reference

