"""Every private viser name the dashboard and its tests use, through app/dashboard/viser_adapter.py,
on a real server: a viser upgrade that moves one fails here, by name, before any panel misbehaves."""

import threading

import pytest
import viser
from viser.extras import ViserUrdf

from app import robot
from app.dashboard import viser_adapter as va
from tests.helpers import free_port


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield s
    s.stop()


def test_viser_is_within_the_pinned_major_version():
    assert int(viser.__version__.split(".")[0]) == 1, viser.__version__


def test_scene_nodes_and_their_props_are_read_back(server):
    box = server.scene.add_box("/adapter/box", dimensions=(0.1, 0.2, 0.3))
    assert va.node(server, "/adapter/box") is box
    assert "/adapter/box" in va.scene_nodes(server)
    assert tuple(va.gui_props(box).dimensions) == pytest.approx((0.1, 0.2, 0.3))
    box.remove()
    assert "/adapter/box" not in va.scene_nodes(server)
    with pytest.raises(KeyError):
        va.node(server, "/adapter/box")


def test_a_gui_update_is_delivered_as_a_page_sends_it(server, monkeypatch):
    slider = server.gui.add_slider("adapter", 0.0, 1.0, 0.1, 0.5)
    seen = threading.Event()
    slider.on_update(lambda _: seen.set())
    assert isinstance(va.gui_uuid(slider), str)
    va.accept_unknown_clients(monkeypatch, server)
    va.deliver(server, va.gui_update(slider, 0.8))
    assert seen.wait(10)
    assert slider.value == pytest.approx(0.8)
    va.set_gui_value_silently(slider, 0.3)
    assert slider.value == pytest.approx(0.3)
    slider.remove()


def test_an_announced_upload_reaches_the_handler_and_can_be_dropped(server):
    upload = server.gui.add_upload_button("adapter upload")
    announced = []
    va.on_upload_announced(server, lambda client_id, message: announced.append(message.transfer_uuid))
    msg = va.FileTransferStartUpload(source_component_uuid=va.gui_uuid(upload), transfer_uuid="t-adapter",
                                     filename="a.csv", mime_type="text/csv", part_count=1, size_bytes=10)
    va.deliver(server, msg)
    assert announced == ["t-adapter"]
    assert "t-adapter" in va.uploads_in_flight(server)
    va.drop_upload(server, "t-adapter")
    assert "t-adapter" not in va.uploads_in_flight(server)
    upload.remove()


def test_the_urdf_a_viser_urdf_draws_is_read_back(server):
    urdf = robot.load_urdf()
    drawn = ViserUrdf(server, urdf, root_node_name="/adapter/psm")
    assert va.urdf_of(drawn) is urdf
    assert "outer_insertion" in va.urdf_of(drawn).joint_map
