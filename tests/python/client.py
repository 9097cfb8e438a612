#!/usr/bin/env python3
"""A kitefest client written only from docs/protocol.md.

Needs Python 3.8+ and the `msgpack` package from PyPI; the WebSocket client is written here
with the standard library.

    python3 tests/python/client.py ws://127.0.0.1:8080/ws [--room festival] [--seconds 4]
    python3 tests/python/client.py --self-test      # decode the examples of docs/protocol.md
    python3 tests/python/client.py --vectors FILE   # decode payloads of the Rust coder
    python3 tests/python/client.py URL --resume     # drop the connection, resume the session

It joins as a pilot, decodes keyframes and deltas, acknowledges every snapshot, reels its line
in, checks what it decodes, prints one JSON line of findings and exits 0 when every check held.
"""

import base64
import hashlib
import json
import math
import os
import socket
import struct
import sys
import time
from urllib.parse import urlparse

import msgpack

# ---------------------------------------------------------------- WebSocket (RFC 6455), minimal


class WebSocket:
    GUID = b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11"

    def __init__(self, url, timeout=10.0):
        u = urlparse(url)
        if u.scheme != "ws":
            raise ValueError("only ws:// URLs")
        self.sock = socket.create_connection((u.hostname, u.port or 80), timeout=timeout)
        key = base64.b64encode(os.urandom(16))
        path = u.path or "/"
        req = (
            f"GET {path} HTTP/1.1\r\nHost: {u.hostname}:{u.port or 80}\r\n"
            "Upgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key.decode()}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        self.sock.sendall(req.encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("closed during the handshake")
            self.buf += chunk
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        if " 101 " not in lines[0] + " ":
            raise ConnectionError("handshake refused: " + lines[0])
        headers = {l.split(":", 1)[0].strip().lower(): l.split(":", 1)[1].strip() for l in lines[1:] if ":" in l}
        expect = base64.b64encode(hashlib.sha1(key + self.GUID).digest()).decode()
        if headers.get("sec-websocket-accept") != expect:
            raise ConnectionError("bad Sec-WebSocket-Accept")
        self.close_reason = None

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("connection closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _send_frame(self, opcode, payload):
        mask = os.urandom(4)
        n = len(payload)
        if n < 126:
            head = struct.pack("!BB", 0x80 | opcode, 0x80 | n)
        elif n < 65536:
            head = struct.pack("!BBH", 0x80 | opcode, 0x80 | 126, n)
        else:
            head = struct.pack("!BBQ", 0x80 | opcode, 0x80 | 127, n)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def send_binary(self, payload):
        self._send_frame(0x2, payload)

    def recv(self):
        """The next data message as bytes, or None once the server closed."""
        message = b""
        while True:
            b0, b1 = self._read(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                (n,) = struct.unpack("!H", self._read(2))
            elif n == 127:
                (n,) = struct.unpack("!Q", self._read(8))
            mask = self._read(4) if b1 & 0x80 else None
            payload = self._read(n)
            if mask:
                payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
            if opcode == 0x8:
                self.close_reason = payload[2:].decode("utf-8", "replace") if len(payload) > 2 else ""
                return None
            if opcode == 0x9:
                self._send_frame(0xA, payload)
                continue
            if opcode == 0xA:
                continue
            message += payload
            if b0 & 0x80:
                return message

    def close(self):
        try:
            self._send_frame(0x8, struct.pack("!H", 1000))
            self.sock.close()
        except OSError:
            pass


# ---------------------------------------------------------------- payload decoding (section 6)


class PayloadError(Exception):
    pass


class Reader:
    def __init__(self, data):
        self.b, self.i = data, 0

    def u8(self):
        if self.i >= len(self.b):
            raise PayloadError("truncated")
        v = self.b[self.i]
        self.i += 1
        return v

    def uvarint(self):
        v = shift = 0
        for _ in range(10):
            x = self.u8()
            v |= (x & 0x7F) << shift
            shift += 7
            if not x & 0x80:
                return v
        raise PayloadError("varint too long")

    def svarint(self):
        u = self.uvarint()
        return (u >> 1) ^ -(u & 1)


def decode_payload(data, baseline):
    """Returns {"kites": {id: (tails, [words])}, "particles": [[w]*3], "sensors": [([w]*3, [w]*3)]}."""
    r = Reader(data)
    version = r.u8()
    if version not in (1, 2):
        raise PayloadError("payload version")
    flags = r.u8()
    if flags & ~1:
        raise PayloadError("flags")
    if flags & 1 and baseline is None:
        raise PayloadError("a delta without its baseline")
    kites, last_id = {}, -1
    if version == 2 and flags & 1:
        # Version 2: kites the payload does not list keep their baseline state.
        kites = dict(baseline["kites"])
    for _ in range(r.uvarint()):
        kid = r.uvarint()
        if version == 2 and last_id >= 0:
            kid += last_id  # ids are gaps from the previous listed id
        if kid <= last_id:
            raise PayloadError("kite ids not ascending")
        last_id = kid
        kind = r.u8()
        if version == 2 and kind == 3:
            if baseline is None or kid not in baseline["kites"]:
                raise PayloadError(f"kite {kid} removed but not in the baseline")
            del kites[kid]
        elif kind == 0:
            tails, n = r.uvarint(), r.uvarint()
            kites[kid] = (tails, [r.svarint() for _ in range(n)])
        elif kind in (1, 2):
            if kid not in baseline["kites"]:
                raise PayloadError(f"kite {kid} not in the baseline")
            tails, words = baseline["kites"][kid]
            words = list(words)
            if kind == 1:
                mask = [r.u8() for _ in range((len(words) + 7) // 8)]
                for i in range(len(words)):
                    if mask[i // 8] >> (i % 8) & 1:
                        words[i] += r.svarint()
            kites[kid] = (tails, words)
        else:
            raise PayloadError(f"kind {kind}")
    particles, prev = [], [0, 0, 0]
    for _ in range(r.uvarint()):
        prev = [prev[a] + r.svarint() for a in range(3)]
        particles.append(prev)
    sensors, prev = [], [0, 0, 0]
    for _ in range(r.uvarint()):
        prev = [prev[a] + r.svarint() for a in range(3)]
        sensors.append((prev, [r.svarint() for _ in range(3)]))
    if r.i != len(data):
        raise PayloadError("trailing bytes")
    return {"kites": kites, "particles": particles, "sensors": sensors}


def decode_kite(tails, w, rg):
    """Section 6.3: the words of a kite to metres."""
    L, T = rg["line_points"], rg["tail_points"]
    full = 15 + 3 * (L - 2) + 3 * T * tails
    coarse = len(w) == 15 and full != 15  # a far kite: straight line, no tail points
    if len(w) != full and not coarse:
        raise PayloadError("word count does not match the tails")
    mn, ps, pt = rg["position_min"], rg["position_step_m"], rg["point_step_m"]
    P = [mn[a] + w[a] * ps for a in range(3)]
    i = w[3]
    small = [c / rg["orientation_scale"] for c in w[4:7]]
    largest = math.sqrt(max(0.0, 1.0 - sum(c * c for c in small)))
    q = small[:i] + [largest] + small[i:]
    H = [mn[a] + w[9 + a] * ps for a in range(3)]
    E = [P[a] + w[12 + a] * pt for a in range(3)]
    line = [H]
    for j in range(1, L - 1):
        o = 15 + 3 * (j - 1)
        line.append([H[a] + (E[a] - H[a]) * j / (L - 1) + (0 if coarse else w[o + a] * pt) for a in range(3)])
    line.append(E)
    at, tail_list = 15 + 3 * (L - 2), []
    for _ in range(0 if coarse else tails):
        prev, tail = P, []
        for _ in range(T):
            prev = [prev[a] + w[at + a] * pt for a in range(3)]
            tail.append(prev)
            at += 3
        tail_list.append(tail)
    return {
        "position": P,
        "orientation": q,
        "line_length_m": w[7] * rg["length_step_m"],
        "tension_hand_n": w[8] * rg["tension_step_n"],
        "hand": H,
        "line": line,
        "tails": tail_list,
    }


# ---------------------------------------------------------------- checks

DEFAULT_RANGES = {
    "position_min": [-500.0, -10.0, -500.0],
    "position_max": [500.0, 490.0, 500.0],
    "position_step_m": 1 / 128,
    "point_step_m": 1 / 64,
    "orientation_scale": 4096.0,
    "length_step_m": 0.001,
    "tension_step_n": 0.1,
    "line_points": 8,
    "tail_points": 6,
    "particle_step_m": 1 / 32,
    "force_scale": 127.0,
}


def check(cond, what):
    if not cond:
        print("CHECK FAILED: " + what, file=sys.stderr)
        sys.exit(1)


def self_test():
    """Decodes the payload examples of docs/protocol.md section 6.4."""
    key = bytes.fromhex(
        "0100010100013380fc07805080e4070600f41200889805f60180c007801680e8070000002021013437033e41"
        "033e3f033233031e1d01004b002600002600002800002600002600000000"
    )
    delta = bytes.fromhex("010101010101000000000000400000")
    s0 = decode_payload(key, None)
    k0 = decode_kite(*s0["kites"][1], DEFAULT_RANGES)
    check(k0["position"] == [10.0, 30.0, -2.0], f"keyframe position {k0['position']}")
    check(abs(k0["orientation"][1] - math.sin(0.3)) < 1e-3, f"orientation {k0['orientation']}")
    check(abs(k0["line_length_m"] - 42.5) < 1e-9 and abs(k0["tension_hand_n"] - 12.3) < 1e-9, "length, tension")
    check(k0["hand"] == [-20.0, 1.0, 0.0], f"hand {k0['hand']}")
    check(len(k0["line"]) == 8 and len(k0["tails"]) == 1 and len(k0["tails"][0]) == 6, "control point counts")
    # The example's line hangs 4 s (1 - s) m below the chord from the hand to the kite:
    # every decoded control point lies on that curve (to the quantization and a little).
    curve = [[-20 + 30 * s, 1 + 29 * s - 4 * s * (1 - s), -2 * s] for s in (i / 2000 for i in range(2001))]
    for p in k0["line"]:
        d = min(norm([p[a] - c[a] for a in range(3)]) for c in curve)
        check(d < 0.02, f"line point {p} is {d} m off the example's curve")
    s1 = decode_payload(delta, s0)
    k1 = decode_kite(*s1["kites"][1], DEFAULT_RANGES)
    check(k1["position"] == [10.25, 30.0, -2.0], f"delta position {k1['position']}")
    check(k1["line"][-1] == [10.25, 30.0, -2.0], "the line end follows the kite")
    print(json.dumps({"self_test": "ok", "keyframe_bytes": len(key), "delta_bytes": len(delta)}))


def vectors(path):
    """Decodes payloads written by the Rust coder and compares with the Rust decoding: the words
    exactly, the metres to float32 rounding. The file is JSON: {"ranges": .., "cases": [{"payload":
    hex, "baseline": index of an earlier case or null, "kites": {id: {"tails", "words",
    "position", "orientation", "line", "tails_m"}}, "particles": [[w]*3], "sensors": ..}]}."""
    with open(path) as f:
        spec = json.load(f)
    rg, decoded, n_kites = spec["ranges"], [], 0
    for i, case in enumerate(spec["cases"]):
        base = decoded[case["baseline"]] if case["baseline"] is not None else None
        got = decode_payload(bytes.fromhex(case["payload"]), base)
        decoded.append(got)
        want = {int(k): v for k, v in case["kites"].items()}
        check(sorted(got["kites"]) == sorted(want), f"case {i}: kite ids {sorted(got['kites'])} != {sorted(want)}")
        for kid, (tails, words) in got["kites"].items():
            w = want[kid]
            check(tails == w["tails"] and words == w["words"], f"case {i} kite {kid}: words differ")
            k = decode_kite(tails, words, rg)
            pairs = [(k["position"], w["position"]), (k["orientation"], w["orientation"])]
            pairs += list(zip(k["line"], w["line"])) + [(a, b) for ta, tb in zip(k["tails"], w["tails_m"]) for a, b in zip(ta, tb)]
            for a, b in pairs:
                check(max(abs(x - y) for x, y in zip(a, b)) < 1e-3, f"case {i} kite {kid}: {a} != {b}")
            n_kites += 1
        check(got["particles"] == case["particles"], f"case {i}: particles differ")
        check([[p, d] for p, d in got["sensors"]] == case["sensors"], f"case {i}: sensors differ")
    print(json.dumps({"vectors": "ok", "cases": len(spec["cases"]), "kites": n_kites}))


def norm(v):
    return math.sqrt(sum(c * c for c in v))


def run(url, room, seconds):
    ws = WebSocket(url)
    send = lambda m: ws.send_binary(msgpack.packb(m, use_bin_type=True))
    send({"type": "hello", "version": 2, "name": "python", "room": room, "passcode": None, "role": "pilot"})
    msg = msgpack.unpackb(ws.recv(), raw=False)
    check(msg.get("type") == "welcome", f"expected a welcome, got {msg}")
    check(msg.get("version") == 2, f"the welcome answers in version 2: {msg.get('version')}")
    # Version 2: tell the server where the camera is (it then sends the kites near it more often).
    send({"type": "view", "eye": [-20.0, 10.0, 0.0], "target": [10.0, 15.0, 0.0], "fov_deg": 60.0})
    welcome = msg
    rg = welcome["room"]["ranges"]
    mine = welcome["kite_id"]
    check(isinstance(mine, int), "a pilot gets a kite id")
    known = {k["id"] for k in welcome["room"]["kites"]}
    states = {}  # tick -> decoded payload, the baselines
    found = {"keyframes": 0, "deltas": 0, "snapshot_bytes": [], "events": 0}
    seq, reel_seq, lengths, acked_reel = 0, None, [], None
    start = time.time()
    ws.sock.settimeout(5.0)
    while time.time() - start < seconds:
        data = ws.recv()
        if data is None:
            check(False, f"server closed: {ws.close_reason}")
        msg = msgpack.unpackb(data, raw=False)
        t = msg["type"]
        if t == "events":
            found["events"] += 1
            for e in msg["events"]:
                if e["kind"] == "kite_added":
                    known.add(e["kite"]["id"])
            continue
        if t == "error":
            check(False, f"server error {msg}")
        if t != "snapshot":
            continue
        base = None
        if not msg["keyframe"]:
            base = states.get(msg["baseline"])
            check(base is not None, f"delta against baseline {msg['baseline']} which was never acked")
        state = decode_payload(msg["payload"], base)
        states[msg["tick"]] = state
        for old in [k for k in states if k < msg["tick"] - 128]:
            del states[old]
        found["keyframes" if msg["keyframe"] else "deltas"] += 1
        # Section 6.6: one speed byte per particle beside the payload (SPH rooms).
        speeds = msg.get("wind_speeds")
        if speeds is not None:
            check(len(speeds) == len(state["particles"]), "one wind speed per particle")
            found["speed_spread_m_s"] = max(found.get("speed_spread_m_s", 0.0), (max(speeds) - min(speeds)) * 0.125)
            found["with_speeds"] = found.get("with_speeds", 0) + 1
        found["snapshot_bytes"].append((msg["keyframe"], len(msg["payload"])))
        send({"type": "ack", "tick": msg["tick"]})
        for kid, (tails, words) in state["kites"].items():
            k = decode_kite(tails, words, rg)
            for a in range(3):
                check(rg["position_min"][a] <= k["position"][a] <= rg["position_max"][a], "position in the box")
            check(abs(norm(k["orientation"]) - 1.0) < 1e-3, f"kite {kid} quaternion not unit")
            check(len(k["line"]) == rg["line_points"], "line control points")
            # The line runs from the hand to near the kite (the bridle is on the kite).
            check(norm([k["line"][-1][a] - k["position"][a] for a in range(3)]) < 5.0, f"kite {kid} line end far from the kite")
            check(0.0 <= k["line_length_m"] < 2000.0, f"kite {kid} line length {k['line_length_m']}")
            check(k["tension_hand_n"] > -1.0, f"kite {kid} tension {k['tension_hand_n']}")
        check(mine in state["kites"] or found["keyframes"] + found["deltas"] < 30, "my kite is in the sky")
        if mine in state["kites"]:
            k = decode_kite(*state["kites"][mine], rg)
            lengths.append(k["line_length_m"])
            if reel_seq is None:
                reel_seq = seq = seq + 1
            if acked_reel is None and msg["ack_input"] >= reel_seq:
                acked_reel = k["line_length_m"]
        # Reel in steadily; each input has the next seq.
        if reel_seq is not None:
            seq += 1
            send({"type": "input", "seq": seq, "reel_rate_m_s": -1.0, "tug": 0})
    send({"type": "ping", "nonce": 7})
    ws.sock.settimeout(5.0)
    while True:
        data = ws.recv()
        check(data is not None, "closed before the pong")
        m = msgpack.unpackb(data, raw=False)
        if m["type"] == "pong":
            check(m["nonce"] == 7, "pong echoes the nonce")
            break
    ws.close()
    check(found["keyframes"] >= 1, "at least one keyframe")
    check(found["deltas"] >= 1, "at least one delta")
    check(len(lengths) >= 2, "my kite in several snapshots")
    key_sizes = [n for kf, n in found["snapshot_bytes"] if kf]
    delta_sizes = sorted(n for kf, n in found["snapshot_bytes"] if not kf)
    print(
        json.dumps(
            {
                "ok": True,
                "kite_id": mine,
                "keyframes": found["keyframes"],
                "deltas": found["deltas"],
                "kites_in_last": len(state["kites"]),
                "line_length_first_m": lengths[0],
                "line_length_last_m": lengths[-1],
                "keyframe_bytes": key_sizes[0],
                "delta_bytes_median": delta_sizes[len(delta_sizes) // 2],
                "seconds": seconds,
                "snapshots_with_wind_speeds": found.get("with_speeds", 0),
                "wind_speed_spread_m_s": found.get("speed_spread_m_s", 0.0),
            }
        )
    )


def resume(url, room):
    """Joins as a pilot and as a watcher, aborts the pilot's TCP connection (a reset, no close
    frame), resumes with the welcome's resume_token (docs/protocol.md, section 2.1) and checks
    that the kite, the player, the name and the line come back and that the watcher saw the
    pilot_status events."""
    def hello(ws, name, role, token=None, version=1):
        m = {"type": "hello", "version": version, "name": name, "room": room, "passcode": None, "role": role}
        if token is not None:
            m["resume_token"] = token
        ws.send_binary(msgpack.packb(m, use_bin_type=True))
        w = msgpack.unpackb(ws.recv(), raw=False)
        check(w.get("type") == "welcome", f"expected a welcome, got {w}")
        return w

    def my_line(ws, rg, kite, states):
        # Reads until a snapshot holding `kite`; acks it; returns its line length.
        while True:
            data = ws.recv()
            check(data is not None, f"server closed: {ws.close_reason}")
            m = msgpack.unpackb(data, raw=False)
            if m["type"] != "snapshot":
                continue
            base = None if m["keyframe"] else states.get(m["baseline"])
            if not m["keyframe"] and base is None:
                continue
            st = decode_payload(m["payload"], base)
            states[m["tick"]] = st
            ws.send_binary(msgpack.packb({"type": "ack", "tick": m["tick"]}))
            if kite in st["kites"]:
                return decode_kite(*st["kites"][kite], rg)["line_length_m"]

    def wait_status(ws, kite, status):
        while True:
            data = ws.recv()
            check(data is not None, f"watcher closed: {ws.close_reason}")
            m = msgpack.unpackb(data, raw=False)
            if m["type"] == "events":
                for e in m["events"]:
                    if e["kind"] == "pilot_status" and e["kite_id"] == kite and e["status"] == status:
                        return m["tick"]

    watcher = WebSocket(url)
    hello(watcher, "watcher", "spectator")
    pilot = WebSocket(url)
    # The pilot speaks version 2 with a view; the resumed session answers in version 2 again.
    w = hello(pilot, "py", "pilot", version=2)
    check(w.get("version") == 2, f"the welcome answers in version 2: {w.get('version')}")
    pilot.send_binary(msgpack.packb({"type": "view", "eye": [-20.0, 10.0, 0.0], "target": [10.0, 15.0, 0.0],
                                     "fov_deg": 60.0}, use_bin_type=True))
    kite, token, rg = w["kite_id"], w["resume_token"], w["room"]["ranges"]
    check(isinstance(token, str) and len(token) == 32 and all(c in "0123456789abcdef" for c in token), f"token {token!r}")
    check(w["resume_grace_s"] > 0, "a grace period")
    before = my_line(pilot, rg, kite, {})
    # Abort: a zero linger turns the close into a TCP reset.
    pilot.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    pilot.sock.close()
    dropped = wait_status(watcher, kite, "reconnecting")
    again = WebSocket(url)
    w2 = hello(again, "another name", "pilot", token, version=2)
    check(w2.get("version") == 2, f"the resumed welcome answers in version 2: {w2.get('version')}")
    check(w2["kite_id"] == kite, f"resumed kite {w2['kite_id']}, had {kite}")
    check(w2["player_id"] == w["player_id"], "the same player")
    check(w2["name"] == w["name"], f"the same name: {w2['name']!r}")
    check(w2["resume_token"] not in (None, token), "a fresh token")
    after = my_line(again, rg, kite, {})
    back = wait_status(watcher, kite, "flying")
    again.close()
    watcher.close()
    print(json.dumps({"resumed": True, "kite_id": kite, "name": w2["name"], "line_before_m": before,
                      "line_after_m": after, "reconnecting_tick": dropped, "flying_tick": back}))


def main():
    args = sys.argv[1:]
    if args == ["--self-test"]:
        self_test()
        return
    if len(args) == 2 and args[0] == "--vectors":
        vectors(args[1])
        return
    if not args:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    url, room, seconds = args[0], "festival", 4.0
    if "--room" in args:
        room = args[args.index("--room") + 1]
    if "--seconds" in args:
        seconds = float(args[args.index("--seconds") + 1])
    if "--resume" in args:
        resume(url, room)
        return
    run(url, room, seconds)


if __name__ == "__main__":
    main()
