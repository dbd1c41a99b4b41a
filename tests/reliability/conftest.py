"""tests/reliability: every child process a test started is ended after it (tests.reliability.common)."""
import pytest

from tests.reliability.common import end_started


@pytest.fixture(autouse=True)
def _end_started_processes():
    yield
    end_started()
