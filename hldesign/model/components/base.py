"""What a model component is, the context components share, and the assembly of a model.

A component (:class:`Component`) adds one part of the system to a
:class:`~hldesign.model.system.SystemBuilder` in three phases, each run for
every component in list order before the next phase starts:

1. :meth:`Component.add_coordinates` - its degrees of freedom (and the inputs
   they need);
2. :meth:`Component.add_elements` - its inputs, force elements (each with its
   stored energy), extra first-order states and element outputs;
3. :meth:`Component.add_outputs` - outputs that need the accelerations.

Components meet through named *ports* of the :class:`CapsuleContext`: the car
body registers ``"carbody"``, the frames ``"frames"``, the guideway
``"guideway"``; a suspension component asks for the bodies it connects.  A new
component (an air spring, lateral guideway bending) is a new class that
provides or uses these ports; no other component changes.  The energy output
comes from the builder's elements (:meth:`SystemBuilder.add_energy_output`),
never from hand bookkeeping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hldesign.errors import ParameterError
from hldesign.model.system import Model, SystemBuilder

__all__ = ["Component", "CapsuleContext", "MagnetSet", "MOTIONS", "assemble"]

#: Motions a layout can have: vertical (bounce, pitch), lateral (sway, yaw), roll.
MOTIONS = ("vertical", "lateral", "roll")


@dataclass(frozen=True)
class MagnetSet:
    """One magnet set of a frame: where it sits and how its gaps are named.

    Attributes
    ----------
    name : str
        ``"<frame>_<side>"`` (3-D) or ``"<frame>"`` (planar layouts).
    frame : str
        Frame name (``"front"`` / ``"rear"``).
    offset : float
        Longitudinal position ahead of the car-body centre [m].
    sign : float
        +1 on the left, -1 on the right, 0 in the planar layouts (no side) [-].
    gap_sign : float
        Orientation of the guidance gap: ``sign`` with two sides, +1 otherwise [-].
    """

    name: str
    frame: str
    offset: float
    sign: float
    gap_sign: float


@dataclass
class CapsuleContext:
    """What the components of one model share.

    Attributes
    ----------
    builder : SystemBuilder
        The model under construction.
    ps : ParameterSet
        Parameter values (SI units).
    motions : frozenset[str]
        Active motions, a subset of :data:`MOTIONS`.
    frames : list[tuple[str, float]]
        ``(name, offset [m])`` of each frame, offset ahead of the car-body centre.
    sides : list[tuple[str or None, float]]
        ``(name, sign)`` of the magnet sides: left (+1) and right (-1) when the
        layout has roll, one unnamed side (0) otherwise.
    frame_half_spacing : float
        Distance from the car-body centre to each frame centre [m].
    magnet_length : float
        Length of every magnet [m].
    purpose : str
        Text naming the model in "needs a parameter" errors.
    ports : dict[str, object]
        Components registered under a role (see :meth:`provide`).
    magnets : list[MagnetChannel]
        Magnet sets and their irregularity inputs (filled by the primary).
    beam : BeamWindow or None
        Guideway window (filled by a flexible guideway).
    load_points : list[tuple[str, float, float]]
        ``(group, offset [m], length [m])`` of the loads on the beam.
    """

    builder: SystemBuilder
    ps: object
    motions: frozenset
    frames: list
    sides: list
    frame_half_spacing: float
    magnet_length: float
    purpose: str
    ports: dict = field(default_factory=dict)
    magnets: list = field(default_factory=list)
    beam: object = None
    load_points: list = field(default_factory=list)

    def P(self, dotted: str):
        """CasADi symbol of parameter ``dotted`` (declared on first use; SI unit of the field)."""
        return self.builder.parameter(dotted, self.ps.require(dotted, f"model {self.purpose}"))

    def has(self, motion: str) -> bool:
        """Whether the layout has ``motion`` (one of :data:`MOTIONS`)."""
        return motion in self.motions

    @property
    def n_sides(self) -> int:
        """Magnet sides per frame [-] (2 with roll, else 1)."""
        return len(self.sides)

    def magnet_sets(self):
        """The magnet sets, frame by frame and side by side (list of :class:`MagnetSet`)."""
        out = []
        for fname, x_off in self.frames:
            for side, sign in self.sides:
                name = f"{fname}_{side}" if side else fname
                gap_sign = sign if self.n_sides > 1 else 1.0
                out.append(MagnetSet(name, fname, x_off, sign, gap_sign))
        return out

    def provide(self, role: str, component) -> None:
        """Register ``component`` as the one playing ``role`` (e.g. ``"guideway"``)."""
        if role in self.ports:
            raise ParameterError(f"model {self.purpose}: two components provide {role!r}")
        self.ports[role] = component

    def port(self, role: str):
        """The component playing ``role``; a clear error if the model has none."""
        try:
            return self.ports[role]
        except KeyError:
            raise ParameterError(
                f"model {self.purpose}: a component needs {role!r}, which no component provides"
            ) from None


class Component:
    """Base class of model components; every phase does nothing by default."""

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Declare degrees of freedom (phase 1)."""

    def add_elements(self, ctx: CapsuleContext) -> None:
        """Declare inputs, force elements, extra states and element outputs (phase 2)."""

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Declare outputs that need accelerations (phase 3).

        Parameters
        ----------
        ctx : CapsuleContext
        acc : callable
            ``acc(dof_name)`` -> acceleration of that coordinate [m/s^2 or rad/s^2].
        """


def assemble(ctx: CapsuleContext, components, options: dict) -> Model:
    """Run the three phases of every component and build the model.

    Parameters
    ----------
    ctx : CapsuleContext
        Shared context (its builder is consumed).
    components : sequence of Component
        In order: the order fixes the order of coordinates, inputs, parameters,
        elements and outputs.
    options : dict
        Recorded as :attr:`Model.options`.

    Returns
    -------
    Model
        With an ``energy`` output [J] when every element is conservative.
    """
    b = ctx.builder
    for c in components:
        c.add_coordinates(ctx)
    for c in components:
        c.add_elements(ctx)
    qdd = b.freeze_accelerations()
    index = {n: i for i, n in enumerate(b.dof_names)}

    def acc(dof):
        return qdd[index[dof]]

    for c in components:
        c.add_outputs(ctx, acc)
    b.add_energy_output("energy")
    return b.build(beam=ctx.beam, magnets=ctx.magnets, options=options,
                   parameter_set=ctx.ps, load_points=ctx.load_points)
