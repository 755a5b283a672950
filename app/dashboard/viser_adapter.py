"""The one place that reaches into viser's private API.

viser has no public hook for an upload's announcement, nor for reading back what a scene holds;
everything here is named after what it does, so a viser upgrade that moves these internals
breaks this module (and tests/test_viser_adapter.py) alone. viser is pinned below its next
major version in pyproject.toml for the same reason.
"""

from __future__ import annotations

import asyncio

import viser
from viser._messages import FileTransferStartUpload, GuiUpdateMessage


def on_upload_announced(server: viser.ViserServer, handler) -> None:
    """Call ``handler(client_id, message: FileTransferStartUpload)`` when a browser announces an
    upload (with its size), before viser buffers any of it. The handler sits beside viser's own
    on the websocket."""
    server._websock_server.register_handler(FileTransferStartUpload, handler)


def drop_upload(server: viser.ViserServer, transfer_uuid: str) -> None:
    """Forget an announced upload: viser buffers none of its parts."""
    getattr(server.gui, "_current_file_upload_states", {}).pop(transfer_uuid, None)


def uploads_in_flight(server: viser.ViserServer) -> dict:
    """transfer uuid → viser's state of each upload it is buffering."""
    return server.gui._current_file_upload_states


def scene_nodes(server: viser.ViserServer) -> dict:
    """Scene node name → handle, of every node the scene holds now."""
    return dict(server.scene._handle_from_node_name)


def node(server: viser.ViserServer, name: str):
    """The handle of the scene node ``name`` (KeyError where the scene has none)."""
    return server.scene._handle_from_node_name[name]


def gui_uuid(handle) -> str:
    """The id a GUI control has in viser's messages."""
    return handle._impl.uuid


def gui_props(handle):
    """What viser sends the browser for a scene node (its props: a mesh's ``glb_data``, …)."""
    return handle._impl.props


def set_gui_value_silently(handle, value) -> None:
    """Set a control's value as viser does on a message, before it runs the callbacks."""
    handle._impl.value = value


def urdf_of(viser_urdf):
    """The yourdfpy URDF a viser.extras.ViserUrdf draws (its joint map, limits and configuration)."""
    return viser_urdf._urdf


def deliver(server: viser.ViserServer, message, client_id: int = 0, timeout_s: float = 10.0) -> None:
    """Hand ``message`` to viser's websocket dispatch as if a page had sent it, and wait until it
    is dispatched (its handlers run; GUI callbacks run on viser's thread pool afterwards)."""
    ws = server._websock_server
    asyncio.run_coroutine_threadsafe(ws._handle_incoming_message(client_id, message),
                                     server.get_event_loop()).result(timeout_s)


def gui_update(handle, value) -> GuiUpdateMessage:
    """The message a page sends when the user sets a control to ``value``."""
    return GuiUpdateMessage(gui_uuid(handle), {"value": value})


def accept_unknown_clients(monkeypatch, server: viser.ViserServer) -> None:
    """Let :func:`deliver`'s client 0 count as a connected page: viser runs the callbacks of known
    clients only (for tests, through pytest's monkeypatch)."""
    monkeypatch.setattr(server.gui, "_resolve_client", lambda client_id: object())
