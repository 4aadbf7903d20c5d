"""A Foxglove WebSocket client that subscribes to every channel and then never reads its
socket again: the slowest client there is (examples/live/cost.sh, docs/live.md).

usage: python3 nonreader.py ws://HOST:PORT
"""
import base64, json, os, socket, struct, sys, time
host, port = sys.argv[1].replace("ws://", "").split(":")
s = socket.create_connection((host, int(port)))
key = base64.b64encode(os.urandom(16)).decode()
s.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
buf = b""
def frames():
    global buf
    while True:
        while len(buf) < 2: buf += s.recv(65536)
        b1 = buf[1] & 127; off = 2
        if b1 == 126: n = struct.unpack(">H", buf[2:4])[0]; off = 4
        elif b1 == 127: n = struct.unpack(">Q", buf[2:10])[0]; off = 10
        else: n = b1
        while len(buf) < off + n: buf += s.recv(65536)
        op, data = buf[0] & 15, buf[off:off+n]; buf = buf[off+n:]
        yield op, data
while b"\r\n\r\n" not in buf: buf += s.recv(4096)
buf = buf.split(b"\r\n\r\n", 1)[1]
def send(text):
    p = text.encode(); mask = os.urandom(4)
    hdr = bytes([0x81]) + (bytes([0x80 | len(p)]) if len(p) < 126 else bytes([0x80 | 126]) + struct.pack(">H", len(p)))
    s.sendall(hdr + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(p)))
subs, sid, start = [], 0, time.time()
for op, data in frames():  # read the advertisements for a second, subscribing to all
    if op == 1:
        m = json.loads(data)
        if m.get("op") == "advertise":
            w = [{"id": sid + i, "channelId": c["id"]} for i, c in enumerate(m["channels"])]
            sid += len(w); send(json.dumps({"op": "subscribe", "subscriptions": w}))
    if time.time() - start > 1.0 and sid > 0:
        break
print(f"subscribed to {sid} channels; reading nothing from now on", file=sys.stderr, flush=True)
time.sleep(3600)
