"""Helpers shared by the recording, analysis and experiment tests (no tests here)."""
import time


def wait_until(predicate, timeout=10.0, period=0.01):
    """Poll ``predicate`` until it is true or ``timeout`` seconds pass; return its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(period)
