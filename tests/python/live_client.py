"""A Foxglove WebSocket client, as a viewer connects to
`cosim run --live` or `cosim serve`: it reads the server's info and channel advertisements,
subscribes to the given topics as they are advertised, decodes every message it receives with
the schema the server advertised for its channel (protobuf descriptor sets), and prints a JSON
report when the server closes the connection. It offers the protocol under both its names,
`foxglove.sdk.v1` (the foxglove crate's server takes only this one) and the older
`foxglove.websocket.v1` (the same protocol), as the Foxglove app does. Exit 1 if a message fails to decode or the
protocol is broken.

usage: python3 live_client.py URL TOPIC,TOPIC,... [--play]
  --play: once subscribed, ask the server (playback control) to seek to the start of its
  time range and play: what a viewer's play button does on `cosim serve`.

Report: {"subprotocol": the one agreed, "server": serverInfo, "channels": {topic: advertised channel}, "messages":
{topic: [[log_time, base64 payload], ...]}, "times": [server time, ...], "states":
[[status, current_time], ...]}.
"""
import base64
import json
import struct
import sys
import time

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

# The whole session, at most: a server that never closes is a failure, not a hang.
DEADLINE_SECONDS = 120


SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def message_class(channel):
    """The protobuf class of a channel's advertised schema."""
    if channel["encoding"] != "protobuf" or channel["schemaEncoding"] != "protobuf":
        raise ValueError(f"{channel['topic']}: not a protobuf channel: {channel}")
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def playback_request(start):
    request_id = b"play-from-start"
    return struct.pack("<BBfBQI", 3, 0, 1.0, 1, start, len(request_id)) + request_id


def main(url, topics, play):
    report = {"subprotocol": None, "server": None, "channels": {}, "messages": {t: [] for t in topics}, "times": [], "states": []}
    by_subscription, classes, next_id = {}, {}, 0
    with connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=20) as ws:
        report["subprotocol"] = ws.subprotocol
        deadline = time.monotonic() + DEADLINE_SECONDS
        while True:
            try:
                frame = ws.recv(timeout=max(deadline - time.monotonic(), 0.001))
            except ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    report["server"] = msg
                elif msg["op"] == "advertise":
                    wanted = []
                    for ch in msg["channels"]:
                        report["channels"][ch["topic"]] = ch
                        if ch["topic"] in topics:
                            classes[ch["id"]] = message_class(ch)
                            by_subscription[next_id] = ch
                            wanted.append({"id": next_id, "channelId": ch["id"]})
                            next_id += 1
                    if wanted:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": wanted}))
                        if play and len(by_subscription) == len(topics):
                            start = report["server"]["dataStartTime"]
                            ws.send(playback_request(start["sec"] * 10**9 + start["nsec"]))
                continue
            op = frame[0]
            if op == 1:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                payload = frame[13:]
                ch = by_subscription[sub]
                classes[ch["id"]].FromString(payload)  # raises if it does not decode
                report["messages"][ch["topic"]].append([log_time, base64.b64encode(payload).decode()])
            elif op == 2:
                report["times"].append(struct.unpack_from("<Q", frame, 1)[0])
            elif op == 5:
                status, current = struct.unpack_from("<BQ", frame, 1)
                report["states"].append([status, current])
    json.dump(report, sys.stdout)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1], sys.argv[2].split(","), "--play" in sys.argv[3:]))
    except Exception as e:  # the test reports what broke
        print(f"live client failed: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
