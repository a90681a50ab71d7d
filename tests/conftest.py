"""Shared fixtures. Engine tests use the real binaries: outside CI a missing engine skips its tests; under
CI=true a missing engine fails them (CI must install it)."""
import os
import shutil

import pytest


def require_binary(name):
    if shutil.which(name) is None:
        if os.environ.get("CI"):
            pytest.fail(f"{name} is not installed but CI must run its tests (apt-get install {name})")
        pytest.skip(f"{name} not installed")


def pytest_runtest_setup(item):
    for marker in ("liggghts", "yade"):
        if item.get_closest_marker(marker):
            require_binary(marker)
