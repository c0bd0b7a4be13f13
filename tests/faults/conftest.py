"""Fixtures of the fault-injection tests (helpers in tests/faults/common.py)."""

from tests.learn.conftest import learn_data  # noqa: F401  (the small dataset laid out as data/, with features)
