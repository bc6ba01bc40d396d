"""Polling for tests that wait on another thread, process or browser."""

import time


def wait_until(predicate, timeout: float = 10.0, interval: float = 0.02):
    """Poll `predicate()` until it returns something truthy; return it (or the last value at timeout)."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(interval)
        value = predicate()
    return value
