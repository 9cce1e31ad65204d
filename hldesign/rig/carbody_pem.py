"""Moved to :mod:`hldesign.identification.carbody_pem`; this old path is the same module."""

from hldesign.rig._moved import alias

alias(__name__, "hldesign.identification.carbody_pem")
