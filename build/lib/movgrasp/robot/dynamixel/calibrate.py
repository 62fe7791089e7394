"""``python -m movgrasp.robot.dynamixel.calibrate``: write an arm's calibration file.

    python -m movgrasp.robot.dynamixel.calibrate --arm follower
    python -m movgrasp.robot.dynamixel.calibrate --arm leader --port /dev/ttyUSB1

Reads ``conf/robot/hardware.yaml`` (``--config``) for the port, baud rate, IDs and the
``calibrate`` settings; ``--port`` and ``--out`` override. Torque stays off the whole
time: the operator moves the arm by hand through the three prompts of
:func:`movgrasp.robot.dynamixel.calibration.calibrate_arm`. Errors print one line
``movgrasp calibrate: error: ...`` and exit with code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from movgrasp.errors import ConfigError, MovgraspError


def load_robot_yaml(path: str | Path) -> dict:
    """The ``robot`` mapping of a conf/robot/*.yaml file (safe YAML, no code runs)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file (expected conf/robot/hardware.yaml)")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping of robot settings")
    return raw


def main(argv: list[str] | None = None, input_fn=input, print_fn=print) -> int:
    parser = argparse.ArgumentParser(prog="python -m movgrasp.robot.dynamixel.calibrate", description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="conf/robot/hardware.yaml", help="robot config (default: %(default)s)")
    parser.add_argument("--arm", choices=("follower", "leader"), default="follower")
    parser.add_argument("--port", help="serial port, overrides <arm>.port")
    parser.add_argument("--out", help="calibration file to write, overrides <arm>.calibration")
    args = parser.parse_args(argv)
    try:
        from movgrasp.robot.dynamixel.bus import DynamixelBus
        from movgrasp.robot.dynamixel.calibration import calibrate_arm, save_calibration
        from movgrasp.robot.hardware import hardware_config_from_dict

        raw = load_robot_yaml(args.config)
        if args.port:
            raw.setdefault(args.arm, {})["port"] = args.port
        config = hardware_config_from_dict(raw)
        arm = getattr(config, args.arm)
        out = Path(args.out or arm.calibration)
        bus = DynamixelBus(arm.bus)
        bus.connect()
        try:
            calibration = calibrate_arm(bus, config.calibrate, arm=args.arm, input_fn=input_fn, print_fn=print_fn)
        finally:
            bus.torque_off()
            bus.close()
        save_calibration(out, calibration)
        print_fn(f"wrote {out}")
        return 0
    except MovgraspError as exc:
        print(f"movgrasp calibrate: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("movgrasp calibrate: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
