"""Differentiable trajectories: the whole run as one CasADi expression of the parameters.

``trajectory_function(model, speed, irregularity, dt, ...)`` returns a CasADi
Function ``p -> Y`` (outputs at every sample, ``(ny, N + 1)``) built from the
RK4 step with ``mapaccum``, so exact first and second derivatives with respect
to any model parameter come from algorithmic differentiation.  The loads'
positions and span switching are fixed data of the run (derivatives with
respect to speed or geometry are refused by :meth:`Model.parameter_index`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hldesign.simulation.integrators import rk4_step
from hldesign.simulation.schedule import InputSchedule, build_schedule
from hldesign.simulation.simulate import default_run, faded_irregularity

__all__ = ["Trajectory", "trajectory_function"]


@dataclass
class Trajectory:
    """A run as a CasADi Function of the parameter vector.

    Attributes
    ----------
    function : casadi.Function
        ``p -> Y`` with ``Y`` of shape ``(n_outputs, N + 1)``.
    schedule : InputSchedule
        The run's inputs.
    output_names : list[str]
        Row names of ``Y``.
    """

    function: ca.Function
    schedule: InputSchedule
    output_names: list

    def row(self, name: str) -> int:
        """Row index of an output."""
        return self.output_names.index(name)


def trajectory_function(model, speed: float, irregularity=None, dt: float = 1e-3,
                        distance: float | None = None, start_position: float | None = None,
                        outputs=None, fade_in: float | None = None) -> Trajectory:
    """Build the run ``p -> outputs`` as a differentiable CasADi Function.

    Parameters
    ----------
    model : Model
        Model to simulate.
    speed : float or SpeedProfile
        [m/s], or a speed profile (:mod:`hldesign.simulation.speed_profile`).
    irregularity : TrackIrregularity, optional
        Track profiles.
    dt : float
        RK4 step [s].
    distance : float, optional
        Run length [m] (default: the whole guideway, see ``default_run``; a varying
        profile runs to its last knot).
    start_position : float, optional
        Car-body centre at t = 0 [m].
    outputs : list[str], optional
        Output names to keep (default all).
    fade_in : float, optional
        Fade-in length [m] of the irregularity, as in
        :func:`~hldesign.simulation.simulate` (default 50 m; 0 disables it).
    """
    from hldesign.simulation.speed_profile import as_profile

    start, dist = default_run(model)
    start = start if start_position is None else start_position
    dist = dist if distance is None else distance
    irregularity, _ = faded_irregularity(model, irregularity, start, fade_in)
    profile = as_profile(speed)
    if profile.is_constant:
        n_steps = max(1, int(np.ceil(dist / (profile.max_speed * dt) - 1e-9)))
    else:
        duration = profile.duration if distance is None else profile.time_at(distance)
        n_steps = max(1, int(np.ceil(duration / dt - 1e-9)))
    speed = profile
    sched = build_schedule(model, speed, dt, n_steps, start, irregularity)
    step = rk4_step(model, dt)
    p = ca.MX.sym("p", model.p.numel())
    X, _ = step.mapaccum(n_steps)(ca.DM.zeros(model.nx), ca.DM(sched.packed()), p)
    X = ca.horzcat(ca.DM.zeros(model.nx), X)
    names = list(outputs or [n for n in model.output_names])
    idx = [model.output_names.index(n) for n in names]
    yfun = model.function("outputs")
    sel = ca.Function("sel", [model.x, model.u, model.p],
                      [yfun(model.x, model.u, model.p)[idx]])
    Y = sel.map(n_steps + 1)(X, ca.DM(sched.u_start), p)
    return Trajectory(ca.Function("trajectory", [p], [Y], ["p"], ["Y"]), sched, names)
