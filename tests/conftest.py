import os

import pytest
import torch

os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
torch.set_num_threads(1)  # tests are tiny; threads only add noise on 2 shared cores


@pytest.fixture
def tiny():
    """Compose the real config at the tiny scale with extra overrides."""
    from zoo.config import load_config

    return lambda *overrides: load_config(["scale=tiny", *overrides])
