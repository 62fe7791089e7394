"""Exceptions named for the user's problem.

Every message names the file or config key at fault and, where possible, what is
allowed. Stage entry points turn these into one line on stderr and exit code 2
(:func:`movgrasp.stage.run_stage`).
"""

from __future__ import annotations


class MovgraspError(Exception):
    """Base class: an error the user can fix (bad input, missing upstream output)."""


class ConfigError(MovgraspError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class DataFormatError(MovgraspError, ValueError):
    """A file on disk (raw log, dataset, trials table) does not follow its documented format."""


class CheckpointError(MovgraspError, ValueError):
    """A checkpoint is missing, truncated, tampered with, or belongs to another model."""


class HardwareError(MovgraspError, RuntimeError):
    """A device (serial port, servo, camera) is missing or does not answer as expected."""


class UpstreamMissingError(MovgraspError, FileNotFoundError):
    """A stage was run before the stage that produces its inputs."""

    def __init__(self, path: str, stage: str) -> None:
        super().__init__(f"{path} not found: run the '{stage}' stage first (dvc repro {stage})")
        self.path = path
        self.stage = stage
