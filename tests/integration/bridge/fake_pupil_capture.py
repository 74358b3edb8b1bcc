#!/usr/bin/python3
"""A fake Pupil Capture for metawall-bridge's integration tests (bridge_test.cpp).

Speaks Capture's network API as the bridge uses it: Pupil Remote, a REP socket on --remote-port
that answers "SUB_PORT" with the port of the IPC backbone's PUB socket and "t" with the current
Pupil time (seconds, as a string; Pupil time is its own clock, here the monotonic clock plus an
offset, so that a bridge that does not map it to the Unix clock is caught), and the PUB socket,
which sends multipart messages [topic, msgpack payload] like the Surface Tracker's.

It is controlled over UDP on 127.0.0.1 (--port-file names the port): each datagram is one JSON
command that says what it publishes, every 20 ms, until the next command:
  {"topic": "surfaces.wall", "gaze": [ENTRY, ...], "fixations": [ENTRY, ...]}
      a surface message; ENTRY is {"x": .., "y": .., "confidence": .., "on_surf": ..}, each key
      optional (a missing key is left out of the entry); "timestamp" is Pupil time now unless given
  {"topic": "...", "raw_hex": "c1ff"}   that payload as it is (garbage)
  {"silent": true}                      nothing
--port-file gets "remote=PORT", "pub=PORT" and "control=PORT" lines once everything is bound.
"""
import argparse
import json
import math
import os
import socket
import time

import msgpack
import zmq

PUPIL_EPOCH_OFFSET = 5000.0  # Pupil time = monotonic clock + this


def pupil_time():
    return time.monotonic() + PUPIL_EPOCH_OFFSET


def entry(spec, now):
    e = {"topic": "gaze.3d.01._on_surface"}
    if "x" in spec or "y" in spec:
        e["norm_pos"] = [float(spec.get("x", 0.5)), float(spec.get("y", 0.5))]
    if "confidence" in spec:
        e["confidence"] = float(spec["confidence"])
    e["on_surf"] = bool(spec.get("on_surf", True))
    e["timestamp"] = float(spec.get("timestamp", now))
    return e


def payload(command, now):
    if "raw_hex" in command:
        return bytes.fromhex(command["raw_hex"])
    message = {
        "topic": command["topic"],
        "name": command["topic"].split(".", 1)[-1],
        "uid": "1",
        "gaze_on_surfaces": [entry(s, now) for s in command.get("gaze", [])],
        "fixations_on_surfaces": [entry(s, now) for s in command.get("fixations", [])],
        "timestamp": now,
    }
    return msgpack.packb(message, use_bin_type=True)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--remote-port", type=int, default=0)
    parser.add_argument("--port-file", required=True)
    args = parser.parse_args()

    context = zmq.Context()
    remote = context.socket(zmq.REP)
    remote.setsockopt(zmq.LINGER, 0)
    if args.remote_port:
        remote.bind("tcp://127.0.0.1:%d" % args.remote_port)
        remote_port = args.remote_port
    else:
        remote_port = remote.bind_to_random_port("tcp://127.0.0.1")
    pub = context.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub_port = pub.bind_to_random_port("tcp://127.0.0.1")
    control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    control.bind(("127.0.0.1", 0))
    control.setblocking(False)

    tmp = args.port_file + ".tmp"
    with open(tmp, "w") as f:
        f.write("remote=%d\npub=%d\ncontrol=%d\n" % (remote_port, pub_port,
                                                     control.getsockname()[1]))
    os.rename(tmp, args.port_file)

    poller = zmq.Poller()
    poller.register(remote, zmq.POLLIN)
    command = {"silent": True}
    next_publish = time.monotonic()
    while True:
        timeout_ms = max(0, math.ceil((next_publish - time.monotonic()) * 1000))
        for sock, _ in poller.poll(timeout_ms):
            if sock is remote:
                request = remote.recv()
                if request == b"SUB_PORT":
                    remote.send_string(str(pub_port))
                elif request == b"t":
                    remote.send_string(repr(pupil_time()))
                else:
                    remote.send_string("Unknown command.")
        while True:
            try:
                data = control.recv(65536)
            except BlockingIOError:
                break
            command = json.loads(data)
        if time.monotonic() >= next_publish:
            next_publish += 0.02
            if not command.get("silent"):
                pub.send_multipart([command["topic"].encode(), payload(command, pupil_time())])


if __name__ == "__main__":
    main()
