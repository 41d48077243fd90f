#!/usr/bin/env python3
"""Fly `ckmpilot sim` with pymavlink as ground software would, and check every answer.

Usage: gcs_check.py CKMPILOT WAYPOINTS PARAMS_JSON

Starts `CKMPILOT sim --listen 127.0.0.1:0 --out 127.0.0.1:W --speedup 20` (ArduPilot flavour)
and talks to it as two ground stations (system 255 and 254) plus a silent watcher on port W:

- telemetry without asking (default streams), health (SYS_STATUS pre-arm bit, GPS 3-D fix,
  EXTENDED_SYS_STATE on the ground), the `--out` watcher and both stations receiving it;
- REQUEST_DATA_STREAM (rate and stop), PING, TIMESYNC, AUTOPILOT_VERSION, COMMAND_INT;
- COMMAND_ACK going to the station that sent the command, addressed to it, and not the other;
- the parameter list against PARAMS_JSON (the table; every value of the `sitl-configs` file it
  names must be in it), PARAM_SET / PARAM_REQUEST_READ;
- the mission WAYPOINTS (`QGC WPL 110`, e.g. `ckmpilot plan`'s mission.waypoints) and the
  `mission.plan` beside it (as QGroundControl uploads it) uploaded with MISSION_ITEM_INT and
  downloaded back identical, an empty fence list;
- GUIDED: arm, takeoff, a velocity setpoint, a position setpoint, DO_REPOSITION by COMMAND_INT,
  an unsupported type mask answered in a STATUSTEXT;
- AUTO with MISSION_START: the uploaded mission flown to its last item, landed and disarmed.

Prints one JSON object {"checks": {name: {"ok": bool, "detail": str}}, ...}; exits 1 if a check
fails.
"""

import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from mavcheck_common import check, f32, read_wpl, report, same_item, start_sim, stop_sim  # noqa: E402

mav = mavutil.mavlink
SPEEDUP = 20
def wait(conn, types, timeout=3.0, cond=lambda m: True):
    """The first message of `types` satisfying `cond` within `timeout` wall seconds, or None."""
    end = time.time() + timeout
    while time.time() < end:
        m = conn.recv_match(type=types, blocking=True, timeout=max(0.01, end - time.time()))
        if m is not None and cond(m):
            return m
    return None


def drain(conn, seconds):
    """Every message received for `seconds`."""
    out, end = [], time.time() + seconds
    while time.time() < end:
        m = conn.recv_match(blocking=True, timeout=max(0.01, end - time.time()))
        if m is not None:
            out.append(m)
    return out


def command(conn, cmd, params, timeout=3.0):
    """COMMAND_LONG; the COMMAND_ACK for it (or None)."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return wait(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd)


def read_plan(path):
    """A QGroundControl `.plan`'s mission as QGC uploads it to ArduPilot: the planned home as
    item 0, then its items (null parameters as NaN)."""
    m = json.load(open(path))["mission"]
    home = m["plannedHomePosition"]
    rows = [dict(command=16, frame=0, params=[0, 0, 0, 0] + home, autoContinue=True)]
    rows += [i for i in m["items"] if i.get("type") == "SimpleItem"]
    items = []
    for seq, r in enumerate(rows):
        p = [float("nan") if v is None else float(v) for v in r["params"]]
        items.append(dict(
            seq=seq, current=1 if seq == 0 else 0, frame=r["frame"], command=r["command"],
            param1=p[0], param2=p[1], param3=p[2], param4=p[3],
            x=int(round(p[4] * 1e7)), y=int(round(p[5] * 1e7)), z=p[6],
            autocontinue=int(r["autoContinue"])))
    return items


def upload(conn, items):
    conn.mav.mission_count_send(1, 1, len(items), mav.MAV_MISSION_TYPE_MISSION)
    sent = 0
    end = time.time() + 20
    while time.time() < end:
        m = wait(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3.0)
        if m is None:
            return False, "no request or ack"
        if m.get_type() == "MISSION_ACK":
            return m.type == mav.MAV_MISSION_ACCEPTED, f"ack {m.type} after {sent} items"
        i = items[m.seq]
        conn.mav.mission_item_int_send(
            1, 1, i["seq"], i["frame"], i["command"], i["current"], i["autocontinue"],
            i["param1"], i["param2"], i["param3"], i["param4"], i["x"], i["y"], i["z"],
            mav.MAV_MISSION_TYPE_MISSION)
        sent += 1
    return False, "upload timed out"


def download(conn, mission_type=mav.MAV_MISSION_TYPE_MISSION):
    conn.mav.mission_request_list_send(1, 1, mission_type)
    c = wait(conn, "MISSION_COUNT", 3.0, lambda m: m.mission_type == mission_type)
    if c is None:
        return None
    got = []
    for seq in range(c.count):
        conn.mav.mission_request_int_send(1, 1, seq, mission_type)
        m = wait(conn, "MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s)
        if m is None:
            return got
        got.append(m)
    conn.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, mission_type)
    return got


def set_mode(conn, custom):
    ack = command(conn, mav.MAV_CMD_DO_SET_MODE, [1, custom])
    return ack is not None and ack.result == 0


def stream_until(conn, send, done, timeout):
    """Calls `send` at 50 Hz (wall) until `done(message)` for a LOCAL_POSITION_NED."""
    end = time.time() + timeout
    while time.time() < end:
        send()
        m = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.02)
        if m is not None and done(m):
            return m
    return None


def main():
    ckmpilot, waypoints, params_json = sys.argv[1:4]
    expected = json.load(open(params_json))
    watch = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=250)
    out_port = watch.port.getsockname()[1]
    record = os.path.join(os.path.dirname(os.path.abspath(params_json)), "sim-record.json")
    sim, port = start_sim(ckmpilot, ["--out", f"127.0.0.1:{out_port}", "--speedup", str(SPEEDUP),
                                     "--record", record])
    try:
        run(watch, port, expected, waypoints)
    finally:
        stop_sim(sim)
    sys.exit(report())


def run(watch, port, expected, waypoints):
    a = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    b = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254, source_component=190)
    for c in (a, b):
        c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = a.wait_heartbeat(timeout=5)
    check("heartbeat", hb is not None and hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA, hb)

    seen = {m.get_type() for m in drain(a, 1.0)}
    want = {"SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "VFR_HUD",
            "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HEARTBEAT"}
    check("default_streams", want <= seen, sorted(want - seen))
    w = {m.get_type() for m in drain(watch, 0.5)}
    check("out_address_gets_telemetry", {"HEARTBEAT", "ATTITUDE"} <= w, sorted(w))
    wb = {m.get_type() for m in drain(b, 0.5)}
    check("second_station_gets_telemetry", {"HEARTBEAT", "ATTITUDE"} <= wb, sorted(wb))

    s = wait(a, "SYS_STATUS")
    g = wait(a, "GPS_RAW_INT")
    e = wait(a, "EXTENDED_SYS_STATE")
    prearm = mav.MAV_SYS_STATUS_PREARM_CHECK
    check("healthy",
          s is not None and s.onboard_control_sensors_health & prearm
          and g is not None and g.fix_type >= 3
          and e is not None and e.landed_state == mav.MAV_LANDED_STATE_ON_GROUND,
          (s, g, e))
    bat = wait(a, "BATTERY_STATUS")
    check("battery", bat is not None and 0 < bat.battery_remaining <= 100 and bat.voltages[0] > 10000, bat)

    # REQUEST_DATA_STREAM: EXTRA1 (ATTITUDE) at 10 Hz, then off.
    a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 10, 1)
    drain(a, 0.2)
    t = [m.time_boot_ms for m in drain(a, 1.0) if m.get_type() == "ATTITUDE"]
    gaps = sorted(t2 - t1 for t1, t2 in zip(t, t[1:]))
    median = gaps[len(gaps) // 2] if gaps else None
    check("request_data_stream_rate", median is not None and 80 <= median <= 120, f"median gap {median} ms")
    a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 0, 0)
    drain(a, 0.2)
    n = sum(1 for m in drain(a, 0.5) if m.get_type() == "ATTITUDE")
    check("request_data_stream_stop", n == 0, f"{n} ATTITUDE after the stop")
    a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 4, 1)

    a.mav.ping_send(int(time.time() * 1e6), 7, 0, 0)
    p = wait(a, "PING", 2.0, lambda m: m.seq == 7)
    check("ping", p is not None and p.target_system == 255, p)
    a.mav.timesync_send(0, 123456789)
    ts = wait(a, "TIMESYNC", 2.0, lambda m: m.ts1 == 123456789)
    check("timesync", ts is not None and ts.tc1 > 0, ts)
    ack = command(a, mav.MAV_CMD_REQUEST_MESSAGE, [mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
    v = wait(a, "AUTOPILOT_VERSION", 2.0)
    caps = mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    check("autopilot_version", ack is not None and ack.result == 0 and v is not None
          and v.capabilities & caps == caps, v)

    # Each station gets its own ACK, addressed to it; the other gets none.
    drain(b, 0.1)
    ack_a = command(a, mav.MAV_CMD_SET_MESSAGE_INTERVAL, [mav.MAVLINK_MSG_ID_VFR_HUD, 500000])
    stray = [m for m in drain(b, 0.4) if m.get_type() == "COMMAND_ACK"]
    check("ack_to_sender_a", ack_a is not None and ack_a.result == 0 and ack_a.target_system == 255
          and not stray, (ack_a, stray))
    drain(a, 0.1)
    ack_b = command(b, mav.MAV_CMD_REQUEST_MESSAGE, [mav.MAVLINK_MSG_ID_HOME_POSITION])
    stray = [m for m in drain(a, 0.4) if m.get_type() == "COMMAND_ACK"]
    check("ack_to_sender_b", ack_b is not None and ack_b.result == 0 and ack_b.target_system == 254
          and not stray, (ack_b, stray))

    # COMMAND_INT: a supported and an unsupported command.
    a.mav.command_int_send(1, 1, 0, mav.MAV_CMD_REQUEST_MESSAGE, 0, 0,
                           mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0)
    ok = wait(a, "COMMAND_ACK", 2.0, lambda m: m.command == mav.MAV_CMD_REQUEST_MESSAGE)
    a.mav.command_int_send(1, 1, 0, mav.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    no = wait(a, "COMMAND_ACK", 2.0, lambda m: m.command == mav.MAV_CMD_DO_DIGICAM_CONTROL)
    check("command_int", ok is not None and ok.result == 0 and no is not None
          and no.result == mav.MAV_RESULT_UNSUPPORTED, (ok, no))

    params_check(a, b, expected)
    plan = read_plan(os.path.join(os.path.dirname(waypoints), "mission.plan"))
    ok, detail = upload(a, plan)
    got = download(a) or []
    diff = [i["seq"] for i, m in zip(plan, got) if not same_item(i, m)]
    check("qgc_plan_upload_download", ok and len(got) == len(plan) and not diff,
          f"{detail}; {len(got)} of {len(plan)} items, differing: {diff}")
    items = read_wpl(waypoints)
    ok, detail = upload(a, items)
    check("mission_upload", ok, detail)
    got = download(a) or []
    diff = [i["seq"] for i, m in zip(items, got) if not same_item(i, m)]
    check("mission_download_identical", len(got) == len(items) and not diff,
          f"{len(got)} of {len(items)} items, differing: {diff}")
    fence = download(a, mav.MAV_MISSION_TYPE_FENCE)
    check("fence_list_empty", fence == [], fence)

    guided_flight(a)
    auto_mission(a, items)


def params_check(a, b, expected):
    table = expected["table"]
    a.mav.param_request_list_send(1, 1)
    got, count = {}, None
    end = time.time() + 10
    while time.time() < end and (count is None or len(got) < count):
        m = wait(a, "PARAM_VALUE", 2.0)
        if m is None:
            break
        count = m.param_count
        got[m.param_index] = (m.param_id, m.param_value)
    names = {n: v for n, v in got.values()}
    check("param_list_matches_table",
          count == len(table) and names == {k: f32(v) for k, v in table.items()},
          f"{len(names)} of {count}; missing {sorted(set(table) - set(names))[:5]}")
    file_ok = []
    for line in open(expected["file"]):
        line = line.split("#")[0].strip()
        if not line:
            continue
        name, value = line.replace(",", " ").split()
        if name in expected["airframe"]:
            continue
        file_ok.append(names.get(name) == f32(float(value)) or name)
    bad = [x for x in file_ok if x is not True]
    check("param_list_holds_the_sitl_file", file_ok and not bad, bad)
    old = names.get("WPNAV_SPEED")
    a.mav.param_set_send(1, 1, b"WPNAV_SPEED", 1500.0, mav.MAV_PARAM_TYPE_REAL32)
    echo = wait(a, "PARAM_VALUE", 2.0, lambda m: m.param_id == "WPNAV_SPEED")
    other = wait(b, "PARAM_VALUE", 2.0, lambda m: m.param_id == "WPNAV_SPEED")
    a.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
    read = wait(a, "PARAM_VALUE", 2.0, lambda m: m.param_id == "WPNAV_SPEED")
    check("param_set_and_read", echo is not None and echo.param_value == 1500.0
          and other is not None and read is not None and read.param_value == 1500.0, (echo, read))
    a.mav.param_set_send(1, 1, b"WPNAV_SPEED", old, mav.MAV_PARAM_TYPE_REAL32)
    wait(a, "PARAM_VALUE", 2.0, lambda m: m.param_id == "WPNAV_SPEED")


def guided_flight(a):
    ok = set_mode(a, 4)
    arm = command(a, mav.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    to = command(a, mav.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, 0, 0, 0, 20])
    up = wait(a, "GLOBAL_POSITION_INT", 10.0, lambda m: m.relative_alt >= 19500)
    air = wait(a, "EXTENDED_SYS_STATE", 3.0, lambda m: m.landed_state == mav.MAV_LANDED_STATE_IN_AIR)
    check("guided_takeoff", ok and arm is not None and arm.result == 0 and to is not None
          and to.result == 0 and up is not None and air is not None, (arm, to, up))
    vel_only = 0x0DC7
    fast = stream_until(
        a, lambda: a.mav.set_position_target_local_ned_send(0, 1, 1, 1, vel_only, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0),
        lambda m: m.vx > 4.5, 5.0)
    check("velocity_setpoint", fast is not None, fast)
    here = wait(a, "LOCAL_POSITION_NED", 2.0)
    pos_only = 0x0DF8
    tx, ty = here.x, here.y + 30.0
    there = stream_until(
        a, lambda: a.mav.set_position_target_local_ned_send(0, 1, 1, 1, pos_only, tx, ty, here.z, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda m: abs(m.x - tx) < 2 and abs(m.y - ty) < 2, 10.0)
    check("position_setpoint", there is not None, (tx, ty, there))
    accel_only = 0x0C3F
    a.mav.set_position_target_local_ned_send(0, 1, 1, 1, accel_only, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0)
    txt = wait(a, "STATUSTEXT", 2.0, lambda m: "not supported" in m.text)
    check("unsupported_setpoint_answered", txt is not None, txt)
    g = wait(a, "GLOBAL_POSITION_INT", 2.0)
    lat = g.lat + 1800  # about 20 m north
    a.mav.command_int_send(1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_DO_REPOSITION, 0, 0,
                           -1, 0, 0, float("nan"), lat, g.lon, 20.0)
    ack = wait(a, "COMMAND_ACK", 2.0, lambda m: m.command == mav.MAV_CMD_DO_REPOSITION)
    moved = wait(a, "GLOBAL_POSITION_INT", 10.0, lambda m: abs(m.lat - lat) < 30)
    check("reposition_by_command_int", ack is not None and ack.result == 0 and moved is not None, (ack, moved))


def auto_mission(a, items):
    last = len(items) - 1
    ok = set_mode(a, 3)
    start = command(a, 300, [0, 0])  # MAV_CMD_MISSION_START
    reached = []
    end = time.time() + 90
    landed = None
    while time.time() < end:
        m = a.recv_match(type=["MISSION_ITEM_REACHED", "HEARTBEAT", "EXTENDED_SYS_STATE"],
                         blocking=True, timeout=1.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ITEM_REACHED" and (not reached or reached[-1] != m.seq):
            reached.append(m.seq)
        if (reached and reached[-1] == last and m.get_type() == "HEARTBEAT"
                and not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED):
            landed = m
            break
    state = wait(a, "EXTENDED_SYS_STATE", 3.0)
    check("auto_flies_the_mission_to_the_last_item",
          ok and start is not None and start.result == 0 and reached == list(range(1, last + 1))
          and landed is not None and state is not None
          and state.landed_state == mav.MAV_LANDED_STATE_ON_GROUND,
          f"mode {ok}, start {start}; reached {reached} of 1..{last}; disarmed {landed is not None}")


if __name__ == "__main__":
    main()
