"""Parameter sweeps: labelled datasets of offline runs, on a local or remote Dask cluster."""

from .spec import SweepError, SweepSpec, load_sweep

__all__ = ["SweepError", "SweepSpec", "load_sweep"]
