"""Shared fixtures: the preset scenes, built once per session."""

import jax
import pytest

from uavjax.scenes import PRESETS, make_scene


@pytest.fixture(scope="session")
def preset_scenes():
    """{name: Scene} for the three presets, seed 0."""
    return {name: make_scene(name, jax.random.key(0)) for name in PRESETS}


@pytest.fixture(scope="session")
def urban_scene(preset_scenes):
    return preset_scenes["urban"]
