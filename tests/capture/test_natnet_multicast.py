"""NatNet over multicast, as Motive streams by default: only inside a network namespace of the test's own.

The test starts a child Python under ``unshare -rn`` (a user and network namespace: no interface
but its own loopback, which it brings up and routes 224.0.0.0/4 to), and the stand-in Motive there
streams to Motive's default group 239.255.42.99 while two clients join it. Nothing is sent on the
machine's network: the child refuses to run if it sees any interface but ``lo``. Without
unprivileged user namespaces (or ``ip``) the test is skipped and says why.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
GROUP = "239.255.42.99"

CHILD = textwrap.dedent('''
    import json, socket, sys, time
    import numpy as np
    if [name for _, name in socket.if_nameindex()] != ["lo"]:
        sys.exit(3)  # not the test's own network namespace: send nothing
    from hara.capture.natnet.client import NatNetClient
    from hara.capture.natnet.scene_frames import RecordingFeed, SceneMapping
    from hara.capture.natnet.server import NatNetServer
    from hara_testing import make_recording

    recording = make_recording(frames=240)
    server = NatNetServer(RecordingFeed(recording, loop=True), host="127.0.0.1", multicast_group="{group}",
                          multicast_interface="127.0.0.1")
    clients = [NatNetClient("127.0.0.1", local_ip="127.0.0.1", multicast_group="{group}") for _ in range(2)]
    with server:
        for client in clients:
            client.start()
        ready = [client.wait_ready(5.0) for client in clients]
        for client in clients:
            client.poll()
        time.sleep(1.0)
        received = [client.poll() for client in clients]
        data = [list(client.data_address or ()) for client in clients]
        for client in clients:
            client.stop()
    out = {{"ready": ready, "data": data, "counts": [], "exact": [],
           "multicast_info": [c.server_info is not None and c.server_info.is_multicast for c in clients],
           "dropped": [c.frames_dropped for c in clients], "sent": server.frames_sent}}
    for client, frames in zip(clients, received):
        mapping = SceneMapping.from_definitions(recording.scene, client.definitions)
        objects, joints, _ = mapping.poses_of_frames([r.frame for r in frames])
        rows = (np.array([r.frame.frame_number for r in frames], dtype=np.int64) - 1) % len(recording)
        sent_objects = recording.object_poses[rows].astype(np.float32).astype(np.float64)
        exact = np.array_equal(objects, sent_objects, equal_nan=True)
        out["counts"].append(len(frames))
        out["exact"].append(bool(exact))
        out.setdefault("numbers", []).append([r.frame.frame_number for r in frames])
    print(json.dumps(out))
''')


def namespace_command(script: str) -> list[str]:
    setup = "ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec \"$0\" -c \"$1\""
    return ["unshare", "-rn", "sh", "-c", setup, sys.executable, script]


def namespaces_unavailable() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "needs unshare and ip (util-linux, iproute2)"
    probe = subprocess.run(["unshare", "-rn", "sh", "-c", "ip link set lo up"], capture_output=True, text=True,
                           timeout=20)
    if probe.returncode != 0:
        return f"unprivileged user and network namespaces are unavailable here: {probe.stderr.strip()[:200]}"
    return None


def test_frames_stream_to_a_multicast_group_inside_a_namespace_of_its_own() -> None:
    reason = namespaces_unavailable()
    if reason is not None:
        pytest.skip(f"the multicast test runs only in a network namespace of its own; {reason}")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")])}
    child = subprocess.run(namespace_command(CHILD.format(group=GROUP)), capture_output=True, text=True, env=env,
                           timeout=120)
    assert child.returncode == 0, child.stderr[-2000:]
    out = json.loads(child.stdout.strip().splitlines()[-1])
    assert out["ready"] == [True, True]  # server info and model definitions over the command channel
    assert out["multicast_info"] == [True, True]
    assert out["data"] == [[GROUP, 1511], [GROUP, 1511]]  # both joined Motive's group on its data port
    # One stream, two receivers: each got every frame of the second (120 Hz), the same ones, no gaps.
    assert all(count >= 100 for count in out["counts"]), out["counts"]
    for numbers in out["numbers"]:
        assert np.all(np.diff(numbers) == 1)
    assert set(out["numbers"][0]) & set(out["numbers"][1])
    assert out["dropped"] == [0, 0] and out["exact"] == [True, True]
