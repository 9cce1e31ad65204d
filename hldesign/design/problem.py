"""The tuning problem a user poses: design variables, load cases, limits, objective.

A :class:`TuningProblem` says *what* to optimise; :mod:`hldesign.design.tune`
builds and solves the NLP.  Defaults pose the seed-000 design question the way a
guideway engineer poses it: the 3-D capsule on the flexible 24 x 25 m guideway,
primary (magnet) and secondary stiffness and damping, vertical and lateral, at
1000 and 2000 km/h on track of the German low-interference spectrum (1-300 m)
over the modelled route; the probability that any gap reaches its clearance (8 mm
vertical, 2 mm lateral) during a crossing stays below ``probability`` (1e-3), the
designer limits of the parameter set's ``[design]`` section hold, and the ISO
2631-1 weighted ride is the best.  The earlier nominal problem (two fixed seeds,
every sample within the limit) is ``constraint="path"``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field, replace

from hldesign.errors import ParameterError

__all__ = ["OBJECTIVES", "DESIGN_BASIS", "SEED_BASIS", "DesignVariable", "LoadCase",
           "TuningProblem", "DesignQuestion", "FormulationSettings", "SolverOptions",
           "ExecutionSpec", "default_variables", "design_basis"]


@dataclass
class DesignVariable:
    """One model parameter to tune.

    Attributes
    ----------
    name : str
        Dotted parameter name (e.g. ``"primary.lateral_stiffness"``).
    lower, upper : float
        Bounds in the parameter's SI unit (> 0 when ``log`` is set).
    initial : float, optional
        Start value (default: the parameter set's value).
    log : bool
        Optimise ``ln(value / initial)`` (recommended for stiffness and damping).
    """

    name: str
    lower: float
    upper: float
    initial: float | None = None
    log: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ParameterError(f"design variable {self.name}: need finite lower < upper, "
                                 f"got {self.lower!r}, {self.upper!r}")
        if self.log and self.lower <= 0:
            raise ParameterError(f"design variable {self.name}: log scaling needs lower > 0")


@dataclass(frozen=True)
class LoadCase:
    """One load case: a speed on a track spectrum over a route, on a guideway variant.

    A *statistical* case (``seed=None`` with ``statistical=True``, the default
    problem's) stands for every track of its spectrum; sample-based formulations draw
    their own realisations of it.  A *realisation* case (``seed`` an int) is one
    synthesised track, as in the nominal (``constraint="path"``) problem; ``seed=None``
    without ``statistical`` is a perfect track.

    Attributes
    ----------
    speed_kmh : float
        Vehicle speed [km/h].
    seed : int or None
        Irregularity seed (``TrackIrregularity.from_psd``) of a realisation case.
    level : str
        German high-speed spectrum (``"low"`` or ``"high"`` interference).
    variant : int
        Index into :attr:`TuningProblem.variants` (guideway / parameter variant).
    weight : float
        Weight of the case's comfort in the objective.
    wavelength_min, wavelength_max : float
        Band of the spectrum [m].
    route_length : float or None
        Route over which the extreme gap is taken [m] (``None``: the modelled guideway).
    statistical : bool
        The case is the spectrum, not one realisation.
    track : str
        Track type (:data:`TRACK_CASES`).
    track_gain : float
        Amplitude factor on the spectrum's profile and alignment [-] (PSD x gain^2).
    """

    speed_kmh: float
    seed: int | None = 0
    level: str = "low"
    variant: int = 0
    weight: float = 1.0
    wavelength_min: float = 1.0
    wavelength_max: float = 300.0
    route_length: float | None = None
    statistical: bool = False
    track: str = "random"
    track_gain: float = 1.0

    @property
    def label(self) -> str:
        """Short name of the case: speed, level, track type and variant (or seed)."""
        kind = "" if self.track == "random" else f"_{self.track}"
        if self.statistical:
            return f"v{self.speed_kmh:g}_{self.level}{kind}_g{self.variant}"
        return f"v{self.speed_kmh:g}_s{self.seed}{kind}_g{self.variant}"

    def describe(self) -> str:
        """The case in words (for reports and figures)."""
        from hldesign.design.cases import EVENTS_TEXT

        track = (f"German {self.level}-interference spectrum, {self.wavelength_min:g}-"
                 f"{self.wavelength_max:g} m")
        if self.track_gain != 1.0:
            track += f", amplitudes x {self.track_gain:g}"
        if self.track == "events":
            track += f", plus {EVENTS_TEXT}"
        if self.statistical:
            return f"{self.speed_kmh:g} km/h, {track}"
        if self.seed is None:
            return f"{self.speed_kmh:g} km/h, perfect track"
        return f"{self.speed_kmh:g} km/h, {track}, realisation {self.seed}"


#: Track types of the load cases (:attr:`TuningProblem.track_cases`): random track of the
#: problem's band; random track plus the span-joint events of
#: :func:`hldesign.design.cases.track_events`; random long-wave track (band up to
#: :data:`LONG_WAVE_MAX`).
TRACK_CASES = ("random", "events", "long-wave")
LONG_WAVE_MAX = 1000.0

#: The default design basis of ``hldesign tune`` (docs/tuning.md, "Design basis"): the
#: guideway of ``kisilowski2020_stiff`` (Table 2's spans with EI x 6, the smallest factor of
#: the scan that keeps the deck acceleration below 5 m/s^2 at 1000 and 2000 km/h) built to
#: an assumed geometric tolerance of 0.25 x the German low-interference amplitudes (0.95 mm
#: r.m.s. vertical, 0.69 mm alignment over 1-300 m): the basis on which a design exists
#: that keeps the clearances with an attraction-only magnet.  ``TuningProblem()`` itself
#: keeps the seed basis, as every library function defaults to the seed parameters.
DESIGN_BASIS = {"parameters": "kisilowski2020_stiff", "track_gain": 0.25}
#: The seed's basis (Table 1-2 on the published railway spectrum): no feasible design.
SEED_BASIS = {"parameters": "kisilowski2020", "track_gain": 1.0}

#: Comfort objectives (:attr:`TuningProblem.objective`).
OBJECTIVES = ("iso2631", "sperling")


def __getattr__(name):
    """``CONSTRAINTS``: the names of the registered constraint formulations
    (:attr:`TuningProblem.constraint`; :func:`hldesign.design.registry.formulation_names`),
    read from the registry each time."""
    if name == "CONSTRAINTS":
        from hldesign.design.registry import formulation_names

        return formulation_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Default bounds as factors of the nominal value ``(lower, upper)`` and what they mean.
#: The bounds are the range in which the model is trusted, not the design answer: the
#: designer limits of the parameter set's ``[design]`` section (ride band, static
#: deflection, working space, magnet force) are what should become active.
BOUND_MEANING = {
    "primary.vertical_stiffness": (0.05, 4.0, "equivalent EMS magnet stiffness: 1/20 of "
                                   "nominal is a controller barely holding the gap, 4x the "
                                   "stiffest gap control the coil bandwidth allows"),
    "primary.vertical_damping": (0.05, 5.0, "equivalent EMS rate gain: from nearly undamped "
                                 "to 5x the nominal rate feedback"),
    "primary.lateral_stiffness": (0.05, 4.0, "guidance magnet stiffness, as vertical"),
    "primary.lateral_damping": (0.05, 5.0, "guidance magnet rate feedback, as vertical"),
    "ems.gap_gain": (0.5, 4.0, "gap gain: below 0.5x the closed loop loses its stability "
                     "margin, above 4x the current loop saturates"),
    "ems.rate_gain": (0.2, 5.0, "rate gain of the gap controller"),
    "secondary.vertical_stiffness": (0.25, 2.0, "secondary spring: 0.25x nominal is a 0.5 Hz "
                                     "car body (below the ride band), 2x a 1.5 Hz one"),
    "secondary.vertical_damping": (0.2, 5.0, "secondary damper: 0.2x is ~8 % of critical "
                                   "damping of the car-body bounce, 5x is over-critical"),
    "secondary.lateral_stiffness": (0.25, 2.0, "lateral secondary spring, as vertical"),
    "secondary.lateral_damping": (0.2, 5.0, "lateral secondary damper, as vertical"),
}

_DEFAULT_FACTORS = {n: (lo, hi) for n, (lo, hi, _m) in BOUND_MEANING.items()}


def default_variables(model) -> list[DesignVariable]:
    """Primary and secondary stiffness and damping that the model has, with default bounds.

    For EMS models the primary vertical pair is the gap controller's
    ``ems.gap_gain`` / ``ems.rate_gain`` (the equivalent linear primary is not
    a parameter of that model).
    """
    names = model.parameter_names
    out = []
    for n, (lo, hi) in _DEFAULT_FACTORS.items():
        if n in names:
            v = float(model.parameter_values[names.index(n)])
            if v > 0:
                out.append(DesignVariable(n, lo * v, hi * v, v))
    return out


@dataclass(frozen=True)
class DesignQuestion:
    """The design question: parameter set, load cases, design variables, limits, objective.

    One part of a :class:`TuningProblem` (:attr:`TuningProblem.question`); the flat
    keywords of ``TuningProblem(...)`` that are not formulation settings, solver options
    or the execution spec land here.  Add a field of the question here (and its name to
    :data:`_FLAT_ORDER`, the order of :meth:`TuningProblem.to_dict`).

    Attributes
    ----------
    parameters : str or ParameterSet
        Parameter set (name, file or object).
    layout, guideway, magnets : str
        Model options (:func:`hldesign.model.build_capsule_model`); ``guideway``
        is the default of every variant.
    modes_per_span : int
        Beam modes per span.
    transverse_modes_per_span : int, optional
        Lateral-bending and torsion modes per span each
        (:func:`~hldesign.model.build_capsule_model`; default ``None``: as many as
        ``modes_per_span`` when the parameter set has the transverse guideway fields;
        0: laterally rigid spans).
    variables : list[DesignVariable], optional
        Default :func:`default_variables`.
    speeds_kmh : tuple[float, ...]
        Speeds of the load cases [km/h].
    seeds : tuple[int, ...]
        Irregularity seeds of the nominal (``"path"`` / ``"ks"``) problem only; the
        statistical formulations draw their own realisations.
    level : str
        Irregularity PSD level.
    track_gain : float
        Amplitude factor on the German spectrum's profile and alignment [-] (PSD x
        gain^2; default 1: the published spectrum).  The guideway's geometric quality
        relative to the railway spectrum: a guideway built and aligned to tighter
        tolerances than ballastless rail track has a gain below 1.
    variants : list[dict]
        Guideway / parameter variants: each ``{"guideway": "flexible"|"rigid",
        "overrides": {dotted: value}}`` (overrides may change structural fields
        such as ``guideway.span_length``: the variant gets its own model).
    margin : float
        Safety margin: every gap must stay within ``limit (1 - margin)``.
    dt : float
        Integration step for the optimisation [s] (the irregularity band is
        limited to wavelengths >= ``10 v dt`` so the step resolves it).
    wavelength_min, wavelength_max : float
        Irregularity band [m] (``wavelength_min`` is raised to ``10 v dt``).
    distance : float, optional
        Run length [m] (default: the whole guideway, :func:`default_run`).
    start_position : float, optional
        Not supported in tuning yet (runs start at the default position).
    fade_length : float
        The irregularity is faded in over this length [m] from ahead of the
        frontmost magnet (0: off), so the run does not start with a gap step.
    objective : str
        ``"iso2631"``: ISO 2631-1 weighted r.m.s. car-body acceleration (Wk
        vertical, Wd lateral), the r.m.s. over the car-body points of the
        vector sum ``sqrt(aw_z^2 + (k_lat aw_y)^2)``, weighted over the cases.
        ``"sperling"``: Sperling ride index ``Wz`` in the energy (r.m.s.) form of
        ``sperling_wz(..., method="rms")``: ``Wz = (sqrt(2) a_B)^0.3`` with ``a_B``
        [cm/s²] the r.m.s. over the car-body points of ``sqrt(aB_z^2 + aB_y^2)``
        (``B_s`` vertical, ``B_w = 1.25 B_s`` lateral, discrete filters in the
        graph), weighted over the cases.  With one channel this is exactly the
        library's ``Wz``.
    lateral_factor : float
        ``k_lat`` of ISO 2631-1 eq. 2 (1.0 for comfort, 1.4 for health); not used
        by ``"sperling"`` (``B_w`` carries the lateral factor 1.25).
    probability : float
        Admissible probability that any gap reaches its clearance in one crossing of
        the route (``"sample"`` / ``"spectral"``).
    route_length : float, optional
        Route of the statistical cases [m] (default: the modelled guideway).
    track_cases : tuple of str
        Track types of the statistical cases, each at every speed (:data:`TRACK_CASES`):
        ``"random"`` (default), ``"events"`` (random track plus span-joint steps and
        kinks and a lateral misalignment, :func:`~hldesign.design.cases.track_events`),
        ``"long-wave"`` (random track 1-1000 m).
    design_limits : bool
        Apply the designer limits of the parameter set's ``[design]`` section.
    force_capacity : bool
        With ``design_limits``: apply ``design.magnet_force_capacity`` (magnet force
        demand <= capacity per set and direction) when the set has it.
    limits : dict, optional
        ``{output name: limit [m]}``; default every ``gap_vertical_*`` with
        ``magnets.vertical_clearance`` and ``gap_lateral_*`` with
        ``magnets.lateral_clearance``.
    comfort : dict or str, optional
        ``{output name: weighting}``; default ``acc_carbody_vertical_<frame>``: Wk,
        ``acc_carbody_lateral_<frame>``: Wd.  With ``objective="sperling"`` the
        weightings become ``Bs`` (``Wd`` channels: ``Bw``; ``Bs`` / ``Bw`` may be
        given directly).  A string ``"iso2631"`` or ``"sperling"`` is shorthand for
        ``objective=`` with the default channels.
    max_static_deflection : float, optional
        Upper bound [m] on the secondary vertical static deflection
        ``(m_c g / 2) / k_s`` (needs ``secondary.vertical_stiffness``).
    max_acceleration : float, optional
        Bound [m/s²] on ``|a|`` of every comfort channel at every sample.
    active : str, optional
        Active secondary suspension of every case's model (``build_capsule_model(
        active=...)``: ``"skyhook"``, ``"groundhook"``); its gains
        (``actuator.skyhook_vertical`` ...) can be design variables.  ``"lqg"``: the
        controller :attr:`controller` (fixed numbers while k / c are tuned; the
        co-design, :mod:`hldesign.design.codesign`, chooses its weights).
    controller : LQGDesign, optional
        The controller of ``active="lqg"`` (:func:`hldesign.linear.lqg.design_lqg`;
        default: its default design on each variant's set).
    """

    parameters: object = "kisilowski2020"
    layout: str = "3d"
    guideway: str = "flexible"
    magnets: str = "linear"
    modes_per_span: int = 3
    transverse_modes_per_span: int | None = None
    variables: list | None = None
    speeds_kmh: tuple = (1000.0, 2000.0)
    seeds: tuple = (0, 1)
    level: str = "low"
    track_gain: float = 1.0
    variants: list = field(default_factory=lambda: [{}])
    margin: float = 0.0
    dt: float = 5e-4
    wavelength_min: float = 1.0
    wavelength_max: float = 300.0
    distance: float | None = None
    start_position: float | None = None
    fade_length: float = 50.0
    objective: str = "iso2631"
    lateral_factor: float = 1.0
    probability: float = 1e-3
    route_length: float | None = None
    track_cases: tuple = ("random",)
    design_limits: bool = True
    force_capacity: bool = True
    limits: dict | None = None
    comfort: dict | None = None
    max_static_deflection: float | None = None
    max_acceleration: float | None = None
    active: str | None = None
    controller: object = None

    def __post_init__(self):
        if isinstance(self.comfort, str):  # comfort="sperling": shorthand for the objective
            if self.comfort not in OBJECTIVES:
                raise ParameterError(f"comfort = {self.comfort!r} is not a channel dict or one "
                                     f"of {', '.join(OBJECTIVES)}")
            object.__setattr__(self, "objective", self.comfort)
            object.__setattr__(self, "comfort", None)
        if self.objective not in OBJECTIVES:
            raise ParameterError(f"objective = {self.objective!r} is not one of "
                                 f"{', '.join(OBJECTIVES)}")
        _check_question(self)
        if not self.variants:
            object.__setattr__(self, "variants", [{}])


def _check_question(q: DesignQuestion) -> None:
    """Refuse out-of-range numbers of a design question (one-line ``ParameterError``)."""
    if not (0.0 < q.probability < 0.5):
        raise ParameterError(f"probability = {q.probability!r} must be in (0, 0.5)")
    if not (0.0 <= q.margin < 1.0):
        raise ParameterError(f"margin = {q.margin!r} must be in [0, 1)")
    if not (isinstance(q.track_gain, (int, float)) and 0.0 < q.track_gain <= 10.0):
        raise ParameterError(f"track_gain = {q.track_gain!r} must be in (0, 10] (an "
                             "amplitude factor on the track spectrum)")
    if not q.speeds_kmh or any(not (s > 0) for s in q.speeds_kmh):
        raise ParameterError("speeds_kmh must be positive speeds [km/h]")


@dataclass(frozen=True)
class FormulationSettings:
    """The constraint formulation and its settings (:attr:`TuningProblem.formulation`).

    ``name`` selects the class from the formulation registry
    (:mod:`hldesign.design.registry`); the other fields are the settings the built-in
    formulations read (each says which).  A new formulation's own setting is a field
    here (and its name in :data:`_FLAT_ORDER`).

    Attributes
    ----------
    name : str
        ``"sample"`` (default): robust, sample-based
        (:class:`~hldesign.design.sample.SampleFormulation`): ``realisations`` tracks per
        speed, a conservative smooth peak over time per realisation and a Gumbel
        quantile over realisations, bounding P(any gap reaches its clearance per
        crossing) by ``probability``; ``"spectral"``: the same question from the gap
        spectra (needs :mod:`hldesign.design.spectral`); ``"path"``:
        ``-lim <= gap_k <= lim`` at every sample of the ``seeds`` realisations (the
        nominal problem, exact for those tracks only); ``"ks"``: one
        Kreisselmeier-Steinhauser aggregate per channel and case of those.
        (Flat keyword ``constraint``.)
    ks_rho : float
        KS sharpness (on the gap normalised by its limit).
    realisations : int
        ``"sample"``: track realisations per speed and variant.
    comfort_realisations : int
        ``"sample"``: how many of them the comfort objective averages.
    confidence : float
        ``"sample"``: the quantile estimate from ``realisations`` tracks covers the true
        quantile with this probability (one-sided Gumbel tolerance factor; 0.5: a
        median-unbiased estimate).
    sample_seed : int
        ``"sample"``: root of the realisations' seeds (verification uses another root).
    screen_fraction : float
        Path constraints: samples with ``|gap| >= screen_fraction (1 - margin) lim``
        (and every channel's peak, with neighbours) enter the NLP; every sample is
        checked after each solve and the NLP re-solved with the new rows until all hold.
    """

    name: str = "sample"
    ks_rho: float = 200.0
    realisations: int = 10
    comfort_realisations: int = 2
    confidence: float = 0.5
    sample_seed: int = 0
    screen_fraction: float = 0.25

    def __post_init__(self):
        self.cls  # noqa: B018 - an unknown name is refused here (the registry's message)
        if not (0.5 <= self.confidence < 1.0):
            raise ParameterError(f"confidence = {self.confidence!r} must be in [0.5, 1)")
        if int(self.realisations) < 3:
            raise ParameterError(f"realisations = {self.realisations!r}: need >= 3 to "
                                 "estimate the spread of the peaks")

    @property
    def cls(self) -> type:
        """The registered class of :attr:`name` (a :class:`~hldesign.errors.ParameterError`
        for an unknown name)."""
        from hldesign.design.registry import formulation_class

        return formulation_class(self.name)


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT and the rounds around it (:attr:`TuningProblem.solver`).

    A new solver option is a field here (and its name in :data:`_FLAT_ORDER`), read as
    ``nlp.problem.solver.<name>`` in :mod:`hldesign.design.nlp` / :mod:`~hldesign.design.tune`.

    Attributes
    ----------
    max_iter : int
        IPOPT iteration limit (per constraint-generation round).
    hessian : str
        ``"gauss-newton"`` (default): IPOPT gets the Gauss-Newton Hessian of the
        comfort objective from the exact output sensitivities (constraint curvature
        neglected); ``"limited-memory"``: IPOPT's L-BFGS (crawls towards bounds
        along directions of small curvature: measured 60+ iterations on the
        default problem).
    max_rounds : int
        Limit of constraint-generation rounds.
    max_seconds : float
        Wall-time budget of the solve [s]: no new round starts after it.
    feasibility_tol : float
        A design is feasible when its worst scaled violation is at most this.
    phase1_tol : float
        Phase 1 found a feasible point when its slack is at most this.
    multiplier_tol : float
        Bound multipliers below this are reported as inactive.
    active_tol : float
        A constraint is reported active when within this fraction of its bound.
    """

    max_iter: int = 60
    hessian: str = "gauss-newton"
    max_rounds: int = 8
    max_seconds: float = 300.0
    feasibility_tol: float = 1e-6
    phase1_tol: float = 1e-7
    multiplier_tol: float = 1e-9
    active_tol: float = 1e-3

    def __post_init__(self):
        if self.hessian not in ("gauss-newton", "limited-memory"):
            raise ParameterError(f"hessian = {self.hessian!r} is not one of gauss-newton, "
                                 "limited-memory")


@dataclass(frozen=True)
class ExecutionSpec:
    """Where the crossings of the NLP run (:attr:`TuningProblem.execution`).

    Attributes
    ----------
    kind : str
        Executor backend of the per-realisation simulations
        (:func:`hldesign.execution.make_executor`; ``"processes"`` only when the models
        are built from the problem). (Flat keyword ``executor``.)
    workers : int, optional
        Number of workers (default: the backend's).
    """

    kind: str = "serial"
    workers: int | None = None


#: The flat keywords of :class:`TuningProblem`, in the order of :meth:`TuningProblem.to_dict`
#: (the order of the fields when the problem was one flat record).
_FLAT_ORDER = (
    "parameters", "layout", "guideway", "magnets", "modes_per_span",
    "transverse_modes_per_span", "variables", "speeds_kmh", "seeds", "level",
    "track_gain", "variants", "margin", "dt", "wavelength_min", "wavelength_max",
    "distance", "start_position", "fade_length", "objective", "lateral_factor",
    "constraint", "ks_rho", "realisations", "comfort_realisations", "probability",
    "confidence", "sample_seed", "route_length", "track_cases", "design_limits",
    "force_capacity", "executor", "workers", "limits", "comfort",
    "max_static_deflection", "max_acceleration", "max_iter", "hessian",
    "screen_fraction", "max_rounds", "max_seconds", "feasibility_tol", "phase1_tol",
    "multiplier_tol", "active_tol", "active", "controller",
)
#: ``{flat keyword: (part, field)}``; the part's field has the flat name but for these.
_RENAMED = {"constraint": "name", "executor": "kind"}
_PARTS = {"question": DesignQuestion, "formulation": FormulationSettings,
          "solver": SolverOptions, "execution": ExecutionSpec}
_FLAT = {flat: (part, _RENAMED.get(flat, flat)) for part, cls in _PARTS.items()
         for flat in _FLAT_ORDER if _RENAMED.get(flat, flat) in cls.__dataclass_fields__}
assert set(_FLAT) == set(_FLAT_ORDER), "every flat keyword belongs to one part"


@dataclass(frozen=True, init=False)
class TuningProblem:
    """What to tune, against which cases and limits: four frozen parts.

    * :attr:`question` (:class:`DesignQuestion`): parameter set, load cases, design
      variables and bounds, limits and clearances, objective;
    * :attr:`formulation` (:class:`FormulationSettings`): the constraint formulation of
      the registry and its settings;
    * :attr:`solver` (:class:`SolverOptions`): IPOPT tolerances, iterations, rounds;
    * :attr:`execution` (:class:`ExecutionSpec`): executor kind and workers.

    The flat constructor of the one-record problem keeps working:
    ``TuningProblem(constraint="sample", feasibility_tol=1e-6, **DESIGN_BASIS)`` routes
    each keyword to its part (an unknown one is a
    :class:`~hldesign.errors.ParameterError`), and flat keywords given with parts
    replace those fields of the parts, so ``dataclasses.replace(problem, hessian=...)``
    works too.  Reading a flat name (``problem.max_iter``) is a read-only compatibility
    alias of the part's field (``problem.solver.max_iter``); the package itself reads
    the parts.

    Parameters
    ----------
    question : DesignQuestion, optional
        Default: ``DesignQuestion()``.
    formulation : FormulationSettings, optional
        Default: ``FormulationSettings()`` (``"sample"``).
    solver : SolverOptions, optional
        Default: ``SolverOptions()``.
    execution : ExecutionSpec, optional
        Default: ``ExecutionSpec()`` (serial).
    **flat
        Fields of the parts by their flat names (:data:`_FLAT_ORDER`; ``constraint`` is
        ``formulation.name``, ``executor`` is ``execution.kind``).

    Raises
    ------
    ParameterError
        An unknown keyword, or a value a part or the formulation class refuses.
    """

    question: DesignQuestion
    formulation: FormulationSettings
    solver: SolverOptions
    execution: ExecutionSpec

    def __init__(self, *, question: DesignQuestion | None = None,
                 formulation: FormulationSettings | None = None,
                 solver: SolverOptions | None = None,
                 execution: ExecutionSpec | None = None, **flat):
        given = {"question": question, "formulation": formulation, "solver": solver,
                 "execution": execution}
        routed = _route(flat)
        for part, cls in _PARTS.items():
            base, changes = given[part], routed[part]
            value = cls(**changes) if base is None else replace(base, **changes) \
                if changes else base
            object.__setattr__(self, part, value)
        self.formulation.cls.check_problem(self)

    def __getattr__(self, name):
        # read-only flat aliases (only called when normal lookup fails)
        where = _FLAT.get(name)
        if where is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(object.__getattribute__(self, where[0]), where[1])

    @property
    def formulation_class(self) -> type:
        """The class of the formulation (:attr:`FormulationSettings.cls`)."""
        return self.formulation.cls

    @property
    def statistical(self) -> bool:
        """The load cases are spectra, not the seeds' realisations (the formulation's
        :attr:`~hldesign.design.formulation.ConstraintFormulation.statistical`)."""
        return bool(self.formulation.cls.statistical)

    def cases(self) -> list[LoadCase]:
        """All load cases: variants x speeds (x seeds for the nominal problem)."""
        q = self.question
        band = {"level": q.level, "track_gain": float(q.track_gain),
                "wavelength_min": q.wavelength_min,
                "wavelength_max": q.wavelength_max, "route_length": q.route_length}
        if self.statistical:
            out = []
            for kind in q.track_cases:
                b = dict(band, wavelength_max=max(LONG_WAVE_MAX, q.wavelength_max)) \
                    if kind == "long-wave" else band
                out += [LoadCase(float(v), None, variant=g, statistical=True, track=kind, **b)
                        for g in range(len(q.variants)) for v in q.speeds_kmh]
            return out
        seeds = list(q.seeds) if q.seeds else [None]
        return [LoadCase(float(v), s, variant=g, **band)
                for g in range(len(q.variants)) for v in q.speeds_kmh for s in seeds]

    def to_dict(self) -> dict:
        """The problem as JSON-serialisable data: the flat keywords in :data:`_FLAT_ORDER`
        (the parameter set by name, the controller by its summary)."""
        d = {}
        for flat in _FLAT_ORDER:
            part, name = _FLAT[flat]
            value = getattr(getattr(self, part), name)
            d[flat] = value if flat in ("parameters", "controller") else copy.deepcopy(value)
        q = self.question
        d["parameters"] = getattr(q.parameters, "name", q.parameters)
        if q.variables is not None:
            d["variables"] = [asdict(v) for v in q.variables]
        if q.controller is not None:   # an LQGDesign: its weights and a digest
            d["controller"] = q.controller.summary()
        return d


def _route(flat: dict) -> dict:
    """``{part: {field: value}}`` of flat keywords; an unknown one is refused."""
    routed = {part: {} for part in _PARTS}
    for key, value in flat.items():
        where = _FLAT.get(key)
        if where is None:
            raise ParameterError(f"TuningProblem: unknown field {key!r} (the fields are "
                                 f"{', '.join(_FLAT_ORDER)})")
        routed[where[0]][where[1]] = value
    return routed


def _band_rms(level: str, gain: float, lo: float, hi: float) -> tuple[float, float]:
    """r.m.s. [m] of the German spectrum's profile and alignment over ``lo``-``hi`` [m]."""
    import numpy as np

    from hldesign.irregularity.spectra import track_spectra

    w = np.geomspace(2 * math.pi / hi, 2 * math.pi / lo, 20001)
    return tuple(float(gain * math.sqrt(np.trapezoid(s(w), w)))
                 for s in track_spectra(f"german-{level}"))


def design_basis(problem) -> dict:
    """The design basis of ``problem``: parameter set, track quality, what it means.

    Parameters
    ----------
    problem : TuningProblem

    Returns
    -------
    dict
        ``{"parameters", "track_gain", "level", "band_m", "rms_vertical_mm",
        "rms_alignment_mm", "basis"}`` (``basis``: ``"default"`` for
        :data:`DESIGN_BASIS`, ``"seed"`` for :data:`SEED_BASIS`, else ``"user"``) and
        ``"text"``, the basis in one line.
    """
    q = problem.question
    name = getattr(q.parameters, "name", q.parameters)
    name = str(name)
    g = float(q.track_gain)
    lo, hi = float(q.wavelength_min), float(q.wavelength_max)
    rv, ra = _band_rms(q.level, g, lo, hi)
    here = {"parameters": name, "track_gain": g}
    basis = ("default" if here == DESIGN_BASIS else "seed" if here == SEED_BASIS
             else "user")
    what = {"default": "the default design basis", "seed": "the seed's basis",
            "user": "a user basis"}[basis]
    text = (f"design basis ({what}): parameter set {name}, track German {q.level}-"
            f"interference x {g:g} ({1e3 * rv:.2f} mm r.m.s. vertical, {1e3 * ra:.2f} mm "
            f"alignment, {lo:g}-{hi:g} m)")
    return {"parameters": name, "track_gain": g, "level": q.level,
            "band_m": [lo, hi], "rms_vertical_mm": 1e3 * rv, "rms_alignment_mm": 1e3 * ra,
            "basis": basis, "text": text}
