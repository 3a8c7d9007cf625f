"""Fixtures shared by the occflow_data tests: the sample builders of occflow_testing.samples."""

from __future__ import annotations

from types import ModuleType

import pytest

from occflow_testing import samples


@pytest.fixture(scope="session")
def builders() -> ModuleType:
    return samples
