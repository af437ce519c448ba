"""Implicit Incompressible SPH fluid simulation on the CPU and the GPU."""

import os
from typing import Any, Dict, List, Literal, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

OverrideValue = Union[bool, int, float, str, Sequence[Union[bool, int, float, str]]]

class SimulationError(Exception):
    """The simulation failed: NaN or a blow-up (the message names the step and the
    particle). The state of the last good step is kept."""

class GpuUnavailableError(Exception):
    """backend="gpu" or rendering found no usable GPU adapter (lavapipe counts:
    apt-get install mesa-vulkan-drivers)."""

def scenes() -> List[str]:
    """The names of the bundled scenes."""

class Simulation:
    """A running simulation of one scene.

    ``scene`` is a scene file (str or path) or a bundled scene name (see ``scenes()``);
    ``backend`` is "seq", "rayon", "gpu" or "auto" (a hardware GPU if there is one, else
    rayon, with a warning); ``overrides`` maps scene keys to values as
    ``iisph run --set`` does, e.g. ``{"simulation.time_step": 0.002}``.

    Raises FileNotFoundError for a missing scene file, ValueError for a bad scene,
    override or backend name, GpuUnavailableError when backend="gpu" finds no adapter.
    Arrays are float32 in scene order (index = the particle's id in the scene's initial
    order).
    """

    def __init__(
        self,
        scene: Union[str, "os.PathLike[str]"] = "breaking_dam",
        backend: Literal["auto", "seq", "rayon", "gpu"] = "auto",
        overrides: Optional[Mapping[str, OverrideValue]] = None,
    ) -> None: ...
    @staticmethod
    def from_checkpoint(
        path: Union[str, "os.PathLike[str]"], backend: Literal["auto", "seq", "rayon", "gpu"] = "auto"
    ) -> "Simulation":
        """Continues a run from a checkpoint file (iisph run --checkpoint-every or
        save_checkpoint). Seq/rayon resumes are bitwise the uninterrupted run. Raises
        FileNotFoundError, or ValueError for a corrupt, truncated or foreign file."""
    def save_checkpoint(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes the whole state to a checkpoint file, atomically."""
    def step(self, n: int = 1) -> None:
        """Advances n time steps with the GIL released; Ctrl-C stops after the step in
        progress. Raises SimulationError on a blow-up."""
    def advance_to(self, t: float) -> int:
        """Steps until simulated time t (s), the last step shortened to end there exactly
        (as `iisph run --until`); returns the steps taken. Raises ValueError for a t before
        the current time."""
    @property
    def positions(self) -> npt.NDArray[np.float32]:
        """Fluid positions, (N, 3) float32, m. Assign a float32 (N, 3) array to move them."""
    @positions.setter
    def positions(self, value: npt.NDArray[np.float32]) -> None: ...
    @property
    def velocities(self) -> npt.NDArray[np.float32]:
        """Fluid velocities, (N, 3) float32, m/s. Assignable like positions."""
    @velocities.setter
    def velocities(self, value: npt.NDArray[np.float32]) -> None: ...
    @property
    def densities(self) -> npt.NDArray[np.float32]:
        """Fluid densities, (N,) float32, kg/m^3."""
    @property
    def pressures(self) -> npt.NDArray[np.float32]:
        """Fluid pressures, (N,) float32, Pa."""
    def surface_mesh(self, cube_size: Optional[float] = None, support_radius: Optional[float] = None,
                     particle_radius: Optional[float] = None, iso: Optional[float] = None,
                     smoothing_iters: Optional[int] = None, normal_smoothing_iters: Optional[int] = None
                     ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]:
        """The fluid's surface mesh now (splashsurf_lib's marching cubes, cleaned up and
        smoothed as `iisph run --mesh-every` writes it): (vertices float32 (V, 3), triangles
        uint32 (T, 3)), outward. Defaults from the scene: particle radius half a spacing,
        support two spacings, cubes of 0.75 particle radii, iso 0.6, 25 smoothing iterations
        (0: the raw surface); the normals the OBJ carries are left out here. A 2D scene
        raises ValueError."""
    def probes(self) -> Dict[str, float]:
        """The scene's probes ([[probe]]) read off the current state, by column: metres for
        level and front, Pa for pressure, N and N m for the components of a force probe
        (NAME_pressure_x, ..., NAME_friction_x, ..., NAME_torque_pressure_x, ...; 2D: per
        metre, x and y, torques about z), J for kinetic (2D: J/m), as probes.csv has them;
        empty without probes. These are the current step's values: probes.csv's force
        probes (and pressure probes with average = true) are means over the steps between
        samples, so average over steps here for a load (a single step scatters)."""
    def bodies(self) -> Dict[str, float]:
        """The rigid bodies ([obstacle.body]) now, by column as bodies.csv has them:
        obstacle.N.x ... the centre of mass (m), the rotation (2D angle in degrees, 3D the
        quaternion qw qx qy qz), velocity (m/s), angular velocity (degrees/s), and the
        fluid's force (N; 2D N/m) and torque about the centre of mass averaged over the steps
        since the previous bodies() call (each weighted by its length); empty without
        bodies."""
    @property
    def stats(self) -> Dict[str, Any]:
        """The last step: step, time, iterations, solver_error (the solver's estimate),
        avg_density_error and max_density_error (measured), max_speed, escaped (particles
        outside the box now: above the wall tops or past the walls), lost (removed for
        good: fallen past the floor outside the walls), drained (removed by the scene's
        [[drain]] boxes so far), hit_max_iterations, physics_ms,
        time_step (this step's, s), rejected (attempts of this step rejected by the step
        checks and retaken with half the step; a step that cannot be made to hold raises)."""
    @property
    def time(self) -> float:
        """Simulated time, s."""
    @property
    def steps(self) -> int:
        """Steps completed."""
    @property
    def fluid_count(self) -> int:
        """The particles the arrays hold: the capacity, the initial fluid and every one the
        scene's emitters will deliver."""
    @property
    def born_count(self) -> int:
        """The particles born so far: ids below it are (or were) fluid, the rest wait,
        unborn, under the grid."""
    def live(self) -> npt.NDArray[np.bool_]:
        """(N,) bool: born, and neither lost nor drained (what PLY and VTK files hold)."""
    @property
    def boundary_count(self) -> int: ...
    @property
    def backend(self) -> Literal["seq", "rayon", "gpu"]: ...
    @property
    def adapter(self) -> Optional[str]:
        """The GPU adapter's name, or None on the CPU backends."""
    @property
    def scene(self) -> str:
        """The scene's name."""
    @property
    def memory_bytes(self) -> int:
        """Bytes the solver allocated (GPU memory on the GPU backend)."""
    def state_hash(self) -> str:
        """Hash of positions and velocities in scene order (summary.json's state_hash)."""
    def write_ply(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes the fluid as binary PLY, as iisph run --ply-every does."""
    def render(
        self,
        path: Union[str, "os.PathLike[str]"],
        color: Literal["speed", "pressure", "density-error", "vorticity"] = "speed",
        show_boundary: bool = False,
        width: int = 960,
        height: int = 540,
        show_container: bool = True,
        style: Literal["spheres", "water"] = "spheres",
    ) -> float:
        """Renders the image of iisph run --png-every (spheres coloured by ``color``, or
        the water style) to a PNG, without the CLI's colour bar; returns the render time in
        ms. density-error and vorticity are computed on the CPU (iisph_core::derived)."""

class SweepError(Exception):
    """A sweep that cannot run (a bad sweep file or argument, a missing package or the
    iisph binary): one line naming the problem, raised before any run starts."""

def sweep(
    spec: Union[str, "os.PathLike[str]", Mapping[str, Any]],
    out: Union[str, "os.PathLike[str]"] = "sweep",
    client: Any = None,
    workers: Optional[int] = None,
    retries: Optional[int] = None,
    progress: bool = True,
) -> List[Dict[str, Any]]:
    """Runs a sweep (a sweep file, or a dict with its keys) on Dask into ``out`` and returns
    one dict per run (the columns of ``out/results.parquet``). ``client``: a
    ``distributed.Client`` (default: a LocalCluster of ``workers`` workers). Needs
    ``pip install 'iisph[sweep]'`` and the iisph binary (IISPH_BIN or PATH). Failed runs
    are rows with status "failed"; a bad sweep raises SweepError."""
