#!/usr/bin/env python3
"""Decode the agent's MAVLink stream with pymavlink (an independent implementation) and check it.

Usage: mavlink_interop.py FLIGHT.tlog KEY_HEX SYSID COMPID   (KEY_HEX "-": an unsigned log)

Reads the telemetry log the agent wrote (`--tlog`, both directions), verifies every frame's
MAVLink 2 signature with the key, and checks the agent's own frames (source SYSID/COMPID):
HEARTBEAT as an onboard controller, SET_POSITION_TARGET_LOCAL_NED with the velocity + yaw type
mask 0x09C7 in MAV_FRAME_LOCAL_NED, COMMAND_LONG and NAMED_VALUE_FLOAT. Then decodes the log again
with a wrong key, which must verify nothing (a signed log only). Prints one JSON object; exits 1
if a check fails.
"""

import json
import os
import sys

# pymavlink picks the protocol version at import time.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402


def decode(path, key, sysid, compid):
    conn = mavutil.mavlink_connection(path, dialect="ardupilotmega", robust_parsing=True)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=False, allow_unsigned_callback=None)
    counts, unsigned, bad = {}, 0, 0
    setpoints, heartbeats, commands, named = [], [], [], set()
    while True:
        m = conn.recv_match(blocking=False)
        if m is None:
            break
        t = m.get_type()
        if t == "BAD_DATA":
            bad += 1
            continue
        if (m.get_srcSystem(), m.get_srcComponent()) != (sysid, compid):
            continue
        counts[t] = counts.get(t, 0) + 1
        if key is not None and not m.get_signed():
            unsigned += 1
        if t == "SET_POSITION_TARGET_LOCAL_NED":
            setpoints.append(m)
        elif t == "HEARTBEAT":
            heartbeats.append(m)
        elif t == "COMMAND_LONG":
            commands.append(m.command)
        elif t == "NAMED_VALUE_FLOAT":
            named.add(m.name)
    sig = conn.mav.signing
    if key is None:
        sig.goodsig_count = sig.badsig_count = 0
    return {
        "counts": counts,
        "unsigned_from_agent": unsigned,
        "bad_data": bad,
        "good_signatures": sig.goodsig_count,
        "bad_signatures": sig.badsig_count,
        "setpoints": setpoints,
        "heartbeats": heartbeats,
        "commands": sorted(set(commands)),
        "named": sorted(named),
    }


def main():
    path, key_hex, sysid, compid = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    key = None if key_hex == "-" else bytes.fromhex(key_hex)
    r = decode(path, key, sysid, compid)
    wrong = decode(path, bytes(b ^ 0xFF for b in key), sysid, compid) if key else None
    problems = []
    sp, hb = r["setpoints"], r["heartbeats"]
    if not sp:
        problems.append("no SET_POSITION_TARGET_LOCAL_NED from the agent")
    masks = sorted({m.type_mask for m in sp})
    frames = sorted({m.coordinate_frame for m in sp})
    if masks != [0x09C7]:
        problems.append(f"type masks {masks}, expected [0x09C7 = 2503]")
    if frames != [mavutil.mavlink.MAV_FRAME_LOCAL_NED]:
        problems.append(f"coordinate frames {frames}, expected [1] (MAV_FRAME_LOCAL_NED)")
    if not hb or any(
        m.type != mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
        or m.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID
        for m in hb
    ):
        problems.append("agent heartbeats missing or not MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID")
    if r["unsigned_from_agent"]:
        problems.append(f"{r['unsigned_from_agent']} agent frames decoded without a valid signature")
    if r["bad_signatures"]:
        problems.append(f"{r['bad_signatures']} frames failed signature verification with the right key")
    for need in ("COMMAND_LONG", "NAMED_VALUE_FLOAT"):
        if need not in r["counts"]:
            problems.append(f"no {need} from the agent")
    if wrong and (wrong["good_signatures"] or wrong["counts"]):
        problems.append("frames verified with a wrong key: the signature check is not real")
    out = {
        "agent_messages": r["counts"],
        "good_signatures": r["good_signatures"],
        "type_masks": masks,
        "frames": frames,
        "commands": r["commands"],
        "named_values": r["named"],
        "wrong_key_verified": wrong["good_signatures"] if wrong else None,
        "wrong_key_rejected_frames": wrong["bad_data"] if wrong else None,
        "problems": problems,
    }
    print(json.dumps(out))
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
