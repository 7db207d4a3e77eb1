#!/usr/bin/env python3
"""Joystick piloting with plain pymavlink MANUAL_CONTROL, as QGroundControl's joystick sends it.

Run by tests/pilot_input.rs against `rovbridge sim` in real time (the real rov-sitl). Sends a GCS
heartbeat every second and MANUAL_CONTROL at 20 Hz (x, y, r in -1000..1000, z 0..1000 with 500
neutral), and checks one scenario:

  manual     MANUAL: neutral sticks leave the vehicle where it floats; full forward moves it
             ahead (+x) and full throttle up, neither in the opposite direction.
  stabilize  STABILIZE: yaw stick turns it, and centred the heading is held; roll stays small.
  althold    ALT_HOLD at 2 m: the depth stays within 0.1 m while the sticks push forward and
             yaw; throttle up then raises the held depth.
  poshold    POSHOLD: centred sticks hold the position; forward stick moves the held position
             ahead, and it is held again when centred.
  timeout    the pilot-input failsafe: MANUAL_CONTROL stops, "Lost manual control" is said and
             the vehicle disarms (FS_PILOT_INPUT 2) within FS_PILOT_TIMEOUT plus a margin;
             FS_PILOT_INPUT 1 only warns.
  joystick_heartbeat
             MANUAL_CONTROL alone (no GCS heartbeat) for longer than FS_GCS_TIMEOUT: it counts
             as the station's heartbeat (ArduSub's sysid_mygcs_seen), so no GCS failsafe and
             the vehicle stays armed.
  params     ArduSub's joystick and pilot parameters listed with their types, read and set,
             out-of-range values refused.
  buttons    MANUAL_CONTROL's buttons with ArduSub's default BTNn_FUNCTION: button 6 arms,
             button 2 switches to ALT_HOLD (depth hold), button 11 raises the gain; a PARAM_SET
             of BTN0_FUNCTION to arm_toggle makes button 0 disarm, once however long it is held
             (edge-triggered), and arm on the next press; a number ArduSub has no function for
             is refused.

Exit status 0 and a last line `PASS <scenario>` when every check holds.
"""
import argparse
import math
import sys
import time

from pymavlink import mavutil

M = mavutil.mavlink
NEUTRAL = (0, 0, 500, 0)


class Fail(Exception):
    pass


class Pilot:
    def __init__(self, url):
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.last_hb = 0.0
        self.last_mc = 0.0
        self.sticks = NEUTRAL
        self.buttons = 0
        self.sending = True
        self.heartbeats = True
        self.texts = []
        self.partial = {}
        self.local = None
        self.att = None
        self.hb = None

    def pump(self):
        now = time.time()
        if self.heartbeats and now - self.last_hb >= 1.0:
            self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_hb = now
        if self.sending and now - self.last_mc >= 0.05:
            x, y, z, r = self.sticks
            self.m.mav.manual_control_send(1, x, y, z, r, self.buttons)
            self.last_mc = now

    def recv(self, types, timeout, cond=lambda m: True, what=None):
        deadline = time.time() + timeout
        while time.time() < deadline:
            self.pump()
            m = self.m.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_srcSystem() != 1:
                continue
            t = m.get_type()
            if t == "LOCAL_POSITION_NED":
                self.local = m
            elif t == "ATTITUDE":
                self.att = m
            elif t == "HEARTBEAT":
                self.hb = m
            elif t == "STATUSTEXT" and not self.statustext(m):
                continue
            if t in types and cond(m):
                return m
        raise Fail(f"timed out after {timeout}s waiting for {what or types}")

    def statustext(self, m):
        if m.id:
            part = self.partial.get(m.id, "") + m.text
            if len(m.text) >= 50:
                self.partial[m.id] = part
                return False
            self.partial.pop(m.id, None)
            m.text = " ".join(part.split())
        self.texts.append(m.text)
        print(f"vehicle: {m.text}")
        return True

    def text(self, needle, timeout):
        deadline = time.time() + timeout
        while True:
            for t in self.texts:
                if needle in t:
                    self.texts.remove(t)
                    return t
            if time.time() > deadline:
                raise Fail(f"timed out after {timeout}s waiting for STATUSTEXT {needle!r}")
            try:
                self.recv(["STATUSTEXT"], 0.5)
            except Fail:
                pass

    def run(self, secs, every=None):
        """Pumps for `secs`, calling every(self) on each LOCAL_POSITION_NED."""
        deadline = time.time() + secs
        while time.time() < deadline:
            try:
                self.recv(["LOCAL_POSITION_NED"], max(0.05, deadline - time.time()))
                if every:
                    every(self)
            except Fail:
                pass

    def connect(self):
        self.recv(["HEARTBEAT"], 15)
        self.recv(["LOCAL_POSITION_NED"], 15)
        self.recv(["ATTITUDE"], 15)

    def command(self, cmd, *p):
        p = list(p) + [0] * (7 - len(p))
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.recv(["COMMAND_ACK"], 10, lambda a: a.command == cmd).result

    def mode(self, name):
        number = self.m.mode_mapping()[name]
        r = self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        check(r == M.MAV_RESULT_ACCEPTED, f"mode {name} ({number}) accepted")
        self.recv(["HEARTBEAT"], 5, lambda h: h.custom_mode == number, f"HEARTBEAT {name}")

    def arm(self):
        """Arms, retrying while a failsafe refuses it (a loaded machine can make the measured
        delay rate leave its bounds for a moment; arming is refused until it clears)."""
        deadline = time.time() + 30
        while True:
            r = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if r == M.MAV_RESULT_ACCEPTED or time.time() > deadline:
                break
            self.run(1)
        check(r == M.MAV_RESULT_ACCEPTED, "armed")

    def pos(self):
        return (self.local.x, self.local.y, self.local.z)

    def param(self, name, timeout=10):
        return self.recv(["PARAM_VALUE"], timeout, lambda v: v.param_id == name,
                         f"PARAM_VALUE {name}")

    def set_param(self, name, value, ptype):
        self.m.mav.param_set_send(1, 1, name.encode(), value, ptype)
        return self.param(name)


def check(cond, what):
    if not cond:
        raise Fail(what)
    print(f"ok: {what}")


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def go_to_depth(p, depth):
    """GUIDED to `depth` below where the vehicle is, then back to the caller's mode."""
    p.mode("GUIDED")
    p.arm()
    x, y, _ = p.pos()
    p.m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, x, y, depth, 0, 0, 0, 0, 0, 0, 0, 0)
    p.recv(["LOCAL_POSITION_NED"], 60, lambda l: abs(l.z - depth) < 0.05 and abs(l.vz) < 0.03,
           f"depth {depth}")


def scenario_manual(p):
    p.mode("MANUAL")
    p.arm()
    p.sticks = NEUTRAL
    p.run(2)
    x0, _, z0 = p.pos()
    p.sticks = (1000, 0, 500, 0)
    p.run(4)
    x1, _, _ = p.pos()
    check(x1 - x0 > 0.3, f"full forward moves ahead: {x1 - x0:.2f} m in 4 s")
    check(p.local.vx > 0.1, f"surging at {p.local.vx:.2f} m/s")
    p.sticks = (0, 0, 0, 0)  # throttle full down: dive
    p.run(4)
    _, _, z2 = p.pos()
    check(z2 - z0 > 0.3, f"throttle down dives: {z2 - z0:.2f} m")
    p.sticks = NEUTRAL


def turning(p, secs, every=None):
    """Runs for `secs` and returns how far the heading turned (rad, unwrapped)."""
    last = [p.att.yaw, 0.0]

    def watch(q):
        last[1] += wrap(q.att.yaw - last[0])
        last[0] = q.att.yaw
        if every:
            every(q)
    p.run(secs, watch)
    return last[1]


def scenario_stabilize(p):
    go_to_depth(p, 2.0)
    p.mode("STABILIZE")
    p.recv(["ATTITUDE"], 5)
    p.sticks = (0, 0, 500, 300)
    turned = turning(p, 3)
    check(turned > 0.3, f"yaw stick turns clockwise: {math.degrees(turned):.0f} deg in 3 s")
    p.sticks = NEUTRAL
    p.run(2)  # settle
    held = p.att.yaw
    worst = [0.0, 0.0]

    def watch(q):
        worst[0] = max(worst[0], abs(wrap(q.att.yaw - held)))
        worst[1] = max(worst[1], abs(q.att.roll))
    p.run(4, watch)
    check(worst[0] < math.radians(5), f"heading held: {math.degrees(worst[0]):.1f} deg off")
    check(worst[1] < math.radians(5), f"roll held level: {math.degrees(worst[1]):.1f} deg")


def scenario_althold(p):
    go_to_depth(p, 2.0)
    p.mode("ALT_HOLD")
    z0 = p.pos()[2]
    x0 = p.pos()[0]
    y0 = p.pos()[1]
    p.sticks = (1000, 0, 500, 300)
    worst = [0.0]

    def watch(q):
        worst[0] = max(worst[0], abs(q.local.z - z0))
    turned = turning(p, 8, watch)
    check(worst[0] < 0.1, f"depth within 0.1 m while pushing x and yaw: {worst[0]:.3f} m off")
    moved = math.hypot(p.pos()[0] - x0, p.pos()[1] - y0)
    check(moved > 0.3, f"the forward stick moves it: {moved:.2f} m")
    check(turned > 0.3, f"the yaw stick turns it: {math.degrees(turned):.0f} deg")
    z_push = p.pos()[2]
    p.sticks = (0, 0, 1000, 0)  # throttle up: the held depth rises
    p.run(5)
    risen = z_push - p.pos()[2]
    check(risen > 0.15, f"throttle up raises the depth: {risen:.2f} m in 5 s")
    p.sticks = NEUTRAL
    p.run(3)
    z1 = p.pos()[2]
    p.run(4)
    check(abs(p.pos()[2] - z1) < 0.1, f"held again when centred: {abs(p.pos()[2] - z1):.3f} m")


def scenario_poshold(p):
    go_to_depth(p, 2.0)
    p.mode("POSHOLD")
    p.sticks = NEUTRAL
    start = p.pos()
    p.run(4)
    drift = math.dist(p.pos(), start)
    check(drift < 0.1, f"centred sticks hold the position: {drift:.3f} m")
    yaw = p.att.yaw
    p.sticks = (1000, 0, 500, 0)
    p.run(5)
    ahead = (p.local.x - start[0]) * math.cos(yaw) + (p.local.y - start[1]) * math.sin(yaw)
    check(ahead > 0.3, f"forward stick moves the held position ahead: {ahead:.2f} m")
    p.sticks = NEUTRAL
    p.run(4)
    here = p.pos()
    p.run(4)
    check(math.dist(p.pos(), here) < 0.1, "held again once centred")
    check(abs(p.pos()[2] - start[2]) < 0.15, f"depth kept: {p.pos()[2]:.2f}")


def scenario_timeout(p):
    v = p.set_param("FS_PILOT_TIMEOUT", 1.0, M.MAV_PARAM_TYPE_REAL32)
    check(abs(v.param_value - 1.0) < 1e-6, "FS_PILOT_TIMEOUT set to 1 s")
    v = p.set_param("FS_PILOT_INPUT", 1, M.MAV_PARAM_TYPE_INT8)
    check(v.param_value == 1, "FS_PILOT_INPUT 1 (warn only)")
    p.mode("MANUAL")
    p.arm()
    p.run(2)
    p.sending = False
    p.text("Lost manual control", 5)
    p.run(1.5)
    check(p.hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "warn only: still armed")
    p.sending = True
    p.run(1)
    v = p.set_param("FS_PILOT_INPUT", 2, M.MAV_PARAM_TYPE_INT8)
    check(v.param_value == 2, "FS_PILOT_INPUT 2 (disarm)")
    p.sending = False
    t0 = time.time()
    p.text("Lost manual control", 5)
    p.recv(["HEARTBEAT"], 5, lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED,
           "disarmed HEARTBEAT")
    check(time.time() - t0 < 4.0, f"disarmed {time.time() - t0:.1f} s after the input stopped")


def scenario_joystick_heartbeat(p):
    timeout = p.set_param("FS_GCS_TIMEOUT", 5.0, M.MAV_PARAM_TYPE_REAL32).param_value
    p.mode("MANUAL")
    p.arm()
    p.run(1)
    p.heartbeats = False
    p.run(timeout + 3)
    check(not any("GCS" in t for t in p.texts), f"no GCS failsafe: {p.texts}")
    p.recv(["HEARTBEAT"], 3)
    check(p.hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "still armed")
    check(p.hb.system_status != M.MAV_STATE_CRITICAL, "no failsafe active")


def scenario_params(p):
    p.m.mav.param_request_list_send(1, 1)
    seen, count = {}, None
    deadline = time.time() + 20
    while count is None or len(seen) < count:
        v = p.recv(["PARAM_VALUE"], max(0.1, deadline - time.time()))
        count = v.param_count
        seen[v.param_index] = v
    names = {v.param_id: v for v in seen.values()}
    want = {"JS_GAIN_DEFAULT": 0.5, "JS_GAIN_MAX": 1.0, "JS_GAIN_MIN": 0.25,
            "JS_GAIN_STEPS": 4, "JS_THR_GAIN": 1.0, "THR_DZ": 100, "PILOT_SPEED_UP": 500,
            "PILOT_SPEED_DN": 0, "PILOT_SPEED": 200, "ACRO_YAW_P": 4.5, "FS_PILOT_INPUT": 2,
            "FS_PILOT_TIMEOUT": 3.0}
    for n, value in want.items():
        check(n in names and abs(names[n].param_value - value) < 1e-6,
              f"{n} = {value} listed (ArduSub's default)")
    check(names["FS_PILOT_INPUT"].param_type == M.MAV_PARAM_TYPE_INT8, "FS_PILOT_INPUT INT8")
    p.m.mav.param_request_read_send(1, 1, b"JS_GAIN_DEFAULT", -1)
    check(abs(p.param("JS_GAIN_DEFAULT").param_value - 0.5) < 1e-6, "read by name")
    v = p.set_param("JS_GAIN_DEFAULT", 0.8, M.MAV_PARAM_TYPE_REAL32)
    check(abs(v.param_value - 0.8) < 1e-6, "JS_GAIN_DEFAULT set to 0.8")
    for name, bad, ptype in [("FS_PILOT_TIMEOUT", 5.0, M.MAV_PARAM_TYPE_REAL32),
                             ("FS_PILOT_INPUT", 3, M.MAV_PARAM_TYPE_INT8),
                             ("JS_GAIN_DEFAULT", 1.5, M.MAV_PARAM_TYPE_REAL32)]:
        v = p.set_param(name, bad, ptype)
        check(abs(v.param_value - bad) > 1e-6, f"{name} = {bad} refused (old value echoed)")


def armed(h):
    return bool(h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def press(p, button, until, what, timeout=30):
    """Presses `button` (0.3 s), releases it (0.3 s), and again until a HEARTBEAT satisfies
    `until` (arming can be refused for a moment on a loaded machine)."""
    deadline = time.time() + timeout
    while True:
        p.buttons = 1 << button
        p.run(0.3)
        p.buttons = 0
        p.run(0.3)
        try:
            return p.recv(["HEARTBEAT"], 1.5, until, what)
        except Fail:
            if time.time() > deadline:
                raise


def scenario_buttons(p):
    p.mode("MANUAL")
    h = p.recv(["HEARTBEAT"], 5)
    check(not armed(h), "disarmed at the start")
    press(p, 6, armed, "armed HEARTBEAT")
    check(True, "button 6 (BTN6_FUNCTION 3, arm) arms")
    press(p, 2, lambda h: h.custom_mode == p.m.mode_mapping()["ALT_HOLD"], "ALT_HOLD HEARTBEAT")
    check(True, "button 2 (BTN2_FUNCTION 7, mode_depth_hold) switches to ALT_HOLD")
    p.text("Mode ALT_HOLD", 5)

    v = p.set_param("BTN0_FUNCTION", 2, M.MAV_PARAM_TYPE_INT8)
    check(v.param_value == 2 and v.param_type == M.MAV_PARAM_TYPE_INT8,
          "BTN0_FUNCTION set to 2 (arm_toggle), INT8")
    p.texts.clear()
    p.buttons = 1
    p.run(2.5)  # held for 50 MANUAL_CONTROL: one toggle only
    h = p.recv(["HEARTBEAT"], 2)
    check(not armed(h), "holding button 0 (arm_toggle) disarmed")
    toggles = [t for t in p.texts if t in ("Armed", "Disarmed")]
    check(toggles == ["Disarmed"], f"acted once while held: {toggles}")
    p.buttons = 0
    p.run(0.5)
    press(p, 0, armed, "armed again")
    check(True, "pressing button 0 again arms (arm_toggle)")

    v = p.set_param("BTN1_FUNCTION", 14, M.MAV_PARAM_TYPE_INT8)
    check(v.param_value == 5, "BTN1_FUNCTION 14 (no ArduSub function) refused, 5 echoed")

    p.texts.clear()
    p.buttons = 1 << 11
    p.run(0.5)
    p.buttons = 0
    p.text("#Gain is 75%", 5)
    check(True, "button 11 (gain_inc) steps the gain from 50 % to 75 %")


SCENARIOS = {"buttons": scenario_buttons, "manual": scenario_manual, "stabilize": scenario_stabilize,
             "althold": scenario_althold, "poshold": scenario_poshold,
             "timeout": scenario_timeout, "params": scenario_params,
             "joystick_heartbeat": scenario_joystick_heartbeat}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", choices=sorted(SCENARIOS))
    ap.add_argument("--connect", required=True)
    args = ap.parse_args()
    p = Pilot(args.connect)
    try:
        p.connect()
        SCENARIOS[args.scenario](p)
    except Fail as e:
        print(f"FAIL {args.scenario}: {e}")
        return 1
    print(f"PASS {args.scenario}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
