// What every part of the operator page shares: element lookup, calls to the REST API, messages.
export const $ = (id) => document.getElementById(id);
export const SVG = "http://www.w3.org/2000/svg";

export function token() {
  return $("token").value || sessionStorage.getItem("lmas-token") || "";
}

// Reads revalidate with the ETag the browser keeps (the server answers 304 when nothing
// changed); `changed` says whether the body differs from the last one seen for that path.
const lastTag = new Map();

export async function api(method, path, body) {
  const headers = { Accept: "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (token()) headers.Authorization = "Bearer " + token();
  const res = await fetch(path, {
    method, headers, body: body === undefined ? undefined : JSON.stringify(body), cache: "no-cache",
  });
  let data = null;
  const type = res.headers.get("content-type") || "";
  if (type.includes("json")) data = await res.json();
  const tag = res.headers.get("etag");
  const changed = !(method === "GET" && tag && lastTag.get(path) === tag);
  if (method === "GET" && tag) lastTag.set(path, tag);
  return { ok: res.ok, status: res.status, data, changed };
}

export function forget(path) {
  lastTag.delete(path);
}

export function explain(node, res) {
  const p = res.data || {};
  const list = (p.violations || []).map((v) => `${v.file} ${v.location} [${v.rule}] ${v.message}`);
  node.textContent = `${p.detail || "error " + res.status}` + (list.length ? "\n" + list.join("\n") : "");
  node.classList.add("error");
}

export function say(node, text) {
  node.textContent = text;
  node.classList.remove("error");
}

export function svgEl(name, attrs, text) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

export function cell(tr, text, className) {
  const td = document.createElement("td");
  td.textContent = text;
  if (className) td.className = className;
  tr.append(td);
  return td;
}

export const fmt = (x) => (x === null || x === undefined ? "–" : Number(x).toFixed(1));

export function niceStep(raw) {
  const p = Math.pow(10, Math.floor(Math.log10(Math.max(raw, 1e-9))));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}
