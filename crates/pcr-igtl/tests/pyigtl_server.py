"""A pyigtl OpenIGTLink server: the independent peer of pcr-igtl's tracker client test.

Listens on 127.0.0.1 at a free port and prints {"port": N}. Once a client has connected
it sends COUNT rounds of two TRANSFORMs, BaseToTracker (header version 1) and
TipToTracker (header version 2 with metadata), with a STRING between them (a type the
client must skip), then prints {"sent": {device: {"timestamp": s, "matrix": 4x4 mm}}}
with the last values of each device. Then it sends nothing more and exits when a line
arrives on stdin (the process exit closes the connection). With PERIOD_S it waits that
long after each round, as a tracker streaming at 1/PERIOD_S Hz (pcrd's test); without,
it sends the rounds back to back. Usage: pyigtl_server.py COUNT [PERIOD_S]
"""

import json
import math
import os
import sys
import time

import numpy as np
import pyigtl

CONNECT_TIMEOUT_S = 20.0
EPOCH = 1766000000.25


def rotation(axis, angle):
    """The 3x3 rotation about the unit vector `axis` by `angle` (Rodrigues)."""
    x, y, z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def matrix(axis, angle, translation_mm):
    m = np.eye(4)
    m[:3, :3] = rotation(axis, angle)
    m[:3, 3] = translation_mm
    # pyigtl sends float32: report exactly what goes on the wire.
    return m.astype(np.float32)


def main():
    count = int(sys.argv[1])
    period_s = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
    server = pyigtl.OpenIGTLinkServer(port=0, local_server=True)
    print(json.dumps({"port": server.server_address[1]}), flush=True)
    deadline = time.time() + CONNECT_TIMEOUT_S
    while not server.is_connected():
        if time.time() > deadline:
            print("no client connected", file=sys.stderr)
            os._exit(1)
        time.sleep(0.01)
    sent = {}
    for i in range(count):
        stamp = EPOCH + i
        base = matrix([0, 0, 1], 0.3 + 0.01 * i, [100.0 + i, -50.0, 1200.0])
        tip = matrix([1, 1, 0], 0.7, [10.0, 20.0 + i, 1300.5])
        message = pyigtl.TransformMessage(base, timestamp=stamp, device_name="BaseToTracker")
        server.send_message(message, wait=True)
        note = pyigtl.StringMessage("round %d" % i, timestamp=stamp, device_name="Note")
        server.send_message(note, wait=True)
        message = pyigtl.TransformMessage(tip, timestamp=stamp + 0.5, device_name="TipToTracker")
        message.header_version = 2
        message.message_id = i
        message.metadata = {"TransformStatus": "OK"}
        server.send_message(message, wait=True)
        sent["BaseToTracker"] = {"timestamp": stamp, "matrix": base.tolist()}
        sent["TipToTracker"] = {"timestamp": stamp + 0.5, "matrix": tip.tolist()}
        time.sleep(period_s)
    print(json.dumps({"sent": sent}), flush=True)
    sys.stdin.readline()
    os._exit(0)


if __name__ == "__main__":
    main()
