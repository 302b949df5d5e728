"""The smallest robot-side consumer of `hara live`: what the person does now, and will do next.

Needs only pyzmq and msgpack (pip install pyzmq msgpack), not hara. Run `hara live ...`, then:

    python examples/robot_subscriber.py tcp://127.0.0.1:5556
"""

import json
import sys

import msgpack
import zmq

address = sys.argv[1] if len(sys.argv) > 1 else "tcp://127.0.0.1:5556"
socket = zmq.Context().socket(zmq.SUB)
socket.setsockopt(zmq.RCVHWM, 10)  # keep only the newest messages if this loop falls behind
for topic in (b"hara.recognition", b"hara.anticipation", b"hara.status"):
    socket.setsockopt(zmq.SUBSCRIBE, topic)
socket.connect(address)
while True:
    topic, payload = socket.recv_multipart()
    message = json.loads(payload) if payload[:1] == b"{" else msgpack.unpackb(payload)  # hara live --json, or not
    if message.get("schema") != 1:
        continue  # a layout this consumer does not know
    t = message["session_time_s"]
    if topic == b"hara.recognition":
        print(f"{t:8.2f} s now: {message['label']} ({message['confidence']:.2f}), gaze {message['inputs']['gaze']}")
    elif topic == b"hara.anticipation" and message["top"]:
        best = message["top"][0]
        hand_end = best["hand_trajectory"][-1] if best["hand_trajectory"] else None
        print(f"{t:8.2f} s next: {best['label']} {best['object'] or ''} (hand to {hand_end})")
    elif topic == b"hara.status" and not message["sources"]["mocap"]["alive"]:
        print(f"{t} motion capture is silent: stop the robot")
