"""What `gcs_check.py` (pymavlink) and `mavsdk_check.py` (MAVSDK) share: the named checks and
their report, starting `ckmpilot sim` on a free port, reading a `QGC WPL 110` file and comparing
mission items as the wire carries them (float32)."""

import json
import math
import re
import signal
import struct
import subprocess
import sys
import threading
import time

checks = {}


def check(name, ok, detail=""):
    """Records check `name` (passed if `ok`) with `detail`; returns `ok`."""
    checks[name] = {"ok": bool(ok), "detail": str(detail)}
    return ok


def until(pred, timeout, step=0.05):
    """The first truthy `pred()` within `timeout` wall seconds, or None."""
    end = time.time() + timeout
    while time.time() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return None


def start_sim(ckmpilot, args):
    """Starts `ckmpilot sim --listen 127.0.0.1:0 ARGS`; (process, the port it listens on)."""
    p = subprocess.Popen([ckmpilot, "sim", "--listen", "127.0.0.1:0", *args],
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    end = time.time() + 60
    port, lines = None, []
    while time.time() < end and port is None:
        line = p.stderr.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
        if m:
            port = int(m.group(1))
    if port is None:
        p.kill()
        raise SystemExit("ckmpilot sim did not say where it listens: " + "".join(lines))
    # Keep reading its log so the pipe never fills.
    threading.Thread(target=lambda: [None for _ in p.stderr], daemon=True).start()
    return p, port


def stop_sim(p):
    """Stops the simulator as Ctrl-C would (killed if it does not end within 10 s)."""
    p.send_signal(signal.SIGINT)
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()


def report():
    """Prints the checks as one JSON object; the exit code: 1 if a check failed."""
    failed = [k for k, v in checks.items() if not v["ok"]]
    print(json.dumps({"checks": checks, "failed": failed}))
    sys.stdout.flush()
    return 1 if failed else 0


def read_wpl(path):
    """QGC WPL 110 lines as MISSION_ITEM_INT field dicts (home line included, as seq 0)."""
    items = []
    with open(path) as f:
        head = f.readline().strip()
        if head != "QGC WPL 110":
            raise SystemExit(f"{path}: not a QGC WPL 110 file (first line {head!r})")
        for line in f:
            a = line.split()
            if len(a) != 12:
                continue
            frame = int(a[2])
            scale = 1e7 if frame in (0, 3, 5, 6, 10, 11) else 1e4
            items.append(dict(
                seq=int(a[0]), current=int(a[1]), frame=frame, command=int(a[3]),
                param1=float(a[4]), param2=float(a[5]), param3=float(a[6]), param4=float(a[7]),
                x=int(round(float(a[8]) * scale)), y=int(round(float(a[9]) * scale)),
                z=float(a[10]), autocontinue=int(a[11])))
    return items


def f32(x):
    """`x` as a float32 round trip (what a MAVLink float field carries)."""
    return struct.unpack("f", struct.pack("f", x))[0]


def same_f32(a, b):
    """Whether `a` (received) is `b` (sent) as float32; NaN equals NaN."""
    return (math.isnan(a) and math.isnan(b)) or f32(a) == f32(b)


ITEM_FIELDS = ("seq", "frame", "command", "autocontinue", "x", "y")
ITEM_FLOATS = ("param1", "param2", "param3", "param4", "z")


def same_item(want, got):
    """Whether item `got` (an object with MISSION_ITEM_INT attributes) is the dict `want`."""
    return (all(getattr(got, k) == want[k] for k in ITEM_FIELDS)
            and all(same_f32(getattr(got, k), want[k]) for k in ITEM_FLOATS))
