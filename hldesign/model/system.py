"""A symbolic mechanical system: generalised coordinates, elements, and the model they make.

:class:`SystemBuilder` collects degrees of freedom (with their mass), inputs,
parameters (CasADi symbols with nominal values) and force elements acting along
a relative displacement ``delta(q, u)``.  An element with force ``f`` along
``delta`` contributes the generalised force ``-f * d delta / d q``, so a spring
``f = k delta`` stores ``k delta^2 / 2`` and the assembled equations conserve
energy when undamped.  Every element carries its stored (potential) energy
[J] when it has one (:meth:`SystemBuilder.spring_damper` and
:meth:`SystemBuilder.constant_force` know theirs), so the total energy
(:meth:`SystemBuilder.stored_energy`, :meth:`SystemBuilder.add_energy_output`)
is never bookkept by hand.  :meth:`SystemBuilder.build` returns a :class:`Model`:
first-order states ``x = [q, qdot, extra]``, ``xdot = f(x, u, p)`` and named
outputs ``y = h(x, u, p)``, all CasADi SX.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError

__all__ = ["SystemBuilder", "Model", "BeamWindow", "MagnetChannel"]


@dataclass(frozen=True)
class MagnetChannel:
    """Where a magnet set sits and which irregularity inputs it reads.

    Attributes
    ----------
    name : str
        Magnet set name, e.g. ``"front_left"``.
    offset : float
        Longitudinal position of the magnet centre ahead of the car-body centre [m].
    length : float
        Magnet length [m] (irregularities are averaged over it).
    vertical_input, lateral_input : str or None
        Names of the irregularity inputs (the matching ``*_rate`` input follows).
    """

    name: str
    offset: float
    length: float
    vertical_input: str | None
    lateral_input: str | None


@dataclass(frozen=True)
class BeamWindow:
    """The sliding window of guideway spans coupled to the vehicle.

    Only ``n_slots`` spans (those the magnets can touch at once) are states; as
    the vehicle advances one span, slot ``s`` takes over the state of slot
    ``s + 1`` and the last slot starts at rest.  A span that leaves the window
    vibrates freely (known in closed form) and no longer touches the vehicle.

    Attributes
    ----------
    n_slots : int
        Spans in the window.
    n_modes : int
        Shape functions per span (mode numbers 1..n_modes): the largest mode count
        of the families (:data:`~hldesign.model.guideway.FAMILIES`), which all read
        the same shape-function inputs.
    span_length : float
        [m]
    span_count : int
        Spans of the whole guideway.
    rear_extent : float
        Distance from the car-body centre back to the rear end of the rearmost magnet [m].
    q_index : numpy.ndarray
        ``(n_slots, n_coords)`` indices of the modal coordinates of each slot within
        ``q``, families in order (vertical, lateral, torsion, those present).
    omega : numpy.ndarray
        ``(n_coords,)`` nominal circular frequencies of the columns [rad/s].
    damping_ratio : float
        Nominal modal damping ratio.
    mode_family : tuple of str
        Family of each column (default: all ``"vertical"``).
    mode_number : tuple of int
        Mode number k of each column (default: 1..n_coords); 0 for the two support
        coordinates of spans on elastic bearings.
    bearings : bool
        The spans rest on elastic bearings in some family (:mod:`hldesign.model.guideway`):
        that family's columns are the sine coefficients ``p_k`` of the deflection, then
        ``u_s`` (mean bearing displacement) and ``u_d`` (half their difference), and
        the loads also read the inputs ``shape_<group>_s<slot>_r0`` / ``_r1``.
    bearing_families : tuple of str
        The bending families on elastic bearings (``"vertical"``, ``"lateral"``): each has
        its two support columns (mode number 0) after its sine columns.
    """

    n_slots: int
    n_modes: int
    span_length: float
    span_count: int
    rear_extent: float
    q_index: np.ndarray
    omega: np.ndarray
    damping_ratio: float
    mode_family: tuple = ()
    mode_number: tuple = ()
    bearings: bool = False
    bearing_families: tuple = ()

    def __post_init__(self):
        n = int(np.shape(self.q_index)[1])
        if not self.mode_family:
            object.__setattr__(self, "mode_family", ("vertical",) * n)
        if not self.mode_number:
            object.__setattr__(self, "mode_number", tuple(range(1, n + 1)))
        object.__setattr__(self, "_families", tuple(dict.fromkeys(self.mode_family)))

    @property
    def n_coords(self) -> int:
        """Modal coordinates per slot (all families) [-]."""
        return int(self.q_index.shape[1])

    @property
    def families(self) -> tuple:
        """Families present, in column order (e.g. ``("vertical", "lateral", "torsion")``)."""
        return self._families

    def columns(self, family: str) -> np.ndarray:
        """Column indices (into ``q_index``, ``omega``) of ``family``'s modes (maybe empty)."""
        return np.array([i for i, f in enumerate(self.mode_family) if f == family], dtype=int)


@dataclass
class Model:
    """A symbolic capsule-guideway model (CasADi SX), ready for any numerics.

    Attributes
    ----------
    name : str
        Model name.
    x, u, p : casadi.SX
        State, input and parameter column vectors.
    xdot : casadi.SX
        Right-hand side ``f(x, u, p)``.
    outputs : dict[str, casadi.SX]
        Named scalar outputs ``h(x, u, p)``.
    state_names, input_names, parameter_names : list[str]
        Names, in vector order.  Parameter names are the dotted names of the
        parameter set (e.g. ``"primary.vertical_stiffness"``).
    parameter_values : numpy.ndarray
        Nominal parameter vector.
    output_units : dict[str, str]
        Unit of every output.
    n_q : int
        Number of generalised coordinates (``x = [q, qdot, extra]``).
    magnets : list[MagnetChannel]
        Magnet sets and their inputs.
    beam : BeamWindow or None
        Guideway window, ``None`` on a rigid guideway.
    load_points : list[tuple[str, float, float]]
        ``(group, offset [m], length [m])`` of every group of loads that reads the
        beam shape-function inputs ``shape_<group>_s<slot>_m<mode>``.
    options : dict
        The options the model was built with.
    parameter_set : object
        The :class:`~hldesign.parameters.ParameterSet` it was built from.
    """

    name: str
    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    outputs: dict
    state_names: list
    input_names: list
    parameter_names: list
    parameter_values: np.ndarray
    output_units: dict
    n_q: int
    magnets: list
    beam: BeamWindow | None
    options: dict
    load_points: list = field(default_factory=list)
    parameter_set: object = None
    _functions: dict = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        return (f"Model({self.name!r}, states={self.nx}, inputs={self.nu}, "
                f"outputs={len(self.outputs)}, parameters={len(self.parameter_names)}, "
                f"magnets={len(self.magnets)}, options={dict(self.options)})")

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.x.numel()

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.u.numel()

    @property
    def output_names(self) -> list:
        """Names of the outputs, in order."""
        return list(self.outputs)

    def parameter_index(self, name: str) -> int:
        """Index of a parameter in ``p``; a clear error for unknown or structural names."""
        if name in self.parameter_names:
            return self.parameter_names.index(name)
        from hldesign.parameters.schema import STRUCTURAL_FIELDS

        if name in STRUCTURAL_FIELDS or name in ("speed", "case.speed"):
            raise ParameterError(
                f"{name!r} fixes the load positions and span switching times of the model; it "
                "is case data, not a CasADi parameter, so derivatives with respect to it are "
                "not available (vary it between runs instead)"
            )
        raise ParameterError(
            f"model {self.name!r} has no parameter {name!r}; its parameters are: "
            + ", ".join(self.parameter_names)
        )

    def input_index(self, name: str) -> int:
        """Index of an input in ``u``."""
        try:
            return self.input_names.index(name)
        except ValueError:
            raise ParameterError(f"model {self.name!r} has no input {name!r}") from None

    def parameter_vector(self, overrides=None) -> np.ndarray:
        """Nominal parameter vector with some entries replaced.

        Parameters
        ----------
        overrides : Mapping[str, float], optional
            ``{dotted name: value}`` in the SI unit of the field.  Fields of the
            parameter schema are validated like a parameter file (sign, range,
            consistency); other parameters (e.g. ``load.force``) must be finite.

        Returns
        -------
        numpy.ndarray
            The parameter vector in :attr:`parameter_names` order.
        """
        p = np.array(self.parameter_values, dtype=float)
        overrides = dict(overrides or {})
        for name in overrides:
            self.parameter_index(name)  # clear error for unknown or structural names
        from hldesign.parameters.schema import SCHEMA

        in_schema = {k: v for k, v in overrides.items()
                     if k.partition(".")[0] in SCHEMA and k.partition(".")[2]
                     in SCHEMA[k.partition(".")[0]]}
        if in_schema and self.parameter_set is not None:
            self.parameter_set.updated(in_schema)  # raises ParameterError if invalid
        for name, value in overrides.items():
            if not np.isfinite(value):
                raise ParameterError(f"parameter {name} = {value!r} must be finite")
            p[self.parameter_index(name)] = value
        return p

    def function(self, kind: str) -> ca.Function:
        """Cached CasADi Functions: ``"rhs"`` (x,u,p)->xdot, ``"outputs"`` (x,u,p)->y."""
        if kind not in self._functions:
            if kind == "rhs":
                f = ca.Function("rhs", [self.x, self.u, self.p], [self.xdot],
                                ["x", "u", "p"], ["xdot"])
            elif kind == "outputs":
                y = ca.vertcat(*self.outputs.values()) if self.outputs else ca.SX(0, 1)
                f = ca.Function("outputs", [self.x, self.u, self.p], [y], ["x", "u", "p"], ["y"])
            else:
                raise ValueError(kind)
            self._functions[kind] = f
        return self._functions[kind]


class SystemBuilder:
    """Collects the pieces of a model; see the module docstring."""

    def __init__(self, name: str):
        self.name = name
        self._dof_names: list[str] = []
        self._dof_mass: list = []
        self.q_sym: list = []
        self.qd_sym: list = []
        self._inputs: list = []
        self._input_names: list[str] = []
        self._rates: dict = {}
        self._params: dict = {}
        self._param_values: dict = {}
        self._extra_states: list = []
        self._extra_names: list[str] = []
        self._extra_rhs: list = []
        self._forces: list = []  # (delta, force, potential) triples
        self._direct: list = []  # (dof index, generalised force, potential)
        self.outputs: dict = {}
        self.output_units: dict = {}

    # -- declarations --------------------------------------------------------
    def parameter(self, name: str, value: float):
        """Declare (or fetch) a CasADi parameter.

        Parameters
        ----------
        name : str
            Dotted name, e.g. ``"primary.vertical_stiffness"``.
        value : float
            Nominal value in the SI unit of the field (used only on first declaration).

        Returns
        -------
        casadi.SX
            The parameter symbol (the same one on every call with ``name``).
        """
        if name not in self._params:
            self._params[name] = ca.SX.sym(name)
            self._param_values[name] = float(value)
        return self._params[name]

    def dof(self, name: str, mass):
        """Declare a generalised coordinate.

        Parameters
        ----------
        name : str
            Coordinate name (its rate state is ``<name>_rate``).
        mass : float or casadi.SX
            Constant mass [kg] or inertia [kg m^2].

        Returns
        -------
        q, qdot : casadi.SX
            The coordinate [m or rad] and its rate [m/s or rad/s].
        """
        q = ca.SX.sym(name)
        qd = ca.SX.sym(f"{name}_rate")
        self._dof_names.append(name)
        self._dof_mass.append(mass)
        self.q_sym.append(q)
        self.qd_sym.append(qd)
        return q, qd

    def input(self, name: str, rate=None):
        """Declare an input (e.g. an irregularity [m]) and return its symbol.

        ``rate`` is the expression of its time derivative [unit/s], if the model
        needs it (see :meth:`rate`).
        """
        u = ca.SX.sym(name)
        self._inputs.append(u)
        self._input_names.append(name)
        if rate is not None:
            self._rates[name] = rate
        return u

    def shared_input(self, name: str):
        """The input ``name`` (e.g. the speed [m/s] several elements read), declared on
        first use: every call returns the same symbol."""
        if name in self._input_names:
            return self._inputs[self._input_names.index(name)]
        return self.input(name)

    def set_rate(self, name: str, rate):
        """Set the time-derivative expression of input ``name`` [unit of the input / s]."""
        self._rates[name] = rate

    def extra_state(self, name: str):
        """Declare a first-order state (e.g. a coil current [A]); set its rhs later.

        Returns
        -------
        casadi.SX
            The state symbol.
        """
        s = ca.SX.sym(name)
        self._extra_states.append(s)
        self._extra_names.append(name)
        self._extra_rhs.append(None)
        return s

    def set_extra_rhs(self, name: str, expr):
        """Set the time derivative of extra state ``name`` [its unit / s]."""
        self._extra_rhs[self._extra_names.index(name)] = expr

    # -- kinematics ----------------------------------------------------------
    @property
    def dof_names(self) -> list:
        """Names of the generalised coordinates declared so far."""
        return list(self._dof_names)

    @property
    def dof_masses(self) -> list:
        """Mass or inertia of each coordinate (numbers or CasADi expressions)."""
        return list(self._dof_mass)

    @property
    def q(self):
        """Generalised coordinates as a column (casadi.SX) [m or rad]."""
        return ca.vertcat(*self.q_sym)

    @property
    def qd(self):
        """Their time derivatives as a column (casadi.SX) [m/s or rad/s]."""
        return ca.vertcat(*self.qd_sym)

    def rate(self, expr):
        """Total time derivative of ``expr(q, u, s)`` [unit of expr / s].

        ``d expr/dq * qdot + sum_i d expr/du_i * rate_i + sum_j d expr/ds_j * sdot_j``
        over the inputs with a rate and the extra states ``s_j`` (e.g. a
        position-controlled platform whose displacement is a first-order state)
        whose right-hand side is already set.

        Raises
        ------
        ValueError
            If ``expr`` depends on an extra state whose right-hand side is not set yet
            (its rate would silently be missing).
        """
        d = ca.mtimes(ca.jacobian(expr, self.q), self.qd)
        for name, r in self._rates.items():
            u = self._inputs[self._input_names.index(name)]
            if ca.depends_on(expr, u):
                d = d + ca.jacobian(expr, u) * r
        for name, s, r in zip(self._extra_names, self._extra_states, self._extra_rhs):
            if ca.depends_on(expr, s):
                if r is None:
                    raise ValueError(f"rate of an expression of extra state {name!r}, "
                                     "whose right-hand side is not set yet")
                d = d + ca.jacobian(expr, s) * r
        return d

    # -- forces --------------------------------------------------------------
    def spring_damper(self, delta, stiffness, damping, delta_rate=None):
        """A linear spring-damper along ``delta``; returns (force, delta_rate).

        Parameters
        ----------
        delta : casadi.SX
            Elongation of the element [m or rad].
        stiffness, damping : float or casadi.SX
            ``k`` [N/m] and ``c`` [N s/m] (or the rotational equivalents).
        delta_rate : casadi.SX, optional
            ``d delta / dt``; by default :meth:`rate` of ``delta``.

        Returns
        -------
        force : casadi.SX
            ``k delta + c d delta/dt`` [N]; the element stores ``k delta^2 / 2`` [J].
        delta_rate : casadi.SX
            [m/s]
        """
        if delta_rate is None:
            delta_rate = self.rate(delta)
        force = stiffness * delta + damping * delta_rate
        self._forces.append((delta, force, 0.5 * stiffness * delta**2))
        return force, delta_rate

    def force_along(self, delta, force, potential=None):
        """A force ``force`` [N] acting to reduce ``delta`` (generalised force -force d delta/dq).

        Parameters
        ----------
        delta : casadi.SX
            Relative displacement the force acts along [m].
        force : casadi.SX
            [N]
        potential : casadi.SX, optional
            Energy the element stores [J] if it is conservative; ``None`` (unknown,
            e.g. an actively controlled magnet) leaves the model without an
            energy output (:meth:`stored_energy` returns ``None``).
        """
        self._forces.append((delta, force, potential))

    def constant_force(self, delta, force):
        """A constant force [N] along ``delta`` [m], e.g. a weight; stores ``force delta`` [J]."""
        self.force_along(delta, force, force * delta)

    def direct_force(self, dof_name: str, expr, potential=None):
        """A generalised force applied directly to one coordinate.

        Parameters
        ----------
        dof_name : str
            Name of the coordinate.
        expr : casadi.SX
            Generalised force [N or N m].
        potential : casadi.SX, optional
            Energy stored by its conservative part [J] (see :meth:`force_along`).
        """
        self._direct.append((self._dof_names.index(dof_name), expr, potential))

    def add_output(self, name: str, expr, unit: str):
        """Declare a named output ``expr`` in ``unit`` (e.g. ``"m"``, ``"m/s^2"``)."""
        if name in self.outputs:
            raise ValueError(f"duplicate output {name}")
        self.outputs[name] = expr
        self.output_units[name] = unit

    def force_on(self, sym):
        """Force all elements exert along the coordinate or state ``sym`` [N or N m].

        ``-sum f d delta/d sym`` over the force elements (``sym`` a scalar symbol:
        a coordinate, or an extra state such as a platform displacement whose
        motion is prescribed); e.g. what a load cell under the elements measures.
        """
        total = ca.SX(0)
        for delta, force, _ in self._forces:
            if ca.depends_on(delta, sym):
                total = total - force * ca.jacobian(delta, sym)
        return total

    def generalised_forces(self):
        """Sum of all generalised forces ``Q(q, qdot, u, p)`` [N or N m], a column."""
        n = len(self.q_sym)
        Q = ca.SX.zeros(n, 1)
        for delta, force, _ in self._forces:
            Q = Q - force * ca.jacobian(delta, self.q).T
        for i, expr, _ in self._direct:
            Q[i] = Q[i] + expr
        return Q

    def kinetic_energy(self):
        """``sum m_i qdot_i^2 / 2`` [J] (diagonal mass matrix)."""
        return 0.5 * sum(m * qd**2 for m, qd in zip(self._dof_mass, self.qd_sym))

    def stored_energy(self):
        """Potential energy of all elements [J], or ``None`` if one of them is not conservative.

        The sum runs over the force elements in the order they were added, then
        over the direct forces.
        """
        terms = [e for _, _, e in self._forces] + [e for _, _, e in self._direct]
        if any(e is None for e in terms):
            return None
        n = len(self._forces)
        potential = sum(terms[:n]) if n else 0
        for e in terms[n:]:
            potential = potential + e
        return potential

    def add_energy_output(self, name: str = "energy") -> bool:
        """Add the output ``name`` = kinetic + stored energy [J] if every element is conservative.

        Returns
        -------
        bool
            Whether the output was added (``False`` when :meth:`stored_energy` is ``None``).
        """
        potential = self.stored_energy()
        if potential is None:
            return False
        self.add_output(name, self.kinetic_energy() + potential, "J")
        return True

    def accelerations(self):
        """``qddot = M^-1 Q`` [m/s^2 or rad/s^2] (diagonal mass matrix), a column."""
        Q = self.generalised_forces()
        return ca.vertcat(*[Q[i] / self._dof_mass[i] for i in range(len(self.q_sym))])

    def build(self, beam=None, magnets=(), options=None, parameter_set=None,
              load_points=()) -> Model:
        """Assemble the :class:`Model`.

        Parameters
        ----------
        beam : BeamWindow, optional
            Guideway window (flexible guideway).
        magnets : sequence of MagnetChannel
            Magnet sets and their irregularity inputs.
        options : dict, optional
            Recorded as :attr:`Model.options`.
        parameter_set : ParameterSet, optional
            The set the model was built from.
        load_points : sequence of tuple
            ``(group, offset [m], length [m])`` of the loads on the beam.

        Returns
        -------
        Model
        """
        if any(r is None for r in self._extra_rhs):
            missing = [n for n, r in zip(self._extra_names, self._extra_rhs) if r is None]
            raise ValueError(f"extra states without rhs: {missing}")
        qdd = self._qdd if hasattr(self, "_qdd") else self.accelerations()
        x = ca.vertcat(self.q, self.qd, *self._extra_states)
        xdot = ca.vertcat(self.qd, qdd, *self._extra_rhs)
        names = (self._dof_names + [f"{n}_rate" for n in self._dof_names] + self._extra_names)
        return Model(
            name=self.name,
            x=x,
            u=ca.vertcat(*self._inputs),
            p=ca.vertcat(*self._params.values()),
            xdot=xdot,
            outputs=dict(self.outputs),
            state_names=names,
            input_names=list(self._input_names),
            parameter_names=list(self._params),
            parameter_values=np.array(list(self._param_values.values()), dtype=float),
            output_units=dict(self.output_units),
            n_q=len(self.q_sym),
            magnets=list(magnets),
            beam=beam,
            options=dict(options or {}),
            parameter_set=parameter_set,
            load_points=list(load_points),
        )

    def freeze_accelerations(self):
        """Compute ``qddot`` [m/s^2 or rad/s^2] once (so outputs can use it) and return it."""
        self._qdd = self.accelerations()
        return self._qdd
