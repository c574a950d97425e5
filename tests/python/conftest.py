# Fixtures of the Python module's tests (ctest runs them: tests/CMakeLists.txt, label python).
# OSOP_TEST_TMP: a folder for caches and outputs (ctest gives one per run); OSOP_SHARED_DATA:
# the real data (tests that need LM-O skip, saying so, when it is absent).
import os
import pathlib

import numpy as np
import pytest

import osop

SHARED = pathlib.Path(os.environ.get("OSOP_SHARED_DATA", pathlib.Path(__file__).resolve().parents[2] / ".." / "shared" / "data"))
LMO = SHARED / "lmo"


@pytest.fixture(scope="session")
def device():
    dev = osop.Device()
    yield dev
    # ctest sets OSOP_VALIDATION=1: any validation warning or error fails the suite.
    assert dev.validation_messages == 0, f"{dev.validation_messages} Vulkan validation message(s)"


@pytest.fixture(scope="session")
def networks(device):
    return osop.Networks(device)


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("osop")


@pytest.fixture(scope="session")
def lmo():
    if not (LMO / "test" / "000002" / "rgb" / "000003.png").exists():
        pytest.skip(f"LM-O is not at {LMO} (the real-data tests need ../shared/data)")
    return LMO


def rgb_of_shape(h, w):
    return np.zeros((h, w, 3), np.uint8)
