// LGrasp6D Studio dashboard: plain JS against the service's own endpoints, no build step, no CDN.
"use strict";

const $ = (sel) => document.querySelector(sel);

function headers() {
  const token = localStorage.getItem("lgrasp6d-token");
  return token ? { Authorization: `Bearer ${token}` } : {};
}

async function api(path, options = {}) {
  const res = await fetch(path, { ...options, headers: { ...headers(), ...(options.headers || {}) } });
  if (res.status === 401) {
    $("#auth").hidden = false;
    throw new Error("this service needs a token");
  }
  const body = await res.json().catch(() => ({}));
  if (!res.ok) throw new Error(typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail || res.statusText));
  return body;
}

function text(tag, value, cls) {
  const el = document.createElement(tag);
  el.textContent = value;
  if (cls) el.className = cls;
  return el;
}

async function loadSummary() {
  const s = await api("/summary");
  const dl = $("#summary");
  dl.replaceChildren();
  const rows = [
    ["folder", s.dataset],
    ["kind", s.kind],
    ["scenes", String(s.scenes)],
    ["model", s.model_loaded ? "loaded" : "not loaded (detection off)"],
  ];
  for (const [k, v] of rows) { dl.append(text("dt", k), text("dd", v)); }
  if (s.viewer_url) {
    const a = document.createElement("a");
    a.href = s.viewer_url; a.textContent = s.viewer_url;
    const dd = document.createElement("dd");
    dd.append(a);
    dl.append(text("dt", "viewer"), dd);
  }
  $("#status").textContent = s.model_loaded ? "model ready" : "no model";
  return s;
}

async function loadProgress(summary) {
  const tbody = $("#progress tbody");
  tbody.replaceChildren();
  if (!summary.review) {
    $("#overall").textContent = "No review store: lift a dataset with `lgrasp6d lift` to review its grasps.";
    $("#export").disabled = true;
    return;
  }
  const p = await api("/review/progress");
  const o = p.overall;
  $("#overall").textContent = `${o.reviewed} of ${o.total} grasps reviewed — accepted ${o.accepted}, rejected ${o.rejected}`;
  for (const s of p.scenes) {
    const tr = document.createElement("tr");
    const pending = s.auto_ok + s.auto_rejected;
    tr.append(text("td", s.id), text("td", s.accepted, "num"), text("td", s.rejected, "num"),
              text("td", pending, "num"), text("td", s.total, "num"));
    const bar = document.createElement("td");
    const span = document.createElement("span");
    span.className = "bar";
    span.style.width = `${Math.round(100 * s.reviewed / Math.max(s.total, 1))}px`;
    bar.append(span);
    if (summary.viewer_url) {
      const a = document.createElement("a");
      a.href = summary.viewer_url; a.textContent = " open viewer"; bar.append(a);
    }
    tr.append(bar);
    tbody.append(tr);
  }
}

async function doExport() {
  const button = $("#export");
  button.disabled = true;
  $("#export-result").className = "muted";
  $("#export-result").textContent = "exporting…";
  try {
    const r = await api("/export", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ name: $("#export-name").value, include_auto_ok: $("#export-auto").checked }),
    });
    $("#export-result").textContent = `exported ${r.grasps} grasps of ${r.scenes} scenes to ${r.out}`;
    $("#export-result").dataset.done = "1";
  } catch (err) {
    $("#export-result").className = "error";
    $("#export-result").textContent = `export failed: ${err.message}`;
  } finally {
    button.disabled = false;
  }
}

async function refresh() {
  try {
    const s = await loadSummary();
    await loadProgress(s);
    document.body.dataset.ready = "1";
  } catch (err) {
    $("#status").textContent = err.message;
  }
}

// A fresh default folder name per page load, so a second export does not collide with the first.
$("#export-name").value = `reviewed-${new Date().toISOString().slice(0, 19).replace(/[-:]/g, "").replace("T", "-")}`;
$("#export").addEventListener("click", doExport);
$("#save-token").addEventListener("click", () => {
  localStorage.setItem("lgrasp6d-token", $("#token").value);
  $("#auth").hidden = true;
  refresh();
});
refresh();
