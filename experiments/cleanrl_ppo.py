"""A CleanRL-style PPO loop (one file, plain PyTorch) on a learnable id.

    PYTHONPATH=$PWD python experiments/cleanrl_ppo.py --env-id CropRowLearn-v1 \
        --total-timesteps 40000 --out results/cleanrl_ppo

CleanRL's ``ppo_continuous_action.py`` on gymnasium's own vector API and wrappers:
``gymnasium.make_vec`` (``SyncVectorEnv``) with ``AutoresetMode.SAME_STEP``, so a finished
episode's last observation comes back in ``info["final_obs"]`` and no step is spent on a
reset; ``gymnasium.wrappers.vector.RecordEpisodeStatistics`` for the curve,
``NormalizeReward`` and ``ClipReward`` as CleanRL stacks them. An episode cut by the
time limit (truncated, not failed) is bootstrapped with the value of its final
observation, and one that ended is not bootstrapped across the reset: CleanRL's script,
written for gymnasium 0.x, reads ``info["final_info"]`` the 0.x way and treats a
truncation as a termination. The id already gives the decision rate, the scaled
observation and the [-1, 1] action, so nothing else is wrapped. Hyperparameters are
``configs/agents/ppo_features.yaml``'s (4 envs, 512 steps each, batches of 256, 10
epochs, 64-64 tanh actor and critic, log std -1, lr 3e-4).

Writes ``OUT/episodes.csv`` (global step, return, length, success of each training
episode) and prints the run's CPU and wall seconds and decisions/s.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Normal


def _layer(n_in: int, n_out: int, std: float = float(np.sqrt(2))) -> nn.Linear:
    layer = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, 0.0)
    return layer


class Agent(nn.Module):
    """CleanRL's actor-critic: separate 64-64 tanh networks, a state-independent log std."""

    def __init__(self, n_obs: int, n_act: int, log_std: float) -> None:
        super().__init__()
        self.critic = nn.Sequential(_layer(n_obs, 64), nn.Tanh(), _layer(64, 64), nn.Tanh(),
                                    _layer(64, 1, 1.0))
        self.actor_mean = nn.Sequential(_layer(n_obs, 64), nn.Tanh(), _layer(64, 64), nn.Tanh(),
                                        _layer(64, n_act, 0.01))
        self.actor_logstd = nn.Parameter(torch.full((1, n_act), log_std))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.value(x)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]  # one line, exit 2
        print(f"cleanrl_ppo: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = _Parser(description=__doc__.splitlines()[0])
    p.add_argument("--env-id", default="CropRowLearn-v1")
    p.add_argument("--total-timesteps", type=int, default=40_000)
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--num-steps", type=int, default=512)
    p.add_argument("--minibatch-size", type=int, default=256)
    p.add_argument("--update-epochs", type=int, default=10)
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--log-std-init", type=float, default=-1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("results/cleanrl_ppo"))
    a = p.parse_args(argv)
    checks = (("--total-timesteps", a.total_timesteps >= 1), ("--num-envs", a.num_envs >= 1),
              ("--num-steps", a.num_steps >= 1), ("--seed", a.seed >= 0),
              ("--minibatch-size", 1 <= a.minibatch_size <= a.num_envs * a.num_steps))
    for flag, ok in checks:
        if not ok:
            print(f"cleanrl_ppo: error: bad {flag}", file=sys.stderr)
            raise SystemExit(2)
    import crowrow_env.learnable as learnable

    if a.env_id not in learnable.LEARN_IDS:
        print(f"cleanrl_ppo: error: --env-id {a.env_id!r} is not one of "
              f"{list(learnable.LEARN_IDS)}", file=sys.stderr)
        raise SystemExit(2)
    return a


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    import crowrow_env  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    torch.manual_seed(a.seed)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    envs = gym.make_vec(f"crowrow_env:{a.env_id}", num_envs=a.num_envs,
                        vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.NormalizeReward(envs, gamma=a.gamma)
    envs = gym.wrappers.vector.ClipReward(envs, -10.0, 10.0)
    n_obs, n_act = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    agent = Agent(n_obs, n_act, a.log_std_init)
    opt = torch.optim.Adam(agent.parameters(), lr=a.learning_rate, eps=1e-5)
    T, N = a.num_steps, a.num_envs
    obs_b = torch.zeros((T, N, n_obs))
    act_b = torch.zeros((T, N, n_act))
    logp_b, rew_b, done_b, val_b = (torch.zeros((T, N)) for _ in range(4))
    low, high = envs.single_action_space.low, envs.single_action_space.high
    a.out.mkdir(parents=True, exist_ok=True)
    rows: list[tuple[int, float, int, float]] = []
    obs_np, _ = envs.reset(seed=a.seed)
    obs = torch.as_tensor(obs_np, dtype=torch.float32)
    step = 0
    env_s = update_s = 0.0
    while step < a.total_timesteps:
        t0 = time.process_time()
        for t in range(T):
            step += N
            obs_b[t] = obs
            with torch.no_grad():
                action, logp, _, value = agent.act(obs)
            act_b[t], logp_b[t], val_b[t] = action, logp, value
            obs_np, reward, term, trunc, info = envs.step(np.clip(action.numpy(), low, high))
            reward = np.asarray(reward, np.float32)
            if "_final_obs" in info:  # bootstrap the episodes cut by the time limit
                for i in np.flatnonzero(info["_final_obs"] & trunc & ~term):
                    final = torch.as_tensor(info["final_obs"][i], dtype=torch.float32)
                    with torch.no_grad():
                        reward[i] += a.gamma * float(agent.value(final[None])[0])
            rew_b[t] = torch.as_tensor(reward)
            done_b[t] = torch.as_tensor(term | trunc, dtype=torch.float32)
            obs = torch.as_tensor(obs_np, dtype=torch.float32)
            if "_episode" in info:
                ok = info.get("final_info", {}).get("is_success", np.zeros(N))
                for i in np.flatnonzero(info["_episode"]):
                    rows.append((step, float(info["episode"]["r"][i]),
                                 int(info["episode"]["l"][i]), float(ok[i])))
        t1 = time.process_time()
        with torch.no_grad():  # GAE; done_b[t] ends the episode after step t
            next_value = agent.value(obs)
            adv = torch.zeros_like(rew_b)
            last = torch.zeros(N)
            for t in reversed(range(T)):
                nv = next_value if t == T - 1 else val_b[t + 1]
                live = 1.0 - done_b[t]
                delta = rew_b[t] + a.gamma * nv * live - val_b[t]
                last = delta + a.gamma * a.gae_lambda * live * last
                adv[t] = last
            ret = adv + val_b
        b_obs, b_act = obs_b.reshape(-1, n_obs), act_b.reshape(-1, n_act)
        b_logp, b_adv, b_ret = logp_b.reshape(-1), adv.reshape(-1), ret.reshape(-1)
        for _ in range(a.update_epochs):
            for mb in torch.randperm(T * N).split(a.minibatch_size):
                _, logp, _, value = agent.act(b_obs[mb], b_act[mb])
                ratio = (logp - b_logp[mb]).exp()
                mb_adv = (b_adv[mb] - b_adv[mb].mean()) / (b_adv[mb].std() + 1e-8)
                pg = torch.max(-mb_adv * ratio,
                               -mb_adv * ratio.clamp(1 - a.clip_coef, 1 + a.clip_coef)).mean()
                v_loss = 0.5 * ((value - b_ret[mb]) ** 2).mean()
                opt.zero_grad()
                (pg + a.vf_coef * v_loss).backward()
                nn.utils.clip_grad_norm_(agent.parameters(), a.max_grad_norm)
                opt.step()
        env_s += t1 - t0
        update_s += time.process_time() - t1
        recent = rows[-10:]
        if recent:
            print(f"step {step}: last {len(recent)} episodes' return "
                  f"{np.mean([r[1] for r in recent]):.0f}, length "
                  f"{np.mean([r[2] for r in recent]):.0f}, success "
                  f"{np.mean([r[3] for r in recent]):.2f}", flush=True)
    envs.close()
    with open(a.out / "episodes.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "return", "length", "is_success"])
        w.writerows(rows)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    print(f"{step} decisions in {wall:.0f} s wall, {cpu:.0f} CPU-s ({step / wall:.0f} "
          f"decisions/s wall; rollouts {env_s:.0f} CPU-s, PPO updates {update_s:.0f} CPU-s); "
          f"{len(rows)} episodes in {a.out / 'episodes.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
