"""Moved to :mod:`hldesign.identification.newton_gain`; this old path is the same module."""

from hldesign.rig._moved import alias

alias(__name__, "hldesign.identification.newton_gain")
