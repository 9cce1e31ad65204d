# %% [markdown]
# # Identifying the 1/10 rig from its log
#
# The reduced-scale HIL rig of seed 001 logs its platform motion, load-cell
# forces and car-body motion (format: `specs/rig-log-format.md`).  From one log
# the identifier estimates the secondary damping, stiffness and load-cell gain,
# with 95 % intervals and an adequacy check of the model against the data.

# %%
import os
import tempfile
from pathlib import Path

import hldesign as hl
from hldesign.identification.identify import plot_fit

try:                                   # run as a script
    ROOT = Path(__file__).resolve().parents[1]
except NameError:                      # run as a notebook from examples/
    ROOT = Path.cwd().parent
LOG = Path(os.environ.get("HLDESIGN_EXAMPLE_LOG",
                          ROOT / "tests" / "data" / "rig-logs" / "example_vertical_1.csv"))

# %%
log = hl.read_rig_log(LOG)
result = hl.identify([log])
result

# %%
for name in result.names:
    lo, hi = result.ci95[name]
    print(f"{name:28s} {result.estimates[name]:10.4g}   95 %: {lo:.4g} .. {hi:.4g}")
print("adequate:", result.adequate)

# %%
figures = plot_fit(result, [log], tempfile.mkdtemp(prefix="rig-fit-"))
print(figures)
