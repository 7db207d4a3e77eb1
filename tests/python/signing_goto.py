#!/usr/bin/env python3
"""Fly one target with pymavlink over a signed MAVLink 2 link (run by tests/security.rs).

Signs everything it sends with --key-hex and accepts nothing unsigned from the vehicle
(an allow_unsigned_callback that refuses, so pymavlink counts them), so the
flight only works if the vehicle verifies our signatures and signs its own frames. After
arriving, a second, unsigned connection sends a far target, which must be ignored.

    python3 tests/python/signing_goto.py --connect udpout:127.0.0.1:14551 --key-hex <64 hex>
"""
import argparse
import math
import os
import sys
import time

# MAVLink 2 from the first packet. Without it pymavlink starts in MAVLink 1 and, on the first
# MAVLink 2 packet it receives, switches by building a new parser object, which silently
# drops the signing set up on the old one (so it would then send unsigned).
os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

TARGET = (2.0, 1.0, 0.5)
FAR = (-4.0, 3.0, 1.5)
POS_YAW = 0x09F8


_last_beat = [0.0]


def heartbeat(m, force=True):
    """A GCS heartbeat (at most 1 Hz unless forced): the vehicle's GCS failsafe watches it."""
    if force or time.time() - _last_beat[0] >= 1.0:
        _last_beat[0] = time.time()
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                             0, 0, 0)


def send_target(m, xyz):
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, POS_YAW,
        xyz[0], xyz[1], xyz[2], 0, 0, 0, 0, 0, 0, 0.0, 0)


def wait_position(m, xyz, tol, timeout):
    deadline = time.time() + timeout
    last = None
    while time.time() < deadline:
        heartbeat(m, force=False)
        msg = m.recv_match(type=["LOCAL_POSITION_NED", "STATUSTEXT"], blocking=True, timeout=1)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            print(f"vehicle: {msg.text}")
            continue
        last = math.dist((msg.x, msg.y, msg.z), xyz)
        if last < tol:
            return last
    raise SystemExit(f"timed out, distance {last}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True)
    ap.add_argument("--key-hex", required=True)
    ap.add_argument("--timeout", type=float, default=90.0)
    args = ap.parse_args()
    key = bytes.fromhex(args.key_hex)

    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190,
                                   dialect="common")
    # Refuse (and count, in reject_count) anything unsigned or badly signed from the vehicle.
    m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _mav, _msg_id: False)
    heartbeat(m)  # udpout: the vehicle learns where we are from our first (signed) packet
    hb = None
    deadline = time.time() + 20
    while hb is None and time.time() < deadline:
        heartbeat(m)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
    if hb is None:
        print("no (validly signed) heartbeat", file=sys.stderr)
        return 1
    m.target_system, m.target_component = 1, 1
    print(f"signed heartbeat from {hb.get_srcSystem()}")
    # Wait for fresh state before arming.
    m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
    m.set_mode("GUIDED")
    m.arducopter_arm()
    m.motors_armed_wait()
    print(f"armed, mode {m.flightmode}")
    send_target(m, TARGET)
    d = wait_position(m, TARGET, 0.1, args.timeout)
    print(f"arrived: distance {d:.3f} m")

    # The same port, no key: its target must change nothing.
    plain = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190,
                                       dialect="common")
    plain.mav.srcSystem = 255
    for _ in range(3):
        send_target(plain, FAR)
        time.sleep(0.1)
    end = time.time() + 3
    while time.time() < end:
        heartbeat(m, force=False)
        msg = m.recv_match(type=["POSITION_TARGET_LOCAL_NED"], blocking=True, timeout=1)
        if msg is None:
            continue
        if math.dist((msg.x, msg.y, msg.z), TARGET) > 1e-3:
            print(f"target changed by an unsigned packet: {msg}", file=sys.stderr)
            return 1
    d = wait_position(m, TARGET, 0.1, 10)
    print(f"unsigned target ignored: distance {d:.3f} m")

    s = m.mav.signing
    print(f"signing: good {s.goodsig_count} bad {s.badsig_count} unsigned {s.unsigned_count} "
          f"rejected {s.reject_count}")
    if s.goodsig_count == 0 or s.badsig_count != 0 or s.reject_count != 0:
        print("the vehicle sent unsigned or badly signed frames", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
