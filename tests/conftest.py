"""Shared fixtures: small recordings built through the public API."""

from __future__ import annotations

import pytest

from hara.recording import Recording
from hara_testing import make_recording


@pytest.fixture
def recording() -> Recording:
    return make_recording()
