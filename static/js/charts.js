/* DriftGuard charts (Plotly, served offline from /vendor/plotly.min.js).
 *
 * Run traces are fetched from the series API with a point budget (max_points); zooming or
 * panning re-requests the visible x-range (t0_s, t1_s) so the server's MinMaxLTTB keeps the
 * detail; the time axes of the run charts are linked. null values are gap breaks.
 */
(function () {
  "use strict";

  var COLORS = {
    blue: "#1f5fa8", orange: "#d9730d", green: "#2e7d32", red: "#c62828", grey: "#6b7280",
    purple: "#6a3d9a", teal: "#00838f", black: "#111827"
  };
  /* topojsonURL: plotly.js's built-in default names its CDN (geo maps only; none is drawn here):
     point it at this server so no chart can ever ask the network */
  var CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"],
                 topojsonURL: "/vendor/topojson/" };
  var FONT = { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12, color: "#1f2937" };

  function baseLayout(extra) {
    var layout = {
      font: FONT,
      margin: { l: 64, r: 24, t: 36, b: 96 },
      paper_bgcolor: "#ffffff",
      plot_bgcolor: "#ffffff",
      hovermode: "x unified",
      legend: { orientation: "h", x: 0, y: -0.3, yanchor: "top" },
      xaxis: { gridcolor: "#e5e7eb", zeroline: false, showline: true, linecolor: "#9ca3af", ticks: "outside" },
      yaxis: { gridcolor: "#e5e7eb", zeroline: false, showline: true, linecolor: "#9ca3af", ticks: "outside" }
    };
    layout = deepMerge(layout, extra || {});
    if (window.innerWidth < 720) {
      // on a narrow screen the toolbar sits over the title: give the title a line of its own
      layout.margin.t = Math.max(layout.margin.t || 0, 64);
      layout.margin.l = Math.min(layout.margin.l || 64, 52);
      if (layout.legend && layout.legend.x > 1) {
        // a legend beside the plot would leave it no width: put it below
        layout.legend = { orientation: "h", x: 0, y: -0.3, yanchor: "top" };
        layout.margin.r = 24;
        layout.margin.b = Math.max(layout.margin.b || 0, 140);
      }
    }
    return layout;
  }

  function deepMerge(a, b) {
    Object.keys(b).forEach(function (k) {
      if (b[k] && typeof b[k] === "object" && !Array.isArray(b[k]) && a[k] && typeof a[k] === "object") {
        deepMerge(a[k], b[k]);
      } else {
        a[k] = b[k];
      }
    });
    return a;
  }

  function hline(y, label, color, yref) {
    return {
      shape: { type: "line", xref: "paper", x0: 0, x1: 1, yref: yref || "y", y0: y, y1: y,
               line: { color: color, width: 1.5, dash: "dash" } },
      annotation: { xref: "paper", x: 1, xanchor: "right", yref: yref || "y", y: y, yanchor: "bottom",
                    text: label, showarrow: false, font: { size: 11, color: color } }
    };
  }

  function vline(x, label, color) {
    return {
      shape: { type: "line", yref: "paper", y0: 0, y1: 1, xref: "x", x0: x, x1: x,
               line: { color: color, width: 1.5, dash: "dot" } },
      annotation: { yref: "paper", y: 1, yanchor: "bottom", xref: "x", x: x, xanchor: "left",
                    text: label, showarrow: false, font: { size: 11, color: color } }
    };
  }

  function fetchSeries(runId, channel, maxPoints, range, origin) {
    var url = "/api/v1/runs/" + runId + "/series/" + encodeURIComponent(channel) + "?max_points=" + maxPoints;
    if (range) {
      url += "&t0_s=" + (range[0] + origin) + "&t1_s=" + (range[1] + origin);
    }
    return fetch(url, { headers: { Accept: "application/json" } }).then(function (r) {
      if (!r.ok) { throw new Error(channel + ": HTTP " + r.status); }
      return r.json();
    });
  }

  /* --- run charts (linked time axes) ----------------------------------------------------- */

  function RunCharts(cfg) {
    this.cfg = cfg;
    this.charts = [];
    this.range = null;
    this.busy = 0;
  }

  RunCharts.prototype.add = function (el, spec) {
    var self = this;
    var chart = { el: el, spec: spec };
    this.charts.push(chart);
    return this.load(chart, null).then(function () {
      el.on("plotly_relayout", function (ev) { self.onRelayout(chart, ev); });
    });
  };

  RunCharts.prototype.onRelayout = function (chart, ev) {
    if (this.busy > 0) { return; }
    var range;
    if (ev["xaxis.range[0]"] !== undefined) {
      range = [Number(ev["xaxis.range[0]"]), Number(ev["xaxis.range[1]"])];
    } else if (ev["xaxis.range"]) {
      range = [Number(ev["xaxis.range"][0]), Number(ev["xaxis.range"][1])];
    } else if (ev["xaxis.autorange"]) {
      range = null;
    } else {
      return; // y-only zoom or other relayout: nothing to refetch
    }
    var self = this;
    this.range = range;
    this.charts.forEach(function (c) { self.load(c, range); });
  };

  RunCharts.prototype.load = function (chart, range) {
    var self = this, cfg = this.cfg, spec = chart.spec;
    var width = chart.el.clientWidth || 1000;
    var budget = Math.max(200, Math.min(4000, Math.round(width * 2)));
    var wanted = spec.traces.filter(function (t) { return cfg.channels.indexOf(t.channel) >= 0; });
    return Promise.all(wanted.map(function (t) {
      return fetchSeries(cfg.run_id, t.channel, budget, range, cfg.t_origin_s).catch(function () { return null; });
    })).then(function (results) {
      var traces = [], shown = 0, total = 0, anyDown = false, missing = [];
      results.forEach(function (res, i) {
        var t = wanted[i], scale = t.scale || 1;
        if (!res) { return; }
        if (!res.values.some(function (v) { return v !== null; })) { missing.push(t.name); return; }
        traces.push({
          type: "scatter", mode: "lines", name: t.name,
          x: res.t_s.map(function (x) { return x - cfg.t_origin_s; }),
          y: res.values.map(function (v) { return v === null ? null : v * scale; }),
          yaxis: t.axis || "y",
          line: { color: COLORS[t.color] || t.color, width: t.width || 1.6, dash: t.dash || "solid" },
          connectgaps: false,
          hovertemplate: "%{y:.4g} " + t.unit + "<extra>" + t.name + "</extra>"
        });
        shown += res.n_points; total += res.n_in_range; anyDown = anyDown || res.downsampled;
      });
      var marks = (spec.marks || []).slice();
      if (cfg.stop_time_s !== null && cfg.stop_time_s !== undefined) {
        marks.push(vline(cfg.stop_time_s, "stop command " + cfg.stop_time_s.toFixed(2) + " s", COLORS.red));
      }
      var layout = baseLayout({
        title: { text: spec.title, x: 0, xanchor: "left", font: { size: 14 } },
        xaxis: { title: { text: "time from run start (s)" } },
        yaxis: { title: { text: spec.ytitle } },
        shapes: marks.map(function (m) { return m.shape; }),
        annotations: marks.map(function (m) { return m.annotation; }),
        height: spec.height || 340
      });
      if (spec.y2title) {
        layout.yaxis2 = { title: { text: spec.y2title }, overlaying: "y", side: "right", showgrid: false, tickformat: ".1f",
                          showline: true, linecolor: "#9ca3af", ticks: "outside" };
        layout.margin.r = 64;
      }
      if (range) {
        layout.xaxis.range = range;
        layout.xaxis.autorange = false;
      }
      self.busy += 1;
      return Plotly.react(chart.el, traces, layout, CONFIG).then(function () {
        self.busy -= 1;
        var cap = chart.el.parentNode.querySelector(".chart-caption");
        if (cap) {
          cap.textContent = (anyDown ? "Downsampled (MinMaxLTTB): " : "All samples: ") + shown.toLocaleString("en") +
            " points shown of " + total.toLocaleString("en") + " samples in the visible range" +
            (range ? " " + range[0].toFixed(2) + "–" + range[1].toFixed(2) + " s" : "") +
            "." + (anyDown ? " Zoom to load more detail." : "") + (missing.length ? " Not recorded in this run: " + missing.join(", ") + "." : "");
        }
        chart.el.setAttribute("data-loaded", "1");
      }, function (err) { self.busy -= 1; throw err; });
    });
  };

  function runCharts(cfg) {
    var rc = new RunCharts(cfg);
    var rad2deg = 180 / Math.PI;
    var limitLabel = cfg.force_limit_label;
    var specs = {
      "chart-current": {
        title: "Joint 1 motor current", ytitle: "current (A)",
        traces: [
          { channel: "robot.actual_current_0", unit: "A", color: "grey", width: 1.2 },
          { channel: "controller.current_meas_a", unit: "A", color: "blue" },
          { channel: "controller.current_filtered_a", unit: "A", color: "orange" }
        ],
        marks: [hline(cfg.stop_current_a, "stop threshold " + cfg.stop_current_a.toFixed(2) + " A (" + cfg.stop_signal + " signal)", COLORS.red)]
      },
      "chart-velocity": {
        title: "Joint 1 velocity", ytitle: "velocity (deg/s)",
        traces: [
          { channel: "controller.v_cmd_deg_s", unit: "deg/s", color: "grey", dash: "dash" },
          { channel: "robot.actual_qd_0", unit: "deg/s", color: "blue", scale: rad2deg },
          { channel: "controller.v_pred_deg_s", unit: "deg/s", color: "green" }
        ]
      },
      "chart-position": {
        title: "Joint 1 position", ytitle: "position (deg)", height: 280,
        traces: [{ channel: "robot.actual_q_0", unit: "deg", color: "blue", scale: rad2deg }]
      },
      "chart-counts": {
        title: "Biofidelic sensor (FDC2214)", ytitle: "raw counts", height: 280,
        traces: [{ channel: "sensor.raw", unit: "counts", color: "purple" }]
      },
      "chart-force": {
        title: "Contact force and deformation (through the device calibration)", ytitle: "force (N)", y2title: "deformation (mm)",
        traces: [
          { channel: "derived.force_n", unit: "N", color: "blue" },
          { channel: "derived.deformation_mm", unit: "mm", color: "teal", axis: "y2", dash: "dot" }
        ],
        marks: [hline(cfg.force_limit_n, limitLabel, COLORS.red)]
      }
    };
    // legend words from the server's vocabulary (app/vocabulary.py), the same as the PDF's
    var labels = cfg.labels || {};
    Object.keys(specs).forEach(function (id) {
      specs[id].traces.forEach(function (t) { t.name = labels[t.channel] || t.channel; });
    });
    var jobs = [];
    Object.keys(specs).forEach(function (id) {
      var el = document.getElementById(id);
      if (el) { jobs.push(rc.add(el, specs[id])); }
    });
    return Promise.all(jobs);
  }

  /* --- campaign summary ------------------------------------------------------------------ */

  function fig10(el, rows, limit) {
    var traces = [];
    /* one line per compensation mode and speed: conditions at other speeds are not joined */
    var speeds = [];
    rows.forEach(function (r) { if (speeds.indexOf(r.speed_deg_s) < 0) { speeds.push(r.speed_deg_s); } });
    speeds.sort(function (a, b) { return a - b; });
    var symbols = ["circle", "diamond", "triangle-up", "x", "star", "hexagon"];
    [false, true].forEach(function (comp) {
      speeds.forEach(function (speed, k) {
        var rs = rows.filter(function (r) { return r.compensation === comp && r.speed_deg_s === speed; });
        if (!rs.length) { return; }
        rs.sort(function (a, b) { return a.drift_ma_s - b.drift_ma_s; });
        var color = comp ? COLORS.green : COLORS.red;
        var name = "compensation " + (comp ? "on" : "off") + (speeds.length > 1 ? ", " + speed + " °/s" : "");
        var symbol = speeds.length > 1 ? symbols[k % symbols.length] : (comp ? "square" : "circle");
        var x = rs.map(function (r) { return r.drift_ma_s + (comp ? 1.5 : -1.5); });
        traces.push({
          type: "scatter", mode: "lines+markers", name: name + " — force", x: x,
          y: rs.map(function (r) { return r.force_mean_n; }),
          error_y: { type: "data", array: rs.map(function (r) { return r.force_sd_n; }), visible: true, thickness: 1.2, width: 5 },
          marker: { color: color, size: 8, symbol: symbol }, line: { color: color },
          hovertemplate: "drift %{customdata} mA/s<br>F = %{y:.1f} N<extra>" + name + "</extra>",
          customdata: rs.map(function (r) { return r.drift_ma_s; })
        });
        traces.push({
          type: "scatter", mode: "lines+markers", name: name + " — deformation", x: x, xaxis: "x2", yaxis: "y2",
          y: rs.map(function (r) { return r.deformation_mean_mm; }),
          error_y: { type: "data", array: rs.map(function (r) { return r.deformation_sd_mm; }), visible: true, thickness: 1.2, width: 5 },
          marker: { color: color, size: 8, symbol: symbol }, line: { color: color, dash: "dot" },
          hovertemplate: "drift %{customdata} mA/s<br>deformation %{y:.2f} mm<extra>" + name + "</extra>",
          customdata: rs.map(function (r) { return r.drift_ma_s; })
        });
      });
    });
    var ax = { gridcolor: "#e5e7eb", showline: true, linecolor: "#9ca3af", ticks: "outside", zeroline: false };
    var layout = baseLayout({
      hovermode: "closest",
      height: 380,
      margin: { t: 40 },
      xaxis: { title: { text: "current drift rate (mA/s)" }, domain: [0, 0.45] },
      yaxis: { title: { text: "steady-state force (N), mean ± 1 SD" } },
      xaxis2: deepMerge({ title: { text: "current drift rate (mA/s)" }, domain: [0.55, 1], anchor: "y2" }, ax),
      yaxis2: deepMerge({ title: { text: "deformation (mm), mean ± 1 SD" }, anchor: "x2" }, ax),
      annotations: [
        { text: "Force vs drift", xref: "x domain", yref: "paper", x: 0, y: 1.08, showarrow: false, xanchor: "left", font: { size: 13 } },
        { text: "Deformation vs drift", xref: "x2 domain", yref: "paper", x: 0, y: 1.08, showarrow: false, xanchor: "left", font: { size: 13 } }
      ]
    });
    if (limit && isFinite(limit.force_n)) {
      /* the region's limit on the force panel, always in view (shapes take part in autorange) */
      layout.shapes = [{
        type: "line", xref: "x domain", x0: 0, x1: 1, yref: "y", y0: limit.force_n, y1: limit.force_n,
        line: { color: COLORS.red, width: 1.5, dash: "dash" }
      }];
      layout.annotations.push({
        text: limit.label, xref: "x domain", x: 1, xanchor: "right", yref: "y", y: limit.force_n,
        yanchor: "bottom", showarrow: false, font: { size: 11, color: COLORS.red }
      });
      var top = Math.max.apply(null, rows.map(function (r) { return (r.force_mean_n || 0) + (r.force_sd_n || 0); }));
      layout.yaxis.range = [0, Math.max(top, limit.force_n) * 1.1];
    }
    if (window.innerWidth < 720) {
      /* a phone: the two panels one above the other, each the screen's width */
      layout.height = 640;
      layout.xaxis.domain = [0, 1];
      layout.xaxis2.domain = [0, 1];
      layout.yaxis.domain = [0.58, 1];
      layout.yaxis2.domain = [0, 0.4];
      layout.annotations[0].y = 1.04;
      layout.annotations[1].yref = "y2 domain";
      layout.annotations[1].y = 1.1;
      layout.legend = { orientation: "h", x: 0, y: -0.12, yanchor: "top" };
      layout.margin.b = Math.max(layout.margin.b || 0, 120);
    }
    return Plotly.newPlot(el, traces, layout, CONFIG);
  }

  function fig9(el, reps, stopCurrent) {
    var palette = [COLORS.blue, COLORS.orange, COLORS.green, COLORS.red, COLORS.purple, COLORS.teal, COLORS.grey, COLORS.black];
    var drifts = [];
    reps.forEach(function (r) { if (drifts.indexOf(r.drift_ma_s) < 0) { drifts.push(r.drift_ma_s); } });
    drifts.sort(function (a, b) { return a - b; });
    var jobs = reps.map(function (r) {
      return Promise.all([
        fetchSeries(r.run_id, "derived.force_n", 800, null, 0).catch(function () { return null; }),
        fetchSeries(r.run_id, "controller.current_meas_a", 800, null, 0).catch(function () { return null; })
      ]);
    });
    return Promise.all(jobs).then(function (results) {
      var traces = [], seen = [];
      results.forEach(function (pair, i) {
        var r = reps[i], color = palette[drifts.indexOf(r.drift_ma_s) % palette.length];
        var col = r.compensation ? 2 : 1;
        var name = "drift " + r.drift_ma_s + " mA/s";
        var first = seen.indexOf(r.drift_ma_s) < 0;
        if (first) { seen.push(r.drift_ma_s); }
        if (pair[0]) {
          traces.push({ type: "scatter", mode: "lines", name: name, legendgroup: name, showlegend: first, x: pair[0].t_s, y: pair[0].values,
            hovertemplate: "%{y:.1f} N at %{x:.2f} s<extra>run " + r.run_id + ", " + name + "</extra>",
            xaxis: col === 1 ? "x" : "x2", yaxis: col === 1 ? "y" : "y2", line: { color: color, width: 1.4 } });
        }
        if (pair[1]) {
          traces.push({ type: "scatter", mode: "lines", name: name, legendgroup: name, showlegend: false, x: pair[1].t_s, y: pair[1].values,
            xaxis: col === 1 ? "x3" : "x4", yaxis: col === 1 ? "y3" : "y4", line: { color: color, width: 1.2 } });
        }
      });
      var ax = function (title, extra) {
        return deepMerge({ title: { text: title }, gridcolor: "#e5e7eb", showline: true, linecolor: "#9ca3af", ticks: "outside", zeroline: false }, extra);
      };
      var shapes = ["y3", "y4"].map(function (yref, i) {
        return { type: "line", xref: (i ? "x4" : "x3") + " domain", x0: 0, x1: 1, yref: yref, y0: stopCurrent, y1: stopCurrent,
                 line: { color: COLORS.red, dash: "dash", width: 1.2 } };
      });
      var layout = baseLayout({
        height: 620, hovermode: "closest", showlegend: true, margin: { t: 40 },
        legend: { orientation: "h", y: -0.1 },
        xaxis: ax("time (s)", { domain: [0, 0.47], anchor: "y" }),
        yaxis: ax("force (N)", { domain: [0.56, 1], anchor: "x" }),
        xaxis2: ax("time (s)", { domain: [0.53, 1], anchor: "y2" }),
        yaxis2: ax("force (N)", { domain: [0.56, 1], anchor: "x2", matches: "y" }),
        xaxis3: ax("time (s)", { domain: [0, 0.47], anchor: "y3" }),
        yaxis3: ax("measured current (drift injected, A)", { domain: [0, 0.42], anchor: "x3" }),
        xaxis4: ax("time (s)", { domain: [0.53, 1], anchor: "y4" }),
        yaxis4: ax("measured current (drift injected, A)", { domain: [0, 0.42], anchor: "x4", matches: "y3" }),
        shapes: shapes,
        annotations: [
          { text: "Compensation off — force", xref: "x domain", yref: "y domain", x: 0, y: 1.06, showarrow: false, xanchor: "left", font: { size: 13 } },
          { text: "Compensation on — force", xref: "x2 domain", yref: "y2 domain", x: 0, y: 1.06, showarrow: false, xanchor: "left", font: { size: 13 } },
          { text: "current; dashed: stop threshold " + stopCurrent.toFixed(2) + " A", xref: "x3 domain", yref: "y3 domain", x: 0, y: 1.08, showarrow: false, xanchor: "left", font: { size: 12 } },
          { text: "current; dashed: stop threshold " + stopCurrent.toFixed(2) + " A", xref: "x4 domain", yref: "y4 domain", x: 0, y: 1.08, showarrow: false, xanchor: "left", font: { size: 12 } }
        ]
      });
      return Plotly.newPlot(el, traces, layout, CONFIG);
    });
  }

  /* --- allowable drift, CV curve, calibration -------------------------------------------- */

  function allowable(el, a, band, limitN) {
    var drifts = [];
    a.points.forEach(function (p) { if (drifts.indexOf(p.drift_ma_s) < 0) { drifts.push(p.drift_ma_s); } });
    drifts.sort(function (x, y) { return x - y; });
    var palette = [COLORS.blue, COLORS.orange, COLORS.green, COLORS.purple, COLORS.teal, COLORS.grey];
    var traces = [
      { type: "scatter", mode: "lines", x: band.x, y: band.hi, line: { width: 0 }, hoverinfo: "skip", showlegend: false },
      { type: "scatter", mode: "lines", x: band.x, y: band.lo, fill: "tonexty", fillcolor: "rgba(31,95,168,0.12)", line: { width: 0 },
        name: (a.confidence * 100).toFixed(0) + " % prediction band", hoverinfo: "skip" },
      { type: "scatter", mode: "lines", x: band.x, y: band.y, name: "OLS fit I = " + a.slope_a_per_n.toFixed(4) + "·F + " + a.intercept_a.toFixed(3) + " A (R² " + a.r2.toFixed(3) + ")",
        line: { color: COLORS.blue, width: 2 } }
    ];
    drifts.forEach(function (d, i) {
      var ps = a.points.filter(function (p) { return p.drift_ma_s === d; });
      traces.push({ type: "scatter", mode: "markers", name: "runs at " + d + " mA/s", x: ps.map(function (p) { return p.force_n; }),
        y: ps.map(function (p) { return p.current_a; }), marker: { size: 8, color: palette[i % palette.length] },
        text: ps.map(function (p) { return "run " + p.run_id; }), hovertemplate: "%{text}<br>F %{x:.1f} N<br>I<sub>ss</sub> %{y:.3f} A<extra></extra>" });
    });
    traces.push({ type: "scatter", mode: "markers", name: "current at the limit " + a.current_at_limit_a.toFixed(2) + " A",
      x: [limitN], y: [a.current_at_limit_a], marker: { symbol: "x", size: 12, color: COLORS.red } });
    traces.push({ type: "scatter", mode: "markers", name: "conservative bound " + a.conservative_current_at_limit_a.toFixed(2) + " A",
      x: [limitN], y: [a.conservative_current_at_limit_a], marker: { symbol: "triangle-up", size: 11, color: COLORS.orange } });
    var marks = [vline(limitN, "limit " + limitN.toFixed(0) + " N", COLORS.red), hline(a.i_ss0_a, "I_ss(0) " + a.i_ss0_a.toFixed(3) + " A", COLORS.grey)];
    var layout = baseLayout({
      height: 460, hovermode: "closest",
      xaxis: { title: { text: "steady-state contact force F (N)" } },
      yaxis: { title: { text: "steady-state measured current I_ss (A)" } },
      shapes: marks.map(function (m) { return m.shape; }),
      annotations: marks.map(function (m) { return m.annotation; }),
      legend: { orientation: "v", x: 1.02, y: 1, traceorder: "normal" }, margin: { r: 260 }
    });
    return Plotly.newPlot(el, traces, layout, CONFIG);
  }

  function cvCurve(el, curve) {
    var layout = baseLayout({
      height: 360, hovermode: "closest",
      xaxis: { title: { text: "L-BFGS iteration" } },
      // ticks at the powers of ten only: Plotly's default log ticks label the 2s and 5s of
      // every decade ("2, 1, 5, 2, 0.1, 5"), which reads as nonsense
      yaxis: { title: { text: "training MSE ((deg/s)²)" }, type: "log", dtick: 1, exponentformat: "power" }
    });
    return Plotly.newPlot(el, [{ type: "scatter", mode: "lines", x: curve.x, y: curve.y, name: "MSE", line: { color: COLORS.blue } }], layout, CONFIG);
  }

  function calibration(el, c) {
    var traces = [], p = c.points;
    var hiGuess = c.force_fit[0] > 0 ? (60 - c.force_fit[1]) / c.force_fit[0] : 100000;
    var xs = p ? p.counts : [0, Math.max(1000, hiGuess)];
    var lo = Math.min.apply(null, xs.concat([0])), hi = Math.max.apply(null, xs);
    var fx = [lo, hi];
    if (p) {
      traces.push({ type: "scatter", mode: "markers", name: "force, measured", x: p.counts, y: p.force, marker: { color: COLORS.blue, size: 7 } });
      traces.push({ type: "scatter", mode: "markers", name: "deformation, measured", x: p.counts, y: p.deformation, yaxis: "y2", marker: { color: COLORS.teal, size: 7, symbol: "square" } });
    }
    var r2 = function (v) { return v === null || v === undefined ? "R² unknown" : "R² " + v.toFixed(4); };
    traces.push({ type: "scatter", mode: "lines", name: "force fit (" + r2(c.force_r2) + ")", x: fx,
      y: fx.map(function (x) { return c.force_fit[0] * x + c.force_fit[1]; }), line: { color: COLORS.blue } });
    traces.push({ type: "scatter", mode: "lines", name: "deformation fit (" + r2(c.deformation_r2) + ")", x: fx, yaxis: "y2",
      y: fx.map(function (x) { return c.deformation_fit[0] * x + c.deformation_fit[1]; }), line: { color: COLORS.teal, dash: "dot" } });
    var layout = baseLayout({
      height: 380, hovermode: "closest",
      xaxis: { title: { text: "Δcounts from the unloaded start (counts)" } },
      yaxis: { title: { text: "force (N)" } },
      yaxis2: { title: { text: "deformation (mm)" }, overlaying: "y", side: "right", showgrid: false, showline: true, linecolor: "#9ca3af", ticks: "outside" },
      margin: { r: 64 }
    });
    return Plotly.newPlot(el, traces, layout, CONFIG);
  }

  // Runs overlaid: one figure, three rows sharing the time axis (linked by construction),
  // one colour per run across the rows.
  function overlay(cfg) {
    var el = document.getElementById("chart-overlay");
    if (!el) { return null; }
    var palette = [COLORS.blue, COLORS.orange, COLORS.green, COLORS.red, COLORS.purple,
                   COLORS.teal, COLORS.grey, COLORS.black];
    var rows = ["current", "force", "position"];
    var narrow = window.innerWidth < 720;  /* a phone: short names, the full ones listed below */
    var traces = [];
    cfg.runs.forEach(function (run, i) {
      rows.forEach(function (ch, j) {
        var d = run.channels[ch];
        traces.push({
          type: "scatter", mode: "lines", x: d.t_s, y: d.values, name: narrow ? "run " + run.run_id : run.label,
          legendgroup: "run" + run.run_id, showlegend: j === 0,
          xaxis: "x", yaxis: j === 0 ? "y" : "y" + (j + 1),
          line: { color: palette[i % palette.length], width: 1.3 },
          hovertemplate: "%{y:.4g} " + cfg.units[ch] + "<extra>run " + run.run_id + "</extra>"
        });
      });
    });
    var zero = { start: "run start", contact: "first contact", stop: "stop command" }[cfg.align];
    /* each tested region's force limit on the force panel (y2) */
    var marks = (cfg.force_limits || []).map(function (l) {
      return hline(l.force_n, narrow ? "limit " + l.force_n + " N" : l.label, COLORS.red, "y2");
    });
    var title = function (ch, unit) { return (narrow ? ch : cfg.labels[ch]) + " (" + unit + ")"; };
    var layout = baseLayout({
      shapes: marks.map(function (m) { return m.shape; }),
      annotations: marks.map(function (m) { return m.annotation; }),
      height: 760, hovermode: "x",
      grid: { rows: 3, columns: 1, pattern: "coupled", roworder: "top to bottom" },
      xaxis: { title: { text: "time from " + zero + " (s)" } },
      yaxis: { title: { text: title("current", "A") } },
      yaxis2: { title: { text: title("force", "N") }, gridcolor: "#e5e7eb" },
      yaxis3: { title: { text: title("position", "°") }, gridcolor: "#e5e7eb" },
      legend: { orientation: "h", x: 0, y: -0.12, yanchor: "top" }
    });
    return Plotly.newPlot(el, traces, layout, CONFIG).then(function () {
      el.setAttribute("data-loaded", "1");
    });
  }

  /* --- sweeps: P(exceed) against drift rate, one band per compensation mode ---------------- */

  function sweep(el, s) {
    var modes = [];
    s.points.forEach(function (p) { if (modes.indexOf(p.compensation) < 0) { modes.push(p.compensation); } });
    var palette = [COLORS.red, COLORS.blue, COLORS.green, COLORS.purple];
    var traces = [];
    modes.forEach(function (m, i) {
      var ps = s.points.filter(function (p) { return p.compensation === m; });
      var x = ps.map(function (p) { return p.drift_ma_s; });
      var c = palette[i % palette.length];
      traces.push({ type: "scatter", mode: "lines", x: x, y: ps.map(function (p) { return 100 * p.ci95_high; }), line: { width: 0 },
        hoverinfo: "skip", showlegend: false, legendgroup: m });
      traces.push({ type: "scatter", mode: "lines", x: x, y: ps.map(function (p) { return 100 * p.ci95_low; }), fill: "tonexty",
        fillcolor: i === 0 ? "rgba(200,40,40,0.15)" : "rgba(31,95,168,0.15)", line: { width: 0 }, hoverinfo: "skip",
        name: m + ": 95 % interval", legendgroup: m });
      traces.push({ type: "scatter", mode: "lines+markers", x: x, y: ps.map(function (p) { return 100 * p.p_exceed; }),
        name: m, legendgroup: m, line: { color: c, width: 2 }, marker: { color: c, size: 7 },
        text: ps.map(function (p) { return p.exceedances + " of " + p.runs; }),
        hovertemplate: "%{x} mA/s: %{y:.2f} % (%{text})<extra>" + m + "</extra>" });
    });
    var mark = hline(1.0, "1 %", COLORS.grey);
    var layout = baseLayout({
      height: 420, hovermode: "closest",
      xaxis: { title: { text: "drift rate (mA/s)" } },
      yaxis: { title: { text: "P(peak force > " + s.limit_n.toFixed(0) + " N or no stop) (%)" }, rangemode: "tozero" },
      shapes: [mark.shape], annotations: [mark.annotation]
    });
    return Plotly.newPlot(el, traces, layout, CONFIG);
  }

  function readJSON(id) {
    var el = document.getElementById(id);
    return el ? JSON.parse(el.textContent) : null;
  }

  window.DG = { runCharts: runCharts, fig10: fig10, fig9: fig9, allowable: allowable, cvCurve: cvCurve,
                calibration: calibration, overlay: overlay, sweep: sweep, readJSON: readJSON };
})();
