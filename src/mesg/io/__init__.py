"""File formats, one module each, and atomic writing.

* :mod:`~mesg.io.atomic` — write to a temporary file in the target folder, then
  rename, so an interrupted run never leaves a half-written output.
* :mod:`~mesg.io.frf_json` / :mod:`~mesg.io.frf_csv` — frequency responses.
"""

from mesg.io import strict_json
from mesg.io.atomic import write_atomic
from mesg.io.frf_csv import frf_to_csv
from mesg.io.frf_json import frf_to_json

__all__ = ["frf_to_csv", "frf_to_json", "strict_json", "write_atomic"]
