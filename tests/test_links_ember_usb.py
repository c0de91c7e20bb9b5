"""Finding an Ember on USB: real pyusb `usb.core.find` over a fake backend."""

from __future__ import annotations

import pytest

from layercode.errors import LayerCodeError
from layercode.links.ember_usb import EMBER_VID, find_embers, gadget_interfaces, interface_ipv4
from test_links_fakes import FakeUsbBackend, ember_device


def fake_sysfs(tmp_path, port_path="1-2", interface="usb0"):
    net = tmp_path / "bus" / "usb" / "devices" / f"{port_path}:1.0" / "net" / interface
    net.mkdir(parents=True)
    (tmp_path / "bus" / "usb" / "devices" / f"{port_path}:1.1").mkdir()
    return tmp_path


def test_finds_the_ember_among_other_devices(tmp_path):
    backend = FakeUsbBackend([
        {"vid": 0x1D6B, "pid": 0x0002, "strings": ["Linux", "xHCI Host Controller", "0000:00:14.0"]},
        {"vid": EMBER_VID, "pid": 0x0902, "strings": ["Autodesk", "other", "x"]},  # wrong PID
        ember_device(bus=3, address=7, ports=(4, 1)),
    ])
    sysfs = fake_sysfs(tmp_path, "3-4.1", "enx0a1b2c3d4e5f")
    found = find_embers(backend=backend, sysfs_root=str(sysfs))
    assert len(found) == 1
    ember = found[0]
    assert (ember.bus, ember.address, ember.port_path) == (3, 7, "3-4.1")
    assert (ember.manufacturer, ember.product, ember.serial) == ("Autodesk", "Ember", "EMB1234567")
    assert ember.interfaces == ("enx0a1b2c3d4e5f",)
    assert "serial EMB1234567" in ember.describe() and "enx0a1b2c3d4e5f" in ember.describe()


def test_no_permission_still_finds_the_device(tmp_path):
    backend = FakeUsbBackend([ember_device(denied=True)])
    (ember,) = find_embers(backend=backend, sysfs_root=str(tmp_path))
    assert ember.serial is None and ember.product is None and ember.interfaces == ()
    assert ember.describe().startswith("Ember on USB bus 1 port 1-2")


def test_none_found_and_missing_library(tmp_path, monkeypatch):
    assert find_embers(backend=FakeUsbBackend([{"vid": 1, "pid": 2, "strings": ["a", "b", "c"]}])) == []
    import usb.core

    def no_backend(*args, **kwargs):
        raise usb.core.NoBackendError("No backend available")

    monkeypatch.setattr(usb.core, "find", no_backend)
    with pytest.raises(LayerCodeError, match="libusb"):
        find_embers()


def test_sysfs_lookup_and_interface_address(tmp_path):
    sysfs = fake_sysfs(tmp_path, "1-2", "usb0")
    assert gadget_interfaces("1-2", str(sysfs)) == ("usb0",)
    assert gadget_interfaces("1-3", str(sysfs)) == ()
    assert interface_ipv4("lo") == "127.0.0.1"
    assert interface_ipv4("no-such-if") is None
