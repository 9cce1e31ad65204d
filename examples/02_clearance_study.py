# %% [markdown]
# # The clearance study (the seed's question)
#
# Does the capsule keep its air gaps (8 mm vertical, 2 mm lateral) at 1000 and
# 2000 km/h on German low-interference track?  This is what
# `hldesign study clearance` runs; here it is from Python, with the report and
# figures written to a folder.

# %%
import os
import tempfile

from hldesign.study import run_clearance_study
from hldesign.study.report import write_study

SMALL = bool(os.environ.get("HLDESIGN_EXAMPLES_SMALL"))

# %%
overrides = {"guideway.span_count": 4} if SMALL else None     # CI: a short guideway
study = run_clearance_study(speeds_kmh=(1000, 2000), irregularity="german-low", seed=1,
                            overrides=overrides)

# %% [markdown]
# Per speed and magnet set, the peak gap excursion against the clearance:

# %%
for speed, entry in study.summary["speeds"].items():
    lateral = entry["clearance"]["magnets"]["front_left"]["lateral"]
    print(speed, "km/h, front left, lateral:", lateral)

# %%
out = tempfile.mkdtemp(prefix="clearance-")
paths = write_study(study, os.path.join(out, "study"))
print("report and figures in", out)
