"""Compose ``conf/`` into ``params.yaml``, the file ``dvc repro`` runs.

``dvc exp run`` composes ``conf/`` itself before running (Hydra composition is enabled
in ``.dvc/config``); ``dvc repro`` does not, so ``params.yaml`` is committed and must
equal the composition. This module produces exactly what DVC would write::

    python -m movgrasp.compose                 # rewrite params.yaml
    python -m movgrasp.compose --check         # exit 1 if params.yaml differs
    python -m movgrasp.compose experiment=ci   # compose with overrides
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def compose_params(config_dir: str | Path = "conf", overrides: list[str] | None = None) -> str:
    """The YAML text DVC's Hydra composition writes for ``overrides``."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(Path(config_dir).resolve()), version_base=None):
        cfg = compose(config_name="config", overrides=list(overrides or []))
    OmegaConf.resolve(cfg)
    return OmegaConf.to_yaml(cfg)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. experiment=ci")
    parser.add_argument("--config-dir", default="conf")
    parser.add_argument("--output", default="params.yaml")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when different")
    args = parser.parse_args(argv)
    try:
        text = compose_params(args.config_dir, args.overrides)
    except Exception as exc:  # Hydra's own errors are already one line
        print(f"movgrasp compose: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    output = Path(args.output)
    if args.check:
        if not output.exists() or output.read_text(encoding="utf-8") != text:
            print(f"{output} differs from the composition of {args.config_dir}/: run `make params`", file=sys.stderr)
            return 1
        return 0
    from movgrasp.io import write_text

    write_text(output, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
