// furuta-rt scope: frames from /ws (one per display period: last, min, max of
// each signal over the frame's ticks) into scrolling uPlot charts.  Read-only:
// this page never sends anything but the websocket's own control frames.
"use strict";
(function () {
  const S = window.scopeState = {frames: 0, lastTick: -1, lastSeq: 0, state: null,
                                 dropped: 0, connected: false, plots: {}, meta: null,
                                 drawnTicks: {first: [], last: []}};
  const X = [];            // t_run of each frame, s
  const T0 = [], T1 = [];  // the first and last tick of each frame (what its min/max cover)
  const cols = {};          // key -> [last[], min[], max[]]
  let meta = null, dirty = false, reconnectDelay = 500;

  const PLOTS = [
    {id: "q1", title: "arm: q1 and q_d1", unit: "rad", sig: ["q1"], extra: ["qd1"]},
    {id: "q2", title: "pendulum: q2", unit: "rad", sig: ["q2"]},
    {id: "e1", title: "tracking error e1", unit: "rad", sig: ["e1"]},
    {id: "tau", title: "torque τ (dashed: ±tau_max)", unit: "N·m", sig: ["tau"], limits: true},
    {id: "vel", title: "velocity estimates", unit: "rad/s", sig: ["dq1", "dq2"]},
    {id: "loop", title: "loop: wake latency and compute time (max per frame)", unit: "µs",
     sig: ["lat", "comp"], maxOnly: true},
  ];
  const COLORS = {q1: "#1565c0", qd1: "#111", q2: "#6a1b9a", e1: "#ef6c00", tau: "#c62828",
                  dq1: "#1565c0", dq2: "#6a1b9a", lat: "#2e7d32", comp: "#ef6c00"};
  const fade = (c) => c + "33";

  function label(key) {
    const s = meta.signals.find((x) => x.key === key);
    return s ? s.label : key;
  }

  function build() {
    const root = document.getElementById("plots");
    root.innerHTML = "";
    for (const p of PLOTS) {
      const series = [{label: "t [s]"}];
      const bands = [];
      p.columns = [];  // [key, part] per series after x
      for (const k of p.sig) {
        if (p.maxOnly) {
          series.push({label: label(k) + " max [" + p.unit + "]", stroke: COLORS[k], width: 1.2});
          p.columns.push([k, 2]);
          continue;
        }
        const i = series.length;
        series.push({label: label(k) + " [" + p.unit + "]", stroke: COLORS[k], width: 1.4});
        series.push({label: label(k) + " min", stroke: fade(COLORS[k]), width: 0.5});
        series.push({label: label(k) + " max", stroke: fade(COLORS[k]), width: 0.5});
        p.columns.push([k, 0], [k, 1], [k, 2]);
        bands.push({series: [i + 2, i + 1], fill: fade(COLORS[k])});
      }
      for (const k of (p.extra || [])) {
        series.push({label: label(k) + " [" + p.unit + "]", stroke: COLORS[k], width: 1.2,
                     dash: [6, 3]});
        p.columns.push([k, 0]);
      }
      if (p.limits) {
        for (const sgn of [1, -1]) {
          series.push({label: (sgn > 0 ? "+" : "−") + "tau_max", stroke: "#999", width: 1,
                       dash: [4, 4]});
          p.columns.push(["limit", sgn]);
        }
      }
      const el = document.createElement("div");
      el.className = "plot";
      el.id = "plot-" + p.id;
      root.appendChild(el);
      const width = Math.max(520, Math.floor(el.getBoundingClientRect().width || 560) - 4);
      const opts = {
        title: p.title, width: width, height: 210, bands: bands,
        scales: {x: {time: false}},
        series: series,
        axes: [{label: "t since the loop started [s]"}, {label: p.unit, size: 60}],
        legend: {live: false},
        cursor: {drag: {x: false, y: false}},
      };
      const u = new uPlot(opts, [[]].concat(p.columns.map(() => [])), el);
      u._spec = p;
      // the min/max bands need no legend entry of their own
      u.root.querySelectorAll(".u-legend .u-series").forEach((row) => {
        if (/ (min|max)\s*$/.test(row.textContent)) row.style.display = "none";
      });
      S.plots[p.id] = u;
    }
  }

  function push(fr) {
    const conn = document.getElementById("conn");
    if (conn.className === "kv down" && S.connected) { conn.textContent = ""; conn.className = "kv"; }
    X.push(fr.t_run);
    T0.push(fr.tick0);
    T1.push(fr.tick);
    for (const s of meta.signals) {
      if (!cols[s.key]) cols[s.key] = [[], [], []];
      const v = fr[s.key] || [null, null, null];
      for (let j = 0; j < 3; j++) cols[s.key][j].push(v[j]);
    }
    // keep the window
    const t0 = fr.t_run - meta.window_s;
    let cut = 0;
    while (cut < X.length && X[cut] < t0) cut++;
    if (cut > 0) {
      X.splice(0, cut);
      T0.splice(0, cut);
      T1.splice(0, cut);
      for (const k in cols) for (const a of cols[k]) a.splice(0, cut);
    }
    S.frames++;
    S.lastTick = fr.tick;
    S.lastSeq = fr.seq;
    S.state = fr.state;
    S.last = fr;
    dirty = true;
  }

  function render() {
    if (!dirty || !meta) return;
    dirty = false;
    S.drawnTicks = {first: T0.slice(), last: T1.slice()};  // of the points drawn now
    for (const id in S.plots) {
      const u = S.plots[id], p = u._spec;
      const data = [X.slice()];
      for (const [k, part] of p.columns) {
        if (k === "limit") data.push(X.map(() => part * meta.tau_max_nm));
        else data.push(cols[k] ? cols[k][part].slice() : X.map(() => null));
      }
      u.setData(data);
    }
    const fr = S.last;
    const d = fr.daemon || {};
    const st = document.getElementById("state");
    // the daemon's state (ENGAGED while engaged); the loop's from the record if no answer
    const shown = d.state && d.state !== "no daemon" ? d.state : fr.state;
    st.textContent = shown;
    st.title = "loop state " + fr.state;
    st.className = "badge " + shown;
    S.shownState = shown;
    document.getElementById("trip").textContent = fr.trip_cause;
    document.getElementById("t").textContent = fr.t.toFixed(3);
    document.getElementById("tick").textContent = fr.tick;
    document.getElementById("overruns").textContent = fr.overruns;
    document.getElementById("latmax").textContent =
      d.wake_latency_us_max != null ? d.wake_latency_us_max.toFixed(0) : "–";
    document.getElementById("frames").textContent = S.frames;
    document.getElementById("lost").textContent = fr.lost;
    document.getElementById("dropped").textContent = S.dropped;
    // the daemon's status (and so its histograms) changes once a second
    if (d.timing && Date.now() - (S.timingAt || 0) > 900) {
      S.timingAt = Date.now();
      drawTiming(d.timing);
    }
  }

  // the loop's timing histograms (status.timing: {edges, counts, p50, p99, max} in us)
  const TCOL = {wake_latency_us: "#1565c0", compute_us: "#e65100", io_round_trip_us: "#2e7d32"};
  function drawTiming(t) {
    const c = document.getElementById("timingc");
    if (!c || !t) return;
    const g = c.getContext("2d"), W = c.width, H = c.height, pad = 18;
    g.clearRect(0, 0, W, H);
    const lx = (us) => Math.log10(Math.max(us, 0.5));
    const x0 = lx(0.5), x1 = lx(1e5);
    let cmax = 1;
    for (const k in TCOL) if (t[k]) for (const n of t[k].counts) cmax = Math.max(cmax, n);
    const X = (us) => pad + (W - 2 * pad) * (lx(us) - x0) / (x1 - x0);
    const Y = (n) => H - pad - (H - 2 * pad) * (n > 0 ? Math.log10(n) / Math.log10(cmax + 1) : 0);
    g.strokeStyle = "#bbb"; g.fillStyle = "#777"; g.font = "10px system-ui";
    for (const us of [1, 10, 100, 1000, 10000, 100000]) {
      g.beginPath(); g.moveTo(X(us), H - pad); g.lineTo(X(us), pad); g.stroke();
      g.fillText(us >= 1000 ? us / 1000 + " ms" : us + " µs", X(us) + 2, H - 4);
    }
    const parts = [];
    for (const k in TCOL) {
      const h = t[k];
      if (!h || !h.counts.length) continue;
      g.strokeStyle = TCOL[k]; g.lineWidth = 1.5; g.beginPath();
      g.moveTo(X(h.edges[0]), Y(0));
      h.counts.forEach((n, i) => { g.lineTo(X(h.edges[i]), Y(n)); g.lineTo(X(h.edges[i + 1]), Y(n)); });
      g.lineTo(X(h.edges[h.edges.length - 1]), Y(0)); g.stroke();
      parts.push(k.replace("_us", "").replace(/_/g, " ") + " p99 " + h.p99.toFixed(0) +
                 " max " + h.max.toFixed(0) + " µs");
    }
    document.getElementById("timingtext").textContent = parts.join(" · ") || "–";
    S.timing = t;
    S.timingDrawn = (S.timingDrawn || 0) + 1;
  }

  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") +
                             location.host + "/ws");
    const conn = document.getElementById("conn");
    ws.onopen = () => { S.connected = true; conn.textContent = ""; conn.className = "kv";
                        reconnectDelay = 500; };
    ws.onmessage = (ev) => {
      const m = JSON.parse(ev.data);
      if (m.type === "meta") {
        meta = S.meta = m;
        document.getElementById("audience").textContent = "served to " + m.audience;
        X.length = 0;
        T0.length = 0;
        T1.length = 0;
        for (const k in cols) delete cols[k];
        build();
      } else if (m.type === "history") {
        for (const fr of m.frames) push(fr);
      } else if (m.type === "frame") {
        push(m);
      } else if (m.type === "idle") {
        const st = document.getElementById("state");
        const d = m.daemon || {};
        st.textContent = d.state || "no daemon";
        st.className = "badge " + (d.state || "");
        S.shownState = st.textContent;
        conn.textContent = "no records from the loop (" + (m.ring_error || d.error ||
                           "the ring " + m.ring + " does not advance") + ")";
        conn.className = "kv down";
      } else if (m.type === "dropped") {
        S.dropped = m.dropped;
      }
    };
    ws.onclose = () => {
      S.connected = false;
      conn.textContent = "scope server gone: reconnecting…";
      conn.className = "kv down";
      setTimeout(connect, reconnectDelay);
      reconnectDelay = Math.min(5000, reconnectDelay * 2);
    };
  }

  setInterval(render, 33);
  connect();
})();
