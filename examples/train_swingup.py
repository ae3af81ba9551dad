#!/usr/bin/env python3
"""Train a swing-up-and-hold policy on FurutaRT/SwingUp-v0 with
stable-baselines3's SAC, then evaluate it on perturbed plants.

Optional (not in CI): ``pip install 'furuta-rt[rl]' stable-baselines3``
(which needs PyTorch; a CPU build is enough).

    nice -n 10 python examples/train_swingup.py --steps 60000 --out sac_swingup.zip
    python examples/train_swingup.py --eval-only --out sac_swingup.zip --episodes 50

Training runs the C vector environment (``make_vec``, 8 environments); the
policy sees (q1, sin q2, cos q2, dq1, dq2) of the measured angles and the
tick's velocity estimate.  Evaluation: 20 seeded episodes on plants drawn
around the nominal one (theta +-10 %, friction x0.5-1.5, action delay 0-3
ticks, encoder 2000-8192 counts per revolution); an episode succeeds when
it is not ended by a hard limit and |q2| < 0.2 rad over its last second.
The figures it prints are in docs/envs.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym

import furuta_rt.envs  # noqa: F401

ENV_KW = dict(
    overrides={"safety.tau_max_nm": 2.0, "velocity.method": "filtered"},
    control_period_s=0.02,
    episode_s=5.0,
)
PERTURBED = {
    "theta": {
        "box": {
            f"theta{i}": [v * 0.9, v * 1.1]
            for i, v in zip(range(1, 6), (0.0619, 0.0149, 0.0185, 0.0131, 0.5076))
        }
    },
    "friction": [0.5, 1.5],
    "delay_ticks": [0, 3],
    "counts_per_rev": [2000, 4000, 8192],
}


def features(obs: np.ndarray) -> np.ndarray:
    """(q1, sin q2, cos q2, dq1 / 10, dq2 / 10) of an observation (or rows)."""
    o = np.asarray(obs, dtype=np.float32)
    q1, q2, dq1, dq2 = o[..., 0], o[..., 1], o[..., 2], o[..., 3]
    return np.stack([q1, np.sin(q2), np.cos(q2), dq1 / 10, dq2 / 10], axis=-1)


def evaluate(model, episodes: int = 20, seed: int = 1000) -> dict:
    env = gym.make("FurutaRT/SwingUp-v0", randomize=PERTURBED, **ENV_KW)
    ok, returns, causes = 0, [], []
    tail = int(round(1.0 / ENV_KW["control_period_s"]))
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        q2s, ret = [], 0.0
        while True:
            a, _ = model.predict(features(obs), deterministic=True)
            obs, r, term, trunc, info = env.step(a)
            q2s.append(obs[1])
            ret += r
            if term or trunc:
                break
        causes.append(info["trip_cause"])
        returns.append(ret)
        ok += bool(trunc and not term and np.max(np.abs(q2s[-tail:])) < 0.2)
    return {
        "episodes": episodes,
        "succeeded": ok,
        "mean_return": float(np.mean(returns)),
        "causes": causes,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60000, help="environment steps to train")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gradient-steps", type=int, default=4, help="SAC updates per vector step")
    ap.add_argument("--out", default="sac_swingup.zip")
    ap.add_argument(
        "--checkpoint-every", type=int, default=0, help="save the model every N steps (0: never)"
    )
    ap.add_argument("--eval-only", action="store_true", help="evaluate --out, do not train")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    args = ap.parse_args()
    try:
        import torch
        from stable_baselines3 import SAC
        from stable_baselines3.common.callbacks import CheckpointCallback
        from stable_baselines3.common.vec_env import VecMonitor
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv
    except ImportError:
        sys.exit(
            "this example needs stable-baselines3 (and PyTorch): pip install stable-baselines3"
        )
    # one thread: the networks are small, and on a loaded shared machine a
    # pool of threads competes with the environments and everyone else
    torch.set_num_threads(1)
    if args.eval_only:
        report(evaluate(SAC.load(args.out), args.episodes))
        return

    venv = gym.make_vec(
        "FurutaRT/SwingUp-v0",
        num_envs=args.envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        **ENV_KW,
    )
    sb3_env = VecMonitor(GymnasiumVecEnv(venv, VecEnv))
    model = SAC(
        "MlpPolicy",
        sb3_env,
        seed=args.seed,
        verbose=0,
        learning_starts=2000,
        train_freq=1,
        gradient_steps=args.gradient_steps,
        batch_size=256,
    )
    callback = None
    if args.checkpoint_every > 0:
        every = max(1, args.checkpoint_every // args.envs)
        callback = CheckpointCallback(every, str(Path(args.out).with_suffix("")) + "_ckpt")
    t0, c0 = time.time(), time.process_time()
    model.learn(total_timesteps=args.steps, callback=callback)
    wall, cpu = time.time() - t0, time.process_time() - c0
    model.save(args.out)
    print(
        f"SAC, {args.steps} environment steps ({args.envs} environments, "
        f"{args.gradient_steps} updates a vector step), {wall:.0f} s wall, {cpu:.0f} s CPU",
        flush=True,
    )
    report(evaluate(model, args.episodes))


def report(res: dict) -> None:
    print(
        f"perturbed plants: {res['succeeded']}/{res['episodes']} swung up and held, "
        f"mean return {res['mean_return']:.1f}; ends: {sorted(set(res['causes']))}",
        flush=True,
    )


def GymnasiumVecEnv(venv, VecEnv):  # noqa: N802 - a class made on demand (SB3 is optional)
    """stable-baselines3's VecEnv over the vector environment made with
    autoreset_mode="SameStep" (SB3's own autoreset: the final observation
    in info)."""

    class _Adapter(VecEnv):
        def __init__(self) -> None:
            box = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
            super().__init__(venv.num_envs, box, venv.single_action_space)
            self._actions = None
            self._seed = None

        def reset(self):
            obs, _ = venv.reset(seed=self._seed)
            return features(obs)

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, r, term, trunc, info = venv.step(self._actions)
            done = term | trunc
            infos = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = features(info["final_obs"][i])
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            return features(obs), r.astype(np.float32), done, infos

        def close(self):
            venv.close()

        def get_attr(self, name, indices=None):
            if name in ("observation_space", "action_space"):
                return [getattr(self, name)] * self.num_envs
            return [getattr(venv, name, None)] * self.num_envs

        def set_attr(self, name, value, indices=None):
            pass

        def env_method(self, name, *args, indices=None, **kw):
            return [None] * self.num_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

        def seed(self, seed=None):
            self._seed = seed
            return [seed]

    return _Adapter()


if __name__ == "__main__":
    main()
