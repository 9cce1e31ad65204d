"""Moved to :mod:`hldesign.identification.experiment_design`; this old path is the same module."""

from hldesign.rig._moved import alias

alias(__name__, "hldesign.identification.experiment_design")
