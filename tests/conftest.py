"""Shared fixtures: small recordings built through the public API."""

from __future__ import annotations

import pytest
from hara_testing import make_recording

from hara.recording import Recording


@pytest.fixture
def recording() -> Recording:
    return make_recording()
