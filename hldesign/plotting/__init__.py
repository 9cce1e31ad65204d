"""Figure style shared by every figure hldesign draws (:mod:`hldesign.plotting.style`).

Importing this package imports matplotlib; the figure modules import it where they draw
(``import hldesign`` does not).
"""
