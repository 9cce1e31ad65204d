# %% [markdown]
# # A first crossing
#
# One crossing of the seed's capsule (Kisilowski 2020, parameter set
# `kisilowski2020`) over 24 flexible 25 m spans at 2000 km/h on German
# low-interference track: air gaps against their clearances, the car-body
# acceleration and its spectrum.  Open this file as a notebook with
# `jupytext --to notebook 01_first_crossing.py`, or run it as a script.

# %%
import os

import matplotlib.pyplot as plt

import hldesign as hl

SMALL = bool(os.environ.get("HLDESIGN_EXAMPLES_SMALL"))   # CI runs a short piece

# %% [markdown]
# The model: 3-D layout (vertical, lateral, roll, pitch, yaw), flexible spans with
# bending, lateral and torsion modes, the equivalent linear primary.

# %%
model = hl.build_capsule_model("kisilowski2020")
model

# %%
track = hl.TrackIrregularity.from_psd("low", seed=1)
result = hl.simulate(model, hl.kmh(2000), track, distance=300.0 if SMALL else None)
result

# %% [markdown]
# The gaps, in mm, with the clearance lines (8 mm vertical, 2 mm lateral):

# %%
fig = result.plot(x="distance")

# %%
fig = result.plot(["acc_carbody_vertical", "acc_carbody_lateral"])

# %% [markdown]
# Everything as an xarray Dataset (units and long names in the attributes, the
# parameters and versions that made the run in `attrs["metadata"]`):

# %%
ds = result.to_xarray()
print(ds["gap_lateral_rear_left"].attrs)
print("worst lateral gap [mm]:",
      1e3 * max(result.peak(n) for n in result.channels if n.startswith("gap_lateral")))

# %% [markdown]
# Amplitude spectrum of the vertical car-body acceleration:

# %%
from hldesign.analysis.spectra import amplitude_spectrum

f, amp = amplitude_spectrum(result["acc_carbody_vertical"], result.dt)
fig, ax = plt.subplots(figsize=(6, 3), layout="constrained")
ax.loglog(f[1:], amp[1:])
ax.set_xlabel("frequency [Hz]")
ax.set_ylabel("amplitude [m/s²]")
