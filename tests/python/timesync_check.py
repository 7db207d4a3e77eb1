#!/usr/bin/env python3
"""TIMESYNC against rovbridge with real pymavlink: requests get ArduPilot-style replies
(tc1 = the bridge's receive time in ns, ts1 mirrored), and, once this script answers the
bridge's own requests as a TIMESYNC-capable ground station does, GCS_RTT_MS is streamed.

    python3 tests/python/timesync_check.py --connect udpin:127.0.0.1:PORT
Exits 0 when every check holds, 1 otherwise (with the reason on stderr).
"""
import argparse
import sys
import time

from pymavlink import mavutil


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--timeout", type=float, default=30.0)
    args = ap.parse_args()
    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    if m.wait_heartbeat(timeout=args.timeout) is None:
        print("no heartbeat", file=sys.stderr)
        return 1
    replies = 0
    last_tc1 = 0
    rtt_seen = None
    deadline = time.time() + args.timeout
    while time.time() < deadline and (replies < 5 or rtt_seen is None):
        ts1 = time.monotonic_ns()
        m.mav.timesync_send(0, ts1)
        got = None
        t_end = time.time() + 2.0
        while time.time() < t_end:
            msg = m.recv_match(type=["TIMESYNC", "NAMED_VALUE_FLOAT"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "NAMED_VALUE_FLOAT":
                if msg.name == "GCS_RTT_MS":
                    rtt_seen = msg.value
                continue
            if msg.tc1 == 0:
                # The bridge measures our round trip: answer as a TIMESYNC-capable GCS does.
                m.mav.timesync_send(time.monotonic_ns(), msg.ts1)
                continue
            if msg.ts1 == ts1:
                got = msg
                break
        if got is None:
            print(f"no TIMESYNC reply mirroring ts1={ts1}", file=sys.stderr)
            return 1
        if got.tc1 <= last_tc1:
            print(f"tc1 not increasing: {got.tc1} after {last_tc1}", file=sys.stderr)
            return 1
        last_tc1 = got.tc1
        replies += 1
    if replies < 5:
        print(f"only {replies} TIMESYNC replies", file=sys.stderr)
        return 1
    if rtt_seen is None or not (0.0 <= rtt_seen < 1000.0):
        print(f"GCS_RTT_MS not streamed sensibly: {rtt_seen}", file=sys.stderr)
        return 1
    print(f"ok: {replies} TIMESYNC replies, GCS_RTT_MS = {rtt_seen:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
