import os
import pathlib
import sys

# As mesg/__init__.py: one BLAS thread for mesg's small matrices (set before numpy loads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
if os.environ.get("PYTEST_XDIST_WORKER"):  # two workers on two cores: no numba thread pool
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

sys.path.insert(0, str(pathlib.Path(__file__).parent))

import pytest  # noqa: E402  (after the environment above)


@pytest.fixture(scope="session")
def table1():
    """The embedded Table 1 set (immutable; the object of support.table1.table1())."""
    from support.table1 import table1

    return table1()


@pytest.fixture(scope="session")
def design(table1):
    """The default controller design on Table 1 (immutable; support.table1's too)."""
    from support.table1 import table1_design

    return table1_design()


@pytest.fixture(scope="session")
def table1_reproduction():
    """``reproduce`` on the embedded Table 1, once per test run (immutable: tests that
    change it use ``dataclasses.replace``)."""
    import mesg
    from mesg.reproduction import reproduce

    return reproduce(mesg.load_params())


@pytest.fixture(scope="session")
def fast_rotor():
    """Issue 16's 30,000 rpm rotor (Je 9e-13): the default knobs leave 19 deg at the
    DSP's torquer command, and the seed's D makes its DSP loop unstable."""
    from mesg.params import params_from_mapping

    return params_from_mapping({"rotor": {"spin_rpm": 30000.0, "Je": 9.0e-13}})


@pytest.fixture(scope="session")
def fast_rotor_verified(fast_rotor):
    """(default design, its verification with the damped D and the default box) on the
    fast rotor (a box search of 1024 corners: computed once for its modules)."""
    import mesg
    from mesg.verification import verify_design

    design = mesg.design_controller(fast_rotor)
    return design, verify_design(fast_rotor, design)


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``--dist loadgroup``): each module whole on one worker, so that
    its module fixtures are built once, and every module that uses the session's
    reproduction on the same worker, so that it runs once."""
    modules: dict[str, list] = {}
    for item in items:
        modules.setdefault(item.nodeid.split("::", 1)[0], []).append(item)
    for module, members in modules.items():
        group = ("reproduction" if any("table1_reproduction" in item.fixturenames
                                       for item in members) else module)
        for item in members:
            item.add_marker(pytest.mark.xdist_group(group))
