"""An independent implementation of the link protocol (docs/link-protocol.md)
in Python, for the tests: frames built with struct and CRC-16/CCITT-FALSE
from binascii, never from the C codec under test."""

from __future__ import annotations

import binascii
import os
import select
import struct
import termios
import time
import tty
from typing import Callable, Dict, List, Optional, Tuple

SYNC, VERSION = 0xA5, 1
HELLO, CMD, IDENT, SAMPLE = 0x01, 0x02, 0x81, 0x82
ENABLE, VOLTAGE, CLEAR = 1, 2, 4
BOOT_SAFE, IDLE, ARMED, FAULT = 0, 1, 2, 3
F_WATCHDOG, F_ARM_LIMIT, F_CLAMPED, F_RESET, F_RX_ERROR, F_SEQ_GAP, F_REFUSED = (
    1, 2, 4, 8, 16, 32, 64,
)  # fmt: skip


def wait_for(pred: Callable[[], bool], timeout: float = 5.0) -> bool:
    """pred() within timeout (polled): for a state another process reaches;
    the bound is generous, the state is what is asserted."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.002)
    return pred()


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def frame(kind: int, seq: int, payload: bytes, version: int = VERSION) -> bytes:
    body = struct.pack("<BBBH", version, kind, len(payload), seq) + payload
    return bytes([SYNC]) + body + struct.pack("<H", crc16(body))


def hello(seq: int, watchdog_us: int = 0, period_us: int = 1000) -> bytes:
    return frame(HELLO, seq, struct.pack("<BBHI", VERSION, 0, period_us, watchdog_us))


def cmd(seq: int, tick: int, output: int, flags: int) -> bytes:
    return frame(CMD, seq, struct.pack("<IhBB", tick, output, flags, 0))


def parse(buf: bytearray) -> List[Tuple[int, int, bytes]]:
    """Complete good frames (kind, seq, payload) taken off the front of buf."""
    out = []
    while True:
        i = buf.find(bytes([SYNC]))
        if i < 0:
            buf.clear()
            return out
        del buf[:i]
        if len(buf) < 4:
            return out
        n = buf[3]
        if len(buf) < 8 + n:
            return out
        body = bytes(buf[1 : 6 + n])
        (want,) = struct.unpack_from("<H", buf, 6 + n)
        if crc16(body) != want:
            del buf[:1]
            continue
        out.append((buf[2], struct.unpack_from("<H", buf, 4)[0], bytes(buf[6 : 6 + n])))
        del buf[: 8 + n]


def sample(p: bytes) -> Dict[str, int]:
    t, c0, c1, tick, applied, state, faults = struct.unpack("<IiiIhBB", p)
    return dict(t_us=t, count=(c0, c1), tick=tick, applied=applied, state=state, faults=faults)


def ident(p: bytes) -> Dict[str, object]:
    v, ma, mi, pa = p[0], p[1], p[2], p[3]
    board = p[4:20].rstrip(b"\0").decode()
    serial, c0, c1 = struct.unpack_from("<III", p, 20)
    lsb, omax, arm = struct.unpack_from("<fff", p, 32)
    (wd,) = struct.unpack_from("<I", p, 44)
    return dict(version=v, fw=(ma, mi, pa), board=board, serial=serial, cpr=(c0, c1),
                lsb=lsb, output_max=omax, arm_limit=arm, watchdog_us=wd, kind=p[48])  # fmt: skip


class Client:
    """The host's end of a pty link, spoken by hand."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd, termios.TCSANOW)
        self.buf = bytearray()
        self.seq = 0

    def close(self) -> None:
        os.close(self.fd)

    def send(self, data: bytes) -> None:
        os.write(self.fd, data)

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq & 0xFFFF

    def recv(self, kind: int, timeout: float = 2.0) -> Optional[Tuple[int, bytes]]:
        end = time.monotonic() + timeout
        while True:
            for k, seq, p in parse(self.buf):
                if k == kind:
                    return seq, p
            left = end - time.monotonic()
            if left <= 0:
                return None
            r, _, _ = select.select([self.fd], [], [], left)
            if r:
                try:
                    self.buf += os.read(self.fd, 4096)
                except OSError:
                    return None

    def hello(self, watchdog_us: int = 0) -> Dict[str, object]:
        self.send(hello(self.next_seq(), watchdog_us))
        got = self.recv(IDENT)
        assert got is not None, "no IDENT"
        return ident(got[1])

    def command(self, tick: int, output: int, flags: int) -> Optional[Dict[str, int]]:
        self.send(cmd(self.next_seq(), tick, output, flags))
        got = self.recv(SAMPLE)
        return None if got is None else sample(got[1])
