#!/usr/bin/env python3
"""Signing set up by SETUP_SIGNING that must survive a bridge restart (run by tests/security.rs).

    setup  sends SETUP_SIGNING with --key-hex, then signs everything and accepts nothing
           unsigned; a signed mode change must be acknowledged.
    check  (after the restart, a new connection) verifies that the vehicle signs with the key,
           that an unsigned arm command is not obeyed (no ACK, still disarmed) and that the same
           command signed arms.

    python3 tests/python/signing_restart.py setup --connect udpout:127.0.0.1:14551 --key-hex <64 hex>
"""
import argparse
import os
import sys
import time

# MAVLink 2 from the first packet (see signing_goto.py: a later switch drops the signing).
os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
ARM = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def heartbeat(m):
    m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                         0, 0, 0)


def wait(m, kind, timeout, cond=lambda _m: True):
    """The next `kind` message from the vehicle (system 1) meeting `cond`, or exit."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = m.recv_match(type=kind, blocking=True, timeout=1)
        if msg is not None and msg.get_srcSystem() == 1 and cond(msg):
            return msg
        heartbeat(m)
    raise SystemExit(f"FAIL: no {kind} within {timeout} s")


def command(m, cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(1, 1, cmd, 0, *p)


def ack(m, cmd, timeout=5.0):
    return wait(m, "COMMAND_ACK", timeout, lambda a: a.command == cmd).result


def setup(m, key):
    heartbeat(m)  # udpout: the vehicle learns where we are from our first packet
    wait(m, "HEARTBEAT", 20)
    stamp = int((time.time() - 1420070400) * 100000)
    m.mav.setup_signing_send(1, 1, key, stamp)
    m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _mav, _id: False)
    # Only signed frames pass now: a heartbeat is one the vehicle signed with our key.
    wait(m, "HEARTBEAT", 10)
    command(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 19)  # MANUAL
    result = ack(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE)
    if result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        raise SystemExit(f"FAIL: signed mode change answered {result}")
    print("signed command accepted")


def check(m, key):
    # Verify what arrives with the key, but send unsigned for now.
    m.setup_signing(key, sign_outgoing=False, allow_unsigned_callback=lambda _mav, _id: False)
    heartbeat(m)
    hb = wait(m, "HEARTBEAT", 20)
    print("vehicle signs with the saved key")
    if hb.base_mode & ARMED:
        raise SystemExit("FAIL: armed after the restart")
    wait(m, "LOCAL_POSITION_NED", 10)  # fresh state: an arm would be obeyed if admitted
    command(m, ARM, 1)
    deadline = time.time() + 3
    while time.time() < deadline:
        msg = m.recv_match(type=["COMMAND_ACK", "HEARTBEAT"], blocking=True, timeout=1)
        if msg is None or msg.get_srcSystem() != 1:
            continue
        if msg.get_type() == "COMMAND_ACK" and msg.command == ARM:
            raise SystemExit(f"FAIL: unsigned arm answered {msg.result}")
        if msg.get_type() == "HEARTBEAT" and msg.base_mode & ARMED:
            raise SystemExit("FAIL: an unsigned arm armed the vehicle")
    print("unsigned arm ignored")
    m.mav.signing.sign_outgoing = True
    command(m, ARM, 1)
    result = ack(m, ARM)
    if result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        raise SystemExit(f"FAIL: signed arm answered {result}")
    wait(m, "HEARTBEAT", 5, lambda h: h.base_mode & ARMED)
    print("signed arm accepted")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("phase", choices=["setup", "check"])
    ap.add_argument("--connect", required=True)
    ap.add_argument("--key-hex", required=True)
    args = ap.parse_args()
    key = bytes.fromhex(args.key_hex)
    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190,
                                   dialect="common")
    {"setup": setup, "check": check}[args.phase](m, key)
    print(f"PASS {args.phase}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
