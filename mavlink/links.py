"""MAVLink links from pymavlink-style URLs: UDP in/out, TCP server/client, serial.

Each link keeps one parser per peer (a ground station at one address or connection) so that
several GCSs can share a port, and remembers whether a peer only ever spoke MAVLink 1 so it can
be answered in kind. Links keep wall-clock time (peer expiry, reconnects) because they are I/O,
whatever speed the vehicle's clock runs at. Receiving never blocks and never raises for what
arrives: a malformed datagram or frame is counted in ``stats.bad`` and dropped; once a signing
key is set, what ``mavlink.signing`` refuses is counted in ``stats.unsigned``, ``bad_signature``
and ``replayed`` and dropped too. A URL may end in options: ``?unsigned=1`` exempts the link from
signing checks (a trusted link such as a loopback port for an onboard companion);
``?radio=57600`` declares a telemetry radio of that baud rate (a serial link is one at its baud),
whose streams ``mavlink.telemetry`` fits to its budget.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from mavlink.dialect import mav

if TYPE_CHECKING:
    from mavlink.signing import Signing

UDP_PEER_EXPIRY_S = 30.0     # wall seconds a udpin peer may be silent before it is forgotten (GCS closed)
TCP_RECONNECT_S = 1.0
MAX_TX_BUFFER = 1 << 20      # bytes queued per stream peer before frames are dropped
RADIO_BAUD_MIN, RADIO_BAUD_MAX = 1200, 2_000_000


class LinkError(ValueError):
    """A URL that names no link this vehicle can open."""


@dataclass
class LinkStats:
    received: int = 0
    bad: int = 0
    unknown: int = 0
    sent: int = 0
    dropped: int = 0
    unsigned: int = 0        # rejected by signing: no signature
    bad_signature: int = 0   # rejected by signing: a signature that does not verify
    replayed: int = 0        # rejected by signing: a timestamp not newer than its stream's


def _new_parser() -> Any:
    """A parser per peer; it verifies no signature (``Signing.accept`` does, vehicle-wide)."""
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    return parser


@dataclass(eq=False)
class Peer:
    """One counterpart on a link: an address (UDP), a connection (TCP) or the serial line."""

    link: "Link"
    address: Any
    parser: Any
    heard_v1: bool = False
    heard_v2: bool = False
    last_heard: float = 0.0
    sock: socket.socket | None = None
    txbuf: bytearray = field(default_factory=bytearray)

    @property
    def mavlink1_only(self) -> bool:
        """Answer in MAVLink 1 only a peer that has spoken nothing else."""
        return self.heard_v1 and not self.heard_v2

    def __repr__(self) -> str:
        return f"Peer({self.link.url}, {self.address})"


class Link:
    """Common part: encoder with our ids and sequence, peers, parsing, stats."""

    datagram = True

    def __init__(self, url: str, sysid: int, compid: int, signing: "Signing | None" = None,
                 link_id: int = 0, unsigned_ok: bool = False, radio_baud: int | None = None) -> None:
        self.url = url
        self.stats = LinkStats()
        self.peers: list[Peer] = []
        self.signing = signing
        self.link_id = link_id
        self.unsigned_ok = unsigned_ok   # ``?unsigned=1``: a trusted link, exempt from signing checks
        self.radio_baud = radio_baud     # ``?radio=BAUD``: a telemetry radio, streams sized to its budget
        self.encoder = mav.MAVLink(None, sysid, compid)

    def _peer(self, address: Any, t: float, sock: socket.socket | None = None) -> Peer:
        for peer in self.peers:
            if peer.address == address:
                return peer
        peer = Peer(self, address, _new_parser(), last_heard=t, sock=sock)
        self.peers.append(peer)
        return peer

    def _parse(self, peer: Peer, data: bytes, t: float) -> list[tuple[Peer, Any]]:
        """Decode bytes from ``peer``; bad frames are counted, never raised."""
        out: list[tuple[Peer, Any]] = []
        signing = self.signing if self.signing is not None and self.signing.active else None
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on hostile input
            self.stats.bad += 1
            self._reset(peer)
            return out
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.stats.bad += 1
                continue
            if kind == "UNKNOWN" or msg.get_msgId() < 0:
                self.stats.unknown += 1
                continue
            if signing is not None and not signing.accept(self, msg):
                continue   # counted by ``accept``; never acted on, never heard
            self.stats.received += 1
            peer.last_heard = t
            if msg.get_msgbuf()[:1] == b"\xfd":
                peer.heard_v2 = True
            else:
                peer.heard_v1 = True
            out.append((peer, msg))
        if self.datagram and peer.parser.buf_len() > 0:
            self.stats.bad += 1   # a datagram ends with a truncated frame: never join it to the next
            self._reset(peer)
        return out

    @staticmethod
    def _reset(peer: Peer) -> None:
        peer.parser.buf = bytearray()
        peer.parser.buf_index = 0
        peer.parser.expected_length = mav.HEADER_LEN_V1 + 2

    def encode(self, msg: Any, mavlink1: bool) -> bytes | None:
        """Frame ``msg``; None if it cannot go to a MAVLink 1 peer (id > 255 or v2-only)."""
        if mavlink1 and msg.get_msgId() > 255:
            return None
        encoder = self.encoder
        signing = self.signing
        if signing is not None and (signing.active or encoder.signing.sign_outgoing):
            signing.prepare(encoder, self.link_id)
        try:
            data = bytes(msg.pack(encoder, force_mavlink1=mavlink1))
        except Exception:  # a field out of its wire range is a bug upstream: drop, count
            self.stats.dropped += 1
            return None
        # one sequence per link, as pymavlink's own send() keeps it: ground stations count the
        # link's packet loss from its gaps
        encoder.seq = (encoder.seq + 1) % 256
        return data

    def send(self, msg: Any, peer: Peer | None = None) -> None:
        """Send to one peer or, with ``peer`` None, to every peer of this link."""
        frames: dict[bool, bytes | None] = {}   # one frame per MAVLink version the peers speak
        for p in [peer] if peer is not None else list(self.peers):
            v1 = p.mavlink1_only
            if v1 not in frames:
                frames[v1] = self.encode(msg, v1)
            self._deliver(p, frames[v1])

    def _deliver(self, peer: Peer, data: bytes | None) -> None:
        if data is None:
            return
        if self._write(peer, data):
            self.stats.sent += 1
        else:
            self.stats.dropped += 1

    def receive(self) -> list[tuple[Peer, Any]]:
        """Everything that has arrived, decoded, with the peer it came from."""
        raise NotImplementedError

    def filenos(self) -> list[int]:
        """What to select() on to wake when data arrives (an I/O thread sleeps on these)."""
        return [p.sock.fileno() for p in self.peers if p.sock is not None]

    def _write(self, peer: Peer, data: bytes) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


def _host_port(rest: str, url: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise LinkError(f"{url!r}: expected HOST:PORT")
    return host or "0.0.0.0", int(port)


class _UdpLink(Link):
    """A non-blocking UDP socket: datagrams in, datagrams out."""

    def __init__(self, url: str, **kw: Any) -> None:
        super().__init__(url, **kw)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # Asked every control tick and mostly empty: a zero-timeout poll is a third of the cost
        # of the failing receive (and its exception) it saves. An error queued on the socket (an
        # ICMP 'refused') also wakes it, so that it is read and skipped as before.
        self._poller = select.poll() if hasattr(select, "poll") else None
        if self._poller is not None:
            self._poller.register(self.sock.fileno(), select.POLLIN | select.POLLERR)

    def filenos(self) -> list[int]:
        return [self.sock.fileno()]

    def _waiting(self) -> bool:
        """Whether a receive can find anything (always, where there is no poll)."""
        return self._poller is None or bool(self._poller.poll(0))

    def _datagrams(self) -> list[tuple[bytes, Any]]:
        """Everything waiting on the socket; an ICMP 'refused' (a peer not listening) is skipped."""
        got = []
        while True:
            try:
                got.append(self.sock.recvfrom(65535))
            except (BlockingIOError, InterruptedError):
                return got
            except (ConnectionRefusedError, ConnectionResetError):
                continue
            except OSError:
                return got

    def _write(self, peer: Peer, data: bytes) -> bool:
        try:
            self.sock.sendto(data, peer.address)
            return True
        except OSError:
            return False

    def close(self) -> None:
        self.sock.close()


class UdpInLink(_UdpLink):
    """Listen on a port; every address that sends to it becomes a peer (one per GCS)."""

    def __init__(self, url: str, host: str, port: int, **kw: Any) -> None:
        super().__init__(url, **kw)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def receive(self) -> list[tuple[Peer, Any]]:
        t = time.monotonic()
        out: list[tuple[Peer, Any]] = []
        if self._waiting():
            for data, addr in self._datagrams():
                out.extend(self._parse(self._peer(addr, t), data, t))
        # a sender is a peer (and gets telemetry) once one of its packets was accepted
        self.peers = [p for p in self.peers if (p.heard_v1 or p.heard_v2) and t - p.last_heard < UDP_PEER_EXPIRY_S]
        return out


class UdpOutLink(_UdpLink):
    """Send to a fixed address (a GCS listening there); its replies come back on our socket."""

    def __init__(self, url: str, host: str, port: int, **kw: Any) -> None:
        super().__init__(url, **kw)
        self.sock.setblocking(False)
        self.address = (socket.gethostbyname(host), port)
        self._peer(self.address, 0.0)

    def receive(self) -> list[tuple[Peer, Any]]:
        if not self._waiting():
            return []   # nothing has arrived
        t = time.monotonic()
        out: list[tuple[Peer, Any]] = []
        peer = self.peers[0]
        for data, _addr in self._datagrams():
            out.extend(self._parse(peer, data, t))
        return out


class _StreamLink(Link):
    """Byte-stream peers (TCP connections) with a send buffer so a slow peer never blocks us."""

    datagram = False

    def _service_peers(self, t: float) -> list[tuple[Peer, Any]]:
        """Read every connected peer, flush what it still has to be sent, drop the closed ones."""
        out: list[tuple[Peer, Any]] = []
        for peer in list(self.peers):
            got, alive = self._read_peer(peer, t)
            out.extend(got)
            if alive:
                self._flush(peer)
            else:
                self._drop(peer)
        return out

    def _read_peer(self, peer: Peer, t: float) -> tuple[list[tuple[Peer, Any]], bool]:
        out: list[tuple[Peer, Any]] = []
        while True:
            try:
                data = peer.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return out, True
            except OSError:
                return out, False
            if not data:
                return out, False
            out.extend(self._parse(peer, data, t))

    def _write(self, peer: Peer, data: bytes) -> bool:
        if len(peer.txbuf) + len(data) > MAX_TX_BUFFER:
            return False
        peer.txbuf += data
        self._flush(peer)
        return True

    @staticmethod
    def _flush(peer: Peer) -> None:
        while peer.txbuf and peer.sock is not None:
            try:
                n = peer.sock.send(peer.txbuf)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                peer.txbuf.clear()
                return
            del peer.txbuf[:n]

    def _drop(self, peer: Peer) -> None:
        if peer.sock is not None:
            peer.sock.close()
        self.peers.remove(peer)


class TcpServerLink(_StreamLink):
    """``tcpin:HOST:PORT``: accept any number of GCS connections."""

    def __init__(self, url: str, host: str, port: int, **kw: Any) -> None:
        super().__init__(url, **kw)
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(8)
        self.server.setblocking(False)

    @property
    def port(self) -> int:
        return self.server.getsockname()[1]

    def filenos(self) -> list[int]:
        return [self.server.fileno()] + super().filenos()

    def receive(self) -> list[tuple[Peer, Any]]:
        t = time.monotonic()
        while True:
            try:
                conn, addr = self.server.accept()
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._peer(addr, t, sock=conn)
        return self._service_peers(t)

    def close(self) -> None:
        for peer in list(self.peers):
            self._drop(peer)
        self.server.close()


class TcpClientLink(_StreamLink):
    """``tcp:HOST:PORT``: connect to a GCS or router, reconnecting when the connection drops."""

    def __init__(self, url: str, host: str, port: int, **kw: Any) -> None:
        super().__init__(url, **kw)
        self.address = (host, port)
        self._next_attempt = 0.0
        self._connecting: socket.socket | None = None

    def _try_connect(self, t: float) -> None:
        if self._connecting is None:
            if t < self._next_attempt:
                return
            self._next_attempt = t + TCP_RECONNECT_S
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setblocking(False)
            rc = s.connect_ex(self.address)
            if rc not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK):
                s.close()
                return
            self._connecting = s
        s = self._connecting
        err = s.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if err:
            s.close()
            self._connecting = None
            return
        try:
            s.getpeername()
        except OSError:
            if t > self._next_attempt:   # still not connected after a whole period: retry
                s.close()
                self._connecting = None
            return
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._connecting = None
        self._peer(self.address, t, sock=s)

    def receive(self) -> list[tuple[Peer, Any]]:
        t = time.monotonic()
        if not self.peers:
            self._try_connect(t)
        return self._service_peers(t)

    def close(self) -> None:
        for peer in list(self.peers):
            self._drop(peer)
        if self._connecting is not None:
            self._connecting.close()


class SerialLink(Link):
    """A telemetry radio on a serial port (``/dev/ttyUSB0:57600`` or ``/dev/ttyUSB0,57600``)."""

    datagram = False

    def __init__(self, url: str, device: str, baud: int, **kw: Any) -> None:
        import serial

        kw["radio_baud"] = kw.get("radio_baud") or baud   # a serial line's budget is its baud rate
        super().__init__(url, **kw)
        self.port = serial.serial_for_url(device, baudrate=baud, timeout=0, write_timeout=0)
        self._peer(device, 0.0)

    def filenos(self) -> list[int]:
        try:
            return [self.port.fileno()]
        except Exception:  # URL handlers such as loop:// have no descriptor
            return []

    def receive(self) -> list[tuple[Peer, Any]]:
        t = time.monotonic()
        try:
            data = self.port.read(self.port.in_waiting or 1)
        except Exception:  # a USB radio unplugged: keep running, count it
            self.stats.bad += 1
            return []
        return self._parse(self.peers[0], data, t) if data else []

    def _write(self, peer: Peer, data: bytes) -> bool:
        try:
            self.port.write(data)
            return True
        except Exception:  # write timeout on a full radio buffer
            return False

    def close(self) -> None:
        self.port.close()


def _link_options(url: str) -> tuple[str, dict[str, Any]]:
    """The URL without its ``?name=value&...`` options, and the options as keyword arguments."""
    base, _sep, query = url.partition("?")
    options: dict[str, Any] = {}
    for item in filter(None, query.split("&")):
        name, _eq, value = item.partition("=")
        if name == "unsigned" and value in ("0", "1"):
            options["unsigned_ok"] = value == "1"
        elif name == "radio" and value.isdigit() and RADIO_BAUD_MIN <= int(value) <= RADIO_BAUD_MAX:
            options["radio_baud"] = int(value)
        else:
            raise LinkError(f"{url!r}: unknown link option {item!r} "
                            f"(known: unsigned=0|1, radio=BAUD with BAUD {RADIO_BAUD_MIN}..{RADIO_BAUD_MAX})")
    return base, options


def open_link(url: str, sysid: int, compid: int, signing: "Signing | None" = None,
              link_id: int = 0) -> Link:
    """Open one link from a pymavlink-style URL, with options after ``?`` (``unsigned=1``, ``radio=BAUD``)."""
    base, options = _link_options(url)
    kw = dict(sysid=sysid, compid=compid, signing=signing, link_id=link_id, **options)
    scheme, sep, rest = base.partition(":")
    if sep and scheme in ("udpin", "udp"):
        return UdpInLink(url, *_host_port(rest, base), **kw)
    if sep and scheme == "udpout":
        return UdpOutLink(url, *_host_port(rest, base), **kw)
    if sep and scheme == "tcpin":
        return TcpServerLink(url, *_host_port(rest, base), **kw)
    if sep and scheme == "tcp":
        return TcpClientLink(url, *_host_port(rest, base), **kw)
    device, baud = base, 57600
    for s in (",", ":"):
        head, sep2, tail = base.rpartition(s)
        if sep2 and tail.isdigit():
            device, baud = head, int(tail)
            break
    if device.startswith(("/dev/", "COM", "loop://")):
        return SerialLink(url, device, baud, **kw)
    raise LinkError(f"{url!r}: not a link URL (udpin:, udpout:, tcpin:, tcp: or a serial device)")
