"""Moved to :mod:`hldesign.identification.friction_kernels`; this old path is the same module."""

from hldesign.rig._moved import alias

alias(__name__, "hldesign.identification.friction_kernels")
