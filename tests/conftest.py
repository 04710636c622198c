"""Shared fixtures: paths to ../shared data and paper-like identification data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import firwin, lfilter

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def filtered_noise_input(n: int, seed: int, scale: float = 20.0) -> np.ndarray:
    """White noise through a Blackman–Harris FIR low-pass (6 Hz at 800 Hz), as in the paper."""
    rng = np.random.default_rng(seed)
    h = firwin(101, 6 / 400, window="blackmanharris")
    return lfilter(h, 1, rng.standard_normal(n + 200))[200:] * scale


@pytest.fixture
def eq13_data():
    from hystnarx.narx.model import paper_model

    x = filtered_noise_input(6000, seed=1)
    y = paper_model().free_run(x, [0.0])
    return x, y


@pytest.fixture
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared is not present")
    return SHARED
