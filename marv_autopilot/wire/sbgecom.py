"""sbgECom, the SBG Ellipse's binary protocol: frame parser and frame generator, bytes in/bytes out.

The boat's driver and the SITL's INS simulator both go through this module, so the simulator
exercises the very parser the boat runs. Layouts, ids and the CRC are those of sbgECom 1.11
(SBG's sbgECom reference); payloads longer than the 1.11 size are accepted (newer
firmware appends fields) and unknown ids are handed on as :class:`UnknownFrame`.

The CRC is CRC-16/KERMIT. It is computed with the C-speed ``binascii.crc_hqx`` (CRC-16/XMODEM)
on bit-reversed bytes, because a reflected CRC with zero init equals the bit-reversed
unreflected CRC of the bit-reversed input; a per-byte Python loop would cap the SITL speed.
"""

from __future__ import annotations

import binascii
import functools
import struct
from dataclasses import dataclass
from typing import ClassVar, Union

SYNC = b"\xff\x5a"
ETX = 0x33
MAX_PAYLOAD = 4086
HEADER_LEN = 6  # sync (2), id, class, length (2)
OVERHEAD = 9    # header, CRC (2), ETX

CLASS_LOG_ECOM_0 = 0x00
CLASS_CMD_0 = 0x10

# EKF solution status word (EKF_EULER, EKF_QUAT, EKF_NAV), §3.6
EKF_MODE_MASK = 0x0F
MODE_UNINITIALIZED, MODE_VERTICAL_GYRO, MODE_AHRS, MODE_NAV_VELOCITY, MODE_NAV_POSITION = range(5)
EKF_ATTITUDE_VALID = 1 << 4
EKF_HEADING_VALID = 1 << 5
EKF_VELOCITY_VALID = 1 << 6
EKF_POSITION_VALID = 1 << 7
EKF_VERT_REF_USED = 1 << 8
EKF_MAG_REF_USED = 1 << 9
EKF_GPS1_VEL_USED = 1 << 10
EKF_GPS1_POS_USED = 1 << 11
EKF_GPS1_HDT_USED = 1 << 13
EKF_GPS2_VEL_USED = 1 << 14
EKF_GPS2_POS_USED = 1 << 15
EKF_GPS2_HDT_USED = 1 << 17
EKF_ALIGN_VALID = 1 << 27
EKF_GNSS_AIDING = EKF_GPS1_VEL_USED | EKF_GPS1_POS_USED | EKF_GPS2_VEL_USED | EKF_GPS2_POS_USED

# STATUS aiding word, §3.1
AIDING_GPS1_POS = 1 << 0
AIDING_GPS1_VEL = 1 << 1
AIDING_GPS1_HDT = 1 << 2
AIDING_GPS1_UTC = 1 << 3

# GNSS solution status (low 6 bits) and position type (bits 6-11), §3.11
GNSS_SOL_COMPUTED = 0
GNSS_POS_TYPE_NAMES = ("NO_SOLUTION", "UNKNOWN_TYPE", "SINGLE", "PSRDIFF", "SBAS", "OMNISTAR",
                       "RTK_FLOAT", "RTK_INT", "PPP_FLOAT", "PPP_INT", "FIXED")


def solution_mode(status: int) -> int:
    return status & EKF_MODE_MASK


def hvp(status: int) -> int:
    """The operator panel's "INS (HVP)" sum: 100 heading + 10 velocity + 1 position valid."""
    return (100 * bool(status & EKF_HEADING_VALID) + 10 * bool(status & EKF_VELOCITY_VALID)
            + bool(status & EKF_POSITION_VALID))


# --- CRC-16/KERMIT ------------------------------------------------------------------------
_REVERSE8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/KERMIT (poly 0x1021 reflected, init 0) as sbgECom uses it; "123456789" -> 0x2189."""
    if isinstance(data, memoryview):
        data = bytes(data)   # bytes and bytearray translate without a copy first
    c = binascii.crc_hqx(data.translate(_REVERSE8), 0)
    return (_REVERSE8[c & 0xFF] << 8) | _REVERSE8[c >> 8]


# --- logs ---------------------------------------------------------------------------------
# Slotted dataclasses; nothing changes a log after it is decoded.
Vec3 = tuple[float, float, float]


@dataclass(slots=True)
class Status:
    """SBG_ECOM_LOG_STATUS (0x00/1): power, communication and aiding health words."""

    MSG_ID: ClassVar[int] = 1
    FMT: ClassVar[struct.Struct] = struct.Struct("<IHHIIIHI")
    MIN_LEN: ClassVar[int] = 22
    time_us: int
    general_status: int
    com_status: int
    aiding_status: int
    uptime_s: int = 0
    com_status2: int = 0

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.general_status, self.com_status2, self.com_status,
                             self.aiding_status, 0, 0, self.uptime_s)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "Status":
        if len(p) < cls.FMT.size:  # 22-byte payloads from protocol < 1.7 carry no uptime
            p = bytes(p[:22]) + b"\x00" * 4
        ts, gen, com2, com, aid, _r2, _r3, up = cls.FMT.unpack_from(p)
        return cls(ts, gen, com, aid, up, com2)


@dataclass(slots=True)
class UtcTime:
    """SBG_ECOM_LOG_UTC_TIME (0x00/2): GNSS date and time with the clock/UTC status word."""

    MSG_ID: ClassVar[int] = 2
    FMT: ClassVar[struct.Struct] = struct.Struct("<IHHbbbbbiI")
    MIN_LEN: ClassVar[int] = 21
    time_us: int
    status: int
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    nanosecond: int
    gps_tow_ms: int

    @property
    def clock_state(self) -> int:
        """0 ERROR, 1 FREE_RUNNING, 2 STEERING, 3 VALID."""
        return (self.status >> 1) & 0xF

    @property
    def utc_sync(self) -> bool:
        return bool(self.status & (1 << 5))

    @property
    def utc_status(self) -> int:
        """0 INVALID, 1 NO_LEAP_SEC, 2 VALID."""
        return (self.status >> 6) & 0xF

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.status, self.year, self.month, self.day, self.hour,
                             self.minute, self.second, self.nanosecond, self.gps_tow_ms)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "UtcTime":
        return cls(*cls.FMT.unpack_from(p))


@dataclass(slots=True)
class ImuData:
    """SBG_ECOM_LOG_IMU_DATA (0x00/3): calibrated body-frame specific force and rates (X fwd, Y right, Z down)."""

    MSG_ID: ClassVar[int] = 3
    FMT: ClassVar[struct.Struct] = struct.Struct("<IH3f3ff3f3f")
    MIN_LEN: ClassVar[int] = 58
    time_us: int
    status: int
    accel: Vec3
    gyro: Vec3
    temperature: float
    delta_velocity: Vec3
    delta_angle: Vec3

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.status, *self.accel, *self.gyro, self.temperature,
                             *self.delta_velocity, *self.delta_angle)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "ImuData":
        f = cls.FMT.unpack_from(p)
        return cls(f[0], f[1], f[2:5], f[5:8], f[8], f[9:12], f[12:15])


@dataclass(slots=True)
class EkfEuler:
    """SBG_ECOM_LOG_EKF_EULER (0x00/6): roll, pitch, yaw (NED heading) and their 1-sigma, in rad."""

    MSG_ID: ClassVar[int] = 6
    FMT: ClassVar[struct.Struct] = struct.Struct("<I3f3fI")
    MIN_LEN: ClassVar[int] = 32
    time_us: int
    roll: float
    pitch: float
    yaw: float
    roll_std: float
    pitch_std: float
    yaw_std: float
    status: int

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.roll, self.pitch, self.yaw, self.roll_std,
                             self.pitch_std, self.yaw_std, self.status)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "EkfEuler":
        return cls(*cls.FMT.unpack_from(p))


@dataclass(slots=True)
class EkfNav:
    """SBG_ECOM_LOG_EKF_NAV (0x00/8): NED velocity, WGS84 position (MSL altitude), 1-sigma, status."""

    MSG_ID: ClassVar[int] = 8
    FMT: ClassVar[struct.Struct] = struct.Struct("<I3f3f3df3fI")
    MIN_LEN: ClassVar[int] = 72
    time_us: int
    velocity: Vec3
    velocity_std: Vec3
    lat: float
    lon: float
    alt: float
    undulation: float
    position_std: Vec3
    status: int

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, *self.velocity, *self.velocity_std, self.lat, self.lon,
                             self.alt, self.undulation, *self.position_std, self.status)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "EkfNav":
        f = cls.FMT.unpack_from(p)
        return cls(f[0], f[1:4], f[4:7], f[7], f[8], f[9], f[10], f[11:14], f[14])


@dataclass(slots=True)
class Gps1Vel:
    """SBG_ECOM_LOG_GPS1_VEL (0x00/13): the receiver's own NED velocity, before any INS fusion."""

    MSG_ID: ClassVar[int] = 13
    FMT: ClassVar[struct.Struct] = struct.Struct("<III3f3fff")
    MIN_LEN: ClassVar[int] = 44
    time_us: int
    status: int
    tow_ms: int
    velocity: Vec3
    velocity_acc: Vec3
    course_deg: float
    course_acc_deg: float

    @property
    def valid(self) -> bool:
        return (self.status & 0x3F) == GNSS_SOL_COMPUTED and ((self.status >> 6) & 0x3F) >= 2

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.status, self.tow_ms, *self.velocity,
                             *self.velocity_acc, self.course_deg, self.course_acc_deg)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "Gps1Vel":
        f = cls.FMT.unpack_from(p)
        return cls(f[0], f[1], f[2], f[3:6], f[6:9], f[9], f[10])


@dataclass(slots=True)
class Gps1Pos:
    """SBG_ECOM_LOG_GPS1_POS (0x00/14): the receiver's own fix at the primary antenna."""

    MSG_ID: ClassVar[int] = 14
    FMT: ClassVar[struct.Struct] = struct.Struct("<IIIdddf3fBHH")
    MIN_LEN: ClassVar[int] = 52
    time_us: int
    status: int
    tow_ms: int
    lat: float
    lon: float
    alt: float
    undulation: float
    position_acc: Vec3
    num_sv: int = 0
    base_station_id: int = 0xFFFF
    differential_age: int = 0xFFFF

    @property
    def position_type(self) -> int:
        return (self.status >> 6) & 0x3F

    @property
    def valid(self) -> bool:
        return (self.status & 0x3F) == GNSS_SOL_COMPUTED and self.position_type >= 2

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.status, self.tow_ms, self.lat, self.lon, self.alt,
                             self.undulation, *self.position_acc, self.num_sv, self.base_station_id,
                             self.differential_age)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "Gps1Pos":
        if len(p) < cls.FMT.size:  # pre-1.4 payload: no satellite count or differential info
            p = bytes(p[:52]) + b"\x00\xff\xff\xff\xff"
        f = cls.FMT.unpack_from(p)
        return cls(f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7:10], f[10], f[11], f[12])


@dataclass(slots=True)
class Gps1Hdt:
    """SBG_ECOM_LOG_GPS1_HDT (0x00/15): dual-antenna true heading in degrees (0..360)."""

    MSG_ID: ClassVar[int] = 15
    FMT: ClassVar[struct.Struct] = struct.Struct("<IHIfffff")
    MIN_LEN: ClassVar[int] = 26
    time_us: int
    status: int
    tow_ms: int
    heading_deg: float
    heading_acc_deg: float
    pitch_deg: float
    pitch_acc_deg: float
    baseline_m: float = 0.0

    @property
    def valid(self) -> bool:
        return (self.status & 0x3F) == GNSS_SOL_COMPUTED

    def pack(self) -> bytes:
        return self.FMT.pack(self.time_us, self.status, self.tow_ms, self.heading_deg,
                             self.heading_acc_deg, self.pitch_deg, self.pitch_acc_deg, self.baseline_m)

    @classmethod
    def unpack(cls, p: bytes | memoryview) -> "Gps1Hdt":
        if len(p) < cls.FMT.size:
            p = bytes(p[:26]) + b"\x00" * 4
        return cls(*cls.FMT.unpack_from(p))


@dataclass(frozen=True, slots=True)
class UnknownFrame:
    """A well-formed frame this module does not decode (commands, ACKs, logs MARV leaves off)."""

    msg_class: int
    msg_id: int
    payload: bytes


Log = Union[Status, UtcTime, ImuData, EkfEuler, EkfNav, Gps1Vel, Gps1Pos, Gps1Hdt]
LOG_TYPES: dict[int, type] = {cls.MSG_ID: cls for cls in (Status, UtcTime, ImuData, EkfEuler, EkfNav,
                                                          Gps1Vel, Gps1Pos, Gps1Hdt)}


# --- generator ----------------------------------------------------------------------------
def encode_frame(msg_class: int, msg_id: int, payload: bytes) -> bytes:
    """One complete frame, sync to ETX."""
    if not 0 <= msg_class <= 0xFF or not 0 <= msg_id <= 0xFF:
        raise ValueError(f"class {msg_class} / id {msg_id} outside 0..255")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds the {MAX_PAYLOAD}-byte limit")
    body = struct.pack("<BBH", msg_id, msg_class, len(payload)) + payload
    return SYNC + body + struct.pack("<HB", crc16(body), ETX)


class LogPacker:
    """One log type's whole frame in one precompiled struct: ``pack(*fields)`` gives exactly the
    bytes of ``encode_log(cls(...))`` for the fields in payload order (vectors flattened).

    For a generator that sends the same logs 50 times a second (the SITL's INS), where building
    the dataclass and packing header, payload and trailer separately would cost more than the
    rest of the frame's life.
    """

    _TRAILER = struct.Struct("<HB")

    def __init__(self, log_type: type) -> None:
        payload = log_type.FMT
        head = SYNC + struct.pack("<BBH", log_type.MSG_ID, CLASS_LOG_ECOM_0, payload.size)
        # the header as one constant field bound in C: no argument list to build per frame
        self._pack_frame = functools.partial(struct.Struct("<6s" + payload.format.lstrip("<")).pack, head)

    def pack(self, *fields: float) -> bytes:
        frame = self._pack_frame(*fields)
        return frame + self._TRAILER.pack(crc16(frame[2:]), ETX)


def encode_log(log: Log | UnknownFrame) -> bytes:
    """The frame a device would send for ``log`` (struct.error if a field does not fit its type)."""
    if isinstance(log, UnknownFrame):
        return encode_frame(log.msg_class, log.msg_id, log.payload)
    return encode_frame(CLASS_LOG_ECOM_0, log.MSG_ID, log.pack())


def decode_payload(msg_class: int, msg_id: int, payload: bytes | memoryview) -> Log | UnknownFrame:
    """Typed log for a known class-0 id with a long enough payload, else :class:`UnknownFrame`
    (which keeps a copy of a view it is given)."""
    cls = LOG_TYPES.get(msg_id) if msg_class == CLASS_LOG_ECOM_0 else None
    if cls is None:
        return UnknownFrame(msg_class, msg_id, bytes(payload))
    if len(payload) < cls.MIN_LEN:
        raise ValueError(f"{cls.__name__}: payload of {len(payload)} bytes, need at least {cls.MIN_LEN}")
    return cls.unpack(payload)


# --- parser -------------------------------------------------------------------------------
_HEADER = struct.Struct("<BBH")   # id, class, payload length after the sync bytes


class SbgParser:
    """Stream parser: feed any chunking of the byte stream, get the complete logs back.

    Resynchronisation follows the safer newer-library rule: any rejected candidate (length too
    large, missing ETX, bad CRC, undecodable payload) drops only its two sync bytes, because
    ``FF 5A`` can occur inside a payload. Counters say what the line looked like.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0          # good frames decoded
        self.crc_errors = 0
        self.format_errors = 0   # good CRC but a payload too short for its log
        self.dropped_bytes = 0   # bytes that ended up in no good frame
        self.resyncs = 0         # rejected sync candidates

    @property
    def buffered(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes) -> list[Log | UnknownFrame]:
        buf = self._buf
        buf += data
        out: list[Log | UnknownFrame] = []
        pos = 0
        n = len(buf)
        # the logs are decoded from slices of one immutable copy of the buffer, and the CRC of
        # every candidate is taken on one bit-reversed copy of that (see crc16): a frame's slice
        # (a few dozen bytes) costs less than a memoryview onto it. Taken over the stored CRC
        # too, the CRC is zero exactly when it matches (the CRC of a message followed by its own
        # CRC, big-endian, is zero; the reversed stored bytes are the unreflected CRC big-endian).
        frozen_buf = bytes(buf)
        reversed_buf = frozen_buf.translate(_REVERSE8)
        while True:
            start = buf.find(SYNC, pos)
            if start < 0:
                keep = n - 1 if n > pos and buf[-1] == 0xFF else n
                self.dropped_bytes += keep - pos
                pos = keep
                break
            if start > pos:
                self.dropped_bytes += start - pos
            pos = start
            if n - pos < 8:
                break
            msg_id, msg_class, length = _HEADER.unpack_from(buf, pos + 2)
            if length > MAX_PAYLOAD:
                pos = self._reject(pos)
                continue
            end = pos + length + OVERHEAD
            if n < end:
                break
            if buf[end - 1] != ETX:
                pos = self._reject(pos)
                continue
            if binascii.crc_hqx(reversed_buf[pos + 2:end - 1], 0):
                self.crc_errors += 1
                pos = self._reject(pos)
                continue
            try:
                log = decode_payload(msg_class, msg_id, frozen_buf[pos + HEADER_LEN:end - 3])
            except ValueError:
                self.format_errors += 1
                pos = self._reject(pos)
                continue
            out.append(log)
            pos = end
        del buf[:pos]
        self.frames += len(out)
        return out

    def _reject(self, pos: int) -> int:
        self.resyncs += 1
        self.dropped_bytes += 2
        return pos + 2
