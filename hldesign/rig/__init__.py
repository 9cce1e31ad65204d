"""The reduced-scale HIL rig's hardware: parameters, logs, HIL simulation, Stewart
platform, similarity scaling, the log generator, generated controller code
(docs/rig.md).  Identification is :mod:`hldesign.identification`
(docs/identification.md); its old ``hldesign.rig.<module>`` paths still import."""
