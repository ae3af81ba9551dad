"""RigEnv: a Furuta task on the rig (or the simulated board), through the
running daemon.

Why a class of its own and not ``FurutaEnv(..., daemon=...)``: the simulated
env owns its loop in-process (seeded physics, randomisation, free-run
ticks); this one owns nothing but a client of a daemon that outlives it.
Its step waits for real ticks, its reset moves a real pendulum for seconds,
it cannot be seeded or randomised, and closing it must leave the rig safe.
What they share is the task: the observation, the action's scale, the
reward (:mod:`furuta_rt.envs.tasks`) and a trip as ``terminated``.

The daemon runs ``controller.kind: external`` (the action slot) with
``swing_up.let_down: true``:

* ``step(a)`` writes ``a * safety.tau_max_nm`` into the action slot (the
  tick takes it at its next tick), waits until the daemon's log ring has
  ``control_period_s`` more ticks, and observes the newest record: what the
  controller saw (``q1_m``, ``q2_m``, the velocity estimates).  A trip of
  the tick (the limits, ``action_stale`` when this process writes nothing in
  time) ends the episode ``terminated`` with its cause in ``info``; Balance
  also ends, with cause ``q2_limit``, when |q2| passes safety.q2_limit_rad
  (the external kind is a hanging kind: the tick does not check it), and the
  rig is let down at once.
* ``reset()`` brings the pendulum to the task's start by itself: the
  daemon's ``rest`` (the tick's let-down: the energy out, the arm centred,
  from any state), then ``arm``: SwingUp (``arming.mode: catch``) engages
  in the catch window around hanging; Balance (``arming.mode: swing_up``)
  swings up and catches, and the tick hands over to the external kind.
  While it waits it writes zero actions, so the stale bound holds.
* ``close()`` lets the pendulum down if the episode is running and gives the
  slot up; a process that dies instead trips ``action_stale``.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any, Dict, Optional, Tuple, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from furuta_rt.config import ConfigError, load_config, validate
from furuta_rt.config.types import Config
from furuta_rt.core import lib, trip_name
from furuta_rt.envs import tasks
from furuta_rt.envs.config import ticks_per_step
from furuta_rt.runtime import client
from furuta_rt.runtime.action import ActionSlot

#: the daemon's arming.mode per task: how the tick reaches the task's start
ARMING = {"SwingUp": "catch", "Balance": "swing_up"}
#: how often reset() polls (and writes its zero action), s
POLL_S = 0.005


class RigError(RuntimeError):
    """The rig did not reach the start, or the daemon refused; says what to do."""


class RigEnv(gym.Env):
    """``task``: "SwingUp" or "Balance"; ``config``: the daemon's config file
    (where its socket is); ``control_period_s``: the action's hold, a
    multiple of loop.period_s and below controller.external.stale_s;
    ``episode_s``: the time limit (default: the task's); ``timeout_s``: how
    long reset() may take per stage (rest, engage)."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        task: str = "SwingUp",
        config: Union[str, Path, None] = None,
        control_period_s: float = 0.02,
        episode_s: Optional[float] = None,
        timeout_s: float = 60.0,
        start_q1_rad: float = 0.15,
        start_speed_rad_s: float = 0.5,
        render_mode: Optional[str] = None,
    ) -> None:
        if task not in ARMING:
            raise ConfigError("task", task, "one of " + ", ".join(ARMING) + " on the rig")
        if config is None:
            raise ConfigError("config", None, "the daemon's config file (its socket)")
        self.task = tasks.TASKS[task]
        local = load_config(config)
        got = client.request(local, "get")
        if not got.get("ok"):
            raise RigError(f"the daemon refused get: {got.get('error')}")
        # what the daemon runs, checked and typed as a file would be
        self.cfg: Config = validate(got["value"], source="the daemon's get")
        _check_daemon(self.cfg, task)
        self.ticks = ticks_per_step(self.cfg, control_period_s)
        self.period_s = float(self.cfg.loop.period_s)
        self.control_period_s = self.ticks * self.period_s
        stale = float(self.cfg.controller.external.stale_s)
        if self.control_period_s >= stale:
            raise ConfigError(
                "control_period_s",
                control_period_s,
                f"below the daemon's controller.external.stale_s = {stale:g} s "
                "(each step writes one action)",
            )
        self.episode_s = float(episode_s if episode_s is not None else self.task.episode_s)
        self.timeout_s = float(timeout_s)
        self.start_q1_rad = float(start_q1_rad)
        self.start_speed_rad_s = float(start_speed_rad_s)
        # the arm centring of SwingUp's reset, a PD through the slot tuned on
        # the arm's inertia theta1: omega 2.5 rad/s, critically damped
        th1 = float(self.cfg.model.theta1)
        self._centre_kp, self._centre_kd = th1 * 2.5**2, 2 * th1 * 2.5
        self.tau_max_nm = float(self.cfg.safety.tau_max_nm)
        self.q2_limit = float(self.cfg.safety.q2_limit_rad) if self.task.q2_limit else 0.0
        self._w = tasks.REWARD_W[task]
        self._target: Any = local
        st = self._status()
        self.ring, self._ring_fd = client.open_ring(local, st["ring"])
        owners, _ = client.ring_owners(local)
        if not st.get("action_slot"):
            raise RigError("the daemon has no action slot: run controller.kind: external")
        self.slot = ActionSlot.open(st["action_slot"], owners)
        self.slot.claim()
        lo, hi = tasks.bounds(self.task, self.cfg)
        self._lo, self._hi = lo, hi
        self.observation_space = spaces.Box(lo, hi, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.render_mode = render_mode
        self._steps = 0
        self._running = False

    # -- the daemon ------------------------------------------------------------
    def _request(self, cmd: str) -> Dict[str, Any]:
        r = client.request(self._target, cmd)
        if not r.get("ok"):
            raise RigError(f"the daemon refused {cmd}: {r.get('error')}")
        return r

    def _status(self) -> Dict[str, Any]:
        return dict(self._request("status")["status"])

    def _latest(self) -> np.void:
        recs = self.ring.peek_latest(1)
        while not len(recs):
            time.sleep(POLL_S)
            recs = self.ring.peek_latest(1)
        return recs[-1]

    def _wait(self, want: str, what: str) -> Dict[str, Any]:
        """Poll the daemon until its state is ``want``, writing zero actions."""
        end = time.monotonic() + self.timeout_s
        while True:
            self.slot.write(0.0)
            st = self._status()
            if st["state"] == want:
                return st
            if st["state"] == "TRIPPED" and want != "TRIPPED":
                raise RigError(f"{what}: the loop tripped ({st['trip_cause']})")
            if time.monotonic() > end:
                raise RigError(
                    f"{what}: not {want} within {self.timeout_s:g} s (state {st['state']}, "
                    f"mode {st.get('mode')}); check the rig"
                )
            time.sleep(POLL_S)

    # -- gymnasium.Env -----------------------------------------------------------
    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)  # the rig cannot be seeded: only np_random is
        self._running = False
        why = ""
        for _attempt in range(3):
            self.slot.write(0.0)
            self._request("rest")
            self._wait("DISARMED", "the let-down")
            rest = self._latest()
            self._request("arm")
            self._wait("ENGAGED", "the engagement")
            why = self._centre() if self.task.name == "SwingUp" else ""
            if not why:
                break
        else:
            raise RigError(f"reset: the start was not reached in 3 attempts ({why})")
        rec = self._latest()
        self._steps = 0
        self._running = True
        info = {
            "t": float(rec["t"]),
            "tick": int(rec["tick"]),
            "rest": {"q1": float(rest["q1_m"]), "q2": float(rest["q2_m"])},
        }
        return self._obs(rec), info

    def _centre(self) -> str:
        """SwingUp: the arm to q1 = 0 by a PD through the slot (the let-down
        leaves it where the energy ran out), then the start checked: hanging,
        |q1| <= start_q1_rad, both speeds <= start_speed_rad_s.  '' when
        reached, else why not (reset lets down again)."""
        end = time.monotonic() + self.timeout_s
        calm = 0
        while time.monotonic() < end:
            rec = self._latest()
            if int(rec["state"]) != lib.FR_STATE_ENGAGED:
                return f"the loop left ENGAGED ({trip_name(int(rec['trip_cause']))})"
            q1, dq1 = float(rec["q1_m"]), float(rec["dq1_est"])
            q2, dq2 = float(rec["q2_m"]), float(rec["dq2_est"])
            at = abs(q1) <= self.start_q1_rad and max(abs(dq1), abs(dq2)) <= self.start_speed_rad_s
            calm = calm + 1 if at and abs(math.remainder(q2 - math.pi, 2 * math.pi)) < 0.2 else 0
            if calm >= 5:
                self.slot.write(0.0)
                return ""
            tau = -self._centre_kp * q1 - self._centre_kd * dq1
            w0 = self.ring.write_count
            self.slot.write(max(-self.tau_max_nm, min(self.tau_max_nm, tau)))
            while self.ring.write_count < w0 + self.ticks:
                time.sleep(min(POLL_S, 0.25 * self.control_period_s))
            if abs(dq2) > 4 * self.start_speed_rad_s:
                return f"the pendulum swings (dq2 {dq2:.2f} rad/s)"
        return f"the arm not centred within {self.timeout_s:g} s"

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        a = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -1.0, 1.0))
        w0 = self.ring.write_count
        n = self.slot.write(a * self.tau_max_nm)
        target = w0 + self.ticks
        while self.ring.write_count < target:
            time.sleep(min(POLL_S, 0.25 * self.control_period_s))
        rec = self._latest()
        self._steps += 1
        obs = self._obs(rec)
        r = self._reward(rec, a)
        cause = (
            trip_name(int(rec["trip_cause"])) if int(rec["state"]) == lib.FR_STATE_TRIPPED else ""
        )
        if not cause and int(rec["state"]) != lib.FR_STATE_ENGAGED:
            cause = "disengaged"  # disarmed or stopped from outside
        if not cause and self.q2_limit and abs(float(rec["q2_m"])) > self.q2_limit:
            cause = "q2_limit"  # the env's bound (a hanging kind's tick skips it)
            self._request("rest")
        terminated = bool(cause)
        truncated = not terminated and self._steps * self.control_period_s >= self.episode_s - 1e-9
        info: Dict[str, Any] = {"t": float(rec["t"]), "tick": int(rec["tick"]), "action": n}
        info["acked"] = self.slot.acked
        if terminated or truncated:
            self._running = False
            info["trip_cause"] = cause or "none"
        return obs, r, terminated, truncated, info

    def close(self) -> None:
        slot = getattr(self, "slot", None)
        if slot is None:
            return
        try:
            if self._running and self._status()["state"] == "ENGAGED":
                self._request("rest")  # the let-down, not a stale trip
        except (client.ClientError, RigError):
            pass
        finally:
            slot.release()
            os.close(self._ring_fd)
            self.slot = None  # type: ignore[assignment]

    # -- the task ----------------------------------------------------------------
    def _obs(self, rec: np.void) -> np.ndarray:
        o = np.array([rec["q1_m"], rec["q2_m"], rec["dq1_est"], rec["dq2_est"]], dtype=np.float64)
        return np.clip(o, self._lo, self._hi)

    def _reward(self, rec: np.void, a: float) -> float:
        """The task's reward from the step's last tick (tasks.REWARD_W, the C
        step's formula: w0 + w1 (1 + cos q2)/2 - w2 q1^2 - w3 q2^2 - w4 (qd1 -
        q1)^2 - w5 a^2)."""
        w = self._w
        q1, q2 = float(rec["q1_m"]), float(rec["q2_m"])
        e = float(rec["qd1"]) - q1 if math.isfinite(float(rec["qd1"])) else 0.0
        return float(
            w[0]
            + w[1] * (1 + math.cos(q2)) / 2
            - w[2] * q1 * q1
            - w[3] * q2 * q2
            - w[4] * e * e
            - w[5] * a * a
        )


def _check_daemon(cfg: Config, task: str) -> None:
    """The daemon runs what the task needs, or a ConfigError naming the key."""
    if cfg.controller.kind != "external":
        raise ConfigError(
            "controller.kind", cfg.controller.kind, "external (the daemon's, for the rig env)"
        )
    if not cfg.swing_up.let_down:
        raise ConfigError("swing_up.let_down", False, "true: reset() lets the pendulum down")
    if cfg.arming.mode != ARMING[task]:
        raise ConfigError(
            "arming.mode",
            cfg.arming.mode,
            f"{ARMING[task]!r} for {task} (how the tick reaches its start)",
        )
