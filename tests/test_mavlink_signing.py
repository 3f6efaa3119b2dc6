"""MAVLink 2 signing: pymavlink stations over loopback UDP against the real endpoint.

A station signs with pymavlink's own signing (``MAVLink.signing``) and reads the vehicle with a
pymavlink parser that holds the key and accepts nothing unsigned, so every packet it decodes is
one the vehicle signed with that key.
"""

from __future__ import annotations

import json
import os
import random
import socket
import stat
import time
from pathlib import Path

import pytest

from marv_autopilot.core.params import ParamStore

from marv_autopilot.files.storage import CheckedFile
from mavlink.dialect import mav
from mavlink.endpoint import MavlinkEndpoint
from mavlink.links import LinkError
from mavlink.signing import (
    EPOCH_UNIX, REPORT_PERIOD_S, STORE_NAME, Signing, SigningError, SigningService, read_key_file,
    split_signature, ticks,
)
from mavlink.tlog import TlogWriter
from tests.support.mavlink_harness import healthy_dbw, stepped_vehicle
from tests.support import free_udp_port

pytestmark = pytest.mark.timeout(60)

KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))


def now_ticks() -> int:
    return int((time.time() - EPOCH_UNIX) * 1e5)


class Station:
    """A ground station on one vehicle port: signs with ``key`` (None: unsigned)."""

    def __init__(self, port: int, key: bytes | None = None, sysid: int = 255, link_id: int = 0,
                 read_key: bytes | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.port = port
        self.enc = mav.MAVLink(None, sysid, 190)
        self.sign_with(key, link_id)
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.read_with(read_key if read_key is not None else key)
        self.rejected = 0   # vehicle packets this station's parser refused

    def sign_with(self, key: bytes | None, link_id: int = 0) -> None:
        s = self.enc.signing
        s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, key is not None, link_id, now_ticks()

    def read_with(self, key: bytes | None) -> None:
        self.parser.signing.secret_key = key
        self.parser.signing.timestamp = now_ticks()
        self.parser.signing.allow_unsigned_callback = None

    def send(self, msg) -> bytes:
        data = bytes(msg.pack(self.enc))
        self.enc.seq = (self.enc.seq + 1) % 256
        self.raw(data)
        return data

    def raw(self, data: bytes, port: int | None = None) -> None:
        self.sock.sendto(data, ("127.0.0.1", port or self.port))

    def frames(self) -> list[bytes]:
        out = []
        while True:
            try:
                out.append(self.sock.recv(65535))
            except BlockingIOError:
                return out

    def received(self) -> list:
        time.sleep(0.03)
        msgs = []
        for data in self.frames():
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    self.rejected += 1
                else:
                    msgs.append(m)
        return msgs

    def heartbeat(self) -> bytes:
        return self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def param_set(self, name: bytes, value: float) -> bytes:
        return self.send(mav.MAVLink_param_set_message(1, 1, name, value, mav.MAV_PARAM_TYPE_REAL32))

    def setup_signing(self, key: bytes, timestamp: int | None = None) -> bytes:
        ts = now_ticks() if timestamp is None else timestamp
        return self.send(mav.MAVLink_setup_signing_message(1, 1, list(key), ts))

    def close(self) -> None:
        self.sock.close()


class Boat:
    """The real endpoint and vehicle, with their state directory, stepped by the test."""

    def __init__(self, state: Path, urls: tuple[str, ...] = ("udpin:127.0.0.1:0",), key: bytes | None = None,
                 tlog: TlogWriter | None = None) -> None:
        self.state = state
        self.params = ParamStore(CheckedFile(state / "params.json"))
        self.vehicle = stepped_vehicle(self.params)
        self.signing = Signing(state / STORE_NAME, key, self.params)
        self.endpoint = MavlinkEndpoint(list(urls), self.vehicle, self.params, signing=self.signing, tlog=tlog)
        self.t = 0.0

    def port(self, i: int = 0) -> int:
        return self.endpoint.links[i].port

    def pump(self, seconds: float = 0.1) -> None:
        time.sleep(0.03)
        end = self.t + seconds
        while self.t < end:
            self.endpoint.poll(self.t)
            self.endpoint.tick(self.t)
            self.t += 0.02

    def stats(self, i: int = 0):
        return self.endpoint.links[i].stats

    def close(self) -> None:
        self.endpoint.close()


@pytest.fixture
def boat(tmp_path):
    b = Boat(tmp_path / "state")
    yield b
    b.close()


def texts(msgs) -> list[str]:
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def keyed(boat: Boat, station: Station) -> None:
    """The station sets KEY with SETUP_SIGNING, as MAVProxy's ``signing setup`` does, then signs."""
    station.heartbeat()
    boat.pump()
    station.setup_signing(KEY)
    station.sign_with(KEY)
    station.read_with(KEY)
    boat.pump()
    assert "Signing key set" in texts(station.received())


def test_setup_signing_stores_the_key_with_its_timestamp_and_everything_sent_after_is_signed(boat):
    gcs = Station(boat.port())
    try:
        keyed(boat, gcs)
        store = boat.state / STORE_NAME
        assert stat.S_IMODE(store.stat().st_mode) == 0o600
        stored = json.loads(store.read_text())
        assert stored["key"] == KEY.hex() and stored["timestamp"] >= now_ticks() - 100_000
        params_file = boat.state / "params.json"
        assert not params_file.exists() or KEY.hex() not in params_file.read_text()
        boat.pump(2.0)
        frames = gcs.frames()
        assert len(frames) >= 2
        assert all(split_signature(f) is not None for f in frames)
        decoded = [m for f in frames for m in gcs.parser.parse_buffer(f) or []]
        assert decoded and all(m.get_type() != "BAD_DATA" for m in decoded)   # ... with the key
    finally:
        gcs.close()


def test_only_packets_signed_with_the_key_are_acted_on(boat):
    gcs, plain, forger = Station(boat.port()), Station(boat.port(), sysid=250), Station(boat.port(), sysid=251)
    try:
        keyed(boat, gcs)
        plain.param_set(b"WP_SPEED", 7.0)
        forger.sign_with(WRONG_KEY)
        forger.param_set(b"WP_SPEED", 8.0)
        boat.pump()
        assert boat.params["WP_SPEED"] == 5.0
        assert plain.frames() == [] and forger.frames() == []   # never became peers: nothing sent to them
        gcs.param_set(b"WP_SPEED", 4.5)
        boat.pump()
        assert boat.params["WP_SPEED"] == 4.5
        assert any(m.get_type() == "PARAM_VALUE" and m.param_value == 4.5 for m in gcs.received())
        assert (boat.stats().unsigned, boat.stats().bad_signature) == (1, 1)
    finally:
        gcs.close(), plain.close(), forger.close()


def test_a_replayed_packet_is_ignored_on_its_own_link_and_on_every_other(tmp_path):
    boat = Boat(tmp_path, ("udpin:127.0.0.1:0", "udpin:127.0.0.1:0"))
    gcs, eavesdropper = Station(boat.port(0)), Station(boat.port(1))
    try:
        keyed(boat, gcs)
        first = gcs.param_set(b"WP_SPEED", 4.0)
        boat.pump()
        gcs.param_set(b"WP_SPEED", 6.0)
        boat.pump()
        assert boat.params["WP_SPEED"] == 6.0
        eavesdropper.raw(first, boat.port(0))
        eavesdropper.raw(first, boat.port(1))
        gcs.raw(first)
        boat.pump()
        assert boat.params["WP_SPEED"] == 6.0
        assert boat.stats(0).replayed == 2 and boat.stats(1).replayed == 1
        gcs.setup_signing(KEY)                 # the same key set again (MAVProxy's setup twice) ...
        boat.pump()
        gcs.raw(first)
        boat.pump()
        assert boat.params["WP_SPEED"] == 6.0 and boat.stats(0).replayed == 3   # ... forgets nothing
    finally:
        gcs.close(), eavesdropper.close(), boat.close()


def test_after_a_restart_the_key_holds_and_timestamps_only_go_forward(tmp_path):
    boat = Boat(tmp_path)
    gcs = Station(boat.port())
    try:
        keyed(boat, gcs)
        old = gcs.param_set(b"WP_SPEED", 4.0)
        boat.pump(1.0)
        sent_before = [split_signature(f)[1] for f in gcs.frames()]
        crash_copy = (tmp_path / STORE_NAME).read_text()   # what a power cut would leave
        boat.close()

        boat = Boat(tmp_path)       # same state dir, no key given
        gcs.sock.close()
        gcs.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        gcs.sock.setblocking(False)
        gcs.port = boat.port()
        gcs.raw(old)                # the old command again: its stream's timestamp survived
        gcs.heartbeat()
        boat.pump(1.0)
        after = gcs.frames()
        assert after and all(split_signature(f) is not None for f in after)
        assert min(split_signature(f)[1] for f in after) > max(sent_before)
        assert boat.stats().replayed == 1 and boat.params["WP_SPEED"] == 4.0
        gcs.param_set(b"WP_SPEED", 3.0)
        boat.pump()
        assert boat.params["WP_SPEED"] == 3.0

        crashed = tmp_path / "crashed"
        crashed.mkdir()
        (crashed / STORE_NAME).write_text(crash_copy)
        assert Signing(crashed / STORE_NAME).timestamp > max(sent_before)   # the restart margin
    finally:
        gcs.close(), boat.close()


def test_an_all_zero_key_with_timestamp_zero_switches_signing_off_and_only_the_key_holder_may(boat):
    gcs, stranger = Station(boat.port()), Station(boat.port(), sysid=250)
    try:
        keyed(boat, gcs)
        stranger.setup_signing(bytes(32), 0)          # unsigned: dropped
        gcs.setup_signing(bytes(32), 5)               # zero key, non-zero time: no secret, refused
        boat.pump()
        assert boat.signing.active
        assert "Signing: refused an all-zero key" in texts(gcs.received())
        gcs.setup_signing(bytes(32), 0)
        boat.pump()
        assert not boat.signing.active and json.loads((boat.state / STORE_NAME).read_text())["key"] is None
        gcs.sign_with(None)
        gcs.read_with(None)
        gcs.param_set(b"WP_SPEED", 4.0)
        boat.pump(1.5)
        frames = gcs.frames()
        assert boat.params["WP_SPEED"] == 4.0 and frames and all(split_signature(f) is None for f in frames)
    finally:
        gcs.close(), stranger.close()


def test_the_key_is_not_changed_while_armed(boat):
    gcs = Station(boat.port())
    try:
        keyed(boat, gcs)
        vehicle = boat.vehicle
        assert vehicle.request_arm(True, t=0.0).ok
        vehicle.step(0.02, vehicle.nav, healthy_dbw(True))
        assert vehicle.armed
        gcs.setup_signing(WRONG_KEY)
        boat.pump()
        assert "Signing: not changed while armed" in texts(gcs.received())
        assert boat.signing.key == KEY
    finally:
        gcs.close()


def test_radio_status_passes_unsigned_and_a_link_marked_unsigned_is_exempt(tmp_path):
    boat = Boat(tmp_path, ("udpin:127.0.0.1:0", "udpin:127.0.0.1:0?unsigned=1"), key=KEY)
    radio, companion = Station(boat.port(0), sysid=51), Station(boat.port(1), sysid=2)
    try:
        radio.send(mav.MAVLink_radio_status_message(180, 170, 50, 40, 30, 0, 0))
        radio.param_set(b"WP_SPEED", 7.0)
        companion.param_set(b"WP_SPEED", 4.0)
        boat.pump()
        assert boat.stats(0).received == 1 and boat.stats(0).unsigned == 1
        assert boat.params["WP_SPEED"] == 4.0 and boat.stats(1).received == 1
        assert all(split_signature(f) is not None for f in companion.frames())   # signed there too
    finally:
        radio.close(), companion.close(), boat.close()


def test_rejections_are_counted_and_reported_at_most_once_per_5_s_per_link(boat):
    gcs, attacker = Station(boat.port()), Station(boat.port(), sysid=250)
    try:
        keyed(boat, gcs)
        for i in range(20):
            attacker.param_set(b"WP_SPEED", 7.0)
            if i % 5 == 0:
                boat.pump(0.05)
        boat.pump(0.5)
        reports = [t for t in texts(gcs.received()) if t.startswith("Link 0 rejected")]
        assert reports == ["Link 0 rejected 1 unsigned, 0 bad sig, 0 replayed"]   # the first at once, then quiet
        assert boat.endpoint.rejected == 20
    finally:
        gcs.close(), attacker.close()


def test_the_report_repeats_after_5_s_only_if_more_was_rejected(tmp_path):
    clock = [0.0]
    boat = Boat(tmp_path, key=KEY)
    service = SigningService(boat.signing, boat.endpoint.links, lambda: False, clock=lambda: clock[0])
    try:
        boat.stats().unsigned = 3
        assert len(service.tick(0.0)) == 1
        boat.stats().unsigned = 4
        clock[0] = REPORT_PERIOD_S - 0.1
        assert service.tick(0.0) == []
        clock[0] = REPORT_PERIOD_S
        assert texts(o.msg for o in service.tick(0.0)) == ["Link 0 rejected 4 unsigned, 0 bad sig, 0 replayed"]
        clock[0] = 3 * REPORT_PERIOD_S
        assert service.tick(0.0) == []
    finally:
        boat.close()


def test_with_MARV_SIGN_REQ_0_unsigned_packets_pass_but_forged_and_replayed_ones_do_not(boat):
    gcs, plain, forger = Station(boat.port()), Station(boat.port(), sysid=250), Station(boat.port(), sysid=251)
    try:
        keyed(boat, gcs)
        gcs.param_set(b"MARV_SIGN_REQ", 0)
        boat.pump()
        assert boat.params["MARV_SIGN_REQ"] == 0
        plain.param_set(b"WP_SPEED", 4.0)
        boat.pump()
        assert boat.params["WP_SPEED"] == 4.0
        forger.sign_with(WRONG_KEY)
        forger.param_set(b"WP_SPEED", 8.0)
        replay = gcs.param_set(b"WP_SPEED", 6.0)
        boat.pump()
        gcs.param_set(b"WP_SPEED", 3.0)
        boat.pump()
        gcs.raw(replay)
        boat.pump()
        assert boat.params["WP_SPEED"] == 3.0
        assert (boat.stats().bad_signature, boat.stats().replayed) == (1, 1)
    finally:
        gcs.close(), plain.close(), forger.close()


def test_the_key_never_reaches_the_tlog_or_the_parameters(tmp_path):
    tlog = TlogWriter(tmp_path / "mavlink.tlog")
    boat = Boat(tmp_path / "state", tlog=tlog)
    gcs = Station(boat.port())
    try:
        keyed(boat, gcs)
        gcs.param_set(b"WP_SPEED", 4.0)
        boat.pump(0.5)
    finally:
        gcs.close(), boat.close()
        tlog.close()
    data = (tmp_path / "mavlink.tlog").read_bytes()
    assert len(data) > 1000 and KEY not in data
    assert KEY.hex() not in (tmp_path / "state" / "params.json").read_text()


def test_a_fuzz_of_signed_looking_packets_finds_no_way_in(boat):
    """Random signatures, link ids, timestamps and keys on valid frames: none is acted on, and the
    forged timestamps do not lock out the real station (the signature is checked first)."""
    gcs = Station(boat.port())
    attacker = Station(boat.port(), sysid=255)   # the ground station's own ids, as a forger would use
    rng = random.Random(18)
    try:
        keyed(boat, gcs)
        boat.pump(0.5)
        gcs.received()
        mode, stored = boat.vehicle.mode, (boat.state / STORE_NAME).read_text()
        now = now_ticks()
        payloads = [
            lambda: mav.MAVLink_param_set_message(1, 1, b"WP_SPEED", rng.uniform(0, 15), 9),
            lambda: mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0),
            lambda: mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0),
            lambda: mav.MAVLink_set_mode_message(1, 1, 4),
            lambda: mav.MAVLink_setup_signing_message(1, 1, list(rng.randbytes(32)), now),
            lambda: mav.MAVLink_mission_clear_all_message(1, 1, 0),
        ]
        n = 1500
        for i in range(n):
            attacker.sign_with(rng.choice([KEY, WRONG_KEY, rng.randbytes(32)]), rng.choice([0, 1, rng.randrange(256)]))
            attacker.enc.signing.timestamp = rng.choice([0, now, now + rng.randrange(1 << 30), (1 << 48) - 1,
                                                         rng.randrange(1 << 48)])
            frame = bytearray(rng.choice(payloads)().pack(attacker.enc))
            frame[-6:] = rng.randbytes(6)                     # a signature nobody computed
            if rng.random() < 0.2:
                frame[-13] = rng.randrange(256)              # link id changed after signing
            attacker.raw(bytes(frame))
            if i % 100 == 99:
                boat.pump(0.02)
        boat.pump(0.3)
        s = boat.stats()
        assert s.bad_signature == n and s.replayed == 0 and s.received >= 2   # only the real station's
        assert boat.endpoint.errors == 0
        assert boat.params["WP_SPEED"] == 5.0 and not boat.vehicle.armed and boat.vehicle.mode == mode
        assert boat.signing.key == KEY and (boat.state / STORE_NAME).read_text() == stored
        gcs.param_set(b"WP_SPEED", 4.0)                      # same ids, a current timestamp: still works
        boat.pump()
        assert boat.params["WP_SPEED"] == 4.0
    finally:
        gcs.close(), attacker.close()


def test_key_files_are_hex_raw_or_a_passphrase_as_mavproxy_hashes_it(tmp_path):
    import hashlib

    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "phrase").write_text("correct horse\n")
    (tmp_path / "empty").write_text("\n")
    assert read_key_file(tmp_path / "hex") == KEY == read_key_file(tmp_path / "raw")
    assert read_key_file(tmp_path / "phrase") == hashlib.sha256(b"correct horse").digest()
    for bad in ("empty", "missing"):
        with pytest.raises(SigningError, match=bad):
            read_key_file(tmp_path / bad)


def test_a_corrupt_store_is_refused_with_a_clear_message_and_links_refuse_unknown_options(tmp_path):
    (tmp_path / STORE_NAME).write_text('{"key": "zz"')
    with pytest.raises(SigningError, match="unreadable signing store"):
        Signing(tmp_path / STORE_NAME)
    with pytest.raises(LinkError, match="unknown link option"):
        MavlinkEndpoint(["udpin:127.0.0.1:0?fast=1"], stepped_vehicle(), ParamStore())


def test_a_key_given_at_start_replaces_the_stored_one_and_the_timestamp_resumes(tmp_path):
    first = Signing(tmp_path / STORE_NAME, KEY, unix_time=lambda: EPOCH_UNIX + 1000.0)
    assert first.timestamp == ticks(EPOCH_UNIX + 1000.0)
    second = Signing(tmp_path / STORE_NAME, WRONG_KEY, unix_time=lambda: EPOCH_UNIX + 10.0)   # clock went back
    assert second.key == WRONG_KEY and second.timestamp == first.timestamp + 60 * 100_000
    assert Signing(tmp_path / STORE_NAME).key == WRONG_KEY
    assert os.stat(tmp_path / STORE_NAME).st_mode & 0o077 == 0


@pytest.mark.parametrize("command", [["sitl", "--speedup", "0", "--duration", "1", "--mavlink", "none"],
                                     ["run", "--ins", "none", "--can-interface", "virtual"]])
def test_a_missing_or_empty_key_file_is_refused_clearly(tmp_path, capsys, command):
    from marv_autopilot.cli import main

    (tmp_path / "empty.key").write_text("")
    for path, message in ((tmp_path / "nope.key", "nope.key"), (tmp_path / "empty.key", "empty signing key")):
        assert main([*command, "--signing-key", str(path)]) == 2
        err = capsys.readouterr().err
        assert "--signing-key" in err and message in err


def test_a_sitl_run_with_a_key_file_counts_what_it_rejected_in_its_signal_log(tmp_path):
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
    from marv_autopilot.files.signals import read_signal_log

    (tmp_path / "key").write_text(KEY.hex())
    port = free_udp_port()
    sitl = Sitl(SitlOptions(speedup=0, duration=2.0, log_dir=str(tmp_path / "log"), signing_key=str(tmp_path / "key"),
                            mavlink=[f"udpin:127.0.0.1:{port}"]))
    attacker = Station(port, sysid=250)
    try:
        for _ in range(5):
            attacker.param_set(b"WP_SPEED", 7.0)   # waiting on the socket when the run starts
        time.sleep(0.05)
        sitl.run()
    finally:
        sitl.close(), attacker.close()
    signals = read_signal_log(sitl.log_dir / "signals.csv")   # the run's own folder inside --log
    assert signals["mavlink_rejected"][-1] == 5
    assert sitl.params["WP_SPEED"] == 5.0


def test_streams_silent_past_the_window_are_forgotten_when_the_table_is_full_and_still_refused(tmp_path):
    from mavlink.links import open_link
    from mavlink.signing import MAX_STREAMS

    clock = [EPOCH_UNIX + 1000.0]
    signing = Signing(tmp_path / STORE_NAME, KEY, unix_time=lambda: clock[0])
    link = open_link("udpin:127.0.0.1:0", 1, 1, signing)
    enc = mav.MAVLink(None, 0, 190)
    enc.signing.secret_key, enc.signing.sign_outgoing = KEY, True

    def frame_from(sysid: int):
        enc.srcSystem, enc.signing.timestamp = sysid, max(enc.signing.timestamp, ticks(clock[0]))
        return mav.MAVLink(None).parse_buffer(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc))[0]

    try:
        assert all(signing.accept(link, frame_from(s)) for s in range(1, MAX_STREAMS + 1))
        recorded = frame_from(1)
        assert signing.accept(link, recorded)
        assert not signing.accept(link, frame_from(200))      # full: a new stream waits ...
        clock[0] += 61.0                                      # ... until the others are a minute silent
        assert signing.accept(link, frame_from(200))
        assert len(signing.streams) == 1
        assert not signing.accept(link, recorded)             # forgotten, and still refused
        assert (link.stats.replayed, link.stats.bad_signature) == (2, 0)
    finally:
        link.close()


def test_every_packet_on_every_kind_of_link_is_signed_once_a_key_is_set(tmp_path):
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    boat = Boat(tmp_path, ("udpin:127.0.0.1:0", "tcpin:127.0.0.1:0", f"udpout:127.0.0.1:{listener.getsockname()[1]}"),
                key=KEY)
    gcs = Station(boat.port(0), key=KEY)
    tcp = socket.create_connection(("127.0.0.1", boat.port(1)))
    tcp.settimeout(2.0)
    try:
        gcs.heartbeat()
        boat.pump(1.5)
        parser = mav.MAVLink(None)
        on_tcp = [m.get_msgbuf() for m in parser.parse_buffer(tcp.recv(65535)) or []]
        on_udpout = [listener.recv(65535) for _ in range(3)]
        for frames in (gcs.frames(), on_tcp, on_udpout):
            assert frames and all(split_signature(f) is not None for f in frames)
        link_ids = {split_signature(f)[0] for f in on_tcp} | {split_signature(f)[0] for f in on_udpout}
        assert link_ids == {1, 2}                      # each link signs with its own link id
    finally:
        gcs.close(), tcp.close(), listener.close(), boat.close()
