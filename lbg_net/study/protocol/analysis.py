"""`lbg-net study report`: the protocol's analysis on the stored test trials, through the
same report code as the simulated studies (:func:`lbg_net.study.report.write_outputs`)."""

from __future__ import annotations

from pathlib import Path

from lbg_net.errors import ConfigError
from lbg_net.study.protocol.schema import Protocol
from lbg_net.study.protocol.store import ResultsStore
from lbg_net.study.protocol.tasks import COLUMNS, derive
from lbg_net.study.report import ReportFiles, write_outputs


def report(protocol: Protocol, protocol_file: str | Path, root: str | Path, out: str | Path | None = None
           ) -> ReportFiles:
    """Tables (text, Markdown, CSV) and charts of the finished test trials into ``out``
    (default: the store's ``report/``)."""
    store = ResultsStore(root, protocol.name, protocol_file, COLUMNS[protocol.task])
    rows = store.test_rows()
    if not rows:
        raise ConfigError(f"no finished test trials in {store.folder / 'trials.csv'} yet", file=str(protocol_file))
    a = protocol.analysis
    two = a.second_factor is not None
    title = a.title or f"{protocol.name}: {len({r['subject'] for r in rows})} subjects, {len(rows)} test trials"
    return write_outputs(derive(protocol.task, rows), list(a.metrics), Path(out) if out else store.folder / "report",
                         modes=[c for c in protocol.condition_names if any(r["mode"] == c for r in rows)],
                         design=a.design, posthoc=a.posthoc, title=title,
                         second_factor=a.second_factor, second_levels=protocol.tasks if two else None)
