"""Dynamixel Protocol 2.0 framing, written from the protocol description (not from the SDK), so
the bus emulator is an independent check of the SDK path.

Packet: FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAMS (byte-stuffed) | CRC_L CRC_H, where LEN
counts INST + PARAMS + CRC and the CRC-16 (poly 0x8005, init 0, MSB first) covers everything
before it. Stuffing: after any FF FF FD inside INST/PARAMS an extra FD is inserted.
"""

from __future__ import annotations

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
PING, READ, WRITE, REBOOT, SYNC_READ, SYNC_WRITE, STATUS = 0x01, 0x02, 0x03, 0x08, 0x82, 0x83, 0x55
MODEL_NUMBER_XL430 = 1060
WATCHDOG_UNIT_S = 0.02
WATCHDOG_FIRED = 0xFF
BROADCAST_ID = 0xFE
ERR_ALERT = 0x80  # status error byte: the servo has a hardware error (see address 70)

# Control table of the XL430 family (addresses used by the runtime).
ADDR_MODEL_NUMBER = 0  # 2 bytes; the XL430-W250 is 1060
ADDR_RETURN_DELAY_TIME = 9  # 1 byte, 2 us units; 0: reply at once
ADDR_OPERATING_MODE = 11
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR = 70  # bits: 0 input voltage, 2 overheating, 3 encoder, 4 electrical shock, 5 overload
ADDR_BUS_WATCHDOG = 98  # 1 byte, 20 ms units, 0: off; the servo writes 0xFF (-1) when it fires
ADDR_PRESENT_INPUT_VOLTAGE = 144  # 2 bytes, 0.1 V units
ADDR_PRESENT_TEMPERATURE = 146  # 1 byte, deg C
ADDR_PROFILE_VELOCITY = 112
ADDR_GOAL_POSITION = 116
ADDR_PRESENT_VELOCITY = 128
ADDR_PRESENT_POSITION = 132
POSITION_MODE = 3


def crc16(data: bytes) -> int:
  crc = 0
  for byte in data:
    crc ^= byte << 8
    for _ in range(8):
      crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
      crc &= 0xFFFF
  return crc


def stuff(payload: bytes) -> bytes:
  out = bytearray()
  for b in payload:
    out.append(b)
    if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
      out.append(0xFD)
  return bytes(out)


def unstuff(payload: bytes) -> bytes:
  out = bytearray()
  i = 0
  while i < len(payload):
    out.append(payload[i])
    if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(payload) and payload[i + 1] == 0xFD:
      i += 1  # drop the stuffed FD
    i += 1
  return bytes(out)


def build(dxl_id: int, inst: int, params: bytes = b"") -> bytes:
  body = stuff(bytes([inst]) + params)
  length = len(body) + 2
  packet = HEADER + bytes([dxl_id, length & 0xFF, length >> 8]) + body
  crc = crc16(packet)
  return packet + bytes([crc & 0xFF, crc >> 8])


def status(dxl_id: int, error: int = 0, params: bytes = b"") -> bytes:
  return build(dxl_id, STATUS, bytes([error]) + params)


def parse(buffer: bytearray):
  """(packet dict or None, bytes consumed). Resyncs past garbage; a bad CRC yields
  {'crc_ok': False}."""
  start = buffer.find(HEADER)
  if start < 0:
    return None, max(0, len(buffer) - 3)
  if len(buffer) < start + 7:
    return None, start
  length = buffer[start + 5] | (buffer[start + 6] << 8)
  end = start + 7 + length
  if len(buffer) < end:
    return None, start
  raw = bytes(buffer[start:end])
  crc_ok = crc16(raw[:-2]) == (raw[-2] | (raw[-1] << 8))
  body = unstuff(raw[7:-2])
  return {"id": raw[4], "inst": body[0] if body else None, "params": body[1:], "crc_ok": crc_ok}, end
