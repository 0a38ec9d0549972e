"""MAVLink on the wire: connection strings, transports, a parser that survives garbage, an encoder.

No ROS import. Every message object is a pymavlink MAVLink 2 message of the ardupilotmega dialect
(a superset of common, so it decodes PX4 and ArduPilot alike).

Connection strings (the same spelling as mavutil/mavros):
    udpin:HOST:PORT     bind HOST:PORT, reply to whoever sent last (the usual companion side of PX4)
    udpout:HOST:PORT    send to HOST:PORT from an ephemeral port, read what comes back
    tcp:HOST:PORT       connect to a TCP server (PX4 SITL's tcp port, a MAVLink router)
    serial:DEVICE:BAUD  or /dev/...:BAUD  a UART (needs pyserial)
Hosts other than loopback are refused unless the caller allows them: tests and defaults stay on
127.0.0.1, a field link is always an explicit choice.
"""

from __future__ import annotations

import ipaddress
import os
import socket
from dataclasses import dataclass, field

# pymavlink picks MAVLink 1 or 2 at import time from this variable.
os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

UDP_MAX_PACKET = 65535


class ConnectionStringError(ValueError):
    pass


@dataclass(frozen=True)
class Endpoint:
    kind: str  # "udpin", "udpout", "tcp", "serial"
    host: str = ""  # udp/tcp
    port: int = 0  # udp/tcp
    device: str = ""  # serial
    baud: int = 0  # serial


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_connection(text: str, allow_remote: bool = False) -> Endpoint:
    """Endpoint of a connection string, or ConnectionStringError saying what is wrong."""
    text = text.strip()
    if text.startswith("/dev/") or text.startswith("serial:"):
        body = text[len("serial:") :] if text.startswith("serial:") else text
        device, _, baud = body.rpartition(":")
        if not device or not baud.isdigit():
            raise ConnectionStringError(f"{text!r}: expected serial:/dev/DEVICE:BAUD")
        return Endpoint("serial", device=device, baud=int(baud))
    kind, _, rest = text.partition(":")
    if kind not in ("udpin", "udpout", "tcp"):
        raise ConnectionStringError(f"{text!r}: kind must be udpin, udpout, tcp or serial")
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConnectionStringError(f"{text!r}: expected {kind}:HOST:PORT")
    if not allow_remote and not _is_loopback(host):
        raise ConnectionStringError(
            f"{text!r}: host {host} is not loopback; a remote link must be allowed explicitly"
        )
    return Endpoint(kind, host=host, port=int(port))


class Transport:
    """Non-blocking byte pipe. `read()` returns what is waiting as (bytes, sender) chunks, [] if
    nothing; sender is an address for UDP, None otherwise."""

    def read(self) -> list[tuple[bytes, object]]:
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        raise NotImplementedError

    def confirm_peer(self, sender) -> None:
        """The sender of valid MAVLink: where replies go (only UDP in listen mode uses it)."""

    def fileno(self) -> int | None:
        return None

    def close(self) -> None:
        pass


class UdpTransport(Transport):
    """udpin replies to the last sender whose datagram held valid MAVLink, so stray datagrams
    (garbage, a port scan) cannot steal the link; udpout talks to its fixed peer."""

    def __init__(self, endpoint: Endpoint):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listening = endpoint.kind == "udpin"
        if self._listening:
            self._sock.bind((endpoint.host, endpoint.port))
            self._peer = None  # learnt from the first valid datagram
        else:
            # An ephemeral port on the same interface as the peer, so loopback stays loopback.
            self._sock.bind((endpoint.host if _is_loopback(endpoint.host) else "", 0))
            self._peer = (endpoint.host, endpoint.port)
        self._sock.setblocking(False)
        self.write_errors = 0

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def peer(self):
        return self._peer

    def read(self) -> list[tuple[bytes, object]]:
        chunks = []
        while True:
            try:
                data, address = self._sock.recvfrom(UDP_MAX_PACKET)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable from a peer that is not up yet
                break
            chunks.append((data, address))
        return chunks

    def confirm_peer(self, sender) -> None:
        if self._listening and sender is not None:
            self._peer = sender

    def write(self, data: bytes) -> None:
        if self._peer is None:
            return  # udpin before the peer spoke: nobody to talk to yet
        try:
            self._sock.sendto(data, self._peer)
        except OSError:
            self.write_errors += 1

    def fileno(self) -> int | None:
        return self._sock.fileno()

    def close(self) -> None:
        self._sock.close()


class MavutilTransport(Transport):
    """tcp and serial through pymavlink's mavutil (it handles reconnects and baud rates)."""

    def __init__(self, endpoint: Endpoint):
        from pymavlink import mavutil

        if endpoint.kind == "tcp":
            self._conn = mavutil.mavlink_connection(f"tcp:{endpoint.host}:{endpoint.port}", autoreconnect=True)
        else:
            try:
                import serial  # noqa: F401
            except ImportError as exc:
                raise ConnectionStringError("serial links need pyserial installed") from exc
            self._conn = mavutil.mavlink_connection(endpoint.device, baud=endpoint.baud)
        self.write_errors = 0

    def read(self) -> list[tuple[bytes, object]]:
        chunks = []
        for _ in range(64):
            data = self._conn.recv(4096)
            if not data:
                break
            chunks.append((data if isinstance(data, bytes) else bytes(data, "latin-1"), None))
        return chunks

    def write(self, data: bytes) -> None:
        try:
            self._conn.write(data)
        except OSError:
            self.write_errors += 1

    def close(self) -> None:
        self._conn.close()


def open_transport(connection: str, allow_remote: bool = False) -> Transport:
    endpoint = parse_connection(connection, allow_remote)
    if endpoint.kind in ("udpin", "udpout"):
        return UdpTransport(endpoint)
    return MavutilTransport(endpoint)


@dataclass
class ParserStats:
    frames: int = 0
    bad_frames: int = 0  # bad CRC, bad prefix, unknown id, truncated-then-resynced
    bytes_in: int = 0
    errors: int = 0  # exceptions pymavlink raised anyway (the parser is reset and goes on)
    by_type: dict = field(default_factory=dict)


class FrameParser:
    """Bytes in, decoded messages out. Garbage and truncated frames cost only the frames they hit:
    pymavlink's robust mode resynchronises on the next start marker; anything it still raises
    resets the parser instead of stopping the caller."""

    def __init__(self):
        self._new_parser()
        self.stats = ParserStats()

    def _new_parser(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True

    def discard_partial(self) -> None:
        """Forgets a frame begun but not finished (a datagram's end: UDP never splits a frame): a
        fresh parser, since pymavlink has no call to drop a partial frame."""
        if self._mav.buf_len():
            self.stats.bad_frames += 1
            self._new_parser()

    def feed(self, data: bytes, whole_frames: bool = False) -> list:
        """Decoded messages in `data`. whole_frames: data is one datagram, so a frame left
        unfinished at its end is garbage, not the start of the next datagram's frame."""
        self.stats.bytes_in += len(data)
        out = self._feed(data)
        if whole_frames:
            self.discard_partial()
        return out

    def _feed(self, data: bytes) -> list:
        out = []
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a link must never stop on what it receives
            self.stats.errors += 1
            self._new_parser()
            return out
        for msg in msgs:
            if isinstance(msg, mavlink.MAVLink_bad_data) or msg.get_type() in ("BAD_DATA", "UNKNOWN"):
                self.stats.bad_frames += 1
                continue
            self.stats.frames += 1
            name = msg.get_type()
            self.stats.by_type[name] = self.stats.by_type.get(name, 0) + 1
            out.append(msg)
        return out


class Encoder:
    """Packs messages as MAVLink 2 from one system/component, with its own sequence counter."""

    def __init__(self, system_id: int, component_id: int):
        self._chunks: list[bytes] = []
        self._mav = mavlink.MAVLink(self, srcSystem=int(system_id), srcComponent=int(component_id))

    # pymavlink's MAVLink.send() writes to its "file": this object.
    def write(self, data: bytes) -> None:
        self._chunks.append(bytes(data))

    def encode(self, msg) -> bytes:
        self._mav.send(msg)
        return self._chunks.pop()


class MavlinkLink:
    """A transport, a parser and an encoder together: what a node owns."""

    def __init__(self, transport: Transport, system_id: int, component_id: int):
        self.transport = transport
        self.parser = FrameParser()
        self.encoder = Encoder(system_id, component_id)
        self.sent = 0

    def receive(self, peer_system: int | None = None) -> list:
        """Decoded messages waiting on the link. A sender whose bytes decode (from `peer_system`,
        if given) becomes the peer replies go to."""
        out = []
        for data, sender in self.transport.read():
            msgs = self.parser.feed(data, whole_frames=sender is not None)
            if msgs and any(peer_system is None or m.get_srcSystem() == peer_system for m in msgs):
                self.transport.confirm_peer(sender)
            out.extend(msgs)
        return out

    def send(self, msg) -> None:
        self.transport.write(self.encoder.encode(msg))
        self.sent += 1

    def close(self) -> None:
        self.transport.close()
