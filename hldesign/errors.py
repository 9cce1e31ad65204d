"""Exception types of hldesign.

Every error a user can cause (bad parameter file, malformed rig log, unstable
step size, solver failure) is raised as a subclass of :class:`HLDesignError`
with a message that names the file, the field and the offending value.  The
command-line interface turns these into one line on stderr and exit code 2.
"""


def plain_value(x) -> str:
    """A value for an error message: numbers as plain Python reprs (never ``np.float64(0.1)``).

    Parameters
    ----------
    x : object
        The offending value.

    Returns
    -------
    str
    """
    try:
        if isinstance(x, bool) or not hasattr(x, "__float__") or isinstance(x, str):
            return repr(x)
        return repr(float(x))
    except (TypeError, ValueError):
        return repr(x)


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


class OutputWriteError(HLDesignError, OSError):
    """Writing an output file failed (full disk, lost folder); nothing was left at the target.

    Parameters
    ----------
    message : str
        One line naming the file and the reason.
    path : pathlib.Path, optional
        The target file.
    """

    def __init__(self, message: str, path=None):
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""
