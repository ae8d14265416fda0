"""Atomic, checksummed checkpoints of a :class:`~rl.ddpg.DDPG` learner.

File layout: a magic line, a SHA-256 line of the payload, then the payload (``torch.save``
of plain containers and tensors, read back with ``weights_only=True``). Writing goes to a
temporary file in the same directory, flushed and fsynced, then ``os.replace``-d over the
target, so a crash leaves either the old or the new checkpoint, never half of one. A file
that is truncated, altered or not a checkpoint raises :class:`CheckpointError` naming it;
so does a checkpoint made for another env id or other spaces.
"""

from __future__ import annotations

import copy
import hashlib
import io
import math
import numbers
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

from stewart_pin.outputs import atomic_write_bytes

if TYPE_CHECKING:
    from rl.ddpg import DDPG

MAGIC = b"STEWART-PIN-DDPG-CHECKPOINT v1\n"


class CheckpointError(RuntimeError):
    """A checkpoint cannot be read, is damaged, or belongs to another env."""


def describe_space(space: gym.Space) -> dict[str, Any]:
    """A comparable, serialisable description of a Box space."""
    if not isinstance(space, gym.spaces.Box):
        raise CheckpointError(f"only Box spaces are checkpointed, got {space}")
    return {
        "type": "Box",
        "shape": list(space.shape),
        "dtype": str(space.dtype),
        "low": space.low.astype(np.float64).ravel().tolist(),
        "high": space.high.astype(np.float64).ravel().tolist(),
    }


def save(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` atomically with a checksum."""
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    body = buffer.getvalue()
    digest = hashlib.sha256(body).hexdigest().encode()
    atomic_write_bytes(Path(path), MAGIC + digest + b"\n" + body)


def load(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save`; CheckpointError if it is not intact."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from exc
    if not raw.startswith(MAGIC):
        raise CheckpointError(f"{path} is not a stewart-pin DDPG checkpoint (bad header)")
    rest = raw[len(MAGIC) :]
    digest, sep, body = rest.partition(b"\n")
    if not sep or len(digest) != 64:
        raise CheckpointError(f"checkpoint {path} is damaged: checksum line missing")
    if hashlib.sha256(body).hexdigest().encode() != digest:
        raise CheckpointError(
            f"checkpoint {path} is damaged: SHA-256 of its {len(body)} payload bytes does not "
            "match the recorded one (truncated or altered file)"
        )
    try:
        return torch.load(io.BytesIO(body), map_location="cpu", weights_only=True)
    except Exception as exc:  # a payload that passed the checksum but does not unpickle
        raise CheckpointError(f"checkpoint {path} cannot be decoded: {exc}") from exc


def check_compatible(
    payload: dict[str, Any],
    env_id: str,
    observation_space: gym.Space,
    action_space: gym.Space,
    path: str | Path = "<checkpoint>",
) -> None:
    """Raise CheckpointError unless the checkpoint was made for this env id and these spaces."""
    if payload.get("env_id") != env_id:
        raise CheckpointError(
            f"checkpoint {path} was made for env {payload.get('env_id')!r}, not {env_id!r}"
        )
    for name, space in (("observation_space", observation_space), ("action_space", action_space)):
        want, have = describe_space(space), payload.get(name)
        if have != want:
            raise CheckpointError(
                f"checkpoint {path} has {name} {_short(have)}, but the env has {_short(want)}"
            )


def _short(desc: Any) -> str:
    if not isinstance(desc, dict):
        return repr(desc)
    low, high = desc.get("low", []), desc.get("high", [])
    return (
        f"Box(shape={desc.get('shape')}, dtype={desc.get('dtype')}, "
        f"low[:3]={low[:3]}, high[:3]={high[:3]})"
    )


# ------------------------------------------------------------------------------ agents
def save_agent(
    path: str | Path,
    agent: Any,
    env_id: str,
    include_buffer: bool = True,
    extra: dict[str, Any] | None = None,
) -> None:
    """Checkpoint a whole :class:`~rl.ddpg.DDPG` learner (to resume training exactly)."""
    save(
        path,
        {
            "kind": "agent",
            "env_id": env_id,
            "observation_space": describe_space(agent.observation_space),
            "action_space": describe_space(agent.action_space),
            "config": agent.config.to_dict(),
            "agent": agent.state_dict(include_buffer=include_buffer),
            "extra": extra or {},
        },
    )


def policy_payload(agent: Any, env_id: str, extra: dict[str, Any] | None = None) -> dict:
    """What a policy file holds: the actor's weights, the config and the spaces."""
    return {
        "kind": "policy",
        "env_id": env_id,
        "observation_space": describe_space(agent.observation_space),
        "action_space": describe_space(agent.action_space),
        "config": agent.config.to_dict(),
        "agent": {
            "actor": copy.deepcopy(agent.actor.state_dict()),
            "counters": agent.state_dict(False)["counters"],
        },
        "extra": extra or {},
    }


def save_policy(
    path: str | Path, agent: Any, env_id: str, extra: dict[str, Any] | None = None
) -> None:
    """Write only what acting needs (:func:`policy_payload`)."""
    save(path, policy_payload(agent, env_id, extra))


def load_agent(
    path: str | Path,
    env_id: str,
    observation_space: gym.Space,
    action_space: gym.Space,
    device: str | None = None,
    kind: str | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Rebuild a learner (or, from a policy file, an agent that can only act).

    Returns the agent and the checkpoint's ``extra`` dict. Raises CheckpointError for a
    damaged file, one made for another env id or other spaces, or (``kind="agent"``) a
    policy file where the whole learner is needed.
    """
    payload = load(path)
    check_payload(payload, path)
    if kind == "agent" and payload["kind"] != "agent":
        raise CheckpointError(
            f"{path} is a policy file (the actor alone), not a checkpoint of the whole "
            "learner: resuming from it would restart the critic and the replay buffer"
        )
    agent = agent_from_payload(payload, env_id, observation_space, action_space, path, device)
    return agent, payload.get("extra", {})


def agent_from_payload(
    payload: dict[str, Any],
    env_id: str,
    observation_space: gym.Space,
    action_space: gym.Space,
    path: str | Path,
    device: str | None = None,
) -> DDPG:
    """The agent of an already :func:`load`-ed checkpoint (``path`` only names it in errors)."""
    from rl.ddpg import DDPG, DDPGConfig

    check_payload(payload, path)
    check_compatible(payload, env_id, observation_space, action_space, path)
    try:
        config = DDPGConfig.from_dict(payload["config"])
        if device is not None:
            config = DDPGConfig.from_dict({**config.to_dict(), "device": device})
    except ValueError as exc:
        raise CheckpointError(f"checkpoint {path} has an invalid DDPG config: {exc}") from None
    state = payload["agent"]
    check_finite_weights(state, path)
    agent = DDPG(observation_space, action_space, config)
    try:
        if payload["kind"] == "policy":
            agent.actor.load_state_dict(state["actor"])
            counters = state["counters"]
            agent.global_step, agent.updates = counters["global_step"], counters["updates"]
            agent.episodes = counters["episodes"]
        else:
            agent.load_state_dict(state)
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"checkpoint {path}: its weights do not fit the networks of its own config "
            f"(hidden_sizes {list(config.hidden_sizes)}): {detail}"
        ) from None
    return agent


_REQUIRED = {
    "kind": str,
    "env_id": str,
    "observation_space": dict,
    "action_space": dict,
    "config": dict,
    "agent": dict,
}
_COUNTERS = ("global_step", "updates", "episodes")
_AGENT_STATE = {
    "policy": ("actor",),
    "agent": (
        "actor",
        "critic",
        "actor_target",
        "critic_target",
        "actor_optimizer",
        "critic_optimizer",
        "noise",
        "sample_rng",
    ),
}
"""The learner state each kind of file must hold (``DDPG.state_dict``'s keys it reads)."""


def check_finite_weights(state: dict[str, Any], path: str | Path) -> None:
    """CheckpointError naming the first network tensor of ``state`` that holds NaN or inf
    (a diverged or damaged training: its actions would be NaN)."""
    import torch

    for net in ("actor", "critic", "actor_target", "critic_target"):
        for name, tensor in (state.get(net) or {}).items():
            if torch.is_tensor(tensor) and tensor.is_floating_point():
                bad = int((~torch.isfinite(tensor)).sum())
                if bad:
                    raise CheckpointError(
                        f"checkpoint {path}: {net} weight {name!r} holds {bad} NaN/inf "
                        f"value(s) of {tensor.numel()}: the network must be finite"
                    )


def check_payload(payload: Any, path: str | Path = "<checkpoint>") -> None:
    """CheckpointError naming ``path`` unless ``payload`` has a checkpoint's schema."""
    if not isinstance(payload, dict):
        raise CheckpointError(
            f"checkpoint {path} holds a {type(payload).__name__}, not a checkpoint's dict"
        )
    for key, kind in _REQUIRED.items():
        if key not in payload:
            raise CheckpointError(f"checkpoint {path} lacks the key {key!r}")
        if not isinstance(payload[key], kind):
            raise CheckpointError(
                f"checkpoint {path}: {key!r} is a {type(payload[key]).__name__}, "
                f"not a {kind.__name__}"
            )
    if payload["kind"] not in ("agent", "policy"):
        raise CheckpointError(
            f"checkpoint {path} is of kind {payload['kind']!r}, not 'agent' or 'policy'"
        )
    if not isinstance(payload.get("extra", {}), dict):
        raise CheckpointError(f"checkpoint {path}: 'extra' is not a dict")
    missing = [k for k in _AGENT_STATE[payload["kind"]] if k not in payload["agent"]]
    if missing:
        raise CheckpointError(
            f"checkpoint {path} (kind {payload['kind']!r}) lacks the learner state {missing}: "
            + (
                "not a whole learner (resume needs actor, critic, targets, optimisers, noise)"
                if payload["kind"] == "agent"
                else "no actor to act with"
            )
        )
    state = payload["agent"]
    counters = state.get("counters")
    if not isinstance(counters, dict):
        raise CheckpointError(
            f"checkpoint {path}: agent counters {counters!r} must be a dict of "
            f"{list(_COUNTERS)}"
        )
    for key in _COUNTERS:
        _check_count(path, f"agent counter {key!r}", counters.get(key), 0)
    if payload["kind"] == "agent":
        sigma = state["noise"].get("sigma") if isinstance(state["noise"], dict) else None
        if not _finite_at_least(sigma, 0.0):
            raise CheckpointError(
                f"checkpoint {path}: exploration noise sigma = {sigma!r} must be finite and >= 0"
            )
        if "buffer" in state:
            _check_buffer(path, state["buffer"])


def _finite_at_least(value: Any, low: float) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value >= low
    )


def _check_count(
    path: str | Path, what: str, value: Any, low: int, high: int | None = None
) -> None:
    """CheckpointError unless ``value`` is an integer in [low, high] (no upper bound: None)."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if ok and value >= low and (high is None or value <= high):
        return
    limit = f">= {low}" if high is None else f"in [{low}, {high}]"
    raise CheckpointError(f"checkpoint {path}: {what} = {value!r} must be an integer {limit}")


def _check_buffer(path: str | Path, buffer: Any) -> None:
    """The replay buffer's capacity, fill and write position are consistent counters."""
    if not isinstance(buffer, dict):
        raise CheckpointError(f"checkpoint {path}: the replay buffer is not a dict")
    _check_count(path, "replay capacity", buffer.get("capacity"), 1)
    capacity = int(buffer["capacity"])  # an integer >= 1, checked above
    _check_count(path, "replay size", buffer.get("size"), 0, capacity)
    _check_count(path, "replay position", buffer.get("position"), 0, capacity - 1)
    top = buffer.get("max_priority", 1.0)
    if not (_finite_at_least(top, 0.0) and top > 0):
        raise CheckpointError(
            f"checkpoint {path}: replay max_priority = {top!r} must be "
            "finite and > 0"
        )
