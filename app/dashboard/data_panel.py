"""The dashboard's "Open from the data folder" panel (``baseplace serve --data DIR``): the
recordings under DIR in a picker, opened from the server's disk on a worker of their own
with a bar and a status line, so a bag of any size loads without blocking the page.

The picker fills the path box; Open reads the path box. Whatever a page sends, the path is
resolved inside DIR by :class:`app.datafolder.DataFolder`, which refuses the rest.
"""

from __future__ import annotations

import logging

from app.dashboard.worker import Worker
from app.datafolder import DataFolder

log = logging.getLogger("baseplace.dashboard")

NONE = "(no recordings found)"


class DataPanel:
    """GUI folder "Open from the data folder" and its loading worker, for one Dashboard."""

    def __init__(self, dash, folder: DataFolder):
        self.dash, self.folder = dash, folder
        gui = dash.server.gui
        entries = folder.entries()
        with gui.add_folder("Open from the data folder"):
            self.g_pick = gui.add_dropdown(f"In {folder.root.name}/", options=tuple(entries) or (NONE,),
                                           hint=f"the recordings under {folder.root} (ROS bags, CSV and text logs, "
                                                "folders of logs)")
            self.g_path = gui.add_text("Path in the folder", initial_value=entries[0] if entries else "")
            self.g_open = gui.add_button("Open")
            self.g_list = gui.add_button("List again")
            self.g_status = gui.add_markdown(self._listed(entries))
            self.g_progress = gui.add_progress_bar(0.0, animated=False)
        self.worker = Worker("open", self._open, self._on_opened, self._on_error, self._on_progress)
        self.g_pick.on_update(lambda _: self._picked())
        self.g_open.on_click(lambda event: self.worker.submit((self.g_path.value, event.client)))
        self.g_list.on_click(lambda _: self.relist())

    def _listed(self, entries: list[str]) -> str:
        more = f" (the first {len(entries)}: the folder holds more)" if self.folder.truncated else ""
        return f"{len(entries)} recordings in {self.folder.root.name}/{more}. Pick one, or type its path, then Open."

    def _picked(self) -> None:
        if self.g_pick.value != NONE:
            self.g_path.value = self.g_pick.value

    def relist(self) -> None:
        entries = self.folder.entries()
        self.g_pick.options = tuple(entries) or (NONE,)
        self.g_status.content = self._listed(entries)

    # ------------------------------------------------------------------ the worker

    def _open(self, request, cancel, progress):
        relative, client = request
        path = self.folder.resolve(relative)  # DataFolderError: refused, said to the page
        progress("reading", 0.0)
        name, dropped = self.dash.session.add_from_disk(path, str(relative).strip().rstrip("/"),
                                                        progress=lambda f: progress("reading", f))
        return name, dropped, client

    def _on_progress(self, generation, stage, fraction) -> None:
        self.g_progress.value = 100.0 * fraction
        self.g_status.content = f"Reading {self.g_path.value}: {100 * fraction:.0f} %"

    def _on_opened(self, generation, request, result) -> None:
        name, dropped, client = result
        self.g_progress.value = 100.0
        self.g_status.content = f"Opened {name}."
        self.dash.recording_added(name, dropped, client)

    def _on_error(self, generation, request, exc) -> None:
        relative, client = request
        self.g_progress.value = 0.0
        self.g_status.content = f"⚠ {exc}"
        self.dash.notify("Could not open the recording", str(exc), error=True, client=client)
