"""Exception types of hldesign.

Every error a user can cause (bad parameter file, malformed rig log, unstable
step size, solver failure) is raised as a subclass of :class:`HLDesignError`
with a message that names the file, the field and the offending value.  The
command-line interface turns these into one line on stderr and exit code 2.
"""


class HLDesignError(Exception):
    """Base class of all errors hldesign raises on purpose."""


class ParameterError(HLDesignError, ValueError):
    """An invalid parameter file, key or value."""


class LogFormatError(HLDesignError, ValueError):
    """A malformed rig log (names the file and the line)."""


class StepSizeError(HLDesignError, ValueError):
    """A time step for which the integrator would be unstable or inaccurate."""


class SolverError(HLDesignError, RuntimeError):
    """A numerical solver (IPOPT, CVODES, root finder) failed."""


class OutputExistsError(HLDesignError, FileExistsError):
    """Refusing to overwrite an existing file or directory."""


class ResourceLimitError(HLDesignError, MemoryError):
    """Work that would exceed the time or memory budget (names the estimate and the knob)."""
