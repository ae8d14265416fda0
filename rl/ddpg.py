"""Deep deterministic policy gradient (Lillicrap et al. 2016) for any Gymnasium Box env.

Read top to bottom: the configuration (general defaults close to Stable-Baselines3's
DDPG/TD3 and rl-zoo's; the paper's Table 2 and Figure 5 settings, Kong et al. 2025, who
trained with MATLAB's toolbox, by name as :meth:`DDPGConfig.paper`), the two networks, the agent (acting, one
gradient update, target tracking, state for checkpoints) and the episode loop. The agent
sees only the Gymnasium API: a Box observation space and a bounded Box action space.
It acts in [-1, 1]^n and maps to the env's action bounds in one place
(:meth:`DDPG.to_env_action`).

Choices the paper leaves open, written where they are made:

- networks: the critic takes ``concat(observation, action)``; every hidden layer is
  ``Linear -> BatchNorm1d -> ReLU``; the actor's last layer is initialised small
  (uniform +-3e-3, as in Lillicrap et al.) so the first policy sits near the box centre.
- batch normalisation: a network is in training mode only while its own loss is being
  minimised; targets, the critic inside the actor loss, and acting use running stats.
  Soft target updates track both parameters and BN running statistics.
- gradient threshold: MATLAB's default method "l2norm" rescales each learnable
  parameter's gradient separately to an L2 norm of at most the threshold; ``clip_method``
  selects that (``"per_parameter"``) or one global norm (``"global"``).
- L2 regularisation applies to the weights of linear layers (MATLAB's ``BiasL2Factor``
  defaults to 0) as the optimiser's weight decay, i.e. a gradient term ``l2 * w``.
- RMSprop uses MATLAB's defaults: squared-gradient decay 0.999, epsilon 1e-8.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn

from rl.noise import GENERAL_NOISE, NoiseConfig, make_noise
from rl.replay import PrioritizedReplayBuffer, ReplayBuffer
from stewart_pin.validation import ParameterError, Range, require, validate


@dataclass(frozen=True)
class DDPGConfig:
    """Hyper-parameters of :class:`DDPG`.

    The defaults are general ones for any Box task (close to Stable-Baselines3's DDPG/TD3:
    Adam 1e-3, tau 0.005, batch 256, Gaussian action noise 0.1, a uniform-random warm-up,
    no batch norm, no gradient clipping). The paper's Table 2 / Figure 5 settings are
    :meth:`DDPGConfig.paper` (the field docs give the paper's value of each).
    """

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Units of the fully connected hidden layers of actor and critic (Figure 5: FC512)."""
    batch_norm: bool = False
    """Batch normalisation after every hidden linear layer (Figure 5: BN)."""
    actor_lr: float = 1e-3
    """Actor learning rate (Table 2: 1e-4)."""
    critic_lr: float = 1e-3
    """Critic learning rate (Table 2: 5e-5)."""
    optimizer: Literal["rmsprop", "adam"] = "adam"
    """Optimiser of both networks (Table 2: RMSprop)."""
    rmsprop_alpha: float = 0.999
    """RMSprop squared-gradient decay factor (MATLAB default 0.999)."""
    optimizer_eps: float = 1e-8
    """Optimiser epsilon (MATLAB default 1e-8)."""
    fused_optimizer: bool = True
    """Adam as one fused kernel per step (PyTorch's ``fused=True``): the same update up to
    float32 rounding (a last-bit difference that training then amplifies like any other;
    tests/test_rl_ddpg.py shows it learns as well), ~1.2x faster updates. False: the
    multi-tensor (foreach) step, bit-identical to the per-parameter loop. RMSprop is
    always the foreach step (PyTorch has no fused RMSprop)."""
    actor_grad_clip: float = math.inf
    """Actor gradient threshold (Table 2: 10); inf disables clipping."""
    critic_grad_clip: float = math.inf
    """Critic gradient threshold (Table 2: 1); inf disables clipping."""
    clip_method: Literal["per_parameter", "global"] = "per_parameter"
    """'per_parameter': each parameter's gradient L2 norm <= threshold (MATLAB 'l2norm');
    'global': the norm over all parameters together."""
    l2: float = 0.0
    """L2 regularisation factor on linear-layer weights (Table 2: 1e-4)."""
    gamma: float = 0.99
    """Discount factor (Table 2: 0.99)."""
    tau: float = 0.005
    """Soft target update factor, applied after every gradient update (Table 2: 0.05)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions (Table 2: 1e6)."""
    batch_size: int = 256
    """Minibatch size (Table 2: 256)."""
    learning_starts: int = 1000
    """Environment steps stored before the first gradient update (the paper: 256)."""
    random_steps: int = 1000
    """The first this many environment steps of learning act uniformly at random in the
    action box instead of mu(s) + noise (a warm-up of the replay buffer; the paper: 0)."""
    update_every: int = 1
    """Run the gradient updates every this many environment steps."""
    updates_per_step: int = 1
    """Gradient updates each time updates run (the paper: 1 every step)."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before they are stored: the critic learns scaled
    returns, the greedy policy is unchanged (1: the paper's rewards as they are)."""
    noise: NoiseConfig = field(default_factory=lambda: GENERAL_NOISE)
    """Exploration noise on normalised actions: Gaussian, std 0.1 by default
    (Table 2: OU, 'variance' 50, decay 1e-4)."""
    twin_critics: bool = False
    """Clipped double-Q learning (Fujimoto et al. 2018, TD3): two critics, each regressed
    on the smaller of their two target values; the actor ascends the first. False: one
    critic (DDPG, the paper)."""
    target_noise: float = 0.0
    """Target policy smoothing (TD3): std of the Gaussian noise added to the target actor's
    normalised action in the critic's target, clipped to +-``target_noise_clip`` and
    then to [-1, 1]. 0: none (DDPG, the paper)."""
    target_noise_clip: float = 0.5
    """Bound on the target policy smoothing noise (TD3: 0.5)."""
    policy_delay: int = 1
    """The actor and the target networks are updated once every this many critic updates
    (TD3: 2). 1: every update (DDPG, the paper)."""
    actor_inputs: int | None = None
    """The actor (the policy) sees the first this many observation entries and the critic
    all of them: an asymmetric actor-critic (Pinto et al. 2018), for an observation whose
    tail holds what only training can know (``StewartPIDEnv(privileged_observation=True)``
    with 24: the policy keeps the paper's observation). None: both see everything."""
    prioritized_replay: bool = False
    """Proportional prioritised replay (Schaul et al. 2016): transitions are replayed with
    probability proportional to (|TD error| + ``priority_eps``)^``priority_alpha``, and
    the critic's squared errors weighted by importance-sampling weights whose exponent
    goes linearly from ``priority_beta`` to 1 over ``priority_beta_updates`` updates; with
    twin critics the priority is the larger of the two TD errors. For tasks whose
    informative transitions are rare (a motion start: 2-3 of an episode's 800). False:
    uniform replay (the paper)."""
    priority_alpha: float = 0.6
    """Prioritisation exponent (0: uniform, 1: fully proportional; Schaul et al.: 0.6)."""
    priority_beta: float = 0.4
    """Initial importance-sampling exponent (Schaul et al.: 0.4), annealed to 1."""
    priority_beta_updates: int = 100_000
    """Gradient updates over which the importance-sampling exponent reaches 1."""
    priority_eps: float = 1e-6
    """Added to |TD error| so that no transition's priority is zero (scaled reward units)."""
    initial_action: tuple[float, ...] | None = None
    """If given, the actor's output bias is set to atanh(initial_action) (values in
    (-1, 1), one per action or one for all) so the untrained policy starts there instead
    of at the box centre; None keeps the small random output layer of Lillicrap et al."""
    seed: int = 0
    """Seeds network initialisation, replay sampling, warm-up actions and exploration
    noise (with private generators: torch's global RNG is left as it was)."""
    device: str = "auto"
    """'auto' (CUDA when available, else CPU), 'cpu' or 'cuda[:n]'."""

    @classmethod
    def paper(cls, **overrides: Any) -> DDPGConfig:
        """Kong et al. 2025, Table 2 and Figure 5 (MATLAB's toolbox defaults elsewhere)."""
        values: dict[str, Any] = dict(
            hidden_sizes=(512, 512),
            batch_norm=True,
            actor_lr=1e-4,
            critic_lr=5e-5,
            optimizer="rmsprop",
            actor_grad_clip=10.0,
            critic_grad_clip=1.0,
            clip_method="per_parameter",
            l2=1e-4,
            gamma=0.99,
            tau=0.05,
            batch_size=256,
            learning_starts=256,
            random_steps=0,
            noise=NoiseConfig(),
        )
        values.update(overrides)
        return cls(**values)

    RANGES = {
        "hidden_sizes": Range(ge=1, le=8192),
        "actor_lr": Range(gt=0, le=1),
        "critic_lr": Range(gt=0, le=1),
        "rmsprop_alpha": Range(gt=0, lt=1),
        "optimizer_eps": Range(gt=0, le=1),
        "actor_grad_clip": Range(gt=0, finite=False),  # inf: no clipping
        "critic_grad_clip": Range(gt=0, finite=False),
        "l2": Range(ge=0, le=1),
        "gamma": Range(ge=0, le=1),
        "tau": Range(gt=0, le=1),
        # a file may ask for a buffer of at most 1e7 transitions (about 3 GB)
        "buffer_size": Range(ge=1, le=10_000_000),
        "batch_size": Range(ge=1, le=65536),
        "learning_starts": Range(ge=0),
        "random_steps": Range(ge=0),
        "update_every": Range(ge=1),
        "updates_per_step": Range(ge=0, le=1000),
        "reward_scale": Range(gt=0),
        "target_noise": Range(ge=0, le=10),
        "target_noise_clip": Range(ge=0, le=10),
        "policy_delay": Range(ge=1, le=1000),
        "actor_inputs": Range(ge=1),
        "priority_alpha": Range(ge=0, le=1),
        "priority_beta": Range(ge=0, le=1),
        "priority_beta_updates": Range(ge=1),
        "priority_eps": Range(gt=0, le=1),
        "initial_action": Range(gt=-1, lt=1),
        "seed": Range(ge=0),
    }

    def __post_init__(self) -> None:
        validate(self, self.RANGES)
        require(self, "hidden_sizes", len(self.hidden_sizes) <= 8, "at most 8 layers")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden_sizes"] = list(self.hidden_sizes)
        if self.initial_action is not None:
            d["initial_action"] = list(self.initial_action)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DDPGConfig:
        """Inverse of :meth:`to_dict`; a wrong or unknown key raises ParameterError. Files
        written before a field existed get the value that reproduces them: no warm-up,
        the OU noise, the unfused Adam."""
        d = dict(_fields_of(cls, d))
        if "noise" in d:
            noise = {"kind": "ou", **_fields_of(NoiseConfig, d["noise"])}
            d["noise"] = NoiseConfig(**noise)
        d.setdefault("random_steps", 0)
        d.setdefault("fused_optimizer", False)
        return cls(**d)


def _fields_of(cls: type, d: Any) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise ParameterError(f"{cls.__name__} needs a dict of its fields, got {d!r}")
    unknown = set(d) - {f.name for f in fields(cls)}
    if unknown:
        raise ParameterError(f"{cls.__name__} has no field(s) {sorted(map(str, unknown))}")
    return d


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, batch_norm: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers.append(nn.Linear(in_dim, width))
        if batch_norm:
            layers.append(nn.BatchNorm1d(width))
        layers.append(nn.ReLU())
        in_dim = width
    last = nn.Linear(in_dim, out_dim)
    nn.init.uniform_(last.weight, -3e-3, 3e-3)
    nn.init.uniform_(last.bias, -3e-3, 3e-3)
    layers.append(last)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """mu(s): observation -> action in [-1, 1]^act_dim (tanh output, Figure 5)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch_norm: bool):
        super().__init__()
        self.net = mlp(obs_dim, hidden, act_dim, batch_norm)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Q(s, a) on the concatenated observation and normalised action."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch_norm: bool):
        super().__init__()
        self.net = mlp(obs_dim + act_dim, hidden, 1, batch_norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], dim=-1))


class TwinCritic(nn.Module):
    """Two independent critics (TD3's clipped double Q); ``forward`` is the first one's."""

    def __init__(self, q1: Critic, q2: Critic):
        super().__init__()
        self.q1, self.q2 = q1, q2

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.q1(obs, action)

    def both(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Both critics' values, one forward pass each."""
        return self.q1(obs, action), self.q2(obs, action)


def box_dims(observation_space: gym.Space, action_space: gym.Space) -> tuple[int, int]:
    """Flat sizes of a Box observation and a bounded Box action space (else ValueError)."""
    if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
        raise ValueError(f"DDPG needs a 1-D Box observation space, got {observation_space}")
    if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
        raise ValueError(f"DDPG needs a 1-D Box action space, got {action_space}")
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise ValueError(f"DDPG needs finite action bounds, got {action_space}")
    return observation_space.shape[0], action_space.shape[0]


def _optimizer(
    params: list[dict[str, Any]], lr: float, config: DDPGConfig
) -> torch.optim.Optimizer:
    # one multi-tensor (foreach) update per optimiser step instead of one per parameter:
    # the same arithmetic, fewer kernel launches (tests/test_rl_ddpg.py checks it bitwise);
    # Adam fused into one kernel if asked
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(
            params, lr=lr, alpha=config.rmsprop_alpha, eps=config.optimizer_eps, foreach=True
        )
    if config.optimizer == "adam":
        if config.fused_optimizer:
            return torch.optim.Adam(params, lr=lr, eps=config.optimizer_eps, fused=True)
        return torch.optim.Adam(params, lr=lr, eps=config.optimizer_eps, foreach=True)
    raise ValueError(f"unknown optimizer {config.optimizer!r} (expected 'rmsprop' or 'adam')")


def _param_groups(net: nn.Module, l2: float) -> list[dict[str, Any]]:
    decay: list[nn.Parameter] = []
    no_decay: list[nn.Parameter] = []
    for module in net.modules():
        for name, p in module.named_parameters(recurse=False):
            (decay if isinstance(module, nn.Linear) and name == "weight" else no_decay).append(p)
    return [{"params": decay, "weight_decay": l2}, {"params": no_decay, "weight_decay": 0.0}]


def clip_gradients(params: Sequence[torch.Tensor], threshold: float, method: str) -> None:
    """Rescale gradients to an L2 norm of at most ``threshold``, in one fused pass.

    ``"per_parameter"``: each tensor's gradient separately (MATLAB's 'l2norm'),
    ``"global"``: all together. The arithmetic is ``torch.nn.utils.clip_grad_norm_``'s
    (coefficient ``threshold / (norm + 1e-6)`` capped at 1), with one multi-tensor norm and
    one multi-tensor multiply for all parameters instead of a call per parameter.
    """
    if math.isinf(threshold):
        return
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    if method == "global":
        nn.utils.clip_grad_norm_(params, threshold, foreach=True)
        return
    norms = torch.stack(torch._foreach_norm(grads, 2.0))
    coefs = torch.clamp(threshold / (norms + 1e-6), max=1.0)
    torch._foreach_mul_(grads, list(coefs.unbind()))


def _direct_fused_adam_args(optimizer: torch.optim.Optimizer) -> list[tuple] | None:
    """The tensor lists and hyper-parameters of ``optimizer.step()`` when it is a fused CPU/CUDA
    Adam in its plain form with every state initialised and every gradient present, one
    entry per distinct weight decay (groups of equal decay merged); None otherwise."""
    if not isinstance(optimizer, torch.optim.Adam):
        return None
    by_decay: dict[tuple, list[list[torch.Tensor]]] = {}
    for g in optimizer.param_groups:
        if not g.get("fused") or g["amsgrad"] or g["maximize"] or g["capturable"]:
            return None
        if g["differentiable"] or g.get("decoupled_weight_decay", False):
            return None
        if isinstance(g["lr"], torch.Tensor) or isinstance(g["betas"][0], torch.Tensor):
            return None
        key = (g["lr"], g["betas"][0], g["betas"][1], g["weight_decay"], g["eps"])
        lists = by_decay.setdefault(key, [[], [], [], [], []])
        for p in g["params"]:
            state = optimizer.state.get(p)
            if p.grad is None or not state or p.grad.is_sparse:
                return None
            for lst, t in zip(
                lists,
                (p, p.grad, state["exp_avg"], state["exp_avg_sq"], state["step"]),
                strict=True,
            ):
                lst.append(t)
    devices = {t.device for lists in by_decay.values() for t in lists[0]}
    if len(devices) != 1:
        return None
    return [(key, lists) for key, lists in by_decay.items()]


def optimizer_step(optimizer: torch.optim.Optimizer) -> None:
    """``optimizer.step()``, for a fused Adam as direct calls of its kernel.

    ``torch.optim.Adam(fused=True).step()`` spends most of its time on a small network in
    Python (hooks, state look-ups, grouping tensors by device; ~0.5 ms a step on this
    project's CPU against ~0.1 ms in the kernel). This makes the same kernel calls on the
    same tensors with the same arguments (``torch._foreach_add_`` on the step counters,
    then ``torch._fused_adam_`` per weight decay), so the result is bit-identical
    (tests/test_rl_ddpg.py checks it); any other optimiser, the first step (which
    creates the state) and unusual settings go through ``optimizer.step()``.
    """
    calls = _direct_fused_adam_args(optimizer)
    if calls is None:
        optimizer.step()
        return
    torch._foreach_add_([s for _, lists in calls for s in lists[4]], 1)
    for (lr, beta1, beta2, weight_decay, eps), (params, grads, avgs, sqs, steps) in calls:
        torch._fused_adam_(
            params,
            grads,
            avgs,
            sqs,
            [],
            steps,
            amsgrad=False,
            lr=lr,
            beta1=beta1,
            beta2=beta2,
            weight_decay=weight_decay,
            eps=eps,
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source on parameters and float buffers (BN stats)."""
    t_float, s_float = [], []
    for t, s in zip(
        [*target.parameters(), *target.buffers()],
        [*source.parameters(), *source.buffers()],
        strict=True,
    ):
        if t.dtype.is_floating_point:
            t_float.append(t)
            s_float.append(s)
        else:
            t.copy_(s)
    torch._foreach_lerp_(t_float, s_float, tau)


class _SoftTargets:
    """:func:`soft_update` of several (target, source) pairs as one multi-tensor lerp.

    The tensor lists are gathered once: parameters and buffers are updated in place by
    the optimisers, BN and ``load_state_dict``, so they stay the same tensors. Float
    tensors get ``lerp_(source, tau)`` (the same arithmetic as :func:`soft_update`), the
    others (BN's batch counters) a copy.
    """

    def __init__(self, pairs: Sequence[tuple[nn.Module, nn.Module]]) -> None:
        self.t_float: list[torch.Tensor] = []
        self.s_float: list[torch.Tensor] = []
        self.t_other: list[torch.Tensor] = []
        self.s_other: list[torch.Tensor] = []
        for target, source in pairs:
            for t, s in zip(
                [*target.parameters(), *target.buffers()],
                [*source.parameters(), *source.buffers()],
                strict=True,
            ):
                # the tensors themselves (not .data views): a deep copy of the learner
                # then maps them onto the copy's own parameters
                if t.dtype.is_floating_point:
                    self.t_float.append(t)
                    self.s_float.append(s)
                else:
                    self.t_other.append(t)
                    self.s_other.append(s)

    @torch.no_grad()
    def __call__(self, tau: float) -> None:
        torch._foreach_lerp_(self.t_float, self.s_float, tau)
        if self.t_other:
            torch._foreach_copy_(self.t_other, self.s_other)


def _zero_grad(params: Sequence[torch.Tensor]) -> None:
    """``optimizer.zero_grad(set_to_none=True)`` for these parameters, without the call's
    wrapper (torch routes it through a dynamo-disabling shim that costs ~0.1 ms a call)."""
    for p in params:
        p.grad = None


def _set_training(modules: Sequence[nn.Module], mode: bool) -> None:
    """``net.train(mode)`` over the net's modules gathered once (no recursion per call)."""
    for m in modules:
        m.training = mode


class DDPG:
    """A DDPG learner for one Box observation space and one bounded Box action space.

    Parameters
    ----------
    observation_space, action_space
        The env's spaces (``env.observation_space``, ``env.action_space``).
    config
        Hyper-parameters; ``config.seed`` fixes initialisation, sampling and noise.
        Initialisation draws from a private copy of torch's RNG: making an agent leaves
        torch's global RNG where it was.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: DDPGConfig | None = None,
    ) -> None:
        self.config = config = config or DDPGConfig()
        self.obs_dim, self.act_dim = box_dims(observation_space, action_space)
        self.observation_space, self.action_space = observation_space, action_space
        self.device = resolve_device(config.device)
        hidden, bn = tuple(config.hidden_sizes), config.batch_norm
        if config.actor_inputs is not None and config.actor_inputs > self.obs_dim:
            raise ParameterError(
                f"DDPGConfig.actor_inputs = {config.actor_inputs} exceeds the observation's "
                f"{self.obs_dim} entries"
            )
        self.actor_inputs = self.obs_dim if config.actor_inputs is None else config.actor_inputs
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            self.actor = Actor(self.actor_inputs, self.act_dim, hidden, bn)
            critic = Critic(self.obs_dim, self.act_dim, hidden, bn)
            # the second critic is drawn after the first, so one critic is initialised
            # exactly as without twins
            self.critic: Critic | TwinCritic = (
                TwinCritic(critic, Critic(self.obs_dim, self.act_dim, hidden, bn))
                if config.twin_critics
                else critic
            )
        if config.initial_action is not None:
            start = np.broadcast_to(np.asarray(config.initial_action, float), (self.act_dim,))
            last = self.actor.net[-1]
            assert isinstance(last, nn.Linear)  # the output layer (tanh is applied in forward)
            with torch.no_grad():
                last.bias.copy_(torch.as_tensor(np.arctanh(start)))
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).eval()
        self.critic_target = copy.deepcopy(self.critic).eval()
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._actor_modules = list(self.actor.modules())
        self._critic_modules = list(self.critic.modules())
        self._soft_targets = _SoftTargets(
            [(self.actor_target, self.actor), (self.critic_target, self.critic)]
        )
        seeds = np.random.SeedSequence(config.seed).spawn(4)
        self.sample_rng = np.random.default_rng(seeds[0])
        self.noise = make_noise((self.act_dim,), config.noise, np.random.default_rng(seeds[1]))
        self.warmup_rng = np.random.default_rng(seeds[2])
        # the target policy smoothing noise (TD3), drawn on the learner's device
        self.target_noise_rng = torch.Generator(device=self.device)
        self.target_noise_rng.manual_seed(int(seeds[3].generate_state(1, np.uint64)[0] >> 1))
        self._last_actor_loss = torch.zeros((), device=self.device)
        self.buffer: ReplayBuffer = (
            PrioritizedReplayBuffer(
                config.buffer_size,
                self.obs_dim,
                self.act_dim,
                config.priority_alpha,
                config.priority_eps,
            )
            if config.prioritized_replay
            else ReplayBuffer(config.buffer_size, self.obs_dim, self.act_dim)
        )
        self.global_step = 0  # environment steps taken while learning
        self.updates = 0  # gradient updates done
        self.episodes = 0  # episodes finished while learning
        assert isinstance(action_space, gym.spaces.Box)  # box_dims checked it
        low, high = action_space.low.astype(np.float64), action_space.high.astype(np.float64)
        self._action_mid, self._action_half = (high + low) / 2.0, (high - low) / 2.0

    @functools.cached_property
    def actor_optimizer(self) -> torch.optim.Optimizer:
        """The actor's optimiser, built on first use: an agent that only acts (a policy
        loaded by ``evaluate``, ``compare`` or the viewer) never imports
        ``torch._dynamo`` (~2 CPU-s), which PyTorch's optimisers load on first use."""
        return _optimizer(
            _param_groups(self.actor, self.config.l2), self.config.actor_lr, self.config
        )

    @functools.cached_property
    def critic_optimizer(self) -> torch.optim.Optimizer:
        """The critic's optimiser, built on first use (see :attr:`actor_optimizer`)."""
        return _optimizer(
            _param_groups(self.critic, self.config.l2), self.config.critic_lr, self.config
        )

    # ----------------------------------------------------------------------------- acting
    def to_env_action(self, normalised: np.ndarray) -> np.ndarray:
        """The one place where [-1, 1]^n maps affinely onto the env's action bounds."""
        a = self._action_mid + self._action_half * np.clip(normalised, -1.0, 1.0)
        return a.astype(self.action_space.dtype)

    @torch.no_grad()
    def policy(self, observation: np.ndarray) -> np.ndarray:
        """Deterministic normalised action mu(s) in [-1, 1]^n (BN in eval mode).

        ``observation`` of shape (obs_dim,) gives (act_dim,); (N, obs_dim) gives (N, act_dim).
        """
        _set_training(self._actor_modules, False)
        obs = torch.as_tensor(np.asarray(observation, dtype=np.float32), device=self.device)
        obs = obs[..., : self.actor_inputs]
        if obs.ndim == 1:
            return self.actor(obs.unsqueeze(0))[0].cpu().numpy().astype(np.float64)
        return self.actor(obs).cpu().numpy().astype(np.float64)

    def explore(self, observation: np.ndarray) -> np.ndarray:
        """mu(s) plus noise, clipped to [-1, 1] (normalised); uniform in [-1, 1] during
        the first ``random_steps`` environment steps of learning (the warm-up)."""
        if self.global_step < self.config.random_steps:
            return self.warmup_rng.uniform(-1.0, 1.0, self.act_dim)
        return np.clip(self.policy(observation) + self.noise.sample(), -1.0, 1.0)

    # ----------------------------------------------------------------------------- learning
    def observe(
        self,
        observation: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        terminated: bool,
    ) -> dict[str, float]:
        """Store one transition (normalised action), then run the updates that are due."""
        scaled = reward * self.config.reward_scale
        self.buffer.add(observation, action, scaled, next_observation, terminated)
        self.global_step += 1
        c = self.config
        losses: dict[str, float] = {}
        if len(self.buffer) >= max(c.learning_starts, 1) and self.global_step % c.update_every == 0:
            for _ in range(c.updates_per_step):
                losses = self.update()
        return losses

    def update(self) -> dict[str, float]:
        """One critic and one actor gradient step on a sampled minibatch, then soft targets.

        Per update: one fused gradient clip per network, one multi-tensor optimiser step
        each (a fused Adam as direct kernel calls, :func:`optimizer_step`), an actor
        backward pass that stops at the actor's parameters (the critic's weight gradients
        of the actor loss are never computed), mode switches without recursion, and both
        target networks tracked by one multi-tensor lerp; one host sync, for the losses.
        With TD3's options (``twin_critics``, ``target_noise``, ``policy_delay``) the
        critic step regresses both critics on the smaller target value of the smoothed
        target action, and the actor step and the targets run every ``policy_delay``-th
        update ("loss/actor" is then the last actor step's).
        """
        c = self.config
        prioritized = self.buffer if isinstance(self.buffer, PrioritizedReplayBuffer) else None
        if prioritized is not None:
            batch, leaves, weights = prioritized.sample_prioritized(
                c.batch_size, self.sample_rng, self.priority_beta(), self.device
            )
        else:
            batch = self.buffer.sample(c.batch_size, self.sample_rng, self.device)
        with torch.no_grad():
            next_action = self.actor_target(batch.next_observations[:, : self.actor_inputs])
            if c.target_noise > 0:
                smoothing = torch.randn(
                    next_action.shape, generator=self.target_noise_rng, device=self.device
                )
                smoothing = (smoothing * c.target_noise).clamp(
                    -c.target_noise_clip, c.target_noise_clip
                )
                next_action = (next_action + smoothing).clamp(-1.0, 1.0)
            if isinstance(self.critic_target, TwinCritic):
                next_q = torch.minimum(
                    *self.critic_target.both(batch.next_observations, next_action)
                )
            else:
                next_q = self.critic_target(batch.next_observations, next_action)
            target_q = batch.rewards + c.gamma * (1.0 - batch.terminated) * next_q

        _set_training(self._critic_modules, True)
        if isinstance(self.critic, TwinCritic):
            q: tuple[torch.Tensor, ...] = self.critic.both(batch.observations, batch.actions)
        else:
            q = (self.critic(batch.observations, batch.actions),)
        if prioritized is None:
            errors = [nn.functional.mse_loss(qi, target_q) for qi in q]
        else:  # importance-weighted squared TD errors; the new priorities are |TD error|
            errors = [(weights * (qi - target_q).square()).mean() for qi in q]
            td_abs = torch.stack([(qi - target_q).abs() for qi in q]).amax(dim=0)
            prioritized.update_priorities(leaves, td_abs.detach().cpu().numpy())
        critic_loss = errors[0] if len(errors) == 1 else errors[0] + errors[1]
        _zero_grad(self._critic_params)
        critic_loss.backward()
        clip_gradients(self._critic_params, c.critic_grad_clip, c.clip_method)
        optimizer_step(self.critic_optimizer)

        if self.updates % c.policy_delay == 0:
            _set_training(self._actor_modules, True)
            _set_training(self._critic_modules, False)
            actor_loss = -self.critic(
                batch.observations, self.actor(batch.observations[:, : self.actor_inputs])
            ).mean()
            _zero_grad(self._actor_params)
            actor_loss.backward(inputs=self._actor_params)
            clip_gradients(self._actor_params, c.actor_grad_clip, c.clip_method)
            optimizer_step(self.actor_optimizer)
            self._soft_targets(c.tau)
            self._last_actor_loss = actor_loss.detach()
        self.updates += 1
        critic_value, actor_value = torch.stack([critic_loss, self._last_actor_loss]).tolist()
        return {"loss/critic": critic_value, "loss/actor": actor_value, "q/mean": -actor_value}

    def priority_beta(self) -> float:
        """The importance-sampling exponent of the next update (prioritised replay)."""
        c = self.config
        frac = min(1.0, self.updates / c.priority_beta_updates)
        return c.priority_beta + (1.0 - c.priority_beta) * frac

    # ----------------------------------------------------------------------------- state
    def state_dict(self, include_buffer: bool = True) -> dict[str, Any]:
        state = {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "noise": self.noise.state_dict(),
            "sample_rng": self.sample_rng.bit_generator.state,
            "warmup_rng": self.warmup_rng.bit_generator.state,
            "target_noise_rng": self.target_noise_rng.get_state(),
            "counters": {
                "global_step": self.global_step,
                "updates": self.updates,
                "episodes": self.episodes,
            },
        }
        if include_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.noise.load_state_dict(state["noise"])
        self.sample_rng.bit_generator.state = state["sample_rng"]
        if "warmup_rng" in state:  # files before the warm-up existed had none
            self.warmup_rng.bit_generator.state = state["warmup_rng"]
        if "target_noise_rng" in state:  # files before TD3's options existed had none
            try:
                self.target_noise_rng.set_state(state["target_noise_rng"])
            except RuntimeError:  # saved on another device type (CPU <-> CUDA generators):
                pass  # the smoothing noise continues from this learner's own seed
        counters = state["counters"]
        self.global_step, self.updates = int(counters["global_step"]), int(counters["updates"])
        self.episodes = int(counters["episodes"])
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])


def unfused_update(agent: DDPG) -> dict[str, float]:
    """:meth:`DDPG.update` without its fusions, as the update was first written: one clip
    call per parameter, per-parameter optimiser loops, the actor loss backpropagated into
    the critic's weights too (then discarded). The reference the tests check the fused
    update against bit for bit, and the baseline of ``benchmarks/bench_rl.py``.
    """
    c = agent.config
    if (
        c.twin_critics
        or c.target_noise > 0
        or c.policy_delay != 1
        or c.actor_inputs is not None
        or c.prioritized_replay
    ):
        raise ValueError(
            "unfused_update is the DDPG update as first written: twin_critics=False, "
            "target_noise=0, policy_delay=1, actor_inputs=None, prioritized_replay=False "
            f"(got {c.twin_critics}, {c.target_noise}, {c.policy_delay}, {c.actor_inputs}, "
            f"{c.prioritized_replay})"
        )
    batch = agent.buffer.sample(c.batch_size, agent.sample_rng, agent.device)
    with torch.no_grad():
        next_q = agent.critic_target(
            batch.next_observations, agent.actor_target(batch.next_observations)
        )
        target_q = batch.rewards + c.gamma * (1.0 - batch.terminated) * next_q

    def clip(net: nn.Module, threshold: float) -> None:
        if math.isinf(threshold):
            return
        if c.clip_method == "global":
            nn.utils.clip_grad_norm_(net.parameters(), threshold, foreach=False)
            return
        for p in net.parameters():
            if p.grad is not None:
                nn.utils.clip_grad_norm_([p], threshold, foreach=False)

    def step(optimizer: torch.optim.Optimizer) -> None:
        saved = [(g.get("foreach"), g.get("fused")) for g in optimizer.param_groups]
        for g in optimizer.param_groups:
            g["foreach"], g["fused"] = False, False if "fused" in g else None
        optimizer.step()
        for g, (foreach, fused) in zip(optimizer.param_groups, saved, strict=True):
            g["foreach"], g["fused"] = foreach, fused

    agent.critic.train()
    critic_loss = nn.functional.mse_loss(agent.critic(batch.observations, batch.actions), target_q)
    agent.critic_optimizer.zero_grad(set_to_none=True)
    critic_loss.backward()
    clip(agent.critic, c.critic_grad_clip)
    step(agent.critic_optimizer)
    agent.actor.train()
    agent.critic.eval()
    actor_loss = -agent.critic(batch.observations, agent.actor(batch.observations)).mean()
    agent.actor_optimizer.zero_grad(set_to_none=True)
    actor_loss.backward()
    clip(agent.actor, c.actor_grad_clip)
    step(agent.actor_optimizer)
    agent.critic_optimizer.zero_grad(set_to_none=True)
    with torch.no_grad():
        for target, source in (
            (agent.actor_target, agent.actor),
            (agent.critic_target, agent.critic),
        ):
            for t, s in zip(
                target.state_dict().values(), source.state_dict().values(), strict=True
            ):
                if t.dtype.is_floating_point:
                    t.lerp_(s, c.tau)
                else:
                    t.copy_(s)
    agent.updates += 1
    return {
        "loss/critic": critic_loss.item(),
        "loss/actor": actor_loss.item(),
        "q/mean": -actor_loss.item(),
    }


@dataclass
class EpisodeResult:
    """What one episode returned."""

    episode_return: float
    length: int
    terminated: bool
    truncated: bool
    last_info: dict[str, Any]
    losses: dict[str, float]


def run_episode(
    env: gym.Env,
    agent: DDPG,
    seed: int | None,
    learn: bool = True,
    step_callback: Any = None,
    max_steps: int | None = None,
) -> EpisodeResult:
    """Roll out one episode; with ``learn`` explore, store transitions and update.

    ``seed`` goes to ``env.reset``. Without ``learn`` the policy acts deterministically
    and nothing is stored. ``step_callback(info)`` is called after every step if given.
    ``max_steps`` stops the episode early (neither terminated nor truncated then).
    """
    obs, info = env.reset(seed=seed)
    if learn:
        agent.noise.reset()
    total, length = 0.0, 0
    losses: dict[str, float] = {}
    terminated = truncated = False
    while not (terminated or truncated) and (max_steps is None or length < max_steps):
        action = agent.explore(obs) if learn else agent.policy(obs)
        next_obs, reward, terminated, truncated, info = env.step(agent.to_env_action(action))
        total += float(reward)
        length += 1
        if learn:
            losses = agent.observe(obs, action, float(reward), next_obs, terminated) or losses
        if step_callback is not None:
            step_callback(info)
        obs = next_obs
    if learn:
        agent.episodes += 1
    return EpisodeResult(total, length, bool(terminated), bool(truncated), info, losses)


def run_episodes_vec(
    venv: Any,
    agent: DDPG,
    seed: int,
    step_callback: Any = None,
) -> list[EpisodeResult]:
    """One learning episode in each of ``venv``'s N plants, in lockstep; returns N results.

    ``venv`` is a vector env whose finished plants stay finished until reset
    (:class:`rl.vector_env.StewartPIDVectorEnv` with ``autoreset_mode="Disabled"``);
    plant j resets with seed ``seed + j``. Every step explores from the batch of
    observations (one actor call, one noise draw per plant) and stores each running
    plant's transition through :meth:`DDPG.observe`, so ``update_every`` and
    ``updates_per_step`` count transitions as with one env. ``step_callback(j, info)``
    gets plant j's info (a dict of its values) after each of its steps.
    """
    n = venv.num_envs
    if agent.noise.shape != (n, agent.act_dim):  # one noise process per plant
        sigma = agent.noise.sigma
        agent.noise = make_noise((n, agent.act_dim), agent.config.noise, agent.noise.rng)
        agent.noise.sigma = sigma
    obs, _ = venv.reset(seed=[seed + j for j in range(n)])
    agent.noise.reset()
    running = np.ones(n, bool)
    totals, lengths = np.zeros(n), np.zeros(n, int)
    flags = np.zeros((n, 2), bool)
    last: list[dict[str, Any]] = [{} for _ in range(n)]
    losses: dict[str, float] = {}
    while running.any():
        if agent.global_step < agent.config.random_steps:
            actions = agent.warmup_rng.uniform(-1.0, 1.0, (n, agent.act_dim))
        else:
            actions = np.clip(agent.policy(obs) + agent.noise.sample(), -1.0, 1.0)
        next_obs, rewards, terminated, truncated, infos = venv.step(agent.to_env_action(actions))
        for j in np.flatnonzero(running):
            totals[j] += float(rewards[j])
            lengths[j] += 1
            losses = (
                agent.observe(obs[j], actions[j], float(rewards[j]), next_obs[j], terminated[j])
                or losses
            )
            info = {k: v[j] for k, v in infos.items() if not k.startswith("_")}
            if not info.get("failure"):
                info.pop("failure", None)
            last[j] = info
            if step_callback is not None:
                step_callback(j, info)
            flags[j] = terminated[j], truncated[j]
        running &= ~(terminated | truncated)
        obs = next_obs
    agent.episodes += n
    return [
        EpisodeResult(
            float(totals[j]), int(lengths[j]), bool(flags[j, 0]), bool(flags[j, 1]), last[j], losses
        )
        for j in range(n)
    ]


def learn(
    env: gym.Env,
    agent: DDPG,
    total_episodes: int | None = None,
    seed: int = 0,
    on_episode: Any = None,
    total_steps: int | None = None,
) -> list[EpisodeResult]:
    """Train until ``agent.episodes == total_episodes`` or ``agent.global_step == total_steps``.

    Give either budget or both (the first reached ends the run). Episode ``k`` (counted
    from 0 over the whole run, resumed or not) resets the env with seed ``seed + k``, so a
    run interrupted after episode ``k`` and resumed from a checkpoint taken there continues
    exactly as an uninterrupted run would. The step budget may end the last episode early
    (that partial episode counts as one). ``on_episode(result)`` runs after each episode
    (logging, checkpointing).
    """
    if total_episodes is None and total_steps is None:
        raise ValueError("learn() needs a budget: total_episodes, total_steps or both")
    results = []
    while (total_episodes is None or agent.episodes < total_episodes) and (
        total_steps is None or agent.global_step < total_steps
    ):
        left = None if total_steps is None else total_steps - agent.global_step
        result = run_episode(env, agent, seed=seed + agent.episodes, learn=True, max_steps=left)
        results.append(result)
        if on_episode is not None:
            on_episode(result)
    return results
