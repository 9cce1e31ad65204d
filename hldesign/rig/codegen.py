"""Real-time C of the rig's controller steps, generated from the rig model by CasADi.

Two steps of the platform controller of :func:`~hldesign.model.rig.build_rig_model`
(the ``controller`` model: the same expressions the Python loop
:mod:`hldesign.model.rig_loop` runs):

* **virtual-bogie step** ``hl_rig_bogie_step`` (seed 001 section 2.3): one classical
  RK4 step of the bogie equation ``m_b z'' = F_meas - k_p (z - z_g)`` over the
  controller period, from the measured load-cell forces and the irregularity held
  over the tick (:func:`~hldesign.model.rig_loop.controller_step`); returns the new
  bogie state and the platform commands (the new bogie displacements);
* **active controller step** ``hl_rig_active_step``: the sampled law of the rig's
  voice coils (:class:`~hldesign.model.components.actuator.ActuatorLaw`, e.g. the
  skyhook ``f = -c_sky v_car``) from the measured velocities; returns the actuator
  force commands and, with voice-coil data, the coil current commands.

Each is a :class:`StepFunction`: a CasADi Function of its inputs and of the
parameters it depends on (a runtime vector, so the lab changes a gain without
regenerating; the tick ``dt`` is a constant of the code).  :func:`generate` writes
the C (:mod:`hldesign.rig.codegen_c` holds the wrapper, harness and README text).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from hldesign.atomic import write_atomic
from hldesign.errors import ParameterError
from hldesign.model.rig import FRAMES, RigModel
from hldesign.model.rig_loop import controller_outputs, controller_step

__all__ = ["StepFunction", "bogie_step_function", "active_step_function", "step_functions",
           "generate", "parameter_unit", "BOGIE_STEP", "ACTIVE_STEP"]

#: C names of the two steps.
BOGIE_STEP = "hl_rig_bogie_step"
ACTIVE_STEP = "hl_rig_active_step"


@dataclass
class StepFunction:
    """One controller step as a CasADi Function ``(inputs..., p) -> outputs``.

    Attributes
    ----------
    name : str
        C name of the function.
    function : casadi.Function
        SX function; its last input is ``p``.
    inputs, outputs : list[tuple[str, list[str], list[str]]]
        ``(vector name, element names, element units)`` in argument order
        (``p`` included as the last input).
    parameter_names : list[str]
        Elements of ``p``; :attr:`parameter_values` their values (SI units).
    summary : str
        One line: what the step computes.
    """

    name: str
    function: ca.Function
    inputs: list
    outputs: list
    parameter_names: list
    parameter_values: np.ndarray
    summary: str

    def __call__(self, *args):
        """Evaluate in Python (CasADi's virtual machine); returns numpy arrays."""
        res = self.function(*args)
        res = res if isinstance(res, tuple) else (res,)
        return tuple(np.asarray(r, dtype=float).ravel() for r in res)


def _parameters(rig: RigModel, exprs):
    """Symbols of ``rig.p`` that ``exprs`` depend on: ``(names, values, symbols)``."""
    e = ca.vertcat(*exprs)
    idx = [i for i in range(rig.p.numel()) if ca.depends_on(e, rig.p[i])]
    return ([rig.parameter_names[i] for i in idx], rig.parameter_values[idx],
            ca.vertcat(*[rig.p[i] for i in idx]) if idx else ca.SX(0, 1))


#: Units of the rig model's own parameters (the actuator's come from the schema).
_PARAMETER_UNITS = {"m_carbody": "kg", "m_bogie": "kg", "k_secondary": "N/m",
                    "c_secondary": "N s/m", "k_primary": "N/m", "loadcell_gain": "-",
                    "carbody_length": "m", "platform_omega": "rad/s", "platform_zeta": "-"}


def parameter_unit(name: str) -> str:
    """SI unit of a rig model parameter (``"?"`` if unknown)."""
    from hldesign.parameters import SCHEMA

    if name in _PARAMETER_UNITS:
        return _PARAMETER_UNITS[name]
    section, _, fld = name.partition(".")
    spec = SCHEMA.get(section, {}).get(fld)
    return spec.unit if spec is not None else "?"


def _unit(state: str) -> str:
    return "m/s" if state.endswith("_rate") else "m"


def _law_inputs(rig: RigModel) -> list:
    d = rig.direction
    fixed = {f"irr_{d}_{f}" for f in FRAMES} | {f"force_measured_{f}" for f in FRAMES}
    return [n for n in rig.controller.input_names if n not in fixed]


def _finish(rig, name, ins, in_doc, outs, out_doc, summary) -> StepFunction:
    names, values, psym = _parameters(rig, outs)
    p = ca.SX.sym("p", len(names))
    outs = [ca.substitute(o, psym, p) for o in outs]
    fn = ca.Function(name, [*ins, p], outs, [d[0] for d in in_doc] + ["p"],
                     [d[0] for d in out_doc])
    if fn.has_free():
        raise ParameterError(f"{name}: free symbols {fn.get_free()} (a bug)")
    in_doc = in_doc + [("p", names, [parameter_unit(n) for n in names])]
    return StepFunction(name, fn, in_doc, out_doc, names, np.array(values, dtype=float),
                        summary)


def bogie_step_function(rig: RigModel) -> StepFunction:
    """The virtual-bogie step: ``(x, zg, f_meas, p) -> (x_next, zb_cmd)``.

    ``x`` the controller state (:attr:`rig.controller.state_names`: bogie
    displacements [m], rates [m/s]), ``zg`` the irregularity under each bogie [m],
    ``f_meas`` the load-cell forces [N] (front, rear), all held over the tick;
    ``x_next`` the state one controller period later (RK4), ``zb_cmd`` the platform
    commands [m].
    """
    ct = rig.controller
    d = rig.direction
    x = ca.SX.sym("x", ct.nx)
    zg = ca.SX.sym("zg", len(FRAMES))
    fm = ca.SX.sym("f_meas", len(FRAMES))
    law = ca.SX.sym("law", len(_law_inputs(rig)))
    cu = {f"irr_{d}_{f}": zg[i] for i, f in enumerate(FRAMES)}
    cu.update({f"force_measured_{f}": fm[i] for i, f in enumerate(FRAMES)})
    cu.update(zip(_law_inputs(rig), ca.vertsplit(law)))
    uc = ca.vertcat(*[cu[n] for n in ct.input_names])
    x_next = controller_step(rig, x, uc)
    platform = [f"platform_command_{f}" for f in FRAMES]
    zb = controller_outputs(rig, platform, x_next, uc)
    if ca.depends_on(ca.vertcat(x_next, zb), law):
        raise ParameterError("the bogie step depends on the laws' measurements (a bug)")
    states = list(ct.state_names)
    return _finish(
        rig, BOGIE_STEP, [x, zg, fm],
        [("x", states, [_unit(s) for s in states]),
         ("zg", [f"zg_{f}" for f in FRAMES], ["m"] * 2),
         ("f_meas", [f"f_meas_{f}" for f in FRAMES], ["N"] * 2)],
        [x_next, zb],
        [("x_next", [f"{s}_next" for s in states], [_unit(s) for s in states]),
         ("zb_cmd", [f"zb_cmd_{f}" for f in FRAMES], ["m"] * 2)],
        f"virtual bogies (seed 001 eq. 3): one classical RK4 step of "
        f"{rig.controller_period:g} s from the measured load-cell forces")


def active_step_function(rig: RigModel) -> StepFunction:
    """The active controller step: ``(meas, p) -> (f_cmd[, i_cmd])``.

    ``meas`` the law's measurements (:attr:`RigModel.measured_outputs` other than
    the forces: car-body and platform absolute velocities [m/s]), ``f_cmd`` the
    actuator force commands [N], ``i_cmd`` the current per voice coil [A] (when the
    set has coil data).

    Raises
    ------
    ParameterError
        If the rig has no sampled actuator law.
    """
    ct = rig.controller
    names = _law_inputs(rig)
    cmds = [n for n in ct.outputs if n.startswith("actuator_command_")]
    if not names or not cmds:
        raise ParameterError("the rig model has no sampled actuator law: build it with "
                             "SecondaryActuators(law, sampled=True)")
    curr = [n for n in ct.outputs if n.startswith("current_command_")]
    meas = ca.SX.sym("meas", len(names))
    cu = dict(zip(names, ca.vertsplit(meas)))
    uc = ca.vertcat(*[cu.get(n, ca.SX(0)) for n in ct.input_names])
    xc = ca.SX.zeros(ct.nx)
    outs = [controller_outputs(rig, cmds, xc, uc)]
    doc = [("f_cmd", cmds, ["N"] * len(cmds))]
    if curr:
        outs.append(controller_outputs(rig, curr, xc, uc))
        doc.append(("i_cmd", curr, ["A"] * len(curr)))
    xs = ca.SX.sym("xs", ct.nx)
    if ca.depends_on(controller_outputs(rig, cmds + curr, xs, uc), xs):
        raise ParameterError("the actuator law depends on the controller's state: "
                             "it is not a static law (the active step has no state)")
    return _finish(rig, ACTIVE_STEP, [meas],
                   [("meas", names, ["m/s"] * len(names))], outs, doc,
                   "active controller: the sampled actuator law from the measured "
                   "velocities, held over the tick")


def step_functions(rig: RigModel) -> list:
    """Both steps (the active one only when the rig has a sampled law)."""
    steps = [bogie_step_function(rig)]
    if _law_inputs(rig):
        steps.append(active_step_function(rig))
    return steps


def generate(rig: RigModel, folder, provenance: str = "", steps=None) -> list:
    """Write the C of :func:`step_functions` (or ``steps``) into ``folder`` (an existing directory).

    Files: ``<step>.c``/``<step>.h`` (CasADi), ``hl_rig.h``/``hl_rig.c`` (the
    calling convention on static buffers), ``main.c`` (CSV test harness and timer),
    ``Makefile`` and ``README.md``.  The caller makes ``folder`` atomic
    (:func:`hldesign.cli.common.staged_output_dir`).  ``steps``: the bogie step first,
    then the controller steps (e.g. :func:`hldesign.rig.active_control.lqg_step_function`).

    Returns
    -------
    list[pathlib.Path]
        The files written.
    """
    from hldesign.rig.codegen_c import harness_c, makefile, readme, wrapper_c, wrapper_h

    folder = Path(folder)
    steps = step_functions(rig) if steps is None else list(steps)
    written = []
    for s in steps:
        cg = ca.CodeGenerator(f"{s.name}.c", {"with_header": True, "casadi_real": "double"})
        cg.add(s.function)
        cg.generate(str(folder) + "/")
        written += [folder / f"{s.name}.c", folder / f"{s.name}.h"]
    texts = {"hl_rig.h": wrapper_h(rig, steps), "hl_rig.c": wrapper_c(rig, steps),
             "main.c": harness_c(rig, steps), "Makefile": makefile(steps),
             "README.md": readme(rig, steps, provenance)}
    for name, text in texts.items():
        written.append(write_atomic(folder / name, text))
    return written
