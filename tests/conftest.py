"""Shared fixtures: the preset scenes, built once per session.

A persistent JAX compilation cache, one per test run, shared by the xdist workers and
every process the tests start (set here, before jax is imported, in the process that
starts the workers): many tests compile the same tiny trainings, CLIs and their
resumes. ``JAX_COMPILATION_CACHE_DIR`` set by the user wins.
"""

import atexit
import os
import shutil
import tempfile

if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="uavjax-tests-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, True)

import jax  # noqa: E402
import pytest  # noqa: E402

from uavjax.scenes import PRESETS, make_scene


@pytest.fixture(scope="session")
def preset_scenes():
    """{name: Scene} for the three presets, seed 0."""
    return {name: make_scene(name, jax.random.key(0)) for name in PRESETS}


@pytest.fixture(scope="session")
def urban_scene(preset_scenes):
    return preset_scenes["urban"]
