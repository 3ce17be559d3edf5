/* Every data table on a page can be saved as CSV, as shown (RFC 4180: comma-separated, fields
   with a comma, quote or line break quoted, quotes doubled; UTF-8 with a byte-order mark so a
   spreadsheet reads the degree signs). A "CSV" link goes under each <table class="data">
   without data-no-csv; the file is named after the table's data-csv, its id, or the page.
   Tables that come with htmx fragments get their link when the fragment settles. Tables whose
   numbers a rig should read (verdicts, conditions, series, audit) also have a server CSV. */
(function () {
  "use strict";

  function field(text) {
    var s = text.replace(/\s+/g, " ").trim();
    return /[",\r\n]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
  }

  function rows(table) {
    return Array.prototype.map.call(table.querySelectorAll("tr"), function (tr) {
      return Array.prototype.map.call(tr.querySelectorAll("th, td"), function (cell) {
        return field(cell.textContent || "");
      }).join(",");
    });
  }

  function slug(text) {
    return text.toLowerCase().replace(/[^a-z0-9]+/g, "-").replace(/^-+|-+$/g, "") || "table";
  }

  function fileName(table) {
    var base = table.getAttribute("data-csv") || table.id || document.title.split("·")[0];
    return "driftguard-" + slug(base) + ".csv";
  }

  function download(table) {
    var blob = new Blob(["\ufeff" + rows(table).join("\r\n") + "\r\n"], { type: "text/csv;charset=utf-8" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = fileName(table);
    document.body.appendChild(a);
    a.click();
    setTimeout(function () { URL.revokeObjectURL(a.href); a.remove(); }, 0);
  }

  function attach(root) {
    var tables = (root || document).querySelectorAll("table.data:not([data-no-csv])");
    Array.prototype.forEach.call(tables, function (table) {
      if (table.getAttribute("data-csv-ready")) { return; }
      table.setAttribute("data-csv-ready", "1");
      var p = document.createElement("p");
      p.className = "hint noprint table-csv";
      var a = document.createElement("a");
      a.href = "#";
      a.textContent = "CSV";
      a.setAttribute("role", "button");
      a.title = "Save this table as CSV (as shown)";
      if (table.id) { a.setAttribute("data-csv-for", table.id); }
      a.addEventListener("click", function (ev) { ev.preventDefault(); download(table); });
      p.appendChild(a);
      var holder = table.parentNode.classList.contains("table-wrap") ? table.parentNode : table;
      holder.parentNode.insertBefore(p, holder.nextSibling);
    });
  }

  function start() {
    attach(document);
    document.body.addEventListener("htmx:afterSettle", function (ev) { attach(ev.target); });
  }

  if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", start); }
  else { start(); }
  window.DGTables = { rows: rows, attach: attach };
})();
