"""uavjax: a batched, jitted UAV obstacle-avoidance simulator and DDPG/TD3 trainers in JAX.

Public API (pure, jittable functions and pytrees; shapes in each docstring):

* scenes: :class:`Scene`, :func:`make_scene`, :func:`make_scene_fn`, :func:`scene_config`,
  :func:`sample_target`, :func:`point_clearance`, :func:`nearby`.
* collision: :func:`swept_sphere`.
* config: :class:`ConfigError`.
"""

from uavjax.collision import swept_sphere
from uavjax.config import ConfigError
from uavjax.scenes import (
    PRESETS,
    Scene,
    SceneConfig,
    make_scene,
    make_scene_fn,
    nearby,
    point_clearance,
    sample_target,
    scene_config,
)

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "ConfigError",
    "Scene",
    "SceneConfig",
    "make_scene",
    "make_scene_fn",
    "nearby",
    "point_clearance",
    "sample_target",
    "scene_config",
    "swept_sphere",
]
