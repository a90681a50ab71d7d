"""Shared fixtures. Engine tests use the real binaries: outside CI a missing engine skips its tests; under
CI=true a missing engine fails them (CI must install it)."""
import os
import shutil
import signal

import pytest

# A suite started in the background (`nohup make test &`) inherits SIGINT and SIGHUP ignored, and every granseg it
# starts would too; the interrupt tests send them as a terminal does, so they get their usual meaning back here
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
if signal.getsignal(signal.SIGHUP) == signal.SIG_IGN:
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def require_binary(name):
    if shutil.which(name) is None:
        if os.environ.get("CI"):
            pytest.fail(f"{name} is not installed but CI must run its tests (apt-get install {name})")
        pytest.skip(f"{name} not installed")


def pytest_runtest_setup(item):
    for marker in ("liggghts", "yade"):
        if item.get_closest_marker(marker):
            require_binary(marker)
