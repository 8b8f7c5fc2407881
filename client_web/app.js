// The capture flow: method -> flash photo -> no-flash photo -> upload -> progress -> result; a method
// that takes a series of flash photos goes through multiflash.js instead of the two photos.
// Plain ES modules, no build step; talks to the server only through the REST API (api.js).
//
// Where the page is lives in the URL hash, so that reload, Back and reopening return to it:
//   #/            the first screen (method choice and this phone's recent captures)
//   #/capture     taking and checking the photos (a reload goes back to #/: the photos are gone)
//   #/job/<id>    a job: its progress while it runs, then its result or its error
// The jobs themselves are kept in localStorage (recent.js).

import { ApiError, deleteJob, followJob, getJSON, setToken, submitJob, withToken } from "./api.js";
import { askOrientationPermission } from "./camera.js";
import { initCameraStep, openCamera, stopCamera } from "./camera_step.js";
import { checkPhoto, pairShapeError } from "./checks.js";
import { timeLeft } from "./format.js";
import { initMultiflash, startMultiflash, takesManyFlash } from "./multiflash.js";
import { forgetJob, markSeen, recentJobs, rememberJob } from "./recent.js";
import { mapFiles, showCoverage, showDownloads, showThumbnails } from "./result.js";
import { $, checkItem } from "./ui.js";
import { Viewer } from "./viewer.js";

const RECOMMENDED = "twoshot";
const LABELS = {
  twoshot: ["Two-shot", "A flash photo and a no-flash photo of the same spot. Best quality: full-size maps of what you photographed."],
  oneshot: ["One-shot", "A single flash photo. Gives a tileable texture that summarises the material."],
  multiflash: ["Multi-flash", "Five or so flash photos from around the sample. Sees the shine from several sides: "
    + "full-size maps with the best roughness and normals."],
  fourier: ["Monitor rig", "Lab capture with a monitor as the light (not from a phone)."],
};
const ANNOUNCE_GAP_MS = 8000;  // live progress is spoken at most this often, and at each new stage
const TILE_REPEAT = 3;         // a tileable result is shown repeated 3 x 3

const state = {
  methods: [],
  method: null,
  role: "flash",
  photos: {},
  routes: {},         // how each photo of the pair came: "live" (the shutter) or "app" (the camera app)
  capturing: false,
  job: null,          // the job the page shows (its last view)
  jobId: null,
  jobAbort: null,     // aborts following the job when the page leaves it
  shownProgress: {},  // job id -> largest progress shown (the bar never moves back)
  announced: { at: 0, stage: null },
  viewer: null,
  pendingBlob: null,
  pendingRoute: null,
  photosJob: null,    // the job the photos in state.photos were uploaded as
  reviewSeq: 0,
};
window.svbrdf = state; // for the browser tests and for curious users

// ---------------------------------------------------------------- steps and navigation

/** Whether a method (an entry of GET /api/v1/methods) takes the no-flash guide photo: its photos.guide. */
function needsGuide(method) {
  return Boolean(method.photos) && method.photos.guide === "required";
}

/** Whether the capture offers the no-flash step: a pair's, or a series' optional last photo. */
function takesGuide(method) {
  return needsGuide(method) || (takesManyFlash(method) && method.photos.guide !== "unused");
}

// The step of the bar each screen belongs to; the photo screens belong to the photo's role.
const BAR_STEPS = { error: "upload", "mf-plan": "flash", "mf-guide": "noflash" };
const PHOTO_SCREENS = ["camera", "review", "mf-review"];

function show(step) {
  if ($("cancel-dialog").open) $("cancel-dialog").close();
  for (const s of document.querySelectorAll(".step")) s.classList.toggle("active", s.dataset.step === step);
  const order = ["method", "flash", "noflash", "upload", "result"];
  const current = PHOTO_SCREENS.includes(step) ? state.role : BAR_STEPS[step] || step;
  const at = order.indexOf(current);
  for (const li of document.querySelectorAll(".steps li")) {
    const i = order.indexOf(li.dataset.for);
    const skipped = li.dataset.for === "noflash" && state.method && !takesGuide(state.method);
    li.classList.toggle("current", i === at);
    li.classList.toggle("done", i < at && !skipped);
    if (i === at) li.setAttribute("aria-current", "step"); else li.removeAttribute("aria-current");
    li.hidden = skipped;
  }
  document.body.dataset.step = step;
  window.scrollTo(0, 0);
  // Keyboard and screen-reader users start at the new step's heading.
  const heading = document.querySelector(`.step[data-step="${step}"] h2`);
  if (heading) heading.focus({ preventScroll: true });
}

// Go to a hash: a new history entry (replace: this one), then show it.
function navigate(hash, { replace = false } = {}) {
  if (location.hash !== hash) history[replace ? "replaceState" : "pushState"](null, "", hash);
  route();
}

function route() {
  const match = location.hash.match(/^#\/job\/([A-Za-z0-9_-]+)$/);
  if (match) { openJob(match[1]); return; }
  if (location.hash === "#/capture" && state.capturing) return;
  leaveJob();
  stopCamera();
  state.capturing = false;
  if (location.hash !== "#/" && location.hash !== "") history.replaceState(null, "", "#/");
  home();
}

function fail(error, { retake = true } = {}) {
  stopCamera();
  $("error-message").textContent = error.message || String(error);
  $("error-code").textContent = error.code ? `Reason: ${error.code}${error.status ? ` (HTTP ${error.status})` : ""}` : "";
  $("error-retake").classList.toggle("hidden", !retake);
  show("error");
}

// ---------------------------------------------------------------- 1. method and recent captures

// The first screen; `note` (optional) says why the page came back here.
async function home(note = "") {
  show("method");
  $("recent-note").textContent = note;
  if (!state.methods.length) await loadMethods();
  await renderRecent(note);
}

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
  // Native radio buttons: arrow keys move the choice, Tab leaves the group.
  for (const m of ordered) {
    const [label, desc] = LABELS[m.name] || [m.name, m.description];
    const choice = document.createElement("label");
    choice.className = "choice";
    choice.dataset.method = m.name;
    choice.innerHTML = `<input type="radio" name="method"><span class="name"></span><span class="desc"></span>`;
    const input = choice.querySelector("input");
    input.value = m.name;
    choice.querySelector(".name").textContent = label;
    if (m.name === RECOMMENDED) {
      const tag = document.createElement("span");
      tag.className = "tag";
      tag.textContent = "Recommended";
      choice.querySelector(".name").append(tag);
    }
    choice.querySelector(".desc").textContent = desc;
    input.addEventListener("change", () => { if (input.checked) choose(m); });
    box.append(choice);
  }
  $("methods-note").textContent = state.methods.length ? ""
    : "No reconstruction method is installed on this server yet, so captures cannot be processed.";
  $("start").disabled = !state.methods.length;
  if (chosen) choose(chosen);
}

function choose(method) {
  state.method = method;
  for (const input of document.querySelectorAll("#methods input")) input.checked = input.value === method.name;
}

const STATE_WORDS = { queued: "Waiting", running: "Running", succeeded: "Finished", failed: "Failed" };

function methodLabel(name) {
  return (LABELS[name] || [name])[0];
}

// The recent captures of this phone, with their state from the server; deleted jobs are dropped,
// with a word after `note`.
async function renderRecent(note) {
  const kept = recentJobs();
  const list = $("recent-list");
  $("recent").hidden = !kept.length;
  $("resume").hidden = true;
  if (!kept.length) return;
  const answers = await Promise.all(kept.map((j) => getJSON(`/jobs/${encodeURIComponent(j.id)}`).catch((e) => e)));
  list.textContent = "";
  let dropped = 0;
  kept.forEach((kept_job, i) => {
    const answer = answers[i];
    if (answer instanceof ApiError && answer.status === 404) { forgetJob(kept_job.id); dropped++; return; }
    const job = answer instanceof ApiError ? null : answer;
    const li = document.createElement("li");
    const a = document.createElement("a");
    a.href = `#/job/${kept_job.id}`;
    a.dataset.job = kept_job.id;
    const thumb = job && job.links && job.links.thumbnails && job.links.thumbnails.diffuse;
    if (thumb) {
      const img = document.createElement("img");
      img.src = withToken(thumb);
      img.alt = "";
      a.append(img);
    }
    const text = document.createElement("span");
    const when = new Date(kept_job.created).toLocaleString([], { dateStyle: "medium", timeStyle: "short" });
    const status = !job ? "state unknown (no answer)"
      : job.state === "running" ? `${STATE_WORDS.running}, ${Math.round(job.progress * 100)} %`
      : STATE_WORDS[job.state] || job.state;
    text.innerHTML = `<b></b><span class="when"></span><span class="status"></span>`;
    text.querySelector("b").textContent = methodLabel(kept_job.method);
    text.querySelector(".when").textContent = when;
    text.querySelector(".status").textContent = status;
    a.append(text);
    li.dataset.state = job ? job.state : "unknown";
    li.append(a);
    list.append(li);
  });
  $("recent").hidden = !list.children.length;
  offerResume(kept, answers);
  const word = !dropped ? ""
    : dropped === 1 ? "One capture was deleted on the server (or expired), so it is no longer listed."
    : `${dropped} captures were deleted on the server (or expired), so they are no longer listed.`;
  $("recent-note").textContent = [note, word].filter(Boolean).join(" ");
}

const RESUME_WORDS = {
  queued: ["is waiting for the server", "Show its progress"],
  running: ["is still running", "Show its progress"],
  succeeded: ["is ready", "Show the result"],
  failed: ["did not work", "See why"],
};

// At the top of the first screen: the newest capture of this phone that runs, waits, or ended without the
// page showing its end (kept: recentJobs(), answers: the server's job or an error for each).
function offerResume(kept, answers) {
  const index = kept.findIndex((k, i) => {
    const job = answers[i];
    return job && !(job instanceof Error) && RESUME_WORDS[job.state]
      && (job.state === "queued" || job.state === "running" || !k.seen);
  });
  $("resume").hidden = index < 0;
  if (index < 0) return;
  const job = answers[index];
  const [words, action] = RESUME_WORDS[job.state];
  const percent = job.state === "running" ? `: ${Math.round((job.progress || 0) * 100)} %` : ".";
  $("resume-text").textContent = `Your ${methodLabel(job.method)} capture ${words}${percent}`;
  $("resume-link").textContent = action;
  $("resume-link").href = `#/job/${kept[index].id}`;
  $("resume-link").dataset.job = kept[index].id;
}

// ---------------------------------------------------------------- 2./3. camera

// A new capture of the chosen method: the pair's flash photo, or a multi-flash series.
function startCapture() {
  state.photos = {};
  state.routes = {};
  state.capturing = true;
  if (location.hash !== "#/capture") history.pushState(null, "", "#/capture");
  if (takesManyFlash(state.method)) startMultiflash(state.method);
  else openPairCamera("flash");
}

function openPairCamera(role) {
  state.role = role;
  state.capturing = true;
  if (location.hash !== "#/capture") history.pushState(null, "", "#/capture");
  const pair = needsGuide(state.method);
  openCamera({
    title: role === "flash" ? (pair ? "Photo 1 of 2: with the flash" : "Photo with the flash")
      : "Photo 2 of 2: without the flash",
    hint: role === "flash" ? "Hold the phone <b>20 to 40 cm</b> above the surface, parallel to it."
      : "<b>Do not move.</b> Same spot, same height: now the flash stays off.",
    fileNote: `Opens your phone's own camera: turn its flash <b>${role === "flash" ? "on" : "off"}</b> for this photo.`,
    light: role === "flash" ? "flash" : "off",
    lock: role === "flash" && pair,
    // the pair must match: a flash photo from the camera app has its no-flash photo from there too
    appOnly: role === "noflash" && state.routes.flash === "app"
      ? "Photo 1 came from your camera app, so take this one with it too: the two photos must match." : null,
    onPhoto: review,
  });
}

// ---------------------------------------------------------------- review

async function review(blob, route) {
  const seq = ++state.reviewSeq;
  state.pendingBlob = blob;
  state.pendingRoute = route;
  const img = $("review-img");
  img.hidden = false;
  img.onerror = () => { img.hidden = true; };
  img.src = URL.createObjectURL(blob);
  $("review-title").textContent = state.role === "flash" ? "Check the flash photo" : "Check the no-flash photo";
  const list = $("review-checks");
  list.textContent = "";
  list.append(checkItem("pending", "checking", "Checking the photo…"));
  $("accept").disabled = true;
  $("accept").hidden = false;
  show("review");
  const verdict = await checkPhoto(blob, state.role, state.method.name);
  if (verdict.ok && state.role === "noflash" && state.photos.flash) {
    const mismatch = await pairShapeError(state.photos.flash, blob, { ...state.routes, noflash: route });
    if (mismatch) { verdict.ok = false; verdict.errors.push(mismatch); }
  }
  if (seq !== state.reviewSeq) return; // retaken meanwhile
  list.textContent = "";
  for (const e of verdict.errors) list.append(checkItem("error", e.code, e.message));
  for (const w of verdict.warnings) list.append(checkItem("warning", w.code, w.message));
  if (verdict.ok && !verdict.warnings.length) list.append(checkItem("ok", "ok", "The photo passed the checks."));
  // Errors block (the server would refuse the photo); warnings leave the choice.
  const blocked = !verdict.ok;
  const warned = !blocked && verdict.warnings.some((w) => w.code !== "checks_unavailable");
  $("accept").hidden = blocked;
  $("accept").disabled = blocked;
  $("accept").textContent = warned ? "Use anyway" : "Use photo";
  $("accept").className = warned ? "secondary big" : "primary big";
  $("retake").className = blocked || warned ? "primary big" : "secondary big";
}

function accept() {
  state.photos[state.role] = state.pendingBlob;
  state.routes[state.role] = state.pendingRoute;
  state.pendingBlob = null;
  if (state.role === "flash" && needsGuide(state.method)) { openPairCamera("noflash"); return; }
  const form = new FormData();
  form.append("method", state.method.name);
  form.append("flash", state.photos.flash, "flash.jpg");
  const thumbs = [{ blob: state.photos.flash, alt: "Flash photo" }];
  if (needsGuide(state.method)) {
    form.append("noflash", state.photos.noflash, "noflash.jpg");
    thumbs.push({ blob: state.photos.noflash, alt: "No-flash photo" });
  }
  upload(form, thumbs);
}

// ---------------------------------------------------------------- upload and progress

function stageLabel(job) {
  if (job.state === "queued") return job.attempt > 1 ? "Waiting for a worker (trying again)" : "Waiting for a free worker";
  return job.stage_label || "Working";
}

// Show a job's progress: the bar and the line never move backwards; the live region speaks at a new
// stage and otherwise at most every ANNOUNCE_GAP_MS.
function showProgress(job) {
  const shown = Math.max(state.shownProgress[job.id] || 0, job.progress || 0);
  state.shownProgress[job.id] = shown;
  $("job-bar").value = shown;
  const label = stageLabel(job);
  const left = timeLeft(job.eta_s);
  const text = `${label}… ${Math.round(shown * 100)} %${left ? `, ${left}` : ""}`;
  $("job-stage").textContent = text;
  const now = Date.now();
  if (label !== state.announced.stage || now - state.announced.at >= ANNOUNCE_GAP_MS) {
    state.announced = { at: now, stage: label };
    $("announce").textContent = text;
  }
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

// The photos being uploaded: [{blob, alt}].
function showThumbs(photos) {
  const thumbs = $("upload-thumbs");
  thumbs.textContent = "";
  thumbs.classList.toggle("many", photos.length > 2);
  for (const { blob, alt } of photos) {
    const img = document.createElement("img");
    img.alt = alt;
    img.src = URL.createObjectURL(blob);
    thumbs.append(img);
  }
}

// Upload a capture (the multipart form of POST /jobs, `thumbs` its photos to show), then follow the job.
// refused(error): true where the caller handles a refused upload itself (else the error screen).
async function upload(form, thumbs, refused = () => false) {
  stopCamera();
  show("upload");
  $("upload-title").textContent = "Uploading…";
  $("upload-meter").hidden = false;
  $("upload-bar").value = 0;
  $("job-bar").value = 0;
  $("job-stage").textContent = "";
  $("job-warnings").textContent = "";
  showThumbs(thumbs);
  let job;
  try {
    job = await submitJob(form, (f) => { $("upload-bar").value = f; });
  } catch (e) {
    if (e.status === 401) { show("token"); return; }
    if (!refused(e)) fail(e);
    return;
  }
  rememberJob(job);
  state.job = job;
  state.photosJob = job.id;
  state.capturing = false;
  navigate(`#/job/${job.id}`, { replace: true });
}

function leaveJob() {
  if (state.jobAbort) state.jobAbort.abort();
  state.jobAbort = null;
  state.jobId = null;
}

// Show a job from its id: progress while it runs, then the result or the error.
async function openJob(id) {
  if (state.jobId === id) return;
  leaveJob();
  stopCamera();
  state.capturing = false;
  state.jobId = id;
  const abort = new AbortController();
  state.jobAbort = abort;
  let job = state.job && state.job.id === id ? state.job : null;
  if (!job) {
    show("upload");
    $("upload-title").textContent = "Opening the capture…";
    try {
      job = await getJSON(`/jobs/${encodeURIComponent(id)}`);
    } catch (e) {
      if (abort.signal.aborted) return;
      if (e.status === 401) { show("token"); return; }
      if (e.status === 404) { forgetJob(id); jobGone(); return; }
      fail(e, { retake: false });
      return;
    }
    if (abort.signal.aborted) return;
  }
  state.job = job;
  rememberJob(job);
  if (!state.methods.length) await loadMethods();
  if (abort.signal.aborted) return;
  state.method = state.methods.find((m) => m.name === job.method) || state.method;
  if (job.state === "succeeded") { await showResult(job); return; }
  if (job.state === "failed") { showFailure(job); return; }
  show("upload");
  $("upload-title").textContent = "Reconstructing the material…";
  $("upload-meter").hidden = true;
  if (state.photosJob !== id) $("upload-thumbs").textContent = "";
  listWarnings($("job-warnings"), job.warnings);
  showProgress(job);
  let final;
  try {
    final = await followJob(job, (j) => { state.job = j; showProgress(j); }, abort.signal);
  } catch (e) {
    if (abort.signal.aborted) return;
    if (e.status === 404) { forgetJob(id); jobGone(); return; }
    fail(e);
    return;
  }
  if (!final || abort.signal.aborted) return;
  if (final.state === "failed") showFailure(final);
  else await showResult(final);
}

function showFailure(job) {
  markSeen(job.id);
  fail(new ApiError(0, job.error.code, job.error.message));
}

// The job of the URL no longer exists: back to the first screen, with a word.
function jobGone() {
  state.jobId = null;
  history.replaceState(null, "", "#/");
  home("That capture was deleted on the server (or it expired), so it cannot be shown.");
}

// ---------------------------------------------------------------- result

async function showResult(job) {
  show("result");
  markSeen(job.id);
  const links = job.links;
  showDownloads(job);
  listWarnings($("result-warnings"), job.warnings);
  showThumbnails(job);
  showCoverage(job);
  $("show-confidence").checked = false;
  let manifest = null;
  try { manifest = await (await fetch(withToken(links.manifest))).json(); } catch { /* default geometry */ }
  // the tint marks the texels below the method's guess level (server.material.uncertainty.GUESS_LEVEL)
  const guessLevel = manifest && manifest.method && manifest.method.confidence
    ? manifest.method.confidence.guess_level : null;
  const tinted = Boolean(links.confidence) && Number.isFinite(guessLevel);
  $("confidence-toggle").hidden = !tinted;
  const share = tinted ? manifest.method.confidence.guess_fraction : null;  // the share the tint covers
  $("guess-share").textContent = Number.isFinite(share) ? `(${Math.round(share * 100)} % of them)` : "";
  const cam = manifest && manifest.capture && manifest.capture.camera;
  const size = manifest && manifest.size ? manifest.size : { width: 1024, height: 768 };
  const repeat = job.tiled ? TILE_REPEAT : 1;
  let geometry;
  if (job.tiled) {
    // A tile has no photo geometry: a 28 mm-equivalent view over the repeated tiles.
    const width = size.width * repeat;
    const height = size.height * repeat;
    geometry = { width, height, focalPx: (28 / 36) * Math.max(width, height) };
  } else {
    geometry = cam ? { width: cam.width, height: cam.height, focalPx: cam.focal_px }
      : { width: size.width, height: size.height, focalPx: (28 / 36) * Math.max(size.width, size.height) };
  }
  $("viewer-hint").textContent = job.tiled
    ? "The tile repeats as it would on a surface. Tap or drag sideways to move the light."
    : "Tap the image, or drag sideways, to move the light. Arrow keys move it too.";
  const canvas = $("viewer");
  if (!state.viewer) state.viewer = new Viewer(canvas);  // one viewer for the page's canvas, loaded per result
  const viewer = state.viewer;
  viewer.setExposure(Number($("exposure").value));
  viewer.setShowConfidence(false);
  const textures = {};
  for (const file of mapFiles(job)) textures[file.map] = withToken(file.texture);
  if (tinted) textures.confidence = withToken(links.confidence);
  try {
    await viewer.load(textures, geometry, { repeat, guessLevel });
    canvas.classList.remove("hidden");
    $("viewer-fallback").classList.add("hidden");
  } catch (e) {
    canvas.classList.add("hidden");
    $("confidence-toggle").hidden = true;
    const img = $("viewer-fallback");
    img.src = withToken(links.preview_relight);
    img.classList.remove("hidden");
  }
}

// ---------------------------------------------------------------- wiring

function init() {
  initCameraStep(show);
  initMultiflash({ state, show, upload });
  $("start").addEventListener("click", async () => {
    await askOrientationPermission();
    startCapture();
  });
  $("retake").addEventListener("click", () => openPairCamera(state.role));
  $("accept").addEventListener("click", accept);
  // Cancel deletes the job: an in-page dialog asks first ("Keep going" has the focus).
  $("cancel").addEventListener("click", () => $("cancel-dialog").showModal());
  $("cancel-keep").addEventListener("click", () => $("cancel-dialog").close());
  $("cancel-confirm").addEventListener("click", async () => {
    $("cancel-dialog").close();
    const id = state.jobId;
    leaveJob();
    if (id) {
      try { await deleteJob(id); } catch { /* gone already */ }
      forgetJob(id);
    }
    navigate("#/");
  });
  $("again").addEventListener("click", () => navigate("#/"));
  $("error-retake").addEventListener("click", () => { leaveJob(); startCapture(); });
  $("error-home").addEventListener("click", () => navigate("#/"));
  $("exposure").addEventListener("input", (e) => { if (state.viewer) state.viewer.setExposure(Number(e.target.value)); });
  $("show-confidence").addEventListener("change", (e) => { if (state.viewer) state.viewer.setShowConfidence(e.target.checked); });
  $("token-save").addEventListener("click", () => { setToken($("token").value.trim()); state.methods = []; route(); });
  window.addEventListener("hashchange", route);
  route();
}

init();
