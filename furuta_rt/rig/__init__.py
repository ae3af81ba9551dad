"""The environments on the rig, through the daemon (docs/envs.md, "On the rig
through the daemon"): :class:`~furuta_rt.rig.env.RigEnv`, registered as
``FurutaRT/RigSwingUp-v0`` and ``FurutaRT/RigBalance-v0`` by
``import furuta_rt.envs``.

A layer of its own above ``runtime`` and ``envs`` (pyproject.toml's
contract): it is a client of the daemon (the control socket, the log ring,
the action slot) and speaks the tasks of :mod:`furuta_rt.envs.tasks`."""
