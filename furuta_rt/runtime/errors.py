"""The errors of the runtime's requests."""


class SupervisorError(Exception):
    """A request that cannot be carried out now; the message says why."""
