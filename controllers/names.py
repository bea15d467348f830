"""The controller kinds and their display names: the one table every table, figure and report uses."""

from __future__ import annotations

__all__ = ["CONTROLLER_KINDS", "DISPLAY_NAMES", "display_name"]

#: The built-in controller kinds, in the order tables and figures list them.
CONTROLLER_KINDS = ("ndobc", "ndobc-no-observer", "pid", "pid-plain", "constant", "adrc")

#: Kind -> the name shown in tables, legends and reports.
DISPLAY_NAMES = {
    "ndobc": "NDOBC",
    "ndobc-no-observer": "NDOBC without observer",
    "pid": "PID (model feedforward)",
    "pid-plain": "PID plain (constant bias)",
    "constant": "constant pressure",
    "adrc": "ADRC (pyadrc)",
}


def display_name(kind: str) -> str:
    """The display name of a controller kind; a name that is not a built-in kind is returned as given.

    Parameters
    ----------
    kind : str
        A controller kind of :data:`CONTROLLER_KINDS`, or any other label (a plug-in's name).
    """
    return DISPLAY_NAMES.get(kind, kind)
