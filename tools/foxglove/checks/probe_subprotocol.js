// Probe which WebSocket subprotocols the foxglove-sdk server accepts: the npm FoxgloveClient's own
// ("foxglove.websocket.v1"), the SDK's ("foxglove.sdk.v1"), both, and none.
// usage: node probe_subprotocol.js ws://HOST:PORT     (exit 0 if "foxglove.sdk.v1" is accepted)
"use strict";
const WebSocket = require("ws");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const url = process.argv[2];
if (!url) { console.error("usage: node probe_subprotocol.js ws://HOST:PORT"); process.exit(2); }
const offers = [[FoxgloveClient.SUPPORTED_SUBPROTOCOL], ["foxglove.sdk.v1"], [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"], []];
function probe(offer) {
  return new Promise((resolve) => {
    const ws = new WebSocket(url, offer);
    const t = setTimeout(() => { resolve({ ok: false, text: "timeout" }); try { ws.terminate(); } catch {} }, 3000);
    let first = null;
    ws.on("unexpected-response", (_q, res) => { clearTimeout(t); resolve({ ok: false, text: `rejected: HTTP ${res.statusCode} ${res.statusMessage}` }); });
    ws.on("error", (e) => { clearTimeout(t); resolve({ ok: false, text: `error: ${e.message}` }); });
    ws.on("message", (d) => {
      if (first) return;
      first = String(d).slice(0, 100); clearTimeout(t);
      resolve({ ok: true, text: `accepted protocol=${JSON.stringify(ws.protocol)}; first message: ${first}` });
      ws.close();
    });
    ws.on("close", (c, r) => { clearTimeout(t); resolve({ ok: false, text: `closed code=${c} reason=${JSON.stringify(String(r))} protocol=${JSON.stringify(ws.protocol)}` }); });
  });
}
(async () => {
  let sdkOk = false;
  for (const o of offers) {
    const r = await probe(o);
    if (o.length === 1 && o[0] === "foxglove.sdk.v1") sdkOk = r.ok;
    console.log(`offer ${JSON.stringify(o)} -> ${r.text}`);
  }
  console.log(`PROBE: ${sdkOk ? "PASS" : "FAIL"} ("foxglove.sdk.v1" ${sdkOk ? "accepted" : "not accepted"})`);
  process.exit(sdkOk ? 0 : 1);
})();
