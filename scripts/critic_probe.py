"""Does a trained critic value the stiff corner (kp 11000) above its own actor's action?

On the states the learner's deterministic policy visits (one episode of its policy
file's env, seed 0), prints the critic's mean Q of: mu(s); mu(s) with every kp at the box
top; the paper's PID (kp 8000, ki and kd at the box bottom, as ``train`` starts them);
the stiff corner with ki and kd low; the share of states where the critic prefers kp at
the top; and dQ/da at mu(s) per gain. Set beside the returns those fixed gains really
earn (``scripts/reward_check.py``).

Run: ``python scripts/critic_probe.py RUN_DIR/checkpoint.pt RUN_DIR/policy.pt``
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from rl.checkpoint import load_agent
from rl.compare import load_policy_env


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", help="the run's checkpoint.pt (the whole learner)")
    p.add_argument("policy", help="the run's policy.pt (names the env)")
    args = p.parse_args()
    _, env, _ = load_policy_env(args.policy, record=False)
    agent, _ = load_agent(
        args.checkpoint, "StewartPID-v0", env.observation_space, env.action_space, kind="agent"
    )
    obs, _ = env.reset(seed=0)
    states, done = [], False
    while not done:
        states.append(obs)
        obs, _, terminated, truncated, _ = env.step(agent.to_env_action(agent.policy(obs)))
        done = terminated or truncated
    s = torch.as_tensor(np.array(states, dtype=np.float32))
    agent.critic.eval()
    agent.actor.eval()
    with torch.no_grad():
        mu = agent.actor(s[:, : agent.actor_inputs])
        stiff_mu = mu.clone()
        stiff_mu[:, :6] = 1.0
        pid = torch.zeros_like(mu)
        pid[:, 6:] = -0.98
        stiff = pid.clone()
        stiff[:, :6] = 1.0
        q = {
            k: agent.critic(s, a).squeeze(-1)
            for k, a in (
                ("mu", mu),
                ("mu, kp top", stiff_mu),
                ("PID", pid),
                ("kp top, ki kd low", stiff),
            )
        }
    print(f"{len(s)} states; mean Q: " + ", ".join(f"{k} {v.mean():.3f}" for k, v in q.items()))
    print(
        f"share of states with Q(mu, kp top) > Q(mu): {(q['mu, kp top'] > q['mu']).float().mean():.2f}"
    )
    mu.requires_grad_(True)
    agent.critic(s, mu).sum().backward()
    assert mu.grad is not None
    for k, name in enumerate(("kp", "ki", "kd")):
        g = mu.grad[:, 6 * k : 6 * k + 6]
        print(
            f"mean dQ/d{name}: {np.round(g.mean(0).numpy(), 4)}  share > 0: "
            f"{np.round((g > 0).float().mean(0).numpy(), 2)}"
        )
    kp = mu[:, :6].detach()
    print(
        f"mu's kp (normalised): mean {np.round(kp.mean(0).numpy(), 2)}, std {np.round(kp.std(0).numpy(), 2)}"
    )


if __name__ == "__main__":
    main()
