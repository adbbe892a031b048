// The failover page's script (control/web/failover_page.py): keeps the participant's token,
// shows the active edge's viser client in a frame, keeps the next edge's client loaded and
// connected in a hidden frame (the standby, not joined), and when the active edge dies joins
// the standby and shows it. The edges are watched and the standby joined from a Web Worker, so
// a main thread busy drawing (software WebGL on a loaded machine stalls it for seconds) does
// not delay the participant's copy; only the visibility flip waits for it.
"use strict";
(() => {
  const config = __CONFIG__;
  const here = new URL(location.href);
  const valid = (t) => /^[0-9a-f]{32}$/.test(t || "");
  let token = here.searchParams.get("participant");
  if (!valid(token)) token = localStorage.getItem(config.key);
  if (!valid(token)) {
    const bytes = crypto.getRandomValues(new Uint8Array(16));
    token = Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
  }
  localStorage.setItem(config.key, token);
  history.replaceState(null, "", here.pathname);
  const self = here.origin + "/";
  const edges = [self].concat(config.peers.filter((p) => p !== self));
  const state = (window.fanfiveFailover = {
    token: token, edges: edges, active: null, standby: null, shown: [],
  });
  const frames = new Map(); // edge -> its client's iframe
  // Frames of edges no longer used are hidden, not removed: removing a frame whose WebGL
  // context is live stalled the page for 3-18 s in software WebGL. Only the oldest beyond
  // config.keptFrames go.
  const dropped = [];

  // The worker's messages name the active edge and the standby (and when it chose them, ms
  // since the epoch); the frames follow them. state.shown: each edge shown, chosen and shown.
  const show = (active, standby, decided) => {
    for (const [edge, frame] of frames) {
      if (edge !== active && edge !== standby) {
        frame.className = "dropped";
        frames.delete(edge);
        dropped.push(frame);
      }
    }
    while (dropped.length > config.keptFrames) dropped.shift().remove();
    for (const edge of [active, standby]) {
      if (edge === null || frames.has(edge)) continue;
      const frame = document.createElement("iframe");
      frame.src = edge + "client?participant=" + token;
      frame.allow = "fullscreen";
      document.body.appendChild(frame);
      frames.set(edge, frame);
    }
    for (const [edge, frame] of frames) frame.className = edge === active ? "active" : "standby";
    if (active !== null) frames.get(active).focus(); // viser's client retries only when focused
    if (active !== null && active !== state.active) {
      const shown = performance.timeOrigin + performance.now();
      state.shown.push({ edge: active, decided: decided, shown: shown });
    }
    state.active = active;
    state.standby = standby;
  };

  const watcher = () => {
    let cfg = null;
    let active = null;
    let standby = null;
    let searching = false;
    const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
    const now = () => performance.timeOrigin + performance.now();
    const tell = () => postMessage({ active: active, standby: standby, at: now() });
    const probe = async (edge) => {
      const stop = new AbortController();
      const timer = setTimeout(() => stop.abort(), cfg.probeMs);
      try {
        await fetch(edge + "alive?probe=1", { mode: "no-cors", cache: "no-store",
                                              signal: stop.signal });
        return true;
      } catch (e) {
        return false;
      } finally {
        clearTimeout(timer);
      }
    };
    const join = (edge) => {
      fetch(edge + "join", { method: "POST", mode: "no-cors", cache: "no-store",
                             body: cfg.token }).catch(() => {});
    };
    // An edge is dead when its /alive stream breaks (a killed edge's socket closes at once)
    // or says nothing for cfg.silentMs (a machine gone without closing it).
    const watch = (edge, died) => {
      const alive = new EventSource(edge + "alive");
      let heard = Date.now();
      let over = false;
      const end = () => {
        if (over) return;
        over = true;
        clearInterval(timer);
        alive.close();
        died(edge);
      };
      const timer = setInterval(() => { if (Date.now() - heard > cfg.silentMs) end(); }, 100);
      alive.onmessage = () => { heard = Date.now(); };
      alive.onerror = end;
    };
    // The standby: the first edge after the active one in the list that answers.
    const findStandby = async () => {
      if (searching) return;
      searching = true;
      for (;;) {
        const at = cfg.edges.indexOf(active);
        const order = cfg.edges.slice(at + 1).concat(cfg.edges.slice(0, at));
        for (const edge of order) {
          if (active === null) {
            searching = false;
            return;
          }
          if (edge !== active && (await probe(edge))) {
            standby = edge;
            watch(edge, standbyDied);
            tell();
            searching = false;
            return;
          }
        }
        await sleep(cfg.standbyRetryMs);
      }
    };
    const activate = (edge) => {
      active = edge;
      join(edge);
      watch(edge, activeDied);
      tell();
      findStandby();
    };
    const activeDied = async (edge) => {
      if (edge !== active) return;
      active = null;
      if (standby !== null) {
        const next = standby;
        standby = null;
        activate(next);
        return;
      }
      tell();
      for (;;) { // no standby: the first edge that answers, its client loaded now
        for (const e of cfg.edges) {
          if (await probe(e)) {
            activate(e);
            return;
          }
        }
        await sleep(cfg.retryMs);
      }
    };
    const standbyDied = (edge) => {
      if (edge !== standby) return;
      standby = null;
      tell();
      findStandby();
    };
    onmessage = (e) => {
      cfg = e.data;
      activate(cfg.edges[0]);
    };
  };

  const code = "(" + watcher.toString() + ")();";
  const worker = new Worker(URL.createObjectURL(new Blob([code], { type: "text/javascript" })));
  worker.onmessage = (e) => show(e.data.active, e.data.standby, e.data.at);
  worker.postMessage({
    token: token, edges: edges, probeMs: config.probeMs, retryMs: config.retryMs,
    standbyRetryMs: config.standbyRetryMs, silentMs: config.silentMs,
  });
})();
