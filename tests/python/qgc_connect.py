#!/usr/bin/env python3
"""QGroundControl's connect-and-fly sequence, replayed with pymavlink (issue 14), and
MAVSDK-Python's mission_raw upload/download.

Run by tests/qgc_connect.rs against `rovbridge sim` (qgc in real time, the others in
lockstep), which listens on udpin; this
script connects with udpout and checks one scenario:

  qgc     what QGroundControl sends an ArduSub vehicle, from its sources:
          - Vehicle / InitialConnectStateMachine: GCS HEARTBEAT at 1 Hz; REQUEST_MESSAGE
            AUTOPILOT_VERSION (capabilities decide the rest: PROTOCOL_VERSION is skipped for
            ArduPilot; fence and rally are loaded only if MISSION_FENCE / MISSION_RALLY are
            set, GeoFenceManager::supported / RallyPointManager::supported); the parameters
            (ParameterManager: PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for any
            missing); the mission (PlanManager: MISSION_REQUEST_LIST, MISSION_REQUEST_INT per
            item, MISSION_ACK).
          - APMFirmwarePlugin::initializeStreamRates: REQUEST_DATA_STREAM per stream group.
          - The map and the Depth readout: GLOBAL_POSITION_INT (relative_alt = -depth) before
            any SET_GPS_GLOBAL_ORIGIN.
          - APMFirmwarePlugin::guidedModeGotoLocation: DO_REPOSITION as COMMAND_INT in
            MAV_FRAME_GLOBAL at the vehicle's AMSL altitude, CHANGE_MODE flag, yaw NaN.
          - APMFirmwarePlugin::guidedModeChangeAltitude: SET_POSITION_TARGET_LOCAL_NED in
            LOCAL_OFFSET_NED, type_mask 0xFFF8, z = -change.
          - PlanManager upload of a plan with QGC's mission speed (DO_CHANGE_SPEED in
            MAV_FRAME_MISSION after the planned home), flown in AUTO: every item reached,
            the setpoint moving along the leg (intermediate targets, not a jump), and the plan
            downloaded back unchanged.
  velocity  an offboard script's GUIDED velocity + yaw-rate target (MAVROS's type mask
          0x05C7) moves the vehicle north; a speed above the certified bound is refused with
          its reason; a target that stops arriving stops the setpoint after ArduSub's 3 s.
  mavsdk  MAVSDK-Python mission_raw: a plan with DO_CHANGE_SPEED and DO_JUMP uploaded and
          downloaded back item for item.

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
DEG_E7_PER_M = 1e7 / 111319.49
SPEED = 0.2  # the plan's DO_CHANGE_SPEED (m/s)


def initial_connect(g):
    """InitialConnectStateMachine's steps up to the mission load."""
    g.connect()
    g.m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                              M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    av = g.recv(["AUTOPILOT_VERSION"], 10)
    caps = av.capabilities
    check(caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, "AUTOPILOT_VERSION: MISSION_INT")
    fence = bool(caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)
    rally = bool(caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)

    # ParameterManager::refreshAllParameters, then the re-requests of what is missing.
    g.m.mav.param_request_list_send(1, 1)
    seen, count = {}, None
    deadline = time.time() + 30
    while time.time() < deadline and (count is None or len(seen) < count):
        try:
            v = g.recv(["PARAM_VALUE"], 2)
        except Fail:
            for i in range(count or 0):
                if i not in seen:
                    g.m.mav.param_request_read_send(1, 1, b"", i)
            continue
        count = v.param_count
        seen[v.param_index] = v
    check(count and len(seen) == count, f"parameters loaded: {len(seen)} of {count}")
    check_sub_setup_params({v.param_id: v for v in seen.values()})

    # APMFirmwarePlugin::initializeStreamRates.
    for stream, hz in [(M.MAV_DATA_STREAM_RAW_SENSORS, 2), (M.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
                       (M.MAV_DATA_STREAM_RC_CHANNELS, 2), (M.MAV_DATA_STREAM_POSITION, 3),
                       (M.MAV_DATA_STREAM_EXTRA1, 10), (M.MAV_DATA_STREAM_EXTRA2, 10),
                       (M.MAV_DATA_STREAM_EXTRA3, 3)]:
        g.m.mav.request_data_stream_send(1, 1, stream, hz, 1)

    # PlanManager::loadFromVehicle for the mission, then fence and rally if supported.
    items = download(g, M.MAV_MISSION_TYPE_MISSION)
    print(f"mission on the vehicle: {len(items)} items")
    for t, supported in [(M.MAV_MISSION_TYPE_FENCE, fence), (M.MAV_MISSION_TYPE_RALLY, rally)]:
        if supported:
            download(g, t)
        else:
            print(f"mission type {t}: not supported (capability bit clear), skipped as QGC does")
    return items


# The ArduSub parameters QGC's Sub setup pages and Sub joystick page read that the bridge
# provides (docs/qgc-parameters.md), with ArduSub's MAVLink types: the Safety page
# (APMFlightSafetyComponentSub.qml) and the joystick buttons (JoystickConfigButtons.qml).
QGC_SUB_PROVIDED = {"FS_GCS_ENABLE": M.MAV_PARAM_TYPE_INT8,
                    "FS_PILOT_INPUT": M.MAV_PARAM_TYPE_INT8,
                    "FS_PILOT_TIMEOUT": M.MAV_PARAM_TYPE_REAL32}
for _n in range(16):
    QGC_SUB_PROVIDED[f"BTN{_n}_FUNCTION"] = M.MAV_PARAM_TYPE_INT8
    QGC_SUB_PROVIDED[f"BTN{_n}_SFUNCTION"] = M.MAV_PARAM_TYPE_INT8
# Read by those pages and left absent (no such concept in the bridge), not faked.
QGC_SUB_ABSENT = ["FRAME_CONFIG", "MOT_1_DIRECTION", "SERVO9_FUNCTION", "JS_LIGHTS_STEPS",
                  "FS_LEAK_ENABLE", "LEAK1_PIN", "FS_PRESS_ENABLE", "FS_TEMP_ENABLE",
                  "FS_EKF_ACTION", "BATT_FS_LOW_ACT", "BATT_MONITOR", "ARMING_CHECK",
                  "ATC_RAT_YAW_P", "PSC_POSZ_P", "WPNAV_SPEED", "MNT1_TYPE"]


def check_sub_setup_params(names):
    missing = [n for n in QGC_SUB_PROVIDED if n not in names]
    check(not missing, f"QGC's Sub setup and joystick parameters the bridge provides are all "
          f"downloaded ({len(QGC_SUB_PROVIDED)}; missing: {missing})")
    wrong = [n for n, t in QGC_SUB_PROVIDED.items() if names[n].param_type != t]
    check(not wrong, f"with ArduSub's types (wrong: {wrong})")
    check(names["BTN6_FUNCTION"].param_value == 3 and names["BTN2_FUNCTION"].param_value == 7,
          "ArduSub's default buttons: BTN6 arm (3), BTN2 depth hold (7)")
    faked = [n for n in QGC_SUB_ABSENT if n in names]
    check(not faked, f"the ones with no concept here are absent (present: {faked})")


def download(g, mission_type):
    g.m.mav.mission_request_list_send(1, 1, mission_type)
    c = g.recv(["MISSION_COUNT", "MISSION_ACK"], 10,
               lambda m: m.mission_type == mission_type, "MISSION_COUNT")
    check(c.get_type() == "MISSION_COUNT", f"MISSION_COUNT for type {mission_type}")
    items = []
    for seq in range(c.count):
        g.m.mav.mission_request_int_send(1, 1, seq, mission_type)
        items.append(g.recv(["MISSION_ITEM_INT"], 10, lambda i: i.seq == seq,
                            f"MISSION_ITEM_INT {seq}"))
    g.m.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return items


def upload(g, items):
    """PlanManager::writeMissionItems: MISSION_COUNT, the items as requested, the ACK."""
    g.m.mav.mission_count_send(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
    while True:
        m = g.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 10)
        if m.get_type() == "MISSION_ACK":
            return m.type
        i = items[m.seq]
        g.m.mav.mission_item_int_send(1, 1, m.seq, i[0], i[1], 0, 1, *i[2], i[3], i[4], i[5],
                                      M.MAV_MISSION_TYPE_MISSION)


def scenario_qgc(g):
    initial_connect(g)
    # The map and the Depth readout, before any origin is sent.
    gp = g.recv(["GLOBAL_POSITION_INT"], 10, lambda p: p.lat != 0)
    check(abs(gp.lat - HOME[0]) < 100 and abs(gp.lon - HOME[1]) < 100, "vehicle on the map")
    check(gp.relative_alt < 0, f"depth readout {-gp.relative_alt / 1000:.2f} m")

    # Arm, then Go to location, as QGC sends it (COMMAND_INT, GLOBAL, AMSL altitude).
    g.m.arducopter_arm()
    g.m.motors_armed_wait()
    amsl = gp.alt / 1000.0
    north = HOME[0] + int(1.0 * DEG_E7_PER_M)
    r = g.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL,
                      [-1, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, float("nan")],
                      north, HOME[1], amsl)
    check(r == M.MAV_RESULT_ACCEPTED, "Go to location accepted (GUIDED via CHANGE_MODE)")
    g.recv(["HEARTBEAT"], 10, lambda h: h.custom_mode == 4, "GUIDED")
    g.recv(["GLOBAL_POSITION_INT"], 60, lambda p: abs(p.lat - north) < 0.3 * DEG_E7_PER_M,
           "at the Go to location")
    check(True, "flew to the Go to location")

    # Change Depth: 1 m deeper (QGC's altitude change of -1 m).
    g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8,
                                               0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0)
    depth0 = -gp.relative_alt / 1000.0
    g.recv(["GLOBAL_POSITION_INT"], 60,
           lambda p: abs(-p.relative_alt / 1000.0 - (depth0 + 1.0)) < 0.15, "1 m deeper")
    check(True, "Change Depth flown")

    # A plan QGC writes: planned home, mission speed, two waypoints 1.5 m below the surface.
    here = g.recv(["GLOBAL_POSITION_INT"], 5)
    a = (here.lat + int(1.0 * DEG_E7_PER_M), here.lon)
    b = (a[0], a[1] + int(1.0 * DEG_E7_PER_M / math.cos(math.radians(HOME[0] * 1e-7))))
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    plan = [
        (M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), HOME[0], HOME[1], HOME_ALT),
        (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, (1, SPEED, -1, 0), 0, 0, 0),
        (rel, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, float("nan")), a[0], a[1], -1.5),
        (rel, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, float("nan")), b[0], b[1], -1.5),
    ]
    check(upload(g, plan) == M.MAV_MISSION_ACCEPTED, "plan with DO_CHANGE_SPEED accepted")
    back = download(g, M.MAV_MISSION_TYPE_MISSION)
    check([(i.command, i.x, i.y) for i in back] == [(p[1], p[3], p[4]) for p in plan],
          "the plan downloads back as uploaded")
    check(abs(back[1].param2 - SPEED) < 1e-6 and back[1].frame == M.MAV_FRAME_MISSION,
          "DO_CHANGE_SPEED downloads with its speed")

    # AUTO; then the vehicle's clock (time_boot_ms) when each item is reached, and the
    # targets seen (in lockstep the simulated clock runs faster than the wall's).
    g.m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
    targets, reached_at, clock, auto_ack = [], {}, None, None
    deadline = time.time() + 150
    while time.time() < deadline and 3 not in reached_at:
        g.beat()
        m = g.m.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != 1:
            continue
        if hasattr(m, "time_boot_ms"):
            clock = m.time_boot_ms
        t = m.get_type()
        if t == "MISSION_ITEM_REACHED":
            reached_at[m.seq] = clock
        elif t == "POSITION_TARGET_LOCAL_NED":
            targets.append((m.time_boot_ms, m.x, m.y, m.z))
        elif t == "STATUSTEXT":
            g.statustext(m)
        elif t == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE:
            auto_ack = m.result
    check(auto_ack == M.MAV_RESULT_ACCEPTED, "AUTO")
    check(sorted(reached_at)[:3] == [1, 2, 3], f"items reached in order: {reached_at}")
    # The setpoint moved along the legs: targets strictly inside item 3's 1 m leg east (a
    # target proposed whole would jump from its start to its end), and the leg took at least
    # most of the 5 s its 1 m takes at 0.2 m/s (the run is in real time: the bridge's
    # time_boot_ms and the vehicle's clock agree).
    leg = (reached_at[3] - reached_at[2]) / 1000.0
    check(leg >= 0.8 * 1.0 / SPEED, f"the 1 m leg took {leg:.1f} s at the mission speed")
    y0 = targets[0][2] if targets else 0.0
    inside = sorted({round(y, 3) for _, x, y, _ in targets if 0.05 < y - y0 < 0.95})
    check(len(inside) >= 3, f"{len(inside)} distinct targets inside the last leg: {inside}")

def scenario_velocity(g):
    g.connect()
    g.m.arducopter_arm()
    g.m.motors_armed_wait()
    check(g.command_long(M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED, "GUIDED")
    g.recv(["HEARTBEAT"], 10, lambda h: h.custom_mode == 4, "GUIDED")
    # Go 1 m down first (a position target), then hold.
    g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED, 0x0DF8,
                                               0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0)
    start = g.recv(["LOCAL_POSITION_NED"], 5)
    g.recv(["LOCAL_POSITION_NED"], 60, lambda p: abs(p.z - (start.z + 1.0)) < 0.15, "1 m down")
    start = g.recv(["LOCAL_POSITION_NED"], 5)

    # Far above any certified speed: refused with the reason.
    g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x05C7,
                                               0, 0, 0, 50.0, 0, 0, 0, 0, 0, 0, 0)
    said = g.text("above the certified", 10)
    check("x speed 50.00 m/s" in said, f"too fast refused: {said!r}")

    # MAVROS-style velocity + yaw rate at 5 Hz for 8 s: 0.15 m/s north, 0.1 rad/s.
    t_end = time.time() + 8
    while time.time() < t_end:
        g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x05C7,
                                                   0, 0, 0, 0.15, 0, 0, 0, 0, 0, 0, 0.1)
        try:
            g.recv(["LOCAL_POSITION_NED"], 0.2)
        except Fail:
            pass
    moved = g.recv(["LOCAL_POSITION_NED"], 5)
    check(moved.x - start.x > 0.4, f"moved {moved.x - start.x:.2f} m north under velocity")
    att = g.recv(["ATTITUDE"], 5)
    print(f"heading now {math.degrees(att.yaw):.1f} deg")

    # No more targets: the setpoint stops moving within ArduSub's 3 s (+ margin).
    g.text("Velocity target timed out", 10)
    a = g.recv(["POSITION_TARGET_LOCAL_NED"], 5)
    time.sleep(2.0)
    b = g.recv(["POSITION_TARGET_LOCAL_NED"], 5)
    check(abs(a.x - b.x) < 1e-3, f"the setpoint stopped at x = {b.x:.2f}")


async def scenario_mavsdk(url):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.plugins.mission_raw import MissionItem

    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        check(system is not None, "MAVSDK found the autopilot")
        raw = MissionRawAsync(system)
        rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        north = HOME[0] + int(2.0 * DEG_E7_PER_M)

        def item(seq, frame, cmd, p, x, y, z):
            return MissionItem(seq, frame, cmd, 1 if seq == 0 else 0, 1, p[0], p[1], p[2], p[3],
                               x, y, z, M.MAV_MISSION_TYPE_MISSION)

        items = [
            item(0, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0),
                 HOME[0], HOME[1], HOME_ALT),
            item(1, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, (1, 0.3, -1, 0), 0, 0, 0),
            item(2, rel, M.MAV_CMD_NAV_WAYPOINT, (1, 0, 0, 0), north, HOME[1], -1.0),
            item(3, rel, M.MAV_CMD_NAV_LOITER_TIME, (2, 0, 0, 0), HOME[0], HOME[1], -1.0),
            item(4, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, (2, 1, 0, 0), 0, 0, 0),
            item(5, M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, (0, 0, 0, 0), 0, 0, 0),
        ]
        await raw.upload_mission(items)
        check(True, "MAVSDK mission_raw upload of 6 items (DO_CHANGE_SPEED, DO_JUMP, RTL)")
        back = await raw.download_mission()
        def fields(i):  # the floats went through f32
            return (i.seq, i.command, i.frame, i.x, i.y,
                    round(i.z, 3), round(i.param1, 5), round(i.param2, 5))

        key = [fields(i) for i in items]
        got = [fields(i) for i in back]
        check(got == key, f"MAVSDK mission_raw download matches: {got}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", choices=["qgc", "velocity", "mavsdk"])
    ap.add_argument("--connect", required=True, help="the bridge's udpin address host:port")
    a = ap.parse_args()
    try:
        if a.scenario == "mavsdk":
            asyncio.run(scenario_mavsdk(f"udpout://{a.connect}"))
        else:
            g = Gcs(f"udpout:{a.connect}")
            {"qgc": scenario_qgc, "velocity": scenario_velocity}[a.scenario](g)
    except Fail as e:
        print(f"FAIL {a.scenario}: {e}")
        sys.exit(1)
    print(f"PASS {a.scenario}")


if __name__ == "__main__":
    main()
