"""Fixtures of the model tests."""

from __future__ import annotations

import pytest
import torch

from model.sampling.diffusion import Schedule
from model.network.network import LGrasp6DNet


@pytest.fixture(scope="module")
def small():
    """A small untrained denoiser (width 32), one random scene's context, and the paper's schedule."""
    torch.manual_seed(0)
    net = LGrasp6DNet(32).eval()
    with torch.no_grad():
        ctx = net.context_from_tokens(torch.randn(1, 128, 32))
    return net, ctx, Schedule.linear()
