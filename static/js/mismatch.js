  /* Overlays (recording vs twin before/after) and normalised residuals, one chart per channel. */
  (function () {
    "use strict";
    var PHASE_FILL = ["rgba(255,255,255,0)", "rgba(253,233,201,0.55)", "rgba(251,211,160,0.55)", "rgba(215,233,247,0.6)", "rgba(227,243,221,0.6)"];
    var PHASES = ["P1", "P2", "P3", "P4", "P5"];
    /* topojsonURL: plotly.js's built-in default names its CDN (geo maps only; none is drawn
       here): point it at this server so no chart can ever ask the network */
    var CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"],
                   topojsonURL: "/vendor/topojson/" };
    var FONT = { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12, color: "#1f2937" };

    function phaseShapes(bounds, yref) {
      if (!bounds) { return []; }
      var out = [];
      for (var i = 1; i < PHASES.length; i++) {
        var x0 = bounds["t_" + PHASES[i]], x1 = i + 1 < PHASES.length ? bounds["t_" + PHASES[i + 1]] : bounds.t_end;
        if (x0 === null || x1 === null || x1 <= x0) { continue; }
        out.push({ type: "rect", xref: "x", yref: yref, x0: x0, x1: x1, y0: 0, y1: 1, fillcolor: PHASE_FILL[i], line: { width: 0 }, layer: "below" });
      }
      return out;
    }

    function scaled(values, s) {
      return values.map(function (v) { return v === null ? null : v / s; });
    }

    function drawRun(data, ov) {
      if (!ov) { return; }
      var bounds = data.phases[ov.run];
      Object.keys(data.labels).forEach(function (ch) {
        var el = document.getElementById("mm-chart-" + ch);
        var d = ov[ch];
        if (!el || !d) { return; }
        var unit = data.units[ch] || "", sigma = data.noise_floor[ch] || 1;
        var traces = [
          { type: "scatter", mode: "lines", name: "recording", x: d.t_s, y: d.recorded, line: { color: "#6b7280", width: 1.2 }, hovertemplate: "%{y:.5g} " + unit + "<extra>recording</extra>" },
          { type: "scatter", mode: "lines", name: "baseline twin", x: d.t_s, y: d.baseline, line: { color: "#c62828", width: 1.4, dash: "dash" }, hovertemplate: "%{y:.5g} " + unit + "<extra>baseline twin</extra>" },
          { type: "scatter", mode: "lines", name: "twin + effects", x: d.t_s, y: d.final, line: { color: "#1f5fa8", width: 1.4 }, hovertemplate: "%{y:.5g} " + unit + "<extra>twin + effects</extra>" },
          { type: "scatter", mode: "lines", name: "residual before (r/σ)", x: d.t_s, y: scaled(d.residual_baseline, sigma), xaxis: "x", yaxis: "y2", line: { color: "#c62828", width: 1 } },
          { type: "scatter", mode: "lines", name: "residual after (r/σ)", x: d.t_s, y: scaled(d.residual_final, sigma), xaxis: "x", yaxis: "y2", line: { color: "#1f5fa8", width: 1 } }
        ];
        var shapes = phaseShapes(bounds, "paper");
        data.located.forEach(function (w) {
          if (w.run === ov.run && w.channel === ch) {
            shapes.push({ type: "rect", xref: "x", yref: "y2 domain", x0: w.t_start_s, x1: w.t_end_s, y0: 0, y1: 1, fillcolor: "rgba(217,115,13,0.18)", line: { color: "#d9730d", width: 1 } });
          }
        });
        [-3, 3].forEach(function (y) {
          shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref: "y2", y0: y, y1: y, line: { color: "#9ca3af", width: 1, dash: "dot" } });
        });
        var ax = { gridcolor: "#e5e7eb", zeroline: false, showline: true, linecolor: "#9ca3af", ticks: "outside" };
        var layout = {
          font: FONT, paper_bgcolor: "#ffffff", plot_bgcolor: "#ffffff", height: 460, hovermode: "x unified",
          margin: { l: 70, r: 24, t: 36, b: 90 },
          title: { text: data.labels[ch] + " — run " + ov.run, x: 0, xanchor: "left", font: { size: 14 } },
          legend: { orientation: "h", x: 0, y: -0.18, yanchor: "top" },
          xaxis: Object.assign({ title: { text: "time from run start (s)" }, anchor: "y2" }, ax),
          yaxis: Object.assign({ title: { text: ch + " (" + unit + ")" }, domain: [0.42, 1] }, ax),
          yaxis2: Object.assign({ title: { text: "residual / noise σ" }, domain: [0, 0.34] }, ax),
          shapes: shapes
        };
        Plotly.react(el, traces, layout, CONFIG).then(function () { el.setAttribute("data-loaded", "1"); });
      });
    }

    function draw() {
      var src = document.getElementById("mismatch-chart-data");
      if (!src || src.getAttribute("data-drawn") || typeof Plotly === "undefined") { return; }
      src.setAttribute("data-drawn", "1");
      var data = JSON.parse(src.textContent);
      var sel = document.getElementById("mismatch-run-select");
      var cache = {};
      if (data.overlay) { cache[data.overlay.run_id] = data.overlay; }
      if (sel) {
        sel.addEventListener("change", function () {
          var id = sel.value;
          if (cache[id]) { drawRun(data, cache[id]); return; }
          fetch(data.api_url + "?overlay_run=" + encodeURIComponent(id), { headers: { Accept: "application/json" } })
            .then(function (r) { if (!r.ok) { throw new Error("HTTP " + r.status); } return r.json(); })
            .then(function (doc) { var ov = (doc.overlays || [])[0]; if (ov) { cache[id] = ov; drawRun(data, ov); } })
            .catch(function (err) { console.error("overlay of run " + id + ": " + err); });
        });
      }
      drawRun(data, data.overlay);
    }

    document.addEventListener("DOMContentLoaded", draw);
    document.body.addEventListener("htmx:afterSettle", draw);
  })();
