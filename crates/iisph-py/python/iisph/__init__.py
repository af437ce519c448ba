"""Implicit Incompressible SPH fluid simulation on the CPU and the GPU.

The simulation is the compiled ``iisph._iisph`` (Rust, pyo3); ``iisph.sweep`` runs many
variants of a scene on Dask (``pip install 'iisph[sweep]'``).
"""

from ._iisph import GpuUnavailableError, Simulation, SimulationError, __version__, scenes
from .sweep import SweepError, sweep

__all__ = ["GpuUnavailableError", "Simulation", "SimulationError", "SweepError", "__version__", "scenes", "sweep"]
