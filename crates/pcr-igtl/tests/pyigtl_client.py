"""A pyigtl OpenIGTLink client: the independent peer of pcr-igtl's publisher test.

Connects to 127.0.0.1:PORT, receives COUNT TRANSFORMs of DEVICE and prints each as a JSON
line {"device", "timestamp", "header_version", "matrix" (4x4, mm)}; exits 0 after COUNT
messages, 1 when they do not come within the time limit.
Usage: pyigtl_client.py PORT DEVICE COUNT
"""

import json
import sys
import time

import pyigtl

TIME_LIMIT_S = 20.0


def main():
    port, device, count = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    deadline = time.time() + TIME_LIMIT_S
    received = 0
    while received < count:
        left = deadline - time.time()
        if left <= 0:
            print("only %d of %d messages came" % (received, count), file=sys.stderr)
            sys.exit(1)
        message = client.wait_for_message(device, timeout=min(left, 1.0))
        if message is None:
            continue
        print(json.dumps({
            "device": message.device_name,
            "timestamp": message.timestamp,
            "header_version": message.header_version,
            "matrix": [[float(v) for v in row] for row in message.matrix],
        }), flush=True)
        received += 1
    client.stop()


if __name__ == "__main__":
    main()
