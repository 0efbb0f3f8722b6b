"""Simulator of charged particulate cluster-droplets hitting an electrified wall.

Implements the model of ``docs/model.md`` (T.I. Zohdi, J. Comput. Phys. 2012, corrected):

>>> import solver
>>> scene = solver.load_scene("cluster-impact", {"field.E": [1000, 0, 0], "duration": 0.05})
>>> result = solver.run(scene)          # doctest: +SKIP
>>> result.fom["deposition_fraction"]   # doctest: +SKIP
"""

from .integrators import SimulationError
from .result import RunResult
from .run import run
from .scene import Scene, SceneError, load_scene, load_setting, preset_names, scene_from_toml, setting_names

__version__ = "0.1.0"

__all__ = [
    "RunResult",
    "Scene",
    "SceneError",
    "SimulationError",
    "load_scene",
    "load_setting",
    "preset_names",
    "run",
    "scene_from_toml",
    "setting_names",
    "__version__",
]
