"""``plot_flight_log``: the figures and the HTML report of a flight log, in one call.

The figures, the summary and the page live in :mod:`quadland.report`; this is
the entry point that ``quadland fly`` and ``quadland plot`` use.
"""

from __future__ import annotations

from pathlib import Path

from quadland.flightlog import read_flight_log
from quadland.report import Report, write_report


def plot_flight_log(log_path: str | Path, directory: str | Path) -> Report:
    """Read the MCAP flight log and write its PNG figures, summary.json and report.html.

    Raises InputDataError (one line) for a missing or foreign file.
    """
    return write_report(read_flight_log(log_path), directory)
