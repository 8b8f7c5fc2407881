// The capture flow: method -> flash photo -> no-flash photo -> upload -> progress -> result.
// Plain ES modules, no build step; talks to the server only through the REST API (api.js).

import { ApiError, deleteJob, followJob, getJSON, setToken, submitJob, withToken } from "./api.js";
import { Camera, askOrientationPermission, watchLevel } from "./camera.js";
import { checkPhoto, samplePixels } from "./checks.js";
import { Viewer } from "./viewer.js";

const $ = (id) => document.getElementById(id);

const RECOMMENDED = "twoshot";
const LABELS = {
  twoshot: ["Two-shot", "A flash photo and a no-flash photo of the same spot. Best quality: full-size maps of what you photographed."],
  oneshot: ["One-shot", "A single flash photo. Gives a tileable texture that summarises the material."],
  fourier: ["Monitor rig", "Lab capture with a monitor as the light (not from a phone)."],
};

const state = {
  methods: [],
  method: null,
  role: "flash",
  photos: {},
  camera: null,
  cameraReady: false,
  stopLevel: null,
  job: null,
  viewer: null,
  pendingBlob: null,
};
window.svbrdf = state; // for the browser tests and for curious users

function show(step) {
  for (const s of document.querySelectorAll(".step")) s.classList.toggle("active", s.dataset.step === step);
  const order = ["method", "flash", "noflash", "upload", "result"];
  const current = step === "camera" || step === "review" ? state.role : step === "error" ? "upload" : step;
  const at = order.indexOf(current);
  for (const li of document.querySelectorAll(".steps li")) {
    const i = order.indexOf(li.dataset.for);
    const skipped = li.dataset.for === "noflash" && state.method && !state.method.needs_noflash;
    li.classList.toggle("current", i === at);
    li.classList.toggle("done", i < at && !skipped);
    li.hidden = skipped;
  }
  document.body.dataset.step = step;
  window.scrollTo(0, 0);
}

function fail(error, { retake = true } = {}) {
  stopCamera();
  $("error-message").textContent = error.message || String(error);
  $("error-code").textContent = error.code ? `Reason: ${error.code}${error.status ? ` (HTTP ${error.status})` : ""}` : "";
  $("error-retake").classList.toggle("hidden", !retake);
  show("error");
}

// ---------------------------------------------------------------- 1. method

async function loadMethods() {
  let answer;
  try {
    answer = await getJSON("/methods");
  } catch (e) {
    if (e.status === 401) { show("token"); return; }
    fail(e, { retake: false });
    return;
  }
  // the phone takes photos; session methods (the monitor rig) come from the rig app
  state.methods = answer.methods.filter((m) => !m.unavailable && (m.inputs || "photos") === "photos");
  const box = $("methods");
  box.textContent = "";
  const ordered = [...state.methods].sort((a, b) => (b.name === RECOMMENDED) - (a.name === RECOMMENDED));
  const chosen = ordered.find((m) => m.name === answer.default) || ordered[0];
  for (const m of ordered) {
    const [label, desc] = LABELS[m.name] || [m.name, m.description];
    const button = document.createElement("button");
    button.type = "button";
    button.className = "choice";
    button.setAttribute("role", "radio");
    button.dataset.method = m.name;
    button.innerHTML = `<span class="name"></span><span class="desc"></span>`;
    button.querySelector(".name").textContent = label;
    if (m.name === RECOMMENDED) {
      const tag = document.createElement("span");
      tag.className = "tag";
      tag.textContent = "Recommended";
      button.querySelector(".name").append(tag);
    }
    button.querySelector(".desc").textContent = desc;
    button.addEventListener("click", () => choose(m));
    box.append(button);
  }
  $("methods-note").textContent = state.methods.length ? ""
    : "No reconstruction method is installed on this server yet, so captures cannot be processed.";
  $("start").disabled = !state.methods.length;
  if (chosen) choose(chosen);
  show("method");
}

function choose(method) {
  state.method = method;
  for (const b of document.querySelectorAll(".choice")) b.setAttribute("aria-checked", String(b.dataset.method === method.name));
}

// ---------------------------------------------------------------- 2./3. camera

async function openCamera(role) {
  state.role = role;
  const pair = state.method.needs_noflash;
  $("camera-title").textContent = role === "flash"
    ? (pair ? "Photo 1 of 2: with the flash" : "Photo with the flash")
    : "Photo 2 of 2: without the flash";
  $("camera-hint").innerHTML = role === "flash"
    ? "Hold the phone <b>20 to 40 cm</b> above the surface, parallel to it."
    : "<b>Do not move.</b> Same spot, same height: now the flash stays off.";
  $("file-note").innerHTML = role === "flash"
    ? "Opens your phone's own camera: turn its flash <b>on</b> for this photo."
    : "Opens your phone's own camera: turn its flash <b>off</b> for this photo.";
  $("shutter").disabled = true;
  show("camera");
  if (!Camera.supported()) {
    cameraUnavailable(window.isSecureContext
      ? "This browser gives no camera access to web pages."
      : "The live camera needs a secure (https) page.");
    return;
  }
  try {
    if (!state.camera) state.camera = new Camera($("video"));
    await state.camera.start();
  } catch (e) {
    cameraUnavailable(e && e.name === "NotAllowedError"
      ? "Camera access was refused. Allow it in the browser settings, or use the camera app."
      : "The camera could not be started.");
    return;
  }
  $("vf-empty").classList.add("hidden");
  // Without flash control, the flash photo is better taken with the camera app (flash on).
  const noFlash = role === "flash" && state.camera.flashMode === "none";
  $("file-label").classList.replace(noFlash ? "secondary" : "primary", noFlash ? "primary" : "secondary");
  $("shutter").disabled = false;
  const mode = state.camera.flashMode;
  $("flash-note").textContent = role === "noflash" ? "The flash stays off for this photo."
    : mode === "flash" ? "The flash fires when you take the photo."
    : mode === "torch" ? "The light turns on for a moment when you take the photo."
    : "This browser cannot fire the flash: take this photo with the camera app (below), flash on.";
  if (role === "flash" && pair) await state.camera.lock(); // same exposure and white balance for both shots
  if (!state.stopLevel) state.stopLevel = watchLevel(showLevel);
}

function cameraUnavailable(reason) {
  $("camera-error").textContent = `${reason} Take the photo with the camera app instead (button below).`;
  $("vf-empty").classList.remove("hidden");
  $("shutter").disabled = true;
  $("file-label").classList.replace("secondary", "primary");
  $("flash-note").textContent = "";
}

function showLevel(beta, gamma) {
  const k = 1.2;
  const clamp = (v) => Math.max(-24, Math.min(24, v * k));
  const bubble = $("bubble");
  bubble.style.transform = `translate(${clamp(gamma)}px, ${clamp(beta)}px)`;
  const tilt = Math.round(Math.hypot(beta, gamma));
  const level = tilt <= 5;
  bubble.classList.toggle("level-ok", level);
  bubble.classList.toggle("level-off", !level);
  $("level-text").textContent = level ? "Level ✓" : `Tilted ${tilt}°: hold it flat`;
}

function stopCamera() {
  if (state.camera) { state.camera.unlock(); state.camera.stop(); state.camera = null; }
  if (state.stopLevel) { state.stopLevel(); state.stopLevel = null; }
}

async function shoot() {
  $("shutter").disabled = true;
  try {
    const blob = await state.camera.shoot({ flash: state.role === "flash" });
    await review(blob);
  } catch (e) {
    $("shutter").disabled = false;
    $("flash-note").textContent = `The photo could not be taken (${e.message || e}). Try again or use the camera app.`;
  }
}

// ---------------------------------------------------------------- review

async function review(blob) {
  state.pendingBlob = blob;
  const url = URL.createObjectURL(blob);
  const img = $("review-img");
  img.src = url;
  $("review-title").textContent = state.role === "flash" ? "Check the flash photo" : "Check the no-flash photo";
  const list = $("review-checks");
  list.textContent = "";
  show("review");
  let result;
  try {
    const bitmap = await createImageBitmap(blob);
    result = await checkPhoto(samplePixels(bitmap, bitmap.width, bitmap.height), state.role);
    bitmap.close();
  } catch {
    result = { issues: [{ code: "unreadable", severity: "error", message: "This file is not a photo this browser can read. Take it again." }] };
  }
  for (const issue of result.issues) {
    const li = document.createElement("li");
    li.className = issue.severity;
    li.dataset.code = issue.code;
    li.textContent = issue.message;
    list.append(li);
  }
  const bad = result.issues.some((i) => i.severity === "error");
  $("accept").textContent = bad ? "Use anyway" : "Use photo";
  $("accept").className = bad ? "secondary big" : "primary big";
  $("retake").className = bad ? "primary big" : "secondary big";
}

function accept() {
  state.photos[state.role] = state.pendingBlob;
  state.pendingBlob = null;
  if (state.role === "flash" && state.method.needs_noflash) openCamera("noflash");
  else upload();
}

// ---------------------------------------------------------------- upload and progress

function stageText(job) {
  if (job.state === "queued") return job.attempt > 1 ? "Waiting for a worker (trying again)…" : "Waiting for a free worker…";
  const names = { starting: "Starting", checks: "Checking the photos", export: "Writing the maps", done: "Done" };
  let text = names[job.stage] || `Working: ${job.stage}`;
  if (job.iteration !== null && job.iteration !== undefined) text += `, step ${job.iteration}`;
  return `${text}… ${Math.round(job.progress * 100)} %`;
}

function listWarnings(list, warnings) {
  list.textContent = "";
  for (const w of warnings || []) {
    const li = document.createElement("li");
    li.className = w.severity === "error" ? "error" : "warning";
    li.textContent = w.message;
    list.append(li);
  }
}

async function upload() {
  stopCamera();
  show("upload");
  $("upload-title").textContent = "Uploading…";
  $("upload-bar").value = 0;
  $("job-bar").value = 0;
  $("job-stage").textContent = "";
  $("job-warnings").textContent = "";
  const thumbs = $("upload-thumbs");
  thumbs.textContent = "";
  for (const role of ["flash", "noflash"]) {
    if (!state.photos[role]) continue;
    const img = document.createElement("img");
    img.alt = role === "flash" ? "Flash photo" : "No-flash photo";
    img.src = URL.createObjectURL(state.photos[role]);
    thumbs.append(img);
  }
  const form = new FormData();
  form.append("method", state.method.name);
  form.append("flash", state.photos.flash, "flash.jpg");
  if (state.method.needs_noflash) form.append("noflash", state.photos.noflash, "noflash.jpg");
  let job;
  try {
    job = await submitJob(form, (f) => { $("upload-bar").value = f; });
  } catch (e) {
    if (e.status === 401) { show("token"); return; }
    fail(e);
    return;
  }
  state.job = job;
  $("upload-title").textContent = "Reconstructing the material…";
  listWarnings($("job-warnings"), job.warnings);
  let final;
  try {
    final = await followJob(job, (j) => {
      state.job = j;
      $("job-bar").value = j.progress;
      $("job-stage").textContent = stageText(j);
    });
  } catch (e) {
    fail(e);
    return;
  }
  if (final.state === "failed") {
    fail(new ApiError(0, final.error.code, final.error.message));
    return;
  }
  await showResult(final);
}

// ---------------------------------------------------------------- result

async function showResult(job) {
  show("result");
  const links = job.links;
  $("download-zip").href = withToken(links.zip);
  $("download-gltf").href = withToken(links.gltf || links.zip);
  listWarnings($("result-warnings"), job.warnings);
  const maps = $("maps");
  maps.textContent = "";
  for (const [name, url] of Object.entries(links.textures || {})) {
    const fig = document.createElement("figure");
    const img = document.createElement("img");
    img.src = withToken(url);
    img.alt = `${name} map`;
    img.loading = "lazy";
    const cap = document.createElement("figcaption");
    cap.textContent = name;
    fig.append(img, cap);
    maps.append(fig);
  }
  let manifest = null;
  try { manifest = await (await fetch(withToken(links.manifest))).json(); } catch { /* default geometry */ }
  const cam = manifest && manifest.capture && manifest.capture.camera;
  const size = manifest ? manifest.size : { width: 1024, height: 768 };
  const geometry = cam ? { width: cam.width, height: cam.height, focalPx: cam.focal_px }
    : { width: size.width, height: size.height, focalPx: (28 / 36) * Math.max(size.width, size.height) };
  const canvas = $("viewer");
  const viewer = new Viewer(canvas);
  state.viewer = viewer;
  const textures = {};
  for (const [k, v] of Object.entries(links.textures)) textures[k] = withToken(v);
  try {
    await viewer.load(textures, geometry);
    canvas.classList.remove("hidden");
    $("viewer-fallback").classList.add("hidden");
  } catch (e) {
    canvas.classList.add("hidden");
    const img = $("viewer-fallback");
    img.src = withToken(links.preview_relight);
    img.classList.remove("hidden");
  }
}

// ---------------------------------------------------------------- wiring

function reset() {
  stopCamera();
  state.photos = {};
  state.job = null;
  state.role = "flash";
  show("method");
}

function init() {
  $("start").addEventListener("click", async () => {
    await askOrientationPermission();
    state.photos = {};
    openCamera("flash");
  });
  $("shutter").addEventListener("click", shoot);
  $("file-input").addEventListener("change", (e) => {
    const file = e.target.files && e.target.files[0];
    e.target.value = "";
    if (file) review(file);
  });
  $("retake").addEventListener("click", () => openCamera(state.role));
  $("accept").addEventListener("click", accept);
  $("cancel").addEventListener("click", async () => {
    if (state.job) { try { await deleteJob(state.job.id); } catch { /* gone already */ } }
    reset();
  });
  $("again").addEventListener("click", reset);
  $("error-retake").addEventListener("click", () => { state.photos = {}; openCamera("flash"); });
  $("error-home").addEventListener("click", reset);
  $("exposure").addEventListener("input", (e) => { if (state.viewer) state.viewer.setExposure(Number(e.target.value)); });
  $("token-save").addEventListener("click", () => { setToken($("token").value.trim()); loadMethods(); });
  loadMethods();
}

init();
