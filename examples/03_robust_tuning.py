# %% [markdown]
# # Tuning the suspension, and proving the design
#
# IPOPT tunes the primary stiffness and the secondary damping with exact
# sensitivities so that the gaps stay inside their clearances on the load cases,
# with the best ride; then the design is re-simulated on track realisations it
# never saw.  The full robust problem is `TuningProblem()` (1000 + 2000 km/h,
# p = 1e-3, force capacity, 3-D flexible guideway; see docs/tuning.md); this
# notebook poses a small vertical one (3 mm instead of 8 mm so that the gaps
# matter on a rigid guideway) so that it runs in a minute.

# %%
import os

import hldesign as hl
from hldesign.design import DesignVariable, TuningProblem, tune
from hldesign.design.verify import monte_carlo

SMALL = bool(os.environ.get("HLDESIGN_EXAMPLES_SMALL"))

# %% [markdown]
# Each variable may move from 0.2 x to 5 x its nominal value (log scale).  This
# small problem leaves out the magnet force capacity (`force_capacity=False`):
# with it, even this one is infeasible — the dynamic primary force that keeps the
# gap within 3 mm at 1000 km/h exceeds what an attractive magnet can give (the
# question of docs/tuning.md, "Is the default design buildable?").

# %%
nominal = hl.load_parameter_set("kisilowski2020")


def around(name):
    return DesignVariable(name, 0.2 * nominal[name], 5.0 * nominal[name], nominal[name])


problem = TuningProblem(
    parameters="kisilowski2020", layout="vertical", guideway="rigid",
    constraint="sample", realisations=8 if SMALL else 20, speeds_kmh=(1000.0,),
    level="low",
    distance=300.0,
    variables=[around("primary.vertical_stiffness"), around("secondary.vertical_damping")],
    limits={"gap_vertical_front": 0.003, "gap_vertical_rear": 0.003},
    force_capacity=False,
)
result = tune(problem)
result

# %%
print(result.summary())

# %% [markdown]
# The optimum on unseen realisations (the verification seed stream is disjoint
# from tuning's).  `level="spec"` runs enough crossings to show P <= p at 95 %
# confidence; `n=` sets the number here.

# %%
mc = monte_carlo(result.optimum, problem, n=10 if SMALL else 200, dt=5e-4)
print(mc["verdict"])
