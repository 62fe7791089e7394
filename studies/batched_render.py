"""Would rendering a lock-step batch's envs in one pass be faster, and give the same frames?

Each env of a lock-step batch owns its renderer (its own GL context) and reads its frame back
on its own. The alternative probed here draws every env's scene into its own viewport of one
large offscreen buffer, with one GL context, and reads the whole buffer back once::

    MUJOCO_GL=egl python studies/batched_render.py --envs 20 --cols 4 --repeats 5

The envs are reset with seeds 0..N-1 on alternating lanes A/B and stepped a few times, so their
scenes differ. Prints how many of the N frames of the one-pass render equal the env's own
``render()`` bit for bit (and the largest pixel difference), and the median time per frame of
each way over ``--repeats`` rounds of ``--rounds`` renders of all envs, measured in one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np
from mujoco import gl_context

from movgrasp.world.env import ConveyorGraspEnv


class OnePassRenderer:
    """Draw the envs' observation cameras into one buffer's viewports; one read-back."""

    def __init__(self, envs: list[ConveyorGraspEnv], cols: int) -> None:
        cfg = envs[0].config
        self.envs, self.cols = envs, cols
        self.h, self.w = cfg.image_height, cfg.image_width
        self.rows = -(-len(envs) // cols)
        model = envs[0].model
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.w * cols)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.h * self.rows)
        self.gl = gl_context.GLContext(self.w * cols, self.h * self.rows)
        self.gl.make_current()
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        self.scene = mujoco.MjvScene(model, maxgeom=10000)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.camera.fixedcamid = model.camera(cfg.camera).id
        self.buffer = np.empty((self.h * self.rows, self.w * cols, 3), np.uint8)

    def render(self) -> list[np.ndarray]:
        self.gl.make_current()
        for i, env in enumerate(self.envs):
            mujoco.mjv_updateScene(env.model, env.data, self.option, None, self.camera,
                                   mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)
            row, col = divmod(i, self.cols)
            mujoco.mjr_render(mujoco.MjrRect(col * self.w, row * self.h, self.w, self.h), self.scene, self.context)
        full = mujoco.MjrRect(0, 0, self.w * self.cols, self.h * self.rows)
        mujoco.mjr_readPixels(self.buffer, None, full, self.context)
        image = np.flipud(self.buffer)  # GL rows run bottom-up: viewport row 0 ends up last
        frames = []
        for i in range(len(self.envs)):
            row, col = divmod(i, self.cols)
            top = (self.rows - 1 - row) * self.h
            frames.append(image[top : top + self.h, col * self.w : (col + 1) * self.w].copy())
        return frames

    def close(self) -> None:
        self.context.free()
        self.gl.free()


def compare(envs_n: int = 20, cols: int = 4, steps: int = 5, repeats: int = 5, rounds: int = 10) -> dict[str, float]:
    """Frames of both ways on ``envs_n`` stepped envs: how many agree bit for bit, the largest
    pixel difference, and the median seconds per frame of each way."""
    envs = [ConveyorGraspEnv() for _ in range(envs_n)]
    batch = None
    try:
        for i, env in enumerate(envs):
            env.reset(seed=i, options={"lane": "AB"[i % 2]})
            for _ in range(steps):
                env.step(env.robot.read_joints())
        own = [env.render() for env in envs]
        batch = OnePassRenderer(envs, cols)
        frames = batch.render()
        per_env, one_pass = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(rounds):
                for env in envs:
                    env.render()
            per_env.append((time.perf_counter() - start) / (rounds * envs_n))
            start = time.perf_counter()
            for _ in range(rounds):
                batch.render()
            one_pass.append((time.perf_counter() - start) / (rounds * envs_n))
    finally:
        if batch is not None:
            batch.close()
        for env in envs:
            env.close()
    return {
        "frames": envs_n,
        "identical": sum(bool(np.array_equal(a, b)) for a, b in zip(own, frames)),
        "max_difference": max(int(np.abs(a.astype(int) - b.astype(int)).max()) for a, b in zip(own, frames)),
        "own_s": statistics.median(per_env),
        "one_pass_s": statistics.median(one_pass),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=20)
    parser.add_argument("--cols", type=int, default=4)
    parser.add_argument("--steps", type=int, default=5, help="control steps of each env before rendering")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=10, help="renders of all envs per timed repeat")
    args = parser.parse_args(argv)
    if args.envs < 1 or args.cols < 1 or args.repeats < 1 or args.rounds < 1:
        parser.error("--envs, --cols, --repeats and --rounds must be at least 1")
    r = compare(args.envs, args.cols, args.steps, args.repeats, args.rounds)
    print(f"bit-identical frames: {r['identical']} of {r['frames']}; largest pixel difference {r['max_difference']}")
    print(f"per frame, median of {args.repeats}: own renderers {r['own_s'] * 1e3:.3f} ms, "
          f"one pass {r['one_pass_s'] * 1e3:.3f} ms (ratio {r['own_s'] / r['one_pass_s']:.2f})")


if __name__ == "__main__":
    main()
