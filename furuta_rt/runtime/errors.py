"""The errors of the runtime's requests."""


class SupervisorError(Exception):
    """A request that cannot be carried out now; the message says why."""


class OutputUnknown(SupervisorError):
    """Zero torque could not be written at the stop: the output may still
    hold torque.  The message says so and what to do."""
