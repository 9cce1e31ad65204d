# %% [markdown]
# # The operating envelope on Dask
#
# Many independent crossings (speeds x tracks x realisations) run on a Dask
# LocalCluster (or any `dask.distributed` scheduler) into a Zarr store that can
# be resumed; the store opens as an xarray Dataset.  (Run as a script, the Dask
# workers re-import this file: the work sits under `if __name__ == "__main__"`,
# which is also true in a notebook.)

# %%
import os
import tempfile

from hldesign.sweep import SweepDefinition, open_sweep, run_sweep

SMALL = bool(os.environ.get("HLDESIGN_EXAMPLES_SMALL"))

# %%
definition = SweepDefinition(
    speeds_kmh=(1000, 1500, 2000) if SMALL else (1000, 1200, 1400, 1600, 1800, 2000),
    tracks=("german-low",), realisations=2 if SMALL else 20,
    overrides={"guideway.span_count": 4} if SMALL else {})
if __name__ == "__main__":
    store = os.path.join(tempfile.mkdtemp(prefix="envelope-"), "envelope.zarr")
    outcome = run_sweep(definition, store, executor="dask", workers=2)
    print(outcome.n_run, "crossings,", outcome.n_contact, "with contact")

# %%
if __name__ == "__main__":
    ds = open_sweep(store, only_done=True)
    print(ds.contact.mean("realisation"))          # P(contact) per speed and track

# %%
if __name__ == "__main__":
    worst = ds.peak_gap_lateral.max("magnet").median("realisation").squeeze(drop=True)
    lines = worst.plot.line(x="speed", marker="o")
