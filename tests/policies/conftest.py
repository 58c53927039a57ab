"""Fixtures of the policies tests."""

import pytest
import torch


@pytest.fixture
def one_torch_thread():
    """Tiny tensors: one intra-op thread is fastest and does not oversubscribe a busy machine."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
