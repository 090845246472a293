"""replay's own log format for grid, network and continuous models (docs/log-format.md).

:mod:`.header` parses the header, :mod:`.rows` the data rows, :mod:`.reader` builds
Tracks from both, :mod:`.writer` writes the format.
"""

from replay.simlog.native.reader import NAME, read, sniff
from replay.simlog.native.writer import write_native

__all__ = ["NAME", "read", "sniff", "write_native"]
