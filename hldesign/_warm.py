"""The Dask worker plugin of :meth:`hldesign.execution.Executor.warm` (imports distributed)."""

from __future__ import annotations

from distributed import WorkerPlugin

__all__ = ["WarmPlugin"]


class WarmPlugin(WorkerPlugin):
    """Run a warm-up ``fn(*args)`` once in every worker before it takes tasks.

    Registered with ``Client.register_plugin``: the call returns once every current
    worker ran it, and a worker that joins later (added, or restarted by its nanny)
    runs it when it starts.

    Parameters
    ----------
    fn : callable
        Module-level (picklable) function; its result is dropped.
    args : tuple
        Its arguments.
    """

    #: Name of the plugin on the workers (registering again replaces it).
    NAME = "hldesign-warm"

    def __init__(self, fn, args) -> None:
        self.fn, self.args = fn, tuple(args)

    def setup(self, worker) -> None:
        """Run the warm-up in ``worker``'s process."""
        self.fn(*self.args)
