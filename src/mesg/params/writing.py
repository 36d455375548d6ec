"""A parameter set written back as a parameter file.

:func:`params_toml` is the inverse of :func:`mesg.params.load_params`: every value is
written exactly (``repr`` of the float), H and lambda resolved, so that the file reads
back to the same set. The tolerance study writes its worst rotors with it, identification
its estimates.
"""

from __future__ import annotations

from mesg.params.model import GyroParams


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def _printable(text: str) -> str:
    """``text`` with the characters a TOML comment may not hold escaped (\\xNN)."""
    return "".join(c if c == "\t" or (c.isprintable() and c != "\x7f")
                   else f"\\x{ord(c):02x}" for c in text)


def params_toml(params: GyroParams, header: str) -> str:
    """A parameter file of ``params`` (every value written exactly, H and lambda
    resolved, the pick-off skew always stated) that :func:`mesg.load_params` reads back
    to the same set."""
    mapping = params.to_mapping()
    mapping["electronics"]["pickoff_skew_rad"] = params.electronics.pickoff_skew_rad
    lines = ["# " + _printable(line) if line else "#" for line in header.splitlines()]
    for section in ("rotor", "electronics", "controller"):
        lines += ["", f"[{section}]"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in mapping[section].items()]
    return "\n".join(lines) + "\n"
