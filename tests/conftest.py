import os
import pathlib
import sys

# As mesg/__init__.py: one BLAS thread for mesg's small matrices (set before numpy loads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

sys.path.insert(0, str(pathlib.Path(__file__).parent))
