"""Writes ``golden_avoidance.npz``: env rollouts with the avoidance state on (issue 24).

Made once with the code from before issue 24 (the avoidance designs as config choices),
so ``tests/test_avoidance_designs.py`` can check that the default design (``sec_kind:
paper``, ``leave: latch``, no duration cap, no yaw term in the state, no bearing reading
in the observation) still gives the same arrays bit for bit:
``python tests/data/make_golden_avoidance.py tests/data/golden_avoidance.npz`` (from the
repository root, with that code on the path).
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np

from uavjax.env import make_env

STEPS = 80
TERMS = ("yaw", "sec", "wander", "height", "progress")


def policy(state):
    """Flies at the target, or at the secondary target while the flag is set, so the
    UAV meets urban's buildings and the flag turns on and off."""
    goal = jnp.where(state.sim.flag, state.sim.sec_target, state.info["target"])
    to = goal - state.info["position"]
    want = 6.0 * to / (jnp.linalg.norm(to) + 1e-6)  # 6 m/s towards the goal
    return jnp.clip(want - state.info["velocity"], -1, 1)


def make(**fields):
    """The env of the golden rollouts (``fields``: more config, for the tests)."""
    return make_env("urban", avoidance="expert", max_steps=STEPS + 5, **fields)


def rollout(seed: int, env=None):
    """Observation, reward, flag, secondary target and step terms of ``STEPS`` steps,
    then (not in the file) the UAV's position and target after each."""
    env = make() if env is None else env
    step = jax.jit(env.step)
    reset = jax.jit(env.reset)
    s = reset(jax.random.key(seed))
    rec = {k: [] for k in ("obs", "rew", "flag", "sec_target", *TERMS, "position",
                           "target")}
    for i in range(STEPS):
        s = step(s, policy(s))
        if bool(s.done | s.truncated):  # a fresh episode, recorded from its first step
            s = reset(jax.random.fold_in(jax.random.key(seed), i))
        rec["obs"].append(s.obs)
        rec["rew"].append(s.reward)
        rec["flag"].append(s.sim.flag)
        rec["sec_target"].append(s.sim.sec_target)
        rec["position"].append(s.info["position"])
        rec["target"].append(s.info["target"])
        for t in TERMS:
            rec[t].append(s.metrics[f"reward/{t}"])
    return {k: np.stack([np.asarray(x) for x in v]) for k, v in rec.items()}


def main(path: str) -> None:
    out = {}
    for seed in (1, 4):
        out.update({f"s{seed}_{k}": v for k, v in rollout(seed).items()
                    if k not in ("position", "target")})
    np.savez_compressed(path, **out)


if __name__ == "__main__":
    main(sys.argv[1])
