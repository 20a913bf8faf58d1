"""Recording (imports bus and models only): bus traffic to MCAP, reading it back, recovering damaged files,
replaying sessions onto the bus, and loading recordings as training data.

See docs/recording.md. Modules: :mod:`.schema` (channel schemas, payload
envelope), :mod:`.writer` (crash-safe MCAP writer), :mod:`.recorder` (queue +
writer thread), :mod:`.manifest`, :mod:`.reader`, :mod:`.recover`,
:mod:`.replay`, :mod:`.data` (training sequences).
"""

from lbg_net.record.reader import RecordedMessage, RecordingError, RecordingReader
from lbg_net.record.recorder import Recorder, RecorderStats
from lbg_net.record.writer import FileSink, McapLog, WriterOptions

__all__ = [
    "FileSink",
    "McapLog",
    "RecordedMessage",
    "Recorder",
    "RecorderStats",
    "RecordingError",
    "RecordingReader",
    "WriterOptions",
]
