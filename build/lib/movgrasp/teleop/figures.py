"""Figures of teaching in the twin: a contact sheet of one demonstration and a picture of the
scene mid-demonstration, driven by the scripted operator.

``python -m movgrasp.teleop.figures [--episode data/raw/slow/slow_01_C_050rpm_d00.npz]``
writes ``reports/figures/teach_demo.png`` and ``reports/figures/scene.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from movgrasp.io import atomic_path


def contact_sheet(images: np.ndarray, path: str | Path, *, every: int = 5, columns: int = 6, title: str = "") -> Path:
    """Frames ``0, every, 2*every, ...`` of a [T, H, W, 3] episode, labelled with their step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = list(range(0, len(images), every))
    rows = int(np.ceil(len(steps) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 2.2, rows * 1.3), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, t in zip(axes.flat, steps):
        ax.imshow(images[t], interpolation="nearest")
        ax.set_title(f"t={t} ({t / 10:.1f} s)", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return Path(path)


def scene_picture(path: str | Path, *, lane: str = "C", step: int = 25, seed: int = 0) -> Path:
    """A 480x960 view (camera "scene") mid-demonstration, beside the 64x128 training frame."""
    import imageio.v3 as iio

    from movgrasp.teleop.operator import ScriptedOperator
    from movgrasp.world import ConveyorGraspEnv

    env = ConveyorGraspEnv()
    obs, info = env.reset(seed=seed, options={"lane": lane, "profile": "fixed-50"})
    op = ScriptedOperator.for_env(env)
    op.reset(seed, 50.0)
    for _ in range(step):
        obs, *_, info = env.step(op.act(obs, info))
    big = env.render_view("scene", 480, 960)
    small = np.kron(obs["image"], np.ones((2, 2, 1), np.uint8))  # 128x256 inset
    big[8 : 8 + small.shape[0], -8 - small.shape[1] : -8] = small
    env.close()
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, big)
    return Path(path)


def main(argv: list[str] | None = None) -> None:
    from movgrasp.data.episode import read_episode

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episode", default="data/raw/slow/slow_01_C_050rpm_d00.npz")
    parser.add_argument("--out", default="reports/figures")
    args = parser.parse_args(argv)
    ep = read_episode(args.episode)
    title = f"{Path(args.episode).name}: lane {ep.meta['lane']}, {ep.meta['belt_rpm']:g} rpm, operator {ep.meta['operator']['name']}"
    contact_sheet(ep.images[:90], Path(args.out) / "teach_demo.png", every=5, title=title)
    scene_picture(Path(args.out) / "scene.png")


if __name__ == "__main__":
    main()
