"""A pyigtl OpenIGTLink client: the independent peer of pcr-igtl's publisher test and of
the emulated tracker's (crates/pcr-cli/tests/emulate_tracker.rs).

Connects to 127.0.0.1:PORT, receives COUNT TRANSFORMs of each DEVICE (one name, or several
separated by commas) and prints each as a JSON line {"device", "timestamp",
"header_version", "matrix" (4x4, mm)}; exits 0 once every device has sent COUNT, 1 when
they do not come within the time limit.
Usage: pyigtl_client.py PORT DEVICE[,DEVICE...] COUNT
"""

import json
import sys
import time

import pyigtl

TIME_LIMIT_S = 20.0


def main():
    port, devices, count = int(sys.argv[1]), sys.argv[2].split(","), int(sys.argv[3])
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    deadline = time.time() + TIME_LIMIT_S
    received = {device: 0 for device in devices}
    while min(received.values()) < count:
        left = deadline - time.time()
        if left <= 0:
            print("only %s of %d messages each came" % (received, count), file=sys.stderr)
            sys.exit(1)
        for device in [d for d in devices if received[d] < count]:
            message = client.wait_for_message(device, timeout=min(left, 0.2))
            if message is None:
                continue
            print(json.dumps({
                "device": message.device_name,
                "timestamp": message.timestamp,
                "header_version": message.header_version,
                "matrix": [[float(v) for v in row] for row in message.matrix],
            }), flush=True)
            received[device] += 1
    client.stop()


if __name__ == "__main__":
    main()
