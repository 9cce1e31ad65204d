"""The reduced-scale HIL rig: parameters, logs, HIL simulation, Stewart platform,
similarity scaling, identification (docs/rig.md, docs/identification.md)."""
