"""Session fixtures for the model tests (datasets written once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from movgrasp.data.dataset import save_dataset
from tiny_data import make_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def datasets_dir(tmp_path_factory) -> Path:
    """data/datasets with proposed.npz, conventional.npz (another speed) and test.npz."""
    folder = tmp_path_factory.mktemp("datasets")
    save_dataset(folder / "proposed.npz", make_dataset(name="proposed"))
    save_dataset(folder / "conventional.npz", make_dataset(name="conventional", speed=4))
    save_dataset(folder / "test.npz", make_dataset(name="test", n_sequences=2, speed=6))
    return folder
