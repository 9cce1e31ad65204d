"""The rig's voice-coil actuators: parameter-set data onto the shared actuator component.

Seed 001 (section 2.2) places three voice coils in each secondary unit of the 1/10
rig, two acting vertically and one laterally, "for future vibration control".  They
are the :class:`~hldesign.model.components.actuator.SecondaryActuators` of the
capsule, standing on the rig's platforms (which play the frames' port): no physics
of their own here, only the mapping of the ``[actuator]`` section of a parameter
set (``krri2021_reduced``: the full-scale ``krri2021_full`` values by the
similarity law, plus the coils' force constant and current limit) onto the rig
model's parameters.
"""

from __future__ import annotations

from hldesign.errors import ParameterError
from hldesign.model.components.actuator import SecondaryActuators, coil_count
from hldesign.parameters import SCHEMA, load_parameter_set

__all__ = ["rig_actuator_parameters", "voice_coil_force_limit", "build_active_rig"]

#: ``[actuator]`` fields the rig model takes as parameters (those the set has).
_FIELDS = ("bandwidth", "delay", "force_constant")


def rig_actuator_parameters(parameters="krri2021_reduced", direction: str = "vertical",
                            law: str = "skyhook", overrides=None) -> dict:
    """Actuator parameters of the rig in ``direction`` from a parameter set.

    Parameters
    ----------
    parameters : str or path or ParameterSet
        Set with an ``[actuator]`` section (default the rig's design set).
    direction : {"vertical", "lateral"}
    law : {"skyhook", "groundhook", "open-loop"}
        Which gain [N s/m] is needed.
    overrides : Mapping[str, float], optional
        ``{"actuator.<field>": value}`` replacing (or supplying) the set's values.

    Returns
    -------
    dict
        ``{"actuator.<field>": value}`` (SI units) for
        :func:`~hldesign.model.rig.build_rig_model`'s ``extra_parameters``: the
        bandwidth [Hz], the delay [s] (if the set states one > 0), the law's gain,
        and with voice-coil data the force constant [N/A] and the coil count.
    """
    if direction not in ("vertical", "lateral"):
        raise ParameterError(f"direction = {direction!r} must be 'vertical' or 'lateral'")
    ps = load_parameter_set(parameters)
    given = _actuator_overrides(overrides)

    def has(key):
        return key in given or key in ps

    def value(key):
        return given[key] if key in given else float(ps[key])

    out = {}
    for f in _FIELDS:
        key = f"actuator.{f}"
        if has(key) and not (f == "delay" and value(key) <= 0):
            out[key] = value(key)
    if law != "open-loop":
        key = f"actuator.{law}_{direction}"
        if not has(key):
            raise ParameterError(f"parameter set {ps.name}: the {law} law needs {key!r} "
                                 f"(give it, e.g. --set {key}=VALUE in N s/m)")
        out[key] = value(key)
    coils = f"actuator.coils_{direction}"
    if has(coils) and has("actuator.force_constant"):
        out[coils] = float(int(round(value(coils))))
    return out


def _actuator_overrides(overrides) -> dict:
    """``{"actuator.<field>": float}``; a key that is no ``[actuator]`` field is refused."""
    given = {}
    for k, v in dict(overrides or {}).items():
        section, _, fld = k.partition(".")
        if section != "actuator" or fld not in SCHEMA["actuator"]:
            raise ParameterError(f"actuator parameter {k!r} = {v!r}: not a field of "
                                 f"[actuator] ({', '.join(SCHEMA['actuator'])})")
        given[k] = float(v)
    return given


def voice_coil_force_limit(parameters="krri2021_reduced", direction: str = "vertical"):
    """Largest force [N] of one unit's voice coils in ``direction``, ``n K I_max``.

    ``None`` when the set has no coil data (``actuator.force_constant``,
    ``actuator.current_limit``, ``actuator.coils_<direction>``).
    """
    ps = load_parameter_set(parameters)
    n = coil_count(ps, direction)
    if n is None or "actuator.force_constant" not in ps or "actuator.current_limit" not in ps:
        return None
    return n * float(ps["actuator.force_constant"]) * float(ps["actuator.current_limit"])


def build_active_rig(parameters="krri2021_reduced", direction: str = "vertical",
                     law: str = "skyhook", sampled: bool = True, rig_parameters=None,
                     overrides=None):
    """The rig model with its voice coils (:func:`~hldesign.model.rig.build_rig_model`).

    Parameters
    ----------
    parameters : str or path or ParameterSet
        Set giving the rig (via :func:`~hldesign.rig.from_set.rig_parameters_from_set`
        unless ``rig_parameters``) and its ``[actuator]`` section.
    direction : {"vertical", "lateral"}
    law : {"skyhook", "groundhook", "open-loop"}
    sampled : bool
        The law runs in the platform controller at its tick (default; the loop of
        :mod:`hldesign.model.rig_loop`) or continuously in the plant.
    rig_parameters : RigParameters, optional
        The rig's own values (default: from ``parameters``).
    overrides : Mapping[str, float], optional
        Replace actuator parameters (``"actuator.skyhook_vertical"`` ...).

    Returns
    -------
    RigModel
    """
    from hldesign.model.rig import build_rig_model
    from hldesign.rig.from_set import rig_parameters_from_set

    ps = load_parameter_set(parameters)
    extra = rig_actuator_parameters(ps, direction, law, overrides)
    if rig_parameters is None:
        rig_parameters = rig_parameters_from_set(ps, direction)
    law_sampled = sampled and law != "open-loop"
    acts = SecondaryActuators(law, directions=(direction,), sampled=law_sampled)
    return build_rig_model(rig_parameters, direction, extra_components=[acts],
                           extra_parameters=extra)
