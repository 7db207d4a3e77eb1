#!/usr/bin/env python3
"""Fly one position target with pymavlink, as an ArduSub user would.

Connects, waits for the vehicle's heartbeat, switches to GUIDED, arms, sends one
SET_POSITION_TARGET_LOCAL_NED and prints the distance until the vehicle arrives.

    python3 examples/goto.py --connect udpin:0.0.0.0:14550 --x 2 --y 1 --z 0.5 --yaw 30
"""
import argparse
import math
import sys
import time

from pymavlink import mavutil


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpin:0.0.0.0:14550")
    ap.add_argument("--x", type=float, default=2.0, help="north (m)")
    ap.add_argument("--y", type=float, default=1.0, help="east (m)")
    ap.add_argument("--z", type=float, default=0.5, help="down (m)")
    ap.add_argument("--yaw", type=float, default=30.0, help="heading (deg)")
    ap.add_argument("--tolerance", type=float, default=0.1, help="arrival radius (m)")
    ap.add_argument("--timeout", type=float, default=120.0, help="give up after (s)")
    args = ap.parse_args()

    master = mavutil.mavlink_connection(args.connect)
    hb = master.wait_heartbeat(timeout=30)
    print(f"heartbeat from system {master.target_system} component {master.target_component}")
    # Wait until the vehicle reports itself healthy (no failsafe: system_status not CRITICAL).
    while hb is None or hb.system_status == mavutil.mavlink.MAV_STATE_CRITICAL:
        hb = master.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
    # rovbridge decides targets with its certificate only once it has measured the link's
    # round-trip delay and its rate: wait for the DELAY_RATE report.
    while True:
        m = master.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=5)
        if m is not None and m.name == "DELAY_RATE":
            break

    master.set_mode("GUIDED")
    master.arducopter_arm()
    master.motors_armed_wait()
    print(f"armed, mode {master.flightmode}")

    master.mav.set_position_target_local_ned_send(
        0, master.target_system, master.target_component,
        mavutil.mavlink.MAV_FRAME_LOCAL_NED,
        0x09F8,  # position + yaw
        args.x, args.y, args.z, 0, 0, 0, 0, 0, 0, math.radians(args.yaw), 0)

    deadline = time.time() + args.timeout
    last_print = 0.0
    while time.time() < deadline:
        m = master.recv_match(type=["LOCAL_POSITION_NED", "STATUSTEXT"], blocking=True, timeout=5)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            print(f"vehicle: {m.text}")
            if "refused" in m.text:
                return 2
            continue
        d = math.dist((m.x, m.y, m.z), (args.x, args.y, args.z))
        if time.time() - last_print > 0.5:
            print(f"distance {d:.3f} m")
            last_print = time.time()
        if d < args.tolerance:
            print(f"arrived: distance {d:.3f} m")
            return 0
    print("timed out", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
