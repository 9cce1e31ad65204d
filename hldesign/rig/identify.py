"""Moved to :mod:`hldesign.identification.identify`; this old path is the same module."""

from hldesign.rig._moved import alias

alias(__name__, "hldesign.identification.identify")
