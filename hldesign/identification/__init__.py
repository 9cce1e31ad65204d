"""Identification of the reduced-scale rig's parameters from its logs.

Estimators (the loop model, the car-body model with its prediction-error
refinement) registered in :mod:`hldesign.identification.registry`, chosen by
:func:`hldesign.identification.identify.identify`, each returning one
:class:`~hldesign.identification.identify.IdentificationResult`.  The hardware
(Stewart platform, HIL simulation, logs, parameters, the log generator) is
:mod:`hldesign.rig` (docs/identification.md, docs/rig.md).
"""
