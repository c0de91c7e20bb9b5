"""Finding an Autodesk Ember on USB (pyusb) and the network interface it brings.

The Ember's USB device port is a network gadget (Linux g_ether, VID 0x2A83, PID
0x0901): no serial port, no mass storage. Once the host side of that link has
192.168.7.1, the printer answers at 192.168.7.2 (see ember_http, ember_ssh).
"""

from __future__ import annotations

import fcntl
import socket
import struct
from dataclasses import dataclass
from pathlib import Path

from layercode.errors import LayerCodeError

EMBER_VID = 0x2A83
EMBER_PID = 0x0901
HOST_ADDRESS = "192.168.7.1"
_SIOCGIFADDR = 0x8915


@dataclass(frozen=True)
class UsbEmber:
    """One Ember on the USB bus. Strings are None when the device may not be opened
    (no permission); ``interfaces`` are the host's network interfaces of its gadget."""

    bus: int | None
    address: int | None
    port_path: str | None
    serial: str | None
    manufacturer: str | None
    product: str | None
    interfaces: tuple[str, ...] = ()

    def describe(self) -> str:
        where = f"USB bus {self.bus} port {self.port_path or '?'} (device {self.address})"
        names = " ".join(x for x in (self.manufacturer, self.product) if x) or "Ember"
        serial = f", serial {self.serial}" if self.serial else ""
        nets = f", network interface {', '.join(self.interfaces)}" if self.interfaces else ""
        return f"{names} on {where}{serial}{nets}"


def find_embers(backend=None, sysfs_root: str = "/sys") -> list[UsbEmber]:
    """Every Ember on USB. ``backend``: a pyusb backend (default: libusb 1.0)."""
    import usb.core
    import usb.util

    try:
        devices = list(usb.core.find(find_all=True, idVendor=EMBER_VID, idProduct=EMBER_PID, backend=backend))
    except usb.core.NoBackendError:
        raise LayerCodeError("pyusb finds no USB library (libusb)", "install libusb: apt install libusb-1.0-0") from None
    except usb.core.USBError as exc:
        raise LayerCodeError(f"cannot list USB devices: {exc}", "run as a user that may read /dev/bus/usb") from None
    found = []
    for device in devices:
        ports = tuple(getattr(device, "port_numbers", None) or ())
        port_path = f"{device.bus}-{'.'.join(str(p) for p in ports)}" if ports and device.bus is not None else None
        found.append(UsbEmber(
            bus=device.bus, address=device.address, port_path=port_path,
            serial=_string(device, device.iSerialNumber), manufacturer=_string(device, device.iManufacturer),
            product=_string(device, device.iProduct),
            interfaces=gadget_interfaces(port_path, sysfs_root) if port_path else (),
        ))
    return found


def gadget_interfaces(port_path: str, sysfs_root: str = "/sys") -> tuple[str, ...]:
    """Network interfaces the kernel made for the USB device at ``port_path`` (e.g.
    ``1-2``), from ``/sys/bus/usb/devices/<port_path>:<cfg>.<intf>/net/<name>``."""
    devices = Path(sysfs_root) / "bus" / "usb" / "devices"
    names = set()
    for interface in devices.glob(f"{port_path}:*"):
        net = interface / "net"
        if net.is_dir():
            names.update(child.name for child in net.iterdir())
    return tuple(sorted(names))


def interface_ipv4(name: str) -> str | None:
    """The IPv4 address of a network interface, or None (Linux ioctl SIOCGIFADDR)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            packed = fcntl.ioctl(sock.fileno(), _SIOCGIFADDR, struct.pack("256s", name.encode()[:15]))
        except OSError:
            return None
    return socket.inet_ntoa(packed[20:24])


def _string(device, index: int) -> str | None:
    import usb.core
    import usb.util

    if not index:
        return None
    try:
        return usb.util.get_string(device, index)
    except (usb.core.USBError, ValueError, NotImplementedError):
        return None
