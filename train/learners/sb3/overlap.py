"""Rollouts collected in a second process while the learner updates (``coop-push train --overlap``).

Sequential PPO alternates two phases on one core each time: collect a rollout (simulator + policy
inference), then update the networks on it. With ``overlap`` a :class:`RolloutWorker` process owns
the training VecEnv (the batched core, ``VecMonitor``, ``VecNormalize``, the planner of the residual
methods) and a copy of the policy; it collects rollout ``k + 1`` with the weights the learner had
*before* its update on rollout ``k``, while the learner runs that update on the other core. Every
update therefore learns from data one update old (the policy lag of asynchronous PPO variants,
e.g. APPO / IMPALA's one-step lag; PPO's ratio and clipping are taken against the behaviour
policy's stored log-probabilities, so the objective stays correct). The learner recomputes the
values (and the time-limit bootstraps) of each rollout with its current critic before GAE, so the
advantages are as fresh as in sequential PPO.

A run is deterministic for its seed: rollout ``k + 1`` always uses the weights before update ``k``,
whatever the timing. Evaluations and checkpoints run between rollouts while the worker waits, so
their time stays out of the training clock as in sequential mode; the observation and return
statistics the worker's ``VecNormalize`` keeps are copied to the learner's after every rollout (for
evaluation and checkpoints). The worker uses a spawned process (not ``fork``: torch's thread pool
does not survive a fork) and stops with the training, also when it fails.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
import traceback
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import set_random_seed

from coop_env import EnvConfig, make_config
from train.config.settings import TrainConfig
from train.learners.process import training_threads
from train.learners.sb3.networks import build_sb3_policy
from train.learners.sb3.venvs import build_training_venv, normalization_state, set_normalization_state

__all__ = ["RolloutWorker"]

#: seconds to wait for the worker to start (imports, numba kernels from the cache)
START_TIMEOUT_S = 300.0
#: seconds to wait for one rollout (about 0.1 s at the default recipe) before giving up
ROLLOUT_TIMEOUT_S = 600.0


class RolloutWorker:
    """A process that collects PPO rollouts on its own training VecEnv (see the module docstring).

    ``request(policy, n_steps)`` sends the policy's weights and starts a rollout; ``receive()``
    returns it (a dict of arrays, see :func:`_collect`). One request may be pending at a time.
    """

    def __init__(self, env_cfg: EnvConfig, tc: TrainConfig, seed: int,
                 init_stats: dict[str, Any] | None = None) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        spec = {"env_config": env_cfg.to_dict(), "training": tc.to_dict(), "seed": int(seed),
                "init_stats": init_stats}
        self.proc = ctx.Process(target=_worker_main, args=(child, spec), daemon=True,
                                name="coop-push-rollout-worker")
        self.proc.start()
        child.close()
        self.pending = False
        #: seconds the worker spent collecting (the rollouts alone)
        self.collect_s = 0.0
        self._expect("ready", START_TIMEOUT_S)

    def _expect(self, kind: str, timeout: float | None = None) -> Any:
        t0 = time.monotonic()
        while not self._conn.poll(1.0):
            if not self.proc.is_alive():
                raise RuntimeError(f"rollout worker exited (code {self.proc.exitcode}) before "
                                   f"sending {kind!r}")
            if timeout is not None and time.monotonic() - t0 > timeout:
                self.close()
                raise RuntimeError(f"rollout worker sent no {kind!r} within {timeout:.0f} s")
        try:
            got, payload = self._conn.recv()
        except EOFError:
            self.proc.join(5.0)
            raise RuntimeError(f"rollout worker exited (code {self.proc.exitcode}) before sending "
                               f"{kind!r}; a spawned worker re-imports the main module, so the "
                               f"training must run from a file or an installed command, not "
                               f"from stdin") from None
        if got == "error":
            self.close()
            raise RuntimeError(f"rollout worker failed:\n{payload}")
        assert got == kind, (got, kind)
        return payload

    def request(self, policy, n_steps: int) -> None:
        if self.pending:
            raise RuntimeError("a rollout is already pending")
        weights = {k: v.detach().cpu().numpy() for k, v in policy.state_dict().items()}
        self._conn.send(("collect", (weights, int(n_steps))))
        self.pending = True

    def receive(self) -> dict[str, Any]:
        if not self.pending:
            raise RuntimeError("no rollout pending")
        data = self._expect("rollout", ROLLOUT_TIMEOUT_S)
        self.pending = False
        self.collect_s += data["seconds"]
        return data

    def close(self) -> None:
        """Stop the worker (it finishes a pending rollout first, for at most 10 s)."""
        if self.proc.is_alive():
            try:
                self._conn.send(("stop", None))
            except (BrokenPipeError, OSError):
                pass
            self.proc.join(10.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5.0)
        self._conn.close()


def _worker_main(conn, spec: dict[str, Any]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the learner handles Ctrl-C and stops us
    try:
        tc = TrainConfig.from_dict(spec["training"])
        with training_threads(tc.torch_threads, tc.sim_threads):
            _serve(conn, tc, spec)
    except (EOFError, KeyboardInterrupt):
        pass
    except BaseException:
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass
    finally:
        conn.close()


def _serve(conn, tc: TrainConfig, spec: dict[str, Any]) -> None:
    """Build the worker's VecEnv and policy, say ready, then collect a rollout per request."""
    set_random_seed(spec["seed"])
    venv0, venv = build_training_venv(make_config(**spec["env_config"]), tc, spec["seed"])
    if spec["init_stats"] is not None:
        set_normalization_state(venv, spec["init_stats"])
    policy = build_sb3_policy(tc, venv0.layout)
    policy.set_training_mode(False)
    state = {"obs": venv.reset(), "starts": np.ones(venv.num_envs, dtype=bool)}
    conn.send(("ready", None))
    while True:
        kind, payload = conn.recv()
        if kind == "stop":
            break
        weights, n_steps = payload
        policy.load_state_dict({k: th.from_numpy(v) for k, v in weights.items()})
        conn.send(("rollout", _collect(policy, venv, state, n_steps)))


def _collect(policy, venv, state: dict[str, Any], n_steps: int) -> dict[str, Any]:
    """One rollout as SB3's ``collect_rollouts`` steps it (sampled actions stored unclipped, the
    env stepped with the clipped ones), without the values: the learner computes those."""
    t0 = time.perf_counter()
    M = venv.num_envs
    low, high = venv.action_space.low, venv.action_space.high
    obs = np.empty((n_steps, M, *venv.observation_space.shape), dtype=np.float32)
    actions = np.empty((n_steps, M, *venv.action_space.shape), dtype=np.float32)
    log_probs = np.empty((n_steps, M), dtype=np.float32)
    rewards = np.empty((n_steps, M), dtype=np.float32)
    starts = np.empty((n_steps, M), dtype=np.float32)
    dones_all = np.zeros((n_steps, M), dtype=bool)
    trunc_t: list[int] = []
    trunc_i: list[int] = []
    trunc_obs: list[np.ndarray] = []
    ep_infos: list[tuple[int, int, dict[str, Any]]] = []
    for t in range(n_steps):
        with th.no_grad():
            dist = policy.get_distribution(th.as_tensor(state["obs"]))
            a = dist.get_actions()
            lp = dist.log_prob(a)
        a_np = a.numpy()
        new_obs, rew, dones, infos = venv.step(np.clip(a_np, low, high))
        obs[t], actions[t], log_probs[t] = state["obs"], a_np, lp.numpy()
        rewards[t], starts[t], dones_all[t] = rew, state["starts"], dones
        for i in np.flatnonzero(dones):
            info = infos[i]
            ep_infos.append((t, int(i), {k: info[k] for k in ("episode", "is_success",
                                                              "TimeLimit.truncated") if k in info}))
            if info.get("TimeLimit.truncated", False) and info.get("terminal_observation") is not None:
                trunc_t.append(t)
                trunc_i.append(int(i))
                trunc_obs.append(info["terminal_observation"])
        state["obs"], state["starts"] = new_obs, dones
    D = obs.shape[2:]
    return {"obs": obs, "actions": actions, "log_probs": log_probs, "rewards": rewards,
            "episode_starts": starts, "dones": dones_all, "last_obs": state["obs"].astype(np.float32),
            "trunc_t": np.asarray(trunc_t, dtype=np.int64), "trunc_i": np.asarray(trunc_i, dtype=np.int64),
            "trunc_obs": (np.stack(trunc_obs).astype(np.float32) if trunc_obs
                          else np.empty((0, *D), dtype=np.float32)),
            "ep_infos": ep_infos, "stats": normalization_state(venv),
            "seconds": time.perf_counter() - t0}
