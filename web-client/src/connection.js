// One WebSocket to the server: hello, then snapshots in and inputs, acks and pings out.
// Messages are MessagePack maps with a "type" key (docs/protocol.md).

import { decode, encode } from '@msgpack/msgpack';

/** Protocol versions this page speaks, newest first. A server that refuses the newest
 * (`version_mismatch`) is asked again with the next; version 2 adds the `view` message. */
export const PROTOCOL_VERSIONS = [2, 1];
/** Seconds between pings. */
const PING_PERIOD_S = 1;

export class Connection {
  /**
   * @param url     ws:// or wss:// URL of /ws
   * @param hello   { version, name, room, role, passcode, color, resumeToken }
   * @param handlers { onWelcome, onSnapshot, onEvents, onError, onClose, onPong }
   */
  constructor(url, hello, handlers) {
    this.handlers = handlers;
    this.closedByUs = false;
    /** Bytes received, for the HUD's kbit/s. */
    this.bytesReceived = 0;
    this.pingNonce = 0;
    /** nonce -> local send time, ms. */
    this.pingsOut = new Map();
    this.rttMs = null;
    this.ws = new WebSocket(url);
    this.ws.binaryType = 'arraybuffer';
    this.ws.onopen = () => {
      const msg = {
        type: 'hello',
        version: hello.version,
        name: hello.name,
        room: hello.room,
        passcode: hello.passcode || null,
        role: hello.role,
      };
      // Optional keys only when set, so that an older server sees the hello it knows.
      if (hello.color) msg.color = hello.color;
      if (hello.resumeToken) msg.resume_token = hello.resumeToken;
      this.send(msg);
      this.pingTimer = setInterval(() => this.ping(), PING_PERIOD_S * 1000);
      this.ping();
    };
    this.ws.onmessage = (ev) => this.receive(ev.data);
    this.ws.onclose = (ev) => {
      clearInterval(this.pingTimer);
      handlers.onClose?.(ev.code, ev.reason, this.closedByUs);
    };
  }

  receive(data) {
    if (!(data instanceof ArrayBuffer)) return; // the protocol is binary only
    this.bytesReceived += data.byteLength;
    let msg;
    try {
      msg = decode(new Uint8Array(data));
    } catch (e) {
      this.handlers.onError?.({ code: 'client_decode', message: `undecodable message: ${e.message}` });
      return;
    }
    switch (msg && msg.type) {
      case 'welcome': this.handlers.onWelcome?.(msg); break;
      case 'snapshot': this.handlers.onSnapshot?.(msg); break;
      case 'events': this.handlers.onEvents?.(msg); break;
      case 'error': this.handlers.onError?.(msg); break;
      case 'pong': {
        const sent = this.pingsOut.get(msg.nonce);
        if (sent !== undefined) {
          this.rttMs = performance.now() - sent;
          this.pingsOut.delete(msg.nonce);
        }
        break;
      }
      default: break; // newer servers may add messages: ignore what we do not know
    }
  }

  send(msg) {
    if (this.ws.readyState === WebSocket.OPEN) this.ws.send(encode(msg));
  }

  ping() {
    const nonce = ++this.pingNonce;
    this.pingsOut.set(nonce, performance.now());
    // Forget pings that never came back, so the map stays small.
    for (const n of this.pingsOut.keys()) if (n < nonce - 10) this.pingsOut.delete(n);
    this.send({ type: 'ping', nonce });
  }

  ack(tick) {
    this.send({ type: 'ack', tick });
  }

  input(inp) {
    this.send({
      type: 'input',
      seq: inp.seq,
      hand_target: inp.handTarget || null,
      hand_velocity: inp.handVelocity || null,
      reel_rate_m_s: inp.reelRateMS,
      tug: inp.tug,
    });
  }

  /** Where the camera looks (protocol v2): the server centres the snapshot's interest there. */
  view(eye, target, fovDeg) {
    this.send({ type: 'view', eye, target, fov_deg: fovDeg });
  }

  close() {
    this.closedByUs = true;
    this.ws.close(1000, 'client left');
  }
}
