"""Links: several ground stations per port, garbage dropped, MAVLink 1 peers answered in kind."""

from __future__ import annotations

import os
import socket
import time

import pytest

from mavlink.dialect import mav
from mavlink.links import LinkError, open_link
from mavlink.signing import Signing, read_key_file

pytestmark = pytest.mark.timeout(20)


def gcs_encoder(sysid: int = 255) -> mav.MAVLink:
    return mav.MAVLink(None, sysid, 190)


def gcs_heartbeat(enc: mav.MAVLink, v1: bool = False) -> bytes:
    msg = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    return bytes(msg.pack(enc, force_mavlink1=v1))


def receive_until(link, n: int, timeout: float = 2.0):
    got = []
    end = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < end:
        got += link.receive()
        time.sleep(0.005)
    return got


def udp_client() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(2.0)
    return s


def parse_all(data: bytes):
    parser = mav.MAVLink(None)
    return parser.parse_buffer(data) or []


def test_udpin_serves_two_ground_stations_and_routes_replies_to_the_asker():
    link = open_link("udpin:127.0.0.1:0", 1, 1)
    a, b = udp_client(), udp_client()
    try:
        a.sendto(gcs_heartbeat(gcs_encoder(255)), ("127.0.0.1", link.port))
        b.sendto(gcs_heartbeat(gcs_encoder(254)), ("127.0.0.1", link.port))
        got = receive_until(link, 2)
        assert sorted(m.get_srcSystem() for _p, m in got) == [254, 255]
        peer_a = next(p for p, m in got if m.get_srcSystem() == 255)
        link.send(mav.MAVLink_statustext_message(6, b"only for a", 0, 0), peer_a)
        link.send(mav.MAVLink_statustext_message(6, b"for all", 0, 0))
        texts_a = [parse_all(a.recv(300))[0].text for _ in range(2)]
        texts_b = [parse_all(b.recv(300))[0].text]
        assert texts_a == ["only for a", "for all"]
        assert texts_b == ["for all"]
    finally:
        a.close(), b.close(), link.close()


def test_garbage_and_truncated_datagrams_are_counted_and_never_spoil_the_next_frame():
    link = open_link("udpin:127.0.0.1:0", 1, 1)
    s = udp_client()
    try:
        good = gcs_heartbeat(gcs_encoder())
        for junk in (b"\x00\x01garbage", b"\xfd\xff\x00", good[:7], os.urandom(300), b"\xfe\x09" + b"\xff" * 20):
            s.sendto(junk, ("127.0.0.1", link.port))
        s.sendto(good, ("127.0.0.1", link.port))
        time.sleep(0.1)
        got = link.receive()
        assert [m.get_type() for _p, m in got] == ["HEARTBEAT"]
        assert link.stats.bad >= 5
    finally:
        s.close(), link.close()


def test_a_mavlink1_only_peer_is_answered_in_mavlink1_and_others_in_mavlink2():
    link = open_link("udpin:127.0.0.1:0", 1, 1)
    v1, v2 = udp_client(), udp_client()
    try:
        v1.sendto(gcs_heartbeat(gcs_encoder(250), v1=True), ("127.0.0.1", link.port))
        v2.sendto(gcs_heartbeat(gcs_encoder(251)), ("127.0.0.1", link.port))
        receive_until(link, 2)
        link.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        assert v1.recv(300)[0] == 0xFE
        assert v2.recv(300)[0] == 0xFD
    finally:
        v1.close(), v2.close(), link.close()


@pytest.fixture
def udpout():
    """A ground station's socket and a vehicle link sending to it (udpout)."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2.0)
    link = open_link(f"udpout:127.0.0.1:{gcs.getsockname()[1]}", 1, 1)
    yield gcs, link
    gcs.close(), link.close()


def test_udpout_sends_before_hearing_anything_and_hears_the_replies(udpout):
    gcs, link = udpout
    link.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
    data, addr = gcs.recvfrom(300)
    assert parse_all(data)[0].get_srcSystem() == 1
    gcs.sendto(gcs_heartbeat(gcs_encoder()), addr)
    assert [m.get_type() for _p, m in receive_until(link, 1)] == ["HEARTBEAT"]


def test_each_packet_on_a_link_carries_the_next_sequence_number_so_losses_show(udpout):
    gcs, link = udpout
    parser, seqs = mav.MAVLink(None), []
    for _ in range(300):          # past the wrap at 256
        link.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        seqs += [m.get_seq() for m in parser.parse_buffer(gcs.recvfrom(65535)[0]) or []]
    assert seqs == [k % 256 for k in range(300)]
    assert parser.total_receive_errors == 0


def test_tcp_server_accepts_several_clients_and_tcp_client_connects():
    server = open_link("tcpin:127.0.0.1:0", 1, 1)
    c1 = socket.create_connection(("127.0.0.1", server.port))
    c2 = socket.create_connection(("127.0.0.1", server.port))
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    client = open_link(f"tcp:127.0.0.1:{listener.getsockname()[1]}", 1, 1)
    try:
        c1.sendall(gcs_heartbeat(gcs_encoder(201)))
        c2.sendall(gcs_heartbeat(gcs_encoder(202)))
        got = receive_until(server, 2)
        assert sorted(m.get_srcSystem() for _p, m in got) == [201, 202]
        server.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        for c in (c1, c2):
            c.settimeout(2)
            assert parse_all(c.recv(300))[0].get_type() == "HEARTBEAT"
        end = time.monotonic() + 3
        while not client.peers and time.monotonic() < end:
            client.receive()
            time.sleep(0.01)
        conn, _ = listener.accept()
        client.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        conn.settimeout(2)
        assert parse_all(conn.recv(300))[0].get_type() == "HEARTBEAT"
        conn.close()
    finally:
        c1.close(), c2.close(), server.close(), client.close(), listener.close()


def test_serial_link_on_a_pty_exchanges_frames():
    master, slave = os.openpty()
    link = open_link(f"{os.ttyname(slave)}:57600", 1, 1)
    try:
        os.write(master, gcs_heartbeat(gcs_encoder()))
        assert [m.get_type() for _p, m in receive_until(link, 1)] == ["HEARTBEAT"]
        link.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        time.sleep(0.05)
        assert parse_all(os.read(master, 300))[0].get_type() == "HEARTBEAT"
    finally:
        link.close(), os.close(master), os.close(slave)


def test_signed_link_rejects_unsigned_packets_when_signing_is_required(tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text("a" * 64)
    key = read_key_file(key_file)
    link = open_link("udpin:127.0.0.1:0", 1, 1, signing=Signing(key=key))
    s = udp_client()
    try:
        s.sendto(gcs_heartbeat(gcs_encoder()), ("127.0.0.1", link.port))
        signed = gcs_encoder(252)
        signed.signing.secret_key = key
        signed.signing.sign_outgoing = True
        signed.signing.timestamp = int((time.time() - 1420070400) * 1e5)
        s.sendto(gcs_heartbeat(signed), ("127.0.0.1", link.port))
        got = receive_until(link, 1)
        time.sleep(0.05)
        got += link.receive()
        assert [m.get_srcSystem() for _p, m in got] == [252]
        link.send(mav.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        assert s.recv(300)[2] & mav.MAVLINK_IFLAG_SIGNED
    finally:
        s.close(), link.close()


@pytest.mark.parametrize("url", ["udpin:nohost", "udpout:127.0.0.1:99999", "carrier-pigeon:1", "tcp:host:port"])
def test_urls_that_name_no_link_are_refused_clearly(url):
    with pytest.raises(LinkError):
        open_link(url, 1, 1)
