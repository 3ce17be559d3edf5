/* DriftGuard page start-up, with no inline script (the pages' CSP is script-src 'self').

   A page names what to draw in JSON blocks (data, never executed):
     <script type="application/json" class="dg-boot">
       {"fn": "fig10", "el": "chart-fig10", "args": [{"json": "fig10-data"}, 160]}
     </script>
   calls DG.fig10(document.getElementById("chart-fig10"), DG.readJSON("fig10-data"), 160) once
   the deferred scripts (charts.js, Plotly) have run. "el" is optional (DG.runCharts takes only
   its config); an argument {"json": id} is the JSON block with that id. */
(function () {
  "use strict";

  function resolve(arg) {
    if (arg && typeof arg === "object" && !Array.isArray(arg) && typeof arg.json === "string") {
      var src = document.getElementById(arg.json);
      return src ? JSON.parse(src.textContent) : null;
    }
    return arg;
  }

  function boot() {
    var el = document.getElementById("printed-at");
    if (el) { el.textContent = new Date().toISOString().replace("T", " ").slice(0, 19) + " UTC"; }
    var blocks = document.querySelectorAll("script.dg-boot[type='application/json']");
    Array.prototype.forEach.call(blocks, function (block) {
      if (block.getAttribute("data-done")) { return; }
      block.setAttribute("data-done", "1");
      var spec = JSON.parse(block.textContent);
      var fn = window.DG && window.DG[spec.fn];
      if (typeof fn !== "function") { console.error("DriftGuard: no chart function " + spec.fn); return; }
      var args = (spec.args || []).map(resolve);
      if (spec.el) { args.unshift(document.getElementById(spec.el)); }
      fn.apply(null, args);
    });
  }

  if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", boot); }
  else { boot(); }
})();
