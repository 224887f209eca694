import os

import matplotlib
import pytest

matplotlib.use("Agg")  # tests never open windows
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def mission():
    import vegasim

    return vegasim.load_mission("vv05-like")
