"""Gymnasium environments on the project's own tick (docs/envs.md).

``import furuta_rt.envs`` registers ``FurutaRT/SwingUp-v0``,
``FurutaRT/Balance-v0`` and ``FurutaRT/ArmTracking-v0``; each takes
``config=`` (a project config file), ``overrides=`` (dotted keys as for
``--set``), ``control_period_s=`` (a multiple of the tick) and
``randomize=`` (:mod:`furuta_rt.envs.randomize`).  ``gymnasium.make(id)`` gives
:class:`~furuta_rt.envs.env.FurutaEnv`; ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` the C vector environment
:class:`~furuta_rt.envs.vector.FurutaVectorEnv`.

Needs the ``rl`` extra (``pip install 'furuta-rt[rl]'``: gymnasium).
"""

from __future__ import annotations

try:
    import gymnasium as gym
except ImportError as e:  # pragma: no cover - the extra is missing
    raise ImportError("furuta_rt.envs needs gymnasium: pip install 'furuta-rt[rl]'") from e

from .env import FurutaEnv
from .vector import FurutaVectorEnv

IDS = {
    "FurutaRT/SwingUp-v0": "SwingUp",
    "FurutaRT/Balance-v0": "Balance",
    "FurutaRT/ArmTracking-v0": "ArmTracking",
}

for _id, _task in IDS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="furuta_rt.envs.env:FurutaEnv",
            vector_entry_point="furuta_rt.envs.vector:FurutaVectorEnv",
            kwargs={"task": _task},
        )

#: the same tasks on the rig, through the daemon (furuta_rt/rig: a layer above
#: this one, named here by a string only)
RIG_IDS = {"FurutaRT/RigSwingUp-v0": "SwingUp", "FurutaRT/RigBalance-v0": "Balance"}
for _id, _task in RIG_IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="furuta_rt.rig.env:RigEnv", kwargs={"task": _task})

__all__ = ["IDS", "RIG_IDS", "FurutaEnv", "FurutaVectorEnv"]
