import os
import pathlib
import sys

# As mesg/__init__.py: one BLAS thread for mesg's small matrices (set before numpy loads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

sys.path.insert(0, str(pathlib.Path(__file__).parent))

import pytest  # noqa: E402  (after the environment above)


@pytest.fixture(scope="session")
def table1():
    """The embedded Table 1 set (immutable; modules may override it)."""
    import mesg

    return mesg.load_params()


@pytest.fixture(scope="session")
def design(table1):
    """The default controller design on Table 1 (immutable)."""
    import mesg

    return mesg.design_controller(table1)
