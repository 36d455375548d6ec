"""File formats, one module each, and atomic writing.

* :mod:`~mesg.io.atomic` — write to a temporary file in the target folder, then
  rename, so an interrupted run never leaves a half-written output.
* :mod:`~mesg.io.frf_json` / :mod:`~mesg.io.frf_csv` — frequency responses.
* :mod:`~mesg.io.csv_header` — the metadata block of every CSV mesg writes (the loop,
  the units), and :mod:`~mesg.io.file_loop` — the loop a measured file names, as the
  commands that model a measurement read it.
* reading every input file safely (regular files only, size limits, UTF-8 byte-order
  marks, CSV tables) is :mod:`mesg.files`, a leaf module, since the parameter files
  (the top layer) are read with it too.
* :mod:`~mesg.io.analyzer` / :mod:`~mesg.io.sdf` — measured FRFs (SDF binary read
  record by record, DSA ASCII, CSV).
"""

from mesg.io import strict_json
from mesg.io.atomic import write_atomic
from mesg.io.frf_csv import frf_to_csv
from mesg.io.frf_json import frf_to_json

__all__ = ["frf_to_csv", "frf_to_json", "strict_json", "write_atomic"]
