#!/usr/bin/env python3
"""Fly `ckmpilot sim --flavour px4` with MAVSDK (the native `mavsdk` package, 4.x) and check it.

Usage: mavsdk_check.py CKMPILOT WAYPOINTS PARAMS_JSON

Starts `CKMPILOT sim --flavour px4 --listen 127.0.0.1:0` in real time (PX4's offboard rules
count setpoint gaps in vehicle time, and MAVSDK streams at its own wall-clock rate), connects
MAVSDK to it and goes through what a MAVSDK user does: wait until the vehicle is healthy and
armable, download every parameter (compared with PARAMS_JSON's table), upload the mission in
WAYPOINTS (without its home line, as PX4 numbers missions from 0) and download it back, arm,
take off, fly an offboard velocity, stop offboard, land. Prints one JSON object
{"checks": {...}, "failed": [...]}; exits 1 if a check fails.
"""

import json
import os
import sys

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import Telemetry

from mavcheck_common import (ITEM_FIELDS, ITEM_FLOATS, check, read_wpl, report, same_item,
                             start_sim, stop_sim, until)

def mission_items(path):
    """The WPL items after the home line, numbered from 0 (PX4's numbering), as MAVSDK's."""
    rows = [r for r in read_wpl(path) if r["seq"] != 0]
    return [MissionItem(seq=k, frame=r["frame"], command=r["command"], current=1 if k == 0 else 0,
                        autocontinue=r["autocontinue"], param1=r["param1"], param2=r["param2"],
                        param3=r["param3"], param4=r["param4"], x=r["x"], y=r["y"], z=r["z"],
                        mission_type=0)
            for k, r in enumerate(rows)]


def run(port, waypoints, expected):
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    r = mav.add_any_connection(f"udpout://127.0.0.1:{port}")
    system = mav.first_autopilot(10.0)
    check("connect", system is not None, r)
    if system is None:
        return
    tel, act, param = Telemetry(system), Action(system), Param(system)
    health = until(lambda: (lambda h: h if h.is_armable and h.is_global_position_ok
                            and h.is_local_position_ok and h.is_home_position_ok else None)(tel.health()), 30)
    check("healthy_and_armable", health is not None, tel.health())

    got = param.get_all_params()
    names = {p.name: p.value for p in got.float_params}
    names.update({p.name: p.value for p in got.int_params})
    table = expected["table"]
    missing = sorted(set(table) - set(names))
    wrong = sorted(k for k in table if k in names and abs(names[k] - table[k]) > 1e-4 * max(1.0, abs(table[k])))
    check("param_download_matches_table", not missing and not wrong and len(names) == len(table),
          f"{len(names)} of {len(table)}; missing {missing[:5]}; different {wrong[:5]}")

    mission = MissionRaw(system)
    items = mission_items(waypoints)
    want = [dict((k, getattr(i, k)) for k in ITEM_FIELDS + ITEM_FLOATS) for i in items]
    mission.upload_mission(items)
    back = mission.download_mission()
    bad = [w["seq"] for w, b in zip(want, back) if not same_item(w, b)]
    check("mission_upload_download", len(back) == len(items) and not bad,
          f"{len(back)} of {len(items)}, differing {bad}")

    act.arm()
    act.takeoff()
    up = until(lambda: tel.position().relative_altitude_m > 2.0, 20)
    check("arm_and_takeoff", up is not None, tel.position())
    until(lambda: str(tel.flight_mode()).endswith("HOLD"), 10)

    off = Offboard(system)
    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    off.start()
    off.set_velocity_ned(VelocityNedYaw(5.0, 0.0, 0.0, 0.0))
    fast = until(lambda: tel.position_velocity_ned().velocity.north_m_s > 4.0, 10)
    check("offboard_velocity", fast is not None and off.is_active(), tel.position_velocity_ned().velocity)
    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    off.stop()
    act.land()
    down = until(lambda: not tel.armed(), 30)
    check("land_and_disarm", down is not None, tel.landed_state())


def main():
    ckmpilot, waypoints, params_json = sys.argv[1:4]
    expected = json.load(open(params_json))
    sim, port = start_sim(ckmpilot, ["--flavour", "px4", "--record", os.devnull])
    try:
        run(port, waypoints, expected)
    except Exception as e:  # a MAVSDK error is a failed check, reported with the rest
        check("no_mavsdk_error", False, repr(e))
    finally:
        stop_sim(sim)
    os._exit(report())


if __name__ == "__main__":
    main()
