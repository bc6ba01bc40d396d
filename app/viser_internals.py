"""The one place that reaches into viser's private API (pinned: viser==1.1.1 in pyproject.toml).

viser 1.1 has no public call that runs a script in every page, also in pages that connect later; its own
message type, queued on the scene's broadcast buffer, does. A newer viser may rename either: then
tests/app/test_viser_internals.py fails naming what moved, instead of the browser view silently losing its keys.
"""

from __future__ import annotations

import viser
from viser import _messages


def run_in_every_page(server: viser.ViserServer, source: str) -> None:
    """Run JavaScript `source` in every page of `server`, those open now and those that connect later."""
    server.scene._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))


def gui_uuid(handle) -> str:
    """The id the browser sends back with a GUI input's updates (tests drive the page with it)."""
    return handle._impl.uuid
