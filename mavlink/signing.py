"""MAVLink 2 signing, as ArduPilot and QGroundControl do it: one secret key for the vehicle; what passes
unsigned, the streams and where the key is kept are in docs/signing.md.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from marv_autopilot.files.storage import atomic_write_text
from mavlink.core import Out, Sender, statustext
from mavlink.dialect import mav

if TYPE_CHECKING:
    from marv_autopilot.core.params import ParamStore
    from mavlink.links import Link

EPOCH_UNIX = 1420070400            # 2015-01-01: the signing timestamp's origin
TICKS_PER_S = 100_000              # the timestamp counts 10 microsecond ticks
SIGNATURE_LEN = 13                 # link id, 48-bit timestamp, 48-bit signature
NEW_STREAM_WINDOW = 60 * TICKS_PER_S   # a new stream may start at most a minute behind our time
RESTART_MARGIN = 60 * TICKS_PER_S      # added to the saved timestamp at start (saved every 30 s)
SAVE_PERIOD_S = 30.0
REPORT_PERIOD_S = 5.0              # at most one STATUSTEXT about rejected packets per link
MAX_STREAMS = 64                   # streams remembered; only holders of the key can add one
STORE_NAME = "signing.json"
UNSIGNED_MESSAGES = frozenset({mav.MAVLINK_MSG_ID_RADIO_STATUS, mav.MAVLINK_MSG_ID_RADIO})

Stream = tuple[int, int, int]      # (link id, system id, component id)


class SigningError(ValueError):
    """A key file or signing store that cannot be used; the message says which and why."""


def read_key_file(path: str | Path) -> bytes:
    """A key file: 64 hex characters, 32 raw bytes, or a passphrase (SHA-256 of it, as MAVProxy)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise SigningError(f"{path}: {exc.strerror or exc}") from None
    text = raw.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode())
        except (ValueError, UnicodeDecodeError):
            pass
    if len(raw) == 32:
        return raw
    if not text:
        raise SigningError(f"{path}: empty signing key file")
    return hashlib.sha256(text).digest()


def ticks(unix_time: float) -> int:
    """A Unix time as a signing timestamp."""
    return max(0, int((unix_time - EPOCH_UNIX) * TICKS_PER_S))


def split_signature(frame: bytes) -> tuple[int, int] | None:
    """(link id, timestamp) of a signed MAVLink 2 frame, None if it carries no signature."""
    if len(frame) < 12 + SIGNATURE_LEN or frame[0] != mav.PROTOCOL_MARKER_V2 \
            or not frame[2] & mav.MAVLINK_IFLAG_SIGNED:
        return None
    return frame[-SIGNATURE_LEN], int.from_bytes(frame[-12:-6], "little")


def signature_matches(key: bytes, frame: bytes) -> bool:
    """The first 48 bits of SHA-256(key, frame up to the signature) are the frame's signature."""
    expected = hashlib.sha256(key + bytes(frame[:-6])).digest()[:6]
    return hmac.compare_digest(expected, bytes(frame[-6:]))


class Signing:
    """The vehicle's signing state, shared by all its links.

    ``path`` is the store (None: in memory only, as without ``--state-dir``); ``key`` is the one
    given at start, which replaces a stored one; ``params`` supplies MARV_SIGN_REQ.
    """

    def __init__(self, path: Path | None = None, key: bytes | None = None, params: "ParamStore | None" = None,
                 unix_time: Callable[[], float] = time.time) -> None:
        if key is not None and len(key) != 32:
            raise SigningError(f"a signing key is 32 bytes, not {len(key)}")
        self.path = path
        self.params = params
        self._unix_time = unix_time
        self.key: bytes | None = None
        self.timestamp = 0
        self.streams: dict[Stream, int] = {}
        stored = self._load()
        if stored is not None:
            self.key, saved, self.streams = stored
            self.timestamp = saved + RESTART_MARGIN
        if key is not None and key != self.key:
            self.key, self.streams = key, {}
        self.timestamp = max(self.timestamp, self.wall_ticks())
        self._saved: tuple | None = None
        if self.path is not None and (stored is not None or self.key is not None):
            self.save()   # the margin is spent at once: a second restart starts later still

    # --- state ------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.key is not None

    def wall_ticks(self) -> int:
        return ticks(self._unix_time())

    def required(self) -> bool:
        """Whether unsigned packets are refused (MARV_SIGN_REQ, 1 unless set otherwise)."""
        return self.params is None or self.params.get_int("MARV_SIGN_REQ") != 0

    def set_key(self, key: bytes, initial_timestamp: int) -> None:
        """A new key (SETUP_SIGNING): stored first, so a key that cannot be kept is never used. The
        same key again keeps its streams (what was heard under it stays a replay)."""
        timestamp = max(self.timestamp, int(initial_timestamp), self.wall_ticks())
        streams = self.streams if key == self.key else {}
        self._store(key, timestamp, streams)
        self.key, self.timestamp, self.streams = key, timestamp, streams

    def disable(self) -> None:
        """Signing off (the all-zero key); the timestamp is kept so a later key resumes after it."""
        self._store(None, self.timestamp, {})
        self.key, self.streams = None, {}

    # --- packets ------------------------------------------------------------------------------
    def prepare(self, encoder: Any, link_id: int) -> None:
        """Make ``encoder`` sign its next packet with a timestamp newer than any used before."""
        state = encoder.signing
        if self.key is None:
            state.sign_outgoing = False
            return
        self.timestamp = max(self.timestamp + 1, self.wall_ticks())
        state.secret_key, state.link_id, state.timestamp = self.key, link_id, self.timestamp
        state.sign_outgoing = True

    def accept(self, link: "Link", msg: Any) -> bool:
        """Whether ``msg``, heard on ``link``, may be acted on; a refusal is counted on the link."""
        if self.key is None or link.unsigned_ok:
            return True
        frame = msg.get_msgbuf()
        signature = split_signature(frame)
        if signature is None:
            if msg.get_msgId() in UNSIGNED_MESSAGES or not self.required():
                return True
            link.stats.unsigned += 1
            return False
        if not signature_matches(self.key, frame):
            link.stats.bad_signature += 1
            return False
        if not self._fresh((signature[0], msg.get_srcSystem(), msg.get_srcComponent()), signature[1]):
            link.stats.replayed += 1
            return False
        return True

    def _fresh(self, stream: Stream, timestamp: int) -> bool:
        last = self.streams.get(stream)
        if last is None:
            # "now" is the clock or the latest time heard, not our own timestamp: after a restart
            # that runs a minute ahead (the margin) and would refuse every station a while
            now = max(self.wall_ticks(), max(self.streams.values(), default=0))
            if timestamp + NEW_STREAM_WINDOW < now:
                return False   # a new stream that starts in the past: a recording
            if len(self.streams) >= MAX_STREAMS:
                self._forget_stale(now)
                if len(self.streams) >= MAX_STREAMS:
                    return False
        elif timestamp <= last:
            return False
        self.streams[stream] = timestamp
        if timestamp > self.timestamp:
            self.timestamp = timestamp   # as the C library: never sign with an older time than heard
        return True

    def _forget_stale(self, now: int) -> None:
        """When the table is full: drop streams silent for longer than the new-stream window (their
        old packets are refused as a new stream that starts in the past). Only then: a station that
        was quiet keeps its stream and its lagging timestamp is still accepted."""
        self.streams = {s: ts for s, ts in self.streams.items() if ts + NEW_STREAM_WINDOW >= now}

    # --- store --------------------------------------------------------------------------------
    def save(self) -> None:
        """Store the key, timestamp and streams (if there is a store and anything changed)."""
        state = (self.key, self.timestamp, tuple(sorted(self.streams.items())))
        if self.path is not None and state != self._saved:
            self._store(self.key, self.timestamp, self.streams)

    def _store(self, key: bytes | None, timestamp: int, streams: dict[Stream, int]) -> None:
        if self.path is None:
            return
        data = {"key": key.hex() if key is not None else None, "timestamp": timestamp,
                "streams": [[*s, ts] for s, ts in sorted(streams.items())]}
        atomic_write_text(self.path, json.dumps(data) + "\n", mode=0o600)   # the key: for the owner only
        self._saved = (key, timestamp, tuple(sorted(streams.items())))

    def _load(self) -> tuple[bytes | None, int, dict[Stream, int]] | None:
        if self.path is None or not self.path.exists():
            return None
        try:
            data = json.loads(self.path.read_text())
            key = bytes.fromhex(data["key"]) if data["key"] is not None else None
            timestamp = int(data["timestamp"])
            streams = {(int(a), int(b), int(c)): int(ts) for a, b, c, ts in data["streams"]}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SigningError(f"{self.path}: unreadable signing store ({exc}); "
                               "restore it or delete it and set the key again") from None
        if key is not None and len(key) != 32:
            raise SigningError(f"{self.path}: the stored key is not 32 bytes")
        return key, timestamp, streams


class SigningService:
    """SETUP_SIGNING, the periodic save and the reports of what was rejected on each link."""

    def __init__(self, signing: Signing, links: list["Link"], is_armed: Callable[[], bool],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.signing = signing
        self.links = links
        self.is_armed = is_armed
        self.clock = clock
        self._next_save = clock() + SAVE_PERIOD_S
        self._reported: dict[int, int] = {}         # link index -> rejections already reported
        self._next_report: dict[int, float] = {}

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        """SETUP_SIGNING: set the key, or switch signing off with an all-zero key and timestamp 0."""
        key, timestamp = bytes(msg.secret_key), int(msg.initial_timestamp)
        if self.is_armed():
            return self._say("Signing: not changed while armed", mav.MAV_SEVERITY_WARNING)
        try:
            if not any(key):
                if timestamp != 0:
                    return self._say("Signing: refused an all-zero key", mav.MAV_SEVERITY_WARNING)
                self.signing.disable()
                return self._say("Signing disabled")
            self.signing.set_key(key, timestamp)
        except OSError as exc:
            return self._say(f"Signing: key not stored ({exc.strerror or exc}); unchanged", mav.MAV_SEVERITY_ERROR)
        stored = "" if self.signing.path is not None else " (not stored: no state dir)"
        return self._say(f"Signing key set{stored}")

    def tick(self, t: float) -> list[Out]:
        if not self.signing.active:
            return []   # nothing is rejected and nothing changes without a key: the usual idle tick
        now = self.clock()
        out: list[Out] = []
        if now >= self._next_save:
            self._next_save = now + SAVE_PERIOD_S
            try:
                self.signing.save()
            except OSError as exc:
                out += self._say(f"Signing: timestamp not stored ({exc.strerror or exc})", mav.MAV_SEVERITY_WARNING)
        for i, link in enumerate(self.links):
            s = link.stats
            total = s.unsigned + s.bad_signature + s.replayed
            if total > self._reported.get(i, 0) and now >= self._next_report.get(i, float("-inf")):
                self._reported[i] = total
                self._next_report[i] = now + REPORT_PERIOD_S
                out += self._say(f"Link {i} rejected {s.unsigned} unsigned, {s.bad_signature} bad sig, "
                                 f"{s.replayed} replayed", mav.MAV_SEVERITY_WARNING)
        return out

    def close(self) -> None:
        try:
            self.signing.save()
        except OSError:
            pass   # stopping anyway; the next start adds its margin to the last saved time

    @staticmethod
    def _say(text: str, severity: int = mav.MAV_SEVERITY_INFO) -> list[Out]:
        """To every link: a key change or an attack on one link concerns every station."""
        return [Out(m) for m in statustext(text, severity)]
