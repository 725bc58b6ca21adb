"""Gymnasium adapters: a uavjax env as ``gymnasium.Env`` and ``gymnasium.vector.VectorEnv``.

Importing this module registers, for every preset and observation mode (SPEC §11):

============================  ===========  ========================================
id                            scene, obs   observation
============================  ===========  ========================================
``uavjax/Urban-v0``           urban        sensors, 20 values
``uavjax/UrbanDepth-v0``      urban        depth, 49 values (frozen encoder)
``uavjax/Rural-v0`` …         rural        as above; also ``RuralDepth-v0``
``uavjax/Forest-v0`` …        forest       as above; also ``ForestDepth-v0``
============================  ===========  ========================================

.. code-block:: python

    import gymnasium as gym
    import uavjax.gym  # registers the ids

    env = gym.make("uavjax/Urban-v0")                          # one UAV
    envs = gym.make_vec("uavjax/Urban-v0", num_envs=64)       # jitted batch, auto-reset
    env = gym.make("uavjax/UrbanDepth-v0", encoder=None)      # raw 48×48 raster instead

Any keyword of :func:`uavjax.env.make_env` passes through (``dynamics="quadrotor"``,
``max_steps=100``, ``overrides={...}``, ``config="my.yaml"``). ``encoder`` is None (the
raw raster, ``1 + H·W + 8`` values), ``"pretrained"`` (the trainer's frozen encoder:
cached, or pre-trained once on first use, a few minutes on a CPU; the default of the
``…Depth-v0`` ids) or a callable ``[H, W] -> [40]``.

* :class:`UAVEnv` runs the single-UAV ``reset`` / ``step`` jitted once (no recompiles);
  it takes and returns NumPy. ``reset(seed=s)`` starts from ``jax.random.key(s)``;
  ``reset()`` without a seed continues the env's own PRNG chain, as the batched
  auto-reset does. ``render_mode="rgb_array"`` draws a top-down map with the path flown.
* :class:`UAVVectorEnv` runs ``batch_env(env, N)`` jitted: one device call per step for
  all N envs, auto-reset in the same step (``AutoresetMode.SAME_STEP``): the returned
  observation of a finished env is the first of its next episode, the last one is in
  ``info["final_obs"]`` (dense ``[N, obs]``, masked by ``info["_final_obs"]``).
  ``reset(seed=s)`` seeds env i with ``s + i`` (gymnasium's convention), so env i
  replays ``UAVEnv.reset(seed=s + i)`` step for step, auto-resets included.
* :func:`sb3_vec_env` wraps a :class:`UAVVectorEnv` as a stable-baselines3 ``VecEnv``
  (stable-baselines3 has its own vector API).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from uavjax import config as config_lib
from uavjax.encoder import encoder_for_env
from uavjax.env import Env, build_env, make_env
from uavjax.plots import draw_top
from uavjax.pretraining import ensure_encoder
from uavjax.scenes import PRESETS
from uavjax.wrappers import batch_env

#: Registered ids: ``{id: (scene, obs)}``.
ENV_IDS: dict[str, tuple[str, str]] = {
    f"uavjax/{scene.capitalize()}{suffix}-v0": (scene, obs)
    for scene in PRESETS
    for suffix, obs in (("", "sensors"), ("Depth", "depth"))
}

#: The ``info`` entries both adapters return each step (besides ``metrics``).
_INFO_KEYS = ("position", "velocity", "target", "steps", "episode_return",
              "init_distance")
_SEED_MOD = 2**32
#: ``uint32 [N] -> keys [N]``, the batched ``jax.random.key``.
_KEYS = jax.jit(jax.vmap(jax.random.key))


def _key(seed: int) -> jax.Array:
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return jax.random.key(np.uint32(int(seed) % _SEED_MOD))


def make_uav_env(scene: str | Path = "urban", obs: str = "sensors", *,
                 encoder: str | Callable | None = None, **make_env_kwargs: Any) -> Env:
    """The uavjax :class:`~uavjax.env.Env` an adapter wraps (``encoder`` as module doc).

    Raises:
      ValueError: an unknown preset or encoder.
    """
    config_lib.scene_source(scene)  # a ConfigError (a ValueError) names the presets
    if isinstance(encoder, str):
        if encoder != "pretrained":
            raise ValueError(f"encoder: {encoder!r} is not None, 'pretrained' or a "
                             "callable")
        plain = make_env(scene, obs=obs, **make_env_kwargs)
        if plain.config.obs != "depth":
            return plain
        ensure_encoder(plain.config)  # the cached one, pre-trained on first use
        avoidance = make_env_kwargs.get("avoidance")
        return build_env(plain.config, encoder=encoder_for_env(plain.config),
                         classifier=avoidance if callable(avoidance) else None,
                         scene_key=make_env_kwargs.get("scene_key"))
    if encoder is not None and not callable(encoder):
        raise ValueError(f"encoder: {encoder!r} is not None, 'pretrained' or a callable")
    return make_env(scene, obs=obs, encoder=encoder, **make_env_kwargs)


def observation_bounds(env: Env) -> tuple[np.ndarray, np.ndarray]:
    """Per-entry ``(low, high)`` ``[obs_size]`` of an env's observation (SPEC §4).

    Known ranges where the layout gives them — range readings, a raw depth raster, the
    bearing reading and the avoidance flag in [0, 1], heading and yaw error in [−1, 1] — and the largest
    float32 for the rest (velocity / v_max, distance ratio, Δz / ceiling, encoder codes),
    which have no hard bound.
    """
    cfg = env.config
    big = float(np.finfo(np.float32).max)
    dz = int(cfg.obs_target_height)
    br = int(cfg.obs_bearing_reading)  # the bearing reading / range, in [0, 1]
    if cfg.obs == "depth":
        codes = env.feature_size - 9 - dz - br
        raw = codes == cfg.sensors.depth_height * cfg.sensors.depth_width
        head = [(0.0, 1.0)] + [(0.0, 1.0) if raw else (-big, big)] * codes
    else:
        head = [(0.0, 1.0)] * 12
    tail = [(-1.0, 1.0)] * 3 + [(-big, big)] * 3 + [(-big, big), (-1.0, 1.0)]
    tail += [(-big, big)] * dz + [(0.0, 1.0)] * br
    tail += [(0.0, 1.0)] * (env.obs_size - env.feature_size)
    low, high = np.asarray(head + tail, np.float32).T
    assert low.shape == (env.obs_size,), (low.shape, env.obs_size)
    return low, high


def _spaces(env: Env) -> tuple[spaces.Box, spaces.Box]:
    low, high = observation_bounds(env)
    obs = spaces.Box(low, high, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
    return obs, act


class _Layout(NamedTuple):
    """Where each output sits in the one float32 array a step sends to the host."""

    fields: tuple[tuple[str, int, Any], ...]  # (name, size, dtype)

    @classmethod
    def of(cls, env: Env, final_obs: bool = False) -> _Layout:
        example = jax.eval_shape(env.reset, jax.random.key(0))
        fields = [("obs", env.obs_size, np.float32), ("reward", 1, np.float32),
                  ("done", 1, bool), ("truncated", 1, bool)]
        fields += [(f"metrics/{k}", 1, np.float32) for k in example.metrics]
        fields += [(f"info/{k}", int(np.prod(example.info[k].shape)),
                    example.info[k].dtype) for k in _INFO_KEYS]
        if final_obs:
            fields.append(("final_obs", env.obs_size, np.float32))
        return cls(tuple(fields))

    def pack(self, state, final_obs=None) -> jax.Array:
        """``State`` (leading batch dims allowed) -> ``[..., F]`` float32."""
        lead = state.obs.shape[:-1]
        parts = []
        for name, _, _ in self.fields:
            if name == "final_obs":
                x = final_obs
            elif name.startswith("metrics/"):
                x = state.metrics[name[8:]]
            elif name.startswith("info/"):
                x = state.info[name[5:]]
            else:
                x = getattr(state, name)
            parts.append(jnp.reshape(x, (*lead, -1)).astype(jnp.float32))
        return jnp.concatenate(parts, axis=-1)

    def unpack(self, flat: np.ndarray) -> dict[str, Any]:
        """``[..., F]`` -> ``{"obs", "reward", "done", "truncated", "metrics": {..},
        "info": {..}, ["final_obs"]}`` as NumPy, scalars squeezed."""
        out: dict[str, Any] = {"metrics": {}, "info": {}}
        i = 0
        for name, size, dtype in self.fields:
            x = flat[..., i:i + size]
            i += size
            if size == 1 and name not in ("obs", "final_obs"):
                x = x[..., 0]
            if np.issubdtype(dtype, np.bool_):
                x = x > 0.5
            elif np.issubdtype(dtype, np.integer):
                x = np.rint(x).astype(dtype)
            group, _, key = name.partition("/")
            if key:
                out[group][key] = x
            else:
                out[name] = x
        return out


#: Jitted functions per wrapped env, so adapters over one env compile once:
#: ``{(id(env.step), kind): (env, fns)}`` (the env is kept so its id stays unique).
_JITTED: dict[tuple[int, Any], tuple[Env, Any]] = {}


def _jitted(env: Env, kind: Any, build: Callable[[], Any]) -> Any:
    key = (id(env.step), kind)
    if key not in _JITTED:
        _JITTED[key] = (env, build())
    return _JITTED[key][1]


def _single_fns(env: Env):
    layout = _Layout.of(env)

    def reset(key):
        s = env.reset(key)
        return s, layout.pack(s)

    def step(state, action):
        s = env.step(state, action)
        return s, layout.pack(s)

    return jax.jit(reset), jax.jit(step), layout


def _vector_fns(env: Env, benv):
    layout = _Layout.of(env, final_obs=True)

    def reset(keys):  # as batch_env.reset, from given per-env keys
        s = jax.vmap(env.reset)(keys)
        s = s.replace(info={**s.info, "final_obs": s.obs})
        return s, layout.pack(s, s.obs)

    def reset_from_chain(state):
        return reset(state.sim.key)

    def step(state, action):
        s = benv.step(state, action)
        return s, layout.pack(s, s.info["final_obs"])

    return jax.jit(reset), jax.jit(reset_from_chain), jax.jit(step), layout


class UAVEnv(gymnasium.Env):
    """One UAV as a ``gymnasium.Env`` (module doc).

    Args:
      scene: preset name (``urban``, ``rural``, ``forest``) or a YAML path.
      obs: ``sensors`` or ``depth``.
      render_mode: None or ``"rgb_array"``.
      encoder: depth encoder (module doc).
      env: an already built uavjax env to wrap (then ``scene``, ``obs`` and the keywords
        are ignored).
      **make_env_kwargs: passed to :func:`uavjax.env.make_env`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, scene: str | Path = "urban", obs: str = "sensors", *,
                 render_mode: str | None = None, encoder: str | Callable | None = None,
                 env: Env | None = None, **make_env_kwargs: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} is not None or 'rgb_array'")
        self.uav_env = env if env is not None else make_uav_env(
            scene, obs, encoder=encoder, **make_env_kwargs)
        self.observation_space, self.action_space = _spaces(self.uav_env)
        self.render_mode = render_mode
        self._reset, self._step, self._layout = _jitted(
            self.uav_env, "single", lambda: _single_fns(self.uav_env))
        self._state = None
        self._path: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """A new episode: from ``key(seed)``, else from the env's own PRNG chain."""
        key = None if seed is None else _key(seed)  # checks the seed first
        super().reset(seed=seed)
        if key is None:
            key = (_key(int(self.np_random.integers(_SEED_MOD))) if self._state is None
                   else self._state.sim.key)
        self._state, flat = self._reset(key)
        out = self._layout.unpack(np.asarray(flat))
        info = self._info(out)
        self._path = [info["position"]]
        return out["obs"], info

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One 0.5 s control step; ``action [3]`` in [−1, 1] (clipped; NaN counts as 0)."""
        if self._state is None:
            raise RuntimeError("UAVEnv.step: call reset() first")
        action = np.asarray(action, np.float32)
        if action.shape != (3,):
            raise ValueError(f"UAVEnv.step: action must have shape (3,), got "
                             f"{action.shape}")
        self._state, flat = self._step(self._state, jnp.asarray(action))
        out = self._layout.unpack(np.asarray(flat))
        info = self._info(out)
        done, truncated = bool(out["done"]), bool(out["truncated"])
        if done or truncated:
            info["is_success"] = bool(out["metrics"]["arrived"] > 0)
        self._path.append(info["position"])
        return out["obs"], float(out["reward"]), done, truncated, info

    @staticmethod
    def _info(out: dict[str, Any]) -> dict[str, Any]:
        info = {k: np.asarray(v) for k, v in out["info"].items()}
        info.update({k: float(v) for k, v in out["metrics"].items()})
        return info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: top-down map, path flown this episode and target, ``[H, W, 3]``."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        fig = Figure(figsize=(4, 4), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        scene = self.uav_env.scene if self._state.sim.scene is None else \
            self._state.sim.scene
        draw_top(ax, scene)
        path = np.stack(self._path)
        target = np.asarray(self._state.sim.target)
        ax.plot(path[:, 0], path[:, 1], "r-", lw=1.2)
        ax.plot(path[-1, 0], path[-1, 1], "ro", ms=3)
        ax.plot(target[0], target[1], "m*", ms=10)
        fig.tight_layout()
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class UAVVectorEnv(VectorEnv):
    """``num_envs`` UAVs as one ``gymnasium.vector.VectorEnv``, stepped jitted (module doc).

    Args:
      num_envs: N.
      scene, obs, encoder, env, **make_env_kwargs: as :class:`UAVEnv`.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, scene: str | Path = "urban", obs: str = "sensors",
                 *, encoder: str | Callable | None = None, env: Env | None = None,
                 render_mode: str | None = None, **make_env_kwargs: Any):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if render_mode is not None:
            raise ValueError("UAVVectorEnv: render_mode must be None (render UAVEnv)")
        self.num_envs = int(num_envs)
        self.uav_env = env if env is not None else make_uav_env(
            scene, obs, encoder=encoder, **make_env_kwargs)
        self.benv = batch_env(self.uav_env, self.num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.uav_env)
        self.observation_space = batch_space(self.single_observation_space,
                                             self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._reset, self._reset_chain, self._step, self._layout = _jitted(
            self.uav_env, ("vector", self.num_envs),
            lambda: _vector_fns(self.uav_env, self.benv))
        self._keys = _KEYS
        self._state = None

    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """All envs start new episodes: env i from seed ``seed + i`` (or ``seed[i]``)."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is None and self._state is not None:
            self._state, flat = self._reset_chain(self._state)
        else:
            if seed is None:
                seed = int(self.np_random.integers(_SEED_MOD))
            if isinstance(seed, int | np.integer):
                seeds = [int(seed) + i for i in range(self.num_envs)]
            else:
                seeds = [int(s) for s in seed]
                if len(seeds) != self.num_envs:
                    raise ValueError(f"reset: {len(seeds)} seeds for {self.num_envs} "
                                     "envs")
            if min(seeds) < 0:
                raise ValueError(f"seed must be >= 0, got {min(seeds)}")
            keys = self._keys(np.asarray([s % _SEED_MOD for s in seeds], np.uint32))
            self._state, flat = self._reset(keys)
        out = self._layout.unpack(np.asarray(flat))
        return out["obs"], self._info(out)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     dict]:
        """Steps every env with ``actions [N, 3]``; finished envs reset in this step."""
        if self._state is None:
            raise RuntimeError("UAVVectorEnv.step: call reset() first")
        actions = np.asarray(actions, np.float32)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(f"UAVVectorEnv.step: actions must have shape "
                             f"({self.num_envs}, 3), got {actions.shape}")
        self._state, flat = self._step(self._state, jnp.asarray(actions))
        out = self._layout.unpack(np.asarray(flat))
        done = np.asarray(out["done"], bool)
        truncated = np.asarray(out["truncated"], bool)
        info = self._info(out)
        finished = done | truncated
        info["final_obs"] = np.asarray(out["final_obs"])
        info["_final_obs"] = finished
        info["is_success"] = info["arrived"] > 0
        info["_is_success"] = finished
        return (out["obs"], np.asarray(out["reward"], np.float32), done, truncated,
                info)

    @staticmethod
    def _info(out: dict[str, Any]) -> dict[str, Any]:
        info = {k: np.asarray(v) for k, v in out["info"].items()}
        info.update({k: np.asarray(v) for k, v in out["metrics"].items()})
        return info


def register_envs() -> None:
    """Registers every id of :data:`ENV_IDS` (done on import; repeated calls are no-ops)."""
    for env_id, (scene, obs) in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        kwargs: dict[str, Any] = {"scene": scene, "obs": obs}
        if obs == "depth":
            kwargs["encoder"] = "pretrained"
        gymnasium.register(id=env_id, entry_point="uavjax.gym:UAVEnv",
                           vector_entry_point="uavjax.gym:UAVVectorEnv",
                           kwargs=kwargs, disable_env_checker=False)


register_envs()


def sb3_vec_env(venv: UAVVectorEnv):
    """``venv`` as a stable-baselines3 ``VecEnv`` (needs stable-baselines3 installed).

    Episode ends follow stable-baselines3's convention: ``dones = terminated |
    truncated``, ``infos[i]["terminal_observation"]`` the last observation,
    ``infos[i]["TimeLimit.truncated"]`` the time-out, ``infos[i]["is_success"]`` arrival.
    """
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv  # noqa: PLC0415

    class _Sb3UAVVecEnv(VecEnv):
        def __init__(self, inner: UAVVectorEnv):
            self.venv = inner
            super().__init__(inner.num_envs, inner.single_observation_space,
                             inner.single_action_space)
            self._seed: int | None = None
            self._actions = None

        def reset(self):
            obs, _ = self.venv.reset(seed=self._seed)
            self._seed = None
            return obs

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, rew, done, trunc, info = self.venv.step(self._actions)
            ends = done | trunc
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(ends):
                infos[i] = {"terminal_observation": info["final_obs"][i],
                            "TimeLimit.truncated": bool(trunc[i] and not done[i]),
                            "is_success": bool(info["arrived"][i] > 0),
                            "episode": {"r": float(info["episode_return"][i]),
                                        "l": int(info["steps"][i])}}
            return obs, rew, ends, infos

        def seed(self, seed: int | None = None):
            self._seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def close(self):
            self.venv.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            """The envs share one batched env: its method is called once, and its
            result stands for every index asked for (as :meth:`get_attr` does)."""
            method = getattr(self.venv, method_name, None)
            if not callable(method):
                raise AttributeError(f"the uavjax vector env has no method {method_name!r}")
            result = method(*args, **kwargs)
            return [result] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

    return _Sb3UAVVecEnv(venv)
