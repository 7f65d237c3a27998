"""The live view (``live_view`` node): a Foxglove WebSocket client (the ``websockets`` package,
subprotocol ``foxglove.sdk.v1``) against the real node processes, one ROS domain per test.

Messages are decoded with the schema the server advertises alone (mcap_ros2's decoder), not with
the package's own types."""

from __future__ import annotations

import asyncio
import json
import re
import signal
import socket
import statistics
import struct
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional

import pytest
import websockets
from mcap_ros2._dynamic import generate_dynamic

from constrained_smc_ros.models.presets import preset_urdf_path
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from rosutil import REPO, NodeProcess, wait_for

pytestmark = pytest.mark.ros

LAUNCH = REPO / "launch" / "paper_scenario.sh"
LAYOUT = REPO / "config" / "foxglove_layout.json"
SUBPROTOCOL = "foxglove.sdk.v1"
ROS_TOPICS = ["/joint_states", "/effort_controller/commands", "/velocity_bounds", "/controller_state",
              "/diagnostics", "/manager_status", "/sim_status", "/robot_description"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client:
    """A Foxglove WebSocket client: the server's info, its channels, subscriptions, decoding."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.info: Optional[dict] = None
        self.channels: Dict[str, dict] = {}  # topic -> channel
        self.by_sub: Dict[int, str] = {}
        self.decoders: Dict[str, Any] = {}
        self.texts: List[dict] = []

    @classmethod
    async def connect(cls, port: int, timeout: float = 30.0) -> "Client":
        deadline = time.monotonic() + timeout
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                              max_size=None)
                return cls(ws)
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)

    async def recv(self, timeout: float = 10.0):
        """The next message: JSON text parsed (serverInfo and advertise kept), bytes as they are."""
        m = await asyncio.wait_for(self.ws.recv(), timeout)
        if isinstance(m, str):
            d = json.loads(m)
            if d["op"] == "serverInfo":
                self.info = d
            elif d["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in d["channels"]})
            else:
                self.texts.append(d)
            return d
        return m

    async def until(self, predicate, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            await self.recv(max(0.1, deadline - time.monotonic()))

    async def subscribe(self, topics: List[str]) -> None:
        subs = []
        for topic in topics:
            sub_id = len(self.by_sub) + 1
            self.by_sub[sub_id] = topic
            subs.append({"id": sub_id, "channelId": self.channels[topic]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def decode(self, frame: bytes):
        """(topic, message) of a message-data frame (opcode 1), decoded with the channel's schema."""
        assert frame[0] == 1
        (sub_id,) = struct.unpack_from("<I", frame, 1)
        topic = self.by_sub[sub_id]
        ch = self.channels[topic]
        payload = frame[13:]
        if ch["encoding"] == "json":
            return topic, json.loads(payload)
        if topic not in self.decoders:
            self.decoders[topic] = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
        return topic, self.decoders[topic](payload)


def layout_topics(layout: Any) -> set:
    """The topics a Foxglove layout names: message paths (``/topic.field``), topic settings' keys,
    and the topic fields of its panels."""
    out = set()

    def walk(node: Any, key: str = "") -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k == "topics" and isinstance(v, dict):
                    out.update(v)
                walk(v, k)
        elif isinstance(node, list):
            for v in node:
                walk(v, key)
        elif isinstance(node, str) and node.startswith("/") and key.lower().endswith(("value", "topic", "torender")):
            out.add(re.split(r"[.\[{]", node, maxsplit=1)[0])

    walk(layout)
    return out


def test_paper_scenario_live_forwards_ros_messages_to_a_client_and_a_stalled_client_delays_nothing(
        node_env, tmp_path):
    port = free_port()
    env = dict(node_env, CSMC_PYTHON=sys.executable, CSMC_RUN_DIR=str(tmp_path / "run"))
    launch = NodeProcess("launch", ["bash", str(LAUNCH), "--no-bag", "--domain-id", env["ROS_DOMAIN_ID"],
                                    "--live", str(port)], env, tmp_path)

    async def run() -> dict:
        reader = await Client.connect(port)
        stalled = await Client.connect(port)
        await reader.until(lambda: reader.info is not None and set(ROS_TOPICS) <= set(reader.channels))
        await stalled.until(lambda: set(ROS_TOPICS) <= set(stalled.channels))
        assert {"parameters", "assets"} <= set(reader.info["capabilities"])
        for topic in ROS_TOPICS:
            ch = reader.channels[topic]
            assert (ch["encoding"], ch["schemaEncoding"]) == ("cdr", "ros2msg"), topic
        assert reader.channels["/joint_states"]["schemaName"] == "sensor_msgs/msg/JointState"
        # the layout names only channels the server advertises
        assert layout_topics(json.loads(LAYOUT.read_text())) <= set(reader.channels)
        # a client that subscribes to everything and then never reads again
        await stalled.subscribe(sorted(stalled.channels))
        await reader.subscribe(["/joint_states", "/diagnostics", "/live_view/telemetry", "/manager_status"])
        await reader.ws.send(json.dumps({"op": "getParameters", "parameterNames": ["/robot_description"],
                                         "id": "urdf"}))
        got: Dict[str, list] = {"/joint_states": [], "/diagnostics": [], "/live_view/telemetry": [],
                                "/manager_status": []}
        arrival: List[float] = []
        deadline = time.monotonic() + 80
        while launch.alive() and time.monotonic() < deadline:
            try:
                m = await reader.recv(timeout=1.0)
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                continue
            if isinstance(m, bytes) and m[0] == 1:
                topic, msg = reader.decode(m)
                got[topic].append(msg)
                if topic == "/joint_states":
                    arrival.append(time.monotonic())
        params = [d for d in reader.texts if d["op"] == "parameterValues"]
        return {"got": got, "arrival": arrival, "params": params}

    try:
        result = asyncio.run(run())
        rc = launch.wait(timeout=30)
    finally:
        launch.stop(signal.SIGINT, timeout=10)
        launch.close()
    out = launch.output()
    lines = out.splitlines()
    assert any(f"live view: connect Foxglove to ws://localhost:{port}" in line for line in lines[:5]), out[:2000]
    assert rc == 0, out[-3000:]
    got = result["got"]
    js = got["/joint_states"]
    assert js, "no joint_states frame"
    assert list(js[-1].name) == ["joint1", "joint2"] and len(js[-1].position) == 2
    # ~50 Hz (the default rate) throughout the run, though the other client never read
    arrival = result["arrival"]
    rate = (len(arrival) - 1) / (arrival[-1] - arrival[0])
    assert 10.0 < rate < 60.0, rate
    assert max(b - a for a, b in zip(arrival, arrival[1:])) < 2.0
    tele = got["/live_view/telemetry"][-1]["joints"]
    assert [j["name"] for j in tele] == ["joint1", "joint2"]
    assert tele[0]["bound_lower"] <= tele[0]["qdot"] <= tele[0]["bound_upper"]
    assert tele[0]["law"] in ("tracking", "c1", "c2")
    # the controller's loop, in its own /diagnostics, kept its period with the stalled client
    medians = [float(kv.value) for arr in got["/diagnostics"] for st in arr.status for kv in st.values
               if kv.key == "loop_period_median_ms"]
    assert medians and statistics.median(medians) < 1.2, medians
    assert "running" in {json.loads(m.data)["state"] for m in got["/manager_status"]}
    (values,) = result["params"]
    urdf = {p["name"]: p["value"] for p in values["parameters"]}["/robot_description"]
    params = TwoLinkParams()
    assert "<robot" in urdf and f'xyz="{params.d1:g} 0 0"' in urdf and f'length="{params.d2:g}"' in urdf


def test_live_view_serves_the_panda_description_and_its_meshes(node_env, tmp_path):
    urdf_path = preset_urdf_path("panda")
    urdf = urdf_path.read_text()
    uri = sorted(set(re.findall(r'filename="(package://[^"]+)"', urdf)))[0]
    port = free_port()
    node = NodeProcess.module("live_view", "constrained_smc_ros.live_view", node_env, tmp_path, params_file=None,
                              ros_args=["-p", f"port:={port}", "-p", f"urdf_file:={urdf_path}"])

    async def run():
        client = await Client.connect(port)
        await client.until(lambda: client.info is not None and "/robot_description" in client.channels)
        await client.ws.send(json.dumps({"op": "getParameters", "parameterNames": ["/robot_description"],
                                         "id": "1"}))
        await client.until(lambda: any(d["op"] == "parameterValues" for d in client.texts))
        replies = {}
        for request_id, asked in ((7, uri), (8, "file:///etc/passwd")):
            await client.ws.send(json.dumps({"op": "fetchAsset", "uri": asked, "requestId": request_id}))
        while len(replies) < 2:
            m = await client.recv()
            if isinstance(m, bytes) and m[0] == 4:  # fetch asset response
                request_id, status, n = struct.unpack_from("<IBI", m, 1)
                replies[request_id] = (status, m[10 + n:])
        await client.ws.close()
        return client, replies

    try:
        wait_for(lambda: "live view on ws://" in node.output(), 30, "the live view's server", procs=[node])
        client, replies = asyncio.run(run())
    finally:
        node.stop(signal.SIGINT, timeout=10)
        node.close()
    (values,) = [d for d in client.texts if d["op"] == "parameterValues"]
    assert values["parameters"][0]["value"] == urdf
    status, data = replies[7]
    mesh = urdf_path.parents[3] / uri[len("package://example-robot-data/"):]
    assert status == 0 and data == mesh.read_bytes() and len(data) > 1000
    assert replies[8][0] == 1  # a file the URDF does not name is not served


@pytest.mark.parametrize("args, message", [(["--live", "80a"], "--live takes a TCP port number"),
                                           (["--live", "70000"], "--live port must be 0..65535")])
def test_live_option_errors_exit_2_with_one_line(tmp_path, args, message):
    res = subprocess.run(["bash", str(LAUNCH), *args], capture_output=True, text=True, timeout=30,
                         env={"PATH": "/usr/bin:/bin", "CSMC_PYTHON": sys.executable, "CSMC_RUN_DIR": str(tmp_path)})
    assert res.returncode == 2 and res.stderr.strip() == f"error: {message}, got '{args[1]}'", res.stderr
