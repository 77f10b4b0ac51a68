from pathlib import Path

import pytest

HERE = Path(__file__).parent


def pytest_collection_modifyitems(config, items):
    """The twins bind fixed loopback addresses (127.0.0.2-4 on the Tello ports), as real drones have them, and a
    second twin bound there would take the first one's datagrams: under pytest-xdist (``--dist loadgroup``) the
    flight-stack tests therefore run in one worker, one after another, beside the other tests."""
    for item in items:
        if HERE in item.path.parents:
            item.add_marker(pytest.mark.xdist_group("tello-addresses"))
