"""Optimal design: tune suspension stiffness and damping against the clearance limits.

* :mod:`hldesign.design.problem` - :class:`TuningProblem` (its parts
  :class:`DesignQuestion`, :class:`FormulationSettings`, :class:`SolverOptions`,
  :class:`ExecutionSpec`), :class:`DesignVariable`, :class:`LoadCase` (what the user poses);
* :mod:`hldesign.design.tune` - :func:`tune`: rounds, phase 1, the result;
* :mod:`hldesign.design.nlp` - :class:`TuningNLP` (variables, objective, IPOPT);
* :mod:`hldesign.design.formulation` - the formulation base (:class:`RunInfo`, path, KS,
  designer limits), :mod:`hldesign.design.sample` (robust, sample-based; the default),
  :mod:`hldesign.design.spectral_formulation`; :mod:`hldesign.design.registry` - the
  formulations by name (the only place one is named);
* :mod:`hldesign.design.modal` - the car-body damping ratios of the linearised model (the
  designer limit ``carbody_damping_min``), exact gradient, modes tracked by shape;
* :mod:`hldesign.design.runs` - the crossings with exact sensitivities (parallel);
* :mod:`hldesign.design.cases` - models of the variants, the tracks of the cases (fade-in);
* :mod:`hldesign.design.channels` - clearance / comfort channels, objective names;
* :mod:`hldesign.design.result` - :class:`TuningResult`, writing it (JSON, TOML);
* :mod:`hldesign.design.verify` - Monte Carlo and nominal verification;
* :mod:`hldesign.design.plots` - figures;
* :mod:`hldesign.design.sensitivity` - exact forward sensitivities of a crossing and
  the normalised sensitivity report;
* :mod:`hldesign.design.pareto` - comfort vs clearance-limit trade-off;
* :mod:`hldesign.design.comfort_filter` - ISO 2631-1 weightings as discrete filters.
"""

from hldesign.design.comfort_filter import WeightingFilter, weighting_filter
from hldesign.design.problem import (
    DesignQuestion,
    DesignVariable,
    ExecutionSpec,
    FormulationSettings,
    LoadCase,
    SolverOptions,
    TuningProblem,
    default_variables,
)
from hldesign.design.result import TuningResult, save_result
from hldesign.design.sensitivity import SensitivityRun, sensitivity_report
from hldesign.design.tune import tune, verify

__all__ = ["DesignQuestion", "DesignVariable", "ExecutionSpec", "FormulationSettings",
           "LoadCase", "SolverOptions", "TuningProblem", "TuningResult", "SensitivityRun",
           "WeightingFilter", "default_variables", "save_result", "sensitivity_report", "tune",
           "verify", "weighting_filter"]
