"""Moved to :mod:`hldesign.identification.platform_kalman`; this old path is the same module."""

from hldesign.rig._moved import alias

alias(__name__, "hldesign.identification.platform_kalman")
