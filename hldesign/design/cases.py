"""Load cases made concrete: the models of the variants and the track of a case.

* :func:`build_models` - one model per guideway / parameter variant;
* :func:`fade_in` - the ONE place where a run's irregularity is faded in (so the
  run, which starts in equilibrium on a perfect track, has no start jolt), with the
  irregularity layer's :meth:`~hldesign.irregularity.TrackIrregularity.faded`; runs
  of a faded track pass ``fade_in=0`` to :func:`~hldesign.simulation.simulate`;
* :func:`case_irregularity` - the band-limited, faded track of a realisation case;
* :func:`realisation_seeds` - the seeds sample-based methods draw for a statistical
  case, from disjoint streams for tuning and verification.
"""

from __future__ import annotations

from hldesign.irregularity import TrackIrregularity

__all__ = ["build_models", "fade_in", "fade_start", "case_irregularity",
           "realisation_seeds", "realisation_irregularity", "track_events", "EVENTS",
           "EVENTS_TEXT", "TUNING_STREAM", "VERIFY_STREAM"]

#: The deterministic events of an ``"events"`` load case (assumed design values, to be
#: replaced by the guideway's tolerance specification; see docs/tuning.md): at every
#: span joint a vertical step of 1 mm (alternating, 0.1 m ramp) and an angular kink of
#: 0.5 mrad (span camber 0.5e-3 L / 8 = 1.6 mm for 25 m spans); laterally 0.5 mm steps
#: and 0.25 mrad kinks (a quarter of the 2 mm clearance is the step).
EVENTS = {"vertical": {"step": 1.0e-3, "kink": 0.5e-3, "ramp_length": 0.1},
          "lateral": {"step": 0.5e-3, "kink": 0.25e-3, "ramp_length": 0.1}}
EVENTS_TEXT = ("span-joint events at every joint: vertical 1 mm steps and 0.5 mrad kinks, "
               "lateral 0.5 mm steps and 0.25 mrad kinks")

#: Seed streams: tuning realisations and verification realisations never share a seed
#: (``stream + 100 000 root + 10 000 case + r``; both far above hand-picked seeds).
TUNING_STREAM = 1_000_000
VERIFY_STREAM = 50_000_000


def build_models(problem, model=None):
    """One model per variant (a given ``model`` is used for every variant)."""
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set

    q = problem.question
    if model is not None:
        return [model] * len(q.variants)
    out = []
    for var in q.variants:
        ps = load_parameter_set(q.parameters)
        if var.get("overrides"):
            ps = ps.updated(dict(var["overrides"]))
        controller = q.controller
        if q.active == "lqg" and controller is None:  # the default weights' design
            from hldesign.linear.lqg import design_lqg

            controller = design_lqg(ps, layout=q.layout, magnets=q.magnets)
        out.append(build_capsule_model(ps, layout=q.layout,
                                       guideway=var.get("guideway", q.guideway),
                                       magnets=q.magnets,
                                       modes_per_span=q.modes_per_span,
                                       transverse_modes_per_span=(
                                           q.transverse_modes_per_span),
                                       active=q.active,
                                       controller=controller))
    return out


def fade_start(model) -> float:
    """Track position [m] 1 m ahead of the frontmost magnet's leading edge at the run start.

    Every magnet is behind this point at ``t = 0``, so a profile faded in from here is
    exactly zero under all of them when the run starts in equilibrium (the same point
    as :func:`hldesign.simulation.simulate.fade_start` for the default run).
    """
    from hldesign.simulation.simulate import default_run
    from hldesign.simulation.simulate import fade_start as run_fade_start

    return run_fade_start(model, default_run(model)[0])


def fade_in(irregularity, model, length: float):
    """``irregularity`` faded in over ``length`` [m] ahead of the model's magnets.

    The one function that fades a run's track in (``length <= 0``: unchanged).
    """
    if irregularity is None or length <= 0:
        return irregularity
    return irregularity.faded(fade_start(model), length)


def case_irregularity(problem, case, dt=None, wavelength_min=None, model=None):
    """The track of a realisation case, band-limited to wavelengths >= 10 v dt.

    ``wavelength_min`` overrides the band's lower end.  With ``problem.question.fade_length >
    0`` and a ``model``, the profile is faded in (:func:`fade_in`).  A case without a
    seed is a perfect track (``None``).
    """
    if case.seed is None:
        return None
    return realisation_irregularity(problem, case, int(case.seed), dt=dt,
                                    wavelength_min=wavelength_min, model=model)


def track_events(model=None, span_length: float | None = None, n_spans: int | None = None):
    """The :data:`EVENTS` of the model's guideway as a :class:`TrackIrregularity`.

    Joints every ``guideway.span_length`` over ``guideway.span_count`` spans of the
    model's parameter set (default 24 x 25 m).
    """
    from hldesign.irregularity import SpanJoints

    ps = getattr(model, "parameter_set", None)

    def get(name, default):
        try:
            return float(ps[name])
        except (KeyError, TypeError, ValueError):
            return default

    L = span_length or get("guideway.span_length", 25.0)
    n = int(n_spans or get("guideway.span_count", 24))
    return TrackIrregularity(SpanJoints(L, n, **EVENTS["vertical"]),
                             SpanJoints(L, n, **EVENTS["lateral"]))


def realisation_irregularity(problem, case, seed: int, dt=None, wavelength_min=None,
                             model=None):
    """One realisation ``seed`` of a case's spectrum (band-limited to >= 10 v dt, faded).

    An ``"events"`` case adds :func:`track_events` (then faded in with the random track).
    """
    v = case.speed_kmh / 3.6
    lam = wavelength_min if wavelength_min is not None else max(
        case.wavelength_min, 10.0 * v * (dt or problem.question.dt))
    irr = TrackIrregularity.from_psd(level=case.level, seed=int(seed), wavelength_min=lam,
                                     wavelength_max=case.wavelength_max,
                                     gain=getattr(case, "track_gain", 1.0))
    if getattr(case, "track", "random") == "events":
        irr = irr + track_events(model)
    if model is not None and problem.question.start_position is None:
        irr = fade_in(irr, model, problem.question.fade_length)
    return irr


def realisation_seeds(case_index: int, n: int, root: int = 0,
                      stream: int = TUNING_STREAM) -> list[int]:
    """The ``n`` seeds of statistical case ``case_index`` in a stream (``r < 10 000``)."""
    if n > 10_000:
        from hldesign.errors import ParameterError

        raise ParameterError(f"{n} realisations per case: at most 10 000")
    base = stream + 100_000 * int(root) + 10_000 * int(case_index)
    return [base + r for r in range(int(n))]
