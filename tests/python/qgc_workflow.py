#!/usr/bin/env python3
"""The QGroundControl / MAVSDK ArduSub workflow from the start, with real clients (issue 14).

Run by tests/qgc_workflow.rs against `rovbridge sim`, which listens on udpin; this script
connects with udpout and checks one scenario:

  health  MAVSDK-Python: with no SET_GPS_GLOBAL_ORIGIN ever sent, health becomes all OK
          (gyro, accel, mag, local and global position, home, armable), the position and home
          are at the parameter file's origin with relative altitude = -depth, the battery
          reads the simulated 4S pack, and the vehicle arms.
  fields  pymavlink: GPS_RAW_INT with a 3D fix, GLOBAL_POSITION_INT, GPS_GLOBAL_ORIGIN and
          HOME_POSITION before any origin is sent; HOME_POSITION resent when one is set;
          BATTERY_STATUS and SYS_STATUS battery from the vehicle, sagging under thrust;
          SYS_STATUS with no extended bits; HEARTBEAT base_mode 0x51; SCALED_PRESSURE2 with
          the water temperature; AUTOPILOT_VERSION's uid stable; SET_MODE acknowledged; QGC's
          Go to (DO_REPOSITION) accepted with no origin sent.
  quiet   pymavlink: a 20 Hz setpoint stream for 10 s brings at most a handful of STATUSTEXT
          (accepted setpoints are answered by their echo); a 20 Hz stream of refused ones one
          text a second with a repeat count; a long refusal arrives whole, in MAVLink 2 chunks
          split between words.

Exit status 0 and a last line `PASS <scenario>` when every check holds.
"""
import argparse
import asyncio
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
from gcs_compat import Fail, Gcs, check, M  # noqa: E402

# params/bluerov2.toml [origin] (ArduPilot's SITL location CMAC), degE7 and m.
HOME = (-353632610, 1491652300)
HOME_ALT = 584.0
# The file's [sitl] initial position: afloat, 0.123 m down.
START_DEPTH = 0.123
WATER_TEMPERATURE = 15.0


async def health(url):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        check(system is not None, "MAVSDK found the autopilot")
        telemetry = TelemetryAsync(system)
        action = ActionAsync(system)

        async def wait_health():
            async for h in telemetry.subscribe_health():
                print(f"health: {vars(h)}")
                if (h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
                        and h.is_magnetometer_calibration_ok and h.is_local_position_ok
                        and h.is_global_position_ok and h.is_home_position_ok
                        and h.is_armable):
                    return h

        await asyncio.wait_for(wait_health(), 30)
        check(True, "health all OK with no origin sent (the usual wait-until-healthy loop ends)")

        async def first(gen):
            async for x in gen:
                return x

        p = await asyncio.wait_for(first(telemetry.subscribe_position()), 10)
        print(f"position: {vars(p)}")
        check(abs(p.latitude_deg - HOME[0] * 1e-7) < 1e-5
              and abs(p.longitude_deg - HOME[1] * 1e-7) < 1e-5, "position at the file's origin")
        check(abs(p.relative_altitude_m + START_DEPTH) < 0.05, "relative altitude = -depth")
        check(abs(p.absolute_altitude_m - (HOME_ALT - START_DEPTH)) < 0.05, "AMSL altitude")
        home = await asyncio.wait_for(telemetry.home(), 10)
        check(abs(home.latitude_deg - HOME[0] * 1e-7) < 1e-5, "home at the file's origin")
        b = await asyncio.wait_for(first(telemetry.subscribe_battery()), 10)
        print(f"battery: {vars(b)}")
        check(15.5 < b.voltage_v < 16.85, f"battery {b.voltage_v:.2f} V: a full 4S pack")
        check(b.remaining_percent > 90, "battery remaining from the vehicle")
        await action.arm()
        armed = await asyncio.wait_for(first(
            (a async for a in telemetry.subscribe_armed() if a)), 10)
        check(armed, "MAVSDK armed the vehicle")
        await action.disarm()


def fields(g):
    raw = g.recv(["GPS_RAW_INT"], 15, lambda m: m.fix_type >= 3, "GPS_RAW_INT with a fix")
    check(raw.fix_type == M.GPS_FIX_TYPE_3D_FIX, "GPS_RAW_INT: 3D fix (the simulator's truth)")
    check(abs(raw.lat - HOME[0]) < 50 and abs(raw.lon - HOME[1]) < 50, "GPS_RAW_INT at home")
    check(raw.satellites_visible == 255, "satellites unknown, not invented")
    gp = g.recv(["GLOBAL_POSITION_INT"], 10)
    check(abs(gp.relative_alt + START_DEPTH * 1000) < 30, "GLOBAL_POSITION_INT relative_alt")
    g.m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 49, 0, 0, 0, 0, 0, 0)
    o = g.recv(["GPS_GLOBAL_ORIGIN"], 10)
    check((o.latitude, o.longitude) == HOME, "GPS_GLOBAL_ORIGIN: the file's origin")
    g.m.mav.command_long_send(1, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    h = g.recv(["HOME_POSITION"], 10)
    check(abs(h.latitude - HOME[0]) < 50, "HOME_POSITION at the origin")

    hb = g.recv(["HEARTBEAT"], 5)
    check(hb.base_mode == 0x51, f"HEARTBEAT base_mode 0x{hb.base_mode:02X} is ArduSub's 0x51")
    s = g.recv(["SYS_STATUS"], 5)
    check(s.onboard_control_sensors_present_extended == 0
          and s.onboard_control_sensors_health_extended == 0, "SYS_STATUS: no extended bits")
    check(s.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK, "PREARM_CHECK")
    bs = g.recv(["BATTERY_STATUS"], 10)
    idle = bs.voltages[0] / 1000.0
    check(15.5 < idle < 16.85 and bs.voltages[1] == 65535, f"BATTERY_STATUS {idle:.2f} V")
    s = g.recv(["SYS_STATUS"], 5, lambda s: s.voltage_battery != 65535)
    check(abs(s.voltage_battery / 1000.0 - idle) < 0.3, "SYS_STATUS battery from the vehicle")
    p2 = g.recv(["SCALED_PRESSURE2"], 10)
    check(p2.temperature == WATER_TEMPERATURE * 100, "SCALED_PRESSURE2 water temperature")
    check(abs(p2.press_abs - (1013.25 + 1025 * 9.80665 * START_DEPTH / 100)) < 2,
          f"SCALED_PRESSURE2 {p2.press_abs:.1f} hPa at the start depth")

    uids = []
    for _ in range(2):
        g.m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        uids.append(g.recv(["AUTOPILOT_VERSION"], 10).uid)
    check(uids[0] != 0 and uids[0] == uids[1], f"AUTOPILOT_VERSION uid {uids[0]:#x} stable")

    # SET_MODE (the message, as pymavlink's set_mode sends it to ArduPilot) is acknowledged.
    g.m.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    a = g.recv(["COMMAND_ACK"], 10, lambda a: a.command == M.MAV_CMD_DO_SET_MODE)
    check(a.result == M.MAV_RESULT_ACCEPTED, "SET_MODE acknowledged")
    g.recv(["HEARTBEAT"], 10, lambda h: h.custom_mode == 4, "GUIDED")

    # Thrust draws current: hold 1.6 m down (the vertical thrusters work against the 2 N of
    # buoyancy), more than the electronics' 1 A; the voltage is below the idle reading.
    g.m.arducopter_arm()
    g.m.motors_armed_wait()
    # QGC's "Go to location" (DO_REPOSITION, COMMAND_INT) with no origin ever sent.
    r = g.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                      [-1, 1, 0, float("nan")], HOME[0] + 45, HOME[1], -1.0)
    check(r == M.MAV_RESULT_ACCEPTED, "Go to location accepted before any origin is sent")
    g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8,
                                               0, 0, 1.6, 0, 0, 0, 0, 0, 0, 0, 0)
    g.wait_local((0, 0, 1.6), 0.1, 60)
    low = g.recv(["BATTERY_STATUS"], 20, lambda b: b.current_battery > 100,
                 "current above the electronics' 1 A under thrust")
    # On the vehicle's clock (lockstep is paced at real time) the hold comes some 25 s after
    # the idle reading: the sag is the pack's 30 mOhm times the extra current, plus that
    # discharge, a few mV (sitl/src/battery.rs).
    check(low.current_battery > bs.current_battery and low.voltages[0] < bs.voltages[0] - 2,
          f"voltage sags under thrust: {idle:.3f} V at {bs.current_battery / 100:.2f} A -> "
          f"{low.voltages[0] / 1000.0:.3f} V at {low.current_battery / 100:.2f} A")

    # A ground station's origin replaces the file's: GPS_GLOBAL_ORIGIN and HOME_POSITION resent.
    new = (473977418, 85455938)
    g.m.mav.set_gps_global_origin_send(1, new[0], new[1], 0)
    o = g.recv(["GPS_GLOBAL_ORIGIN"], 10, lambda o: o.latitude == new[0])
    h = g.recv(["HOME_POSITION"], 10, lambda h: abs(h.latitude - new[0]) < 50)
    check(o and h, "GPS_GLOBAL_ORIGIN and HOME_POSITION resent for the new origin")
    g.m.arducopter_disarm()


def stream(g, seconds, send):
    """Calls send(k) at 20 Hz for `seconds`; returns the STATUSTEXT frames that came back."""
    frames = []
    t0 = time.time()
    k = 0
    while time.time() - t0 < seconds:
        if time.time() - t0 >= k / 20.0:
            send(k)
            k += 1
        g.beat()
        m = g.m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.01)
        if m is not None and m.get_srcSystem() == 1:
            frames.append(m)
    print(f"{k} setpoints in {seconds} s, {len(frames)} STATUSTEXT frames")
    return frames


def quiet(g):
    g.recv(["LOCAL_POSITION_NED"], 15)
    g.m.set_mode("GUIDED")
    g.recv(["HEARTBEAT"], 10, lambda h: h.custom_mode == 4, "GUIDED")
    g.m.arducopter_arm()
    g.m.motors_armed_wait()
    g.recv(["NAMED_VALUE_FLOAT"], 15, lambda v: v.name == "DELAY_RATE", "delay rate measured")
    time.sleep(1.0)
    g.m.recv_match(type="STATUSTEXT", blocking=False)

    def near(k):  # a slow circle of setpoints around (0, 0, 1), every one certifiable
        a = k * 0.05
        g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8,
                                                   0.3 * math.cos(a), 0.3 * math.sin(a), 1.0,
                                                   0, 0, 0, 0, 0, 0, 0, 0)
    frames = stream(g, 10, near)
    for f in frames:
        print(f"  text: {f.text!r}")
    check(len(frames) <= 5, f"{len(frames)} STATUSTEXT for 200 accepted setpoints (was 400)")
    echo = g.recv(["POSITION_TARGET_LOCAL_NED"], 5)
    check(abs(echo.z - 1.0) < 1e-3, "accepted setpoints are echoed")

    def refused(k):  # GLOBAL frame in a LOCAL message: refused, same reason each time
        g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_GLOBAL, 0x0DF8,
                                                   0.0, 0.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0)
    texts = {}
    for i, f in enumerate(stream(g, 5, refused)):
        key = f.id or -i  # chunks of one text share an id
        texts[key] = texts.get(key, "") + f.text
    texts = [" ".join(t.split()) for t in texts.values()]
    print(texts)
    check(3 <= len(texts) <= 7, f"{len(texts)} refusal texts in 5 s at 20 Hz (was 100)")
    check(any("(x" in t for t in texts), "the repeats are counted")

    # A long refusal (a target 1 m above the surface, with numbers in it) arrives whole.
    g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8,
                                               0.25, -0.5, -1.0, 0, 0, 0, 0, 0, 0, 0, 0)
    chunks = []
    deadline = time.time() + 10
    while time.time() < deadline and not (chunks and len(chunks[-1].text) < 50):
        g.beat()
        m = g.m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != 1:
            continue
        if not chunks and m.id != 0 and m.chunk_seq == 0 and "SET_POSITION" in m.text:
            chunks.append(m)
        elif chunks and m.id == chunks[0].id:
            chunks.append(m)
    check(chunks and len(chunks[-1].text) < 50, "a chunked refusal, whole")
    check([c.chunk_seq for c in chunks] == list(range(len(chunks))), "chunk_seq 0, 1, ...")
    whole = " ".join("".join(c.text for c in chunks).split())
    print(f"refusal ({len(whole)} characters, {len(chunks)} chunks): {whole}")
    check(len(whole) > 100, "a long refusal")
    check(all(c.text.endswith(" ") for c in chunks[:-1]), "chunks end between words")
    check("above the surface: z -1.00 m (NED), the shallowest target is z" in whole,
          "the refusal's words and numbers arrive whole")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", choices=["health", "fields", "quiet"])
    ap.add_argument("--connect", required=True, help="host:port of the bridge's udpin")
    args = ap.parse_args()
    try:
        if args.scenario == "health":
            asyncio.run(health(f"udpout://{args.connect}"))
        else:
            g = Gcs(f"udpout:{args.connect}")
            g.beat()
            g.connect()
            {"fields": fields, "quiet": quiet}[args.scenario](g)
    except (Fail, asyncio.TimeoutError) as e:
        print(f"FAIL {args.scenario}: {e!r}")
        return 1
    print(f"PASS {args.scenario}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
