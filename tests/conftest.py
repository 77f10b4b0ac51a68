import numpy as np
import pytest

from pb_pursuit import Simulator, TelloParams, pursuit_evasion_v0

TWIN_MODULES = {"test_flight_day.py", "test_link_twin.py", "test_mocap.py", "test_imports.py"}


def pytest_collection_modifyitems(items):
    """The tests that serve the twin run in one worker, one after another, when the suite runs in parallel
    (`make test`: pytest-xdist's ``--dist loadgroup``): a twin's drones bind 127.0.0.2-4:8889, so two twins
    cannot fly at once. They spend their time in real-time flight, mostly asleep, while the other worker trains."""
    for item in items:
        code = getattr(item, "callspec", None) and item.callspec.params.get("code")
        if item.path.name in TWIN_MODULES or (isinstance(code, str) and "twin" in code.lower()):
            item.add_marker(pytest.mark.xdist_group("twin"))


@pytest.fixture(scope="session")
def tello():
    return TelloParams.from_urdf()


@pytest.fixture
def make_sim():
    """Simulator factory; every simulator made is closed after the test."""
    made = []

    def make(n=1, **kwargs):
        sim = Simulator(n, **kwargs)
        made.append(sim)
        return sim

    yield make
    for sim in made:
        sim.close()


@pytest.fixture
def make_game():
    """PettingZoo game factory (pursuit_evasion_v0.parallel_env); every game made is closed after the test."""
    made = []

    def make(**kwargs):
        env = pursuit_evasion_v0.parallel_env(**kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


def fly(sim, cmd, seconds):
    """Step a constant velocity command; returns the states after each step."""
    cmd = np.asarray(cmd, dtype=float).reshape(sim.n_drones, 4)
    states = []
    for _ in range(round(seconds * sim.ctrl_hz)):
        sim.step(cmd)
        states.append(sim.state)
    return states


@pytest.fixture
def bounded_memory():
    """Fails the test if it raised the process's peak memory (its high-water mark) by more than 300 MiB: a fuzz
    case that inflates (an alias bomb grew past 1.9 GB, a million chasers ran the machine out of memory) must be
    refused before it allocates."""
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    yield
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown < 300, f"the peak memory grew by {grown:.0f} MiB"


@pytest.fixture
def mutate_bytes():
    """``mutate(data, raw, edits, span)``: ``raw`` with 1 to ``edits`` edits drawn by hypothesis's ``data``, each a
    byte replaced, a run of up to ``span`` bytes deleted or one of up to ``span // 2`` inserted; never empty."""
    from hypothesis import strategies as st

    def mutate(data, raw: bytes, edits: int, span: int) -> bytes:
        raw = bytearray(raw)
        for _ in range(data.draw(st.integers(1, edits))):
            at = data.draw(st.integers(0, len(raw) - 1))
            kind = data.draw(st.sampled_from(["flip", "delete", "insert"]))
            if kind == "flip":
                raw[at] = data.draw(st.integers(0, 255))
            elif kind == "delete":
                del raw[at:at + data.draw(st.integers(1, span))]
            else:
                raw[at:at] = data.draw(st.binary(min_size=1, max_size=span // 2))
            if not raw:
                raw = bytearray(b"x")
        return bytes(raw)

    return mutate


@pytest.fixture
def unwrapped():
    """Text without whitespace: what the CLI printed, whether rich broke its lines at a space or inside a long
    path (which depends on the length of the temporary paths in it), compares with a message treated the same."""
    return lambda text: "".join(text.split())
