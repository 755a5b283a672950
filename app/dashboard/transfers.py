"""Files in and out (a part of :class:`app.dashboard.server.Dashboard`): uploads, refused when too large as
soon as announced, and the export of a result."""

from __future__ import annotations

import logging

from app import logs
from app.dashboard import recordings, viser_adapter
from app.dashboard.export import export_filename, export_notice, export_zip
from app.dashboard.recordings import MAX_UPLOAD_BYTES, MAX_UPLOADS, display_name

log = logging.getLogger("baseplace.dashboard")


class Transfers:
    """Files in and out: a part of the Dashboard, which holds its state."""

    def _on_upload(self, event) -> None:
        f = self.controls.g_upload.value
        try:
            name, dropped = self.session.add_upload(f.name, f.content)
        except (logs.LogFormatError, ValueError) as exc:
            more = f" {self.open_instead()}" if isinstance(exc, recordings.UploadTooLarge) else ""
            self.notify("Could not read the recording", str(exc) + more, error=True, client=event.client)
            return
        self.recording_added(name, dropped, event.client)

    def recording_added(self, name: str, dropped: list, client=None) -> None:
        """A recording the user brought (an upload, a file opened from the data folder) is in the
        session: choose it, start at its recorded set-up where it has one, and say what it holds."""
        self.controls.g_recording.options = self.session.names()
        self.controls.g_recording.value = name  # a new, unique name: triggers submit_view through on_update
        if self.session.recorded_setup(name) is not None:  # a bag that says where its arms were: start there
            self.controls.g_robots_at.value = "recorded set-up"
        self.notify("Recording loaded", f"{name}: " + self.session.recording(name)[0].summary(), client=client)
        if dropped:
            self.notify("Older recordings dropped", f"At most {MAX_UPLOADS} uploaded or opened recordings are kept; "
                        "dropped: " + ", ".join(dropped), client=client)

    def _refuse_oversized_upload(self, client_id, message: viser_adapter.FileTransferStartUpload) -> None:
        if message.size_bytes <= MAX_UPLOAD_BYTES:
            return
        viser_adapter.drop_upload(self.server, message.transfer_uuid)
        client = self.server.get_clients().get(client_id)
        if client is not None:
            self.notify("Could not read the recording",
                        f"{display_name(message.filename)}: {message.size_bytes / 2**20:.1f} MB is over the "
                        f"{MAX_UPLOAD_BYTES // 2**20} MB upload limit; nothing of it was kept. {self.open_instead()}",
                        error=True, client=client)

    def open_instead(self) -> str:
        """How to open a recording too large to upload."""
        if self.data is not None:
            return (f"Copy it into the data folder, {self.data.folder.root}, and open it from \"Open from the data "
                    "folder\" (large bags load from disk with a progress bar).")
        return ("Start the dashboard with `baseplace serve --data DIR`, DIR a folder that holds it, and open it from "
                "\"Open from the data folder\".")

    def _on_export(self, event) -> None:
        opt = self.optimum
        if opt is None:
            return
        try:
            data = export_zip(opt, self.read_view())
        except Exception as exc:
            log.exception("export failed")
            self.notify("Export failed", str(exc), error=True, client=event.client)
            return
        event.client.send_file_download(export_filename(opt), data, save_immediately=True)
        notice = export_notice(opt, self.read_view())
        self.notify("Exported", f"{export_filename(opt)}: the recommendation for {opt.recording}."
                    + (f" ⚠ {notice}" if notice else ""), error=bool(notice), client=event.client)
