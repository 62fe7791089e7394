"""``python -m movgrasp.data.lerobot``: :func:`movgrasp.data.lerobot.cli.main`."""

from movgrasp.data.lerobot.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
