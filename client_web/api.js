// The REST API of the server (same origin, /api/v1/): the same calls an app would make.
// Errors are {error: {code, message}}; ApiError carries them to the page.
//
// Access: a server that needs a token is opened from its access URL, https://host:port/#token=...
// (the fragment never reaches the server, its logs or a Referer). This module takes the token from the
// fragment, removes it from the address bar, keeps it for the tab (sessionStorage) and sends it as
// "Authorization: Bearer" on every call. It also trades it once (POST /access) for an HttpOnly cookie
// scoped to /api/, which is what images, the event stream and download links then carry: withToken adds
// ?access_token= to their URLs only while that cookie is not in place.

const BASE = "/api/v1";
const TOKEN_KEY = "svbrdf.token";

export class ApiError extends Error {
  constructor(status, code, message, field) {
    super(message);
    this.status = status;
    this.code = code;
    this.field = field || null;
  }
}

let memoryToken = "";
let cookieGranted = false;

export function token() {
  try { return sessionStorage.getItem(TOKEN_KEY) || memoryToken; } catch { return memoryToken; }
}

export function setToken(value) {
  memoryToken = value;
  try {
    if (value) sessionStorage.setItem(TOKEN_KEY, value); else sessionStorage.removeItem(TOKEN_KEY);
  } catch { /* storage blocked: keep it for this page only */ }
  cookieGranted = false;
  accessReady = value ? grantAccess() : Promise.resolve();
}

function headers() {
  const t = token();
  return t ? { Authorization: `Bearer ${t}` } : {};
}

// POST /access: the server sets its access cookie for the token. A token it refuses is forgotten, so the
// page's next call gets the 401 that shows how to open the page properly.
async function grantAccess() {
  try {
    const response = await fetch(`${BASE}/access`, { method: "POST", headers: headers() });
    if (response.status === 401) setToken("");
    else cookieGranted = response.ok;
  } catch { /* offline: the calls themselves will say so */ }
}

let accessReady = Promise.resolve();
const fromUrl = location.hash.match(/^#token=([^&]+)/);
if (fromUrl) {
  history.replaceState(null, "", location.pathname + location.search);
  setToken(decodeURIComponent(fromUrl[1]));
} else if (token()) {
  setToken(token());
}

// Add the token to a URL for what cannot send headers (<img>, EventSource, download links), unless the
// access cookie carries it.
export function withToken(url) {
  const t = token();
  if (!t || cookieGranted) return url;
  return url + (url.includes("?") ? "&" : "?") + "access_token=" + encodeURIComponent(t);
}

// The QR code of this server's access URL (for a phone to scan), as an object URL; null when the
// server needs no token or will not draw it.
export async function accessQrCode() {
  if (!token()) return null;
  try {
    const response = await fetch(`${BASE}/access/qr.svg`, { headers: headers() });
    return response.ok ? URL.createObjectURL(await response.blob()) : null;
  } catch { return null; }
}

async function asError(response) {
  let body = null;
  try { body = await response.json(); } catch { /* not JSON */ }
  const e = body && body.error;
  return new ApiError(response.status, e ? e.code : "http_" + response.status,
    e ? e.message : `The server answered ${response.status} ${response.statusText}.`, e && e.field);
}

export async function getJSON(path) {
  await accessReady;
  let response;
  try {
    response = await fetch(BASE + path, { headers: headers(), cache: "no-store" });
  } catch {
    throw new ApiError(0, "network", "Cannot reach the server. Check the connection and try again.");
  }
  if (!response.ok) throw await asError(response);
  return response.json();
}

export async function deleteJob(id) {
  const response = await fetch(`${BASE}/jobs/${encodeURIComponent(id)}`, { method: "DELETE", headers: headers() });
  if (!response.ok && response.status !== 404) throw await asError(response);
}

// POST /jobs as multipart with upload progress (fetch has no upload progress, XMLHttpRequest does).
export function submitJob(form, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", `${BASE}/jobs`);
    for (const [k, v] of Object.entries(headers())) xhr.setRequestHeader(k, v);
    xhr.responseType = "json";
    xhr.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded / e.total); };
    xhr.onload = () => {
      const body = xhr.response;
      if (xhr.status === 202) { onProgress(1); resolve(body); return; }
      const e = body && body.error;
      reject(new ApiError(xhr.status, e ? e.code : "http_" + xhr.status,
        e ? e.message : `The server answered ${xhr.status}.`, e && e.field));
    };
    xhr.onerror = () => reject(new ApiError(0, "network", "The upload was interrupted. Check the connection and try again."));
    xhr.send(form);
  });
}

// POST /checks: the server's capture checks on one photo for `method` (the same code path as a job
// submission; the smallest side depends on the method); with `reference` (the first shot of a series)
// also how much of the photo lands on it.
// Resolves with {ok, errors: [{code, message}], warnings: [{code, message}], measures, overlap}; rejects
// with an ApiError when the server gives no verdict (network, an older server without the endpoint).
export async function checkPhotoOnServer(blob, role, method, reference = null) {
  const form = new FormData();
  form.append("photo", blob, "photo.jpg");
  form.append("role", role);
  form.append("method", method);
  if (reference) form.append("reference", reference, "reference.jpg");
  let response;
  try {
    response = await fetch(`${BASE}/checks`, { method: "POST", headers: headers(), body: form });
  } catch {
    throw new ApiError(0, "network", "Cannot reach the server. Check the connection and try again.");
  }
  if (!response.ok) throw await asError(response);
  return response.json();
}

// Follow a job through its server-sent events; falls back to polling if the stream breaks.
// onJob(job) is called at every change; resolves with the final job, or with null once `signal`
// (an AbortSignal) aborts: the page left the job.
export function followJob(job, onJob, signal) {
  return new Promise((resolve, reject) => {
    let done = false;
    let source = null;
    let pollTimer = null;
    const stop = () => {
      done = true;
      if (source) source.close();
      clearTimeout(pollTimer);
    };
    const finish = (j) => {
      if (done) return;
      stop();
      resolve(j);
    };
    if (signal) {
      if (signal.aborted) { finish(null); return; }
      signal.addEventListener("abort", () => finish(null), { once: true });
    }
    const handle = (j) => {
      if (done) return;
      onJob(j);
      if (j.state === "succeeded" || j.state === "failed") finish(j);
    };
    const gone = () => {
      stop();
      reject(new ApiError(404, "job_not_found", "This capture was deleted on the server (or it expired)."));
    };
    const poll = async () => {
      if (done) return;
      try {
        handle(await getJSON(`/jobs/${encodeURIComponent(job.id)}`));
      } catch (e) {
        if (e.status === 404) { gone(); return; }
      }
      if (!done) pollTimer = setTimeout(poll, 1000);
    };
    if (!("EventSource" in window)) { poll(); return; }
    source = new EventSource(withToken(job.links.events));
    source.addEventListener("job", (e) => handle(JSON.parse(e.data)));
    source.addEventListener("gone", gone);
    source.onerror = () => {
      // The stream closes after a while or when the network blips: poll until the next event.
      if (!done && source.readyState === EventSource.CLOSED) { source = null; poll(); }
    };
  });
}
