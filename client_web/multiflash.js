// The multi-flash capture: photo 1 straight above the sample, then photos tilted from around it, each
// checked (sharpness, exposure, the flash, overlap with photo 1) with a retake before the next one; an
// optional photo without the flash last; then the upload (app.js). Offered for every method of
// GET /api/v1/methods that takes more than one flash photo (photos.flash.max > 1).
//
// The photos are lit by the torch where the browser lists one (the same light for every shot), else
// by the flash the browser fires, else they come from the camera app with its flash (camera_step.js).

import { openCamera } from "./camera_step.js";
import { checkPhoto, shotChecks } from "./checks.js";
import { TILT, countRange, drawPlan, shotPlan } from "./shot_plan.js";
import { $, checkItem } from "./ui.js";

// Whether a method (an entry of GET /api/v1/methods) takes a series of flash photos.
export function takesManyFlash(method) {
  return Boolean(method && method.photos && method.photos.flash && method.photos.flash.max > 1);
}

let page = null;  // app.js: {state, show(step), upload(form, thumbs, refused)}

// What the server says when the no-flash photo does not line up with photo 1 (the pair's checks).
const GUIDE_REFUSALS = ["size_mismatch", "not_aligned"];
const series = {
  method: null,
  plan: [],        // shot_plan.js: where each photo is taken from
  shots: [],       // the kept flash photos, in order
  guide: null,     // the kept no-flash photo
  index: 0,        // the flash photo being taken
  role: "flash",   // "flash", or "noflash" for the guide
  pending: null,   // the photo under review
  seq: 0,          // reviews started, so that a late verdict of a retaken photo is dropped
  preview: null,   // object URL of the photo under review
};

export function initMultiflash(app) {
  page = app;
  page.state.series = series;  // for the browser tests and for curious users
  $("mf-count").addEventListener("change", (e) => planShots(Number(e.target.value)));
  $("mf-begin").addEventListener("click", () => takeShot(0));
  $("mf-retake").addEventListener("click", () => (series.role === "noflash" ? takeGuide() : takeShot(series.index)));
  $("mf-keep").addEventListener("click", keep);
  $("mf-guide-take").addEventListener("click", takeGuide);
  $("mf-guide-skip").addEventListener("click", submit);
}

// The first screen of a series: how many photos, and where they are taken from.
export function startMultiflash(method) {
  Object.assign(series, { method, shots: [], guide: null, index: 0, role: "flash", pending: null });
  const { low, high, initial } = countRange(method.photos.flash);
  const select = $("mf-count");
  select.textContent = "";
  for (let n = low; n <= high; n++) select.append(new Option(`${n} photos`, String(n)));
  select.value = String(initial);
  select.disabled = low === high;
  planShots(initial);
  page.state.role = "flash";
  page.show("mf-plan");
}

function planShots(count) {
  series.plan = shotPlan(count);
  drawPlan($("mf-plan-diagram"), series.plan, -1);
  $("mf-plan-words").innerHTML = `Photo 1 <b>straight above</b> the centre, then ${count - 1} <b>tilted</b> from `
    + "around the sample: about 30°, 20 to 40 cm away, the flash on. Each is checked before the next.";
}

function takeShot(index) {
  series.index = index;
  series.role = page.state.role = "flash";
  const shot = series.plan[index];
  openCamera({
    title: `Photo ${index + 1} of ${series.plan.length}: ${shot.name}`,
    hint: shot.hint,
    fileNote: "Opens your phone's own camera: turn its flash <b>on</b> for every photo of the series.",
    light: "torch",
    tilt: shot.tilted ? TILT : null,
    target: (svg) => drawPlan(svg, series.plan, index),
    onPhoto: review,
  });
}

function takeGuide() {
  series.role = page.state.role = "noflash";
  openCamera({
    title: "The photo without the flash",
    hint: "Back to the place of photo 1: <b>straight above the centre</b>, at the same height. "
      + "The flash stays off.",
    fileNote: "Opens your phone's own camera: turn its flash <b>off</b> for this photo.",
    light: "off",
    target: (svg) => drawPlan(svg, series.plan, 0),
    onPhoto: review,
  });
}

// The review of a photo: the server's checks, grouped; errors (the server would refuse the photo)
// leave only "Retake", warnings (too little overlap, some blur, ...) leave the choice to the user.
async function review(blob) {
  const seq = ++series.seq;
  const guide = series.role === "noflash";
  series.pending = blob;
  if (series.preview) URL.revokeObjectURL(series.preview);
  series.preview = URL.createObjectURL(blob);
  const img = $("mf-review-img");
  img.hidden = false;
  img.onerror = () => { img.hidden = true; };
  img.src = series.preview;
  img.alt = guide ? "The photo without the flash, as taken" : `Photo ${series.index + 1}, as taken`;
  $("mf-review-title").textContent = guide ? "Check the photo without the flash"
    : `Check photo ${series.index + 1} of ${series.plan.length}`;
  const list = $("mf-checks");
  list.textContent = "";
  list.append(checkItem("pending", "checking", "Checking the photo…"));
  $("mf-review-note").textContent = "";
  $("mf-keep").hidden = false;
  $("mf-keep").disabled = true;
  page.show("mf-review");
  // The guide is not placed on photo 1 here: the matching needs both under the flash; the upload checks
  // that it lines up with photo 1.
  const reference = !guide && series.index > 0 ? series.shots[0] : null;
  const verdict = await checkPhoto(blob, series.role, series.method.name, reference);
  if (seq !== series.seq) return;  // retaken meanwhile
  const lines = shotChecks(verdict, { role: series.role, tilted: !guide && series.plan[series.index].tilted });
  list.textContent = "";
  for (const l of lines) list.append(checkItem(l.className, l.code, l.message, l.label));
  const blocked = !verdict.ok;
  const warned = !blocked && lines.some((l) => l.className === "warning" && l.code !== "checks_unavailable");
  const keepButton = $("mf-keep");
  keepButton.hidden = blocked;
  keepButton.disabled = blocked;
  keepButton.textContent = warned ? "Keep anyway" : "Keep";
  keepButton.className = warned ? "secondary big" : "primary big";
  $("mf-retake").className = blocked || warned ? "primary big" : "secondary big";
  $("mf-review-note").textContent = blocked ? "The server would refuse this photo: take it again."
    : warned ? "You may keep it anyway, or take it again." : "";
}

function keep() {
  if (series.role === "noflash") {
    series.guide = series.pending;
    submit();
    return;
  }
  series.shots[series.index] = series.pending;
  series.pending = null;
  if (series.index + 1 < series.plan.length) takeShot(series.index + 1);
  else if (series.method.photos.guide === "unused") submit();
  else offerGuide();
}

// The last, skippable step (unless the method requires it): a photo without the flash; `note` says why
// the page came back to it.
function offerGuide(note = "") {
  const required = series.method.photos.guide === "required";
  $("mf-guide-title").textContent = required ? "Last: a photo without the flash"
    : "Last, if you like: a photo without the flash";
  $("mf-guide-skip").hidden = required;
  $("mf-guide-note").textContent = note;
  drawPlan($("mf-guide-diagram"), series.plan, 0);
  page.state.role = "noflash";
  page.show("mf-guide");
}

function submit() {
  const form = new FormData();
  form.append("method", series.method.name);
  const thumbs = series.shots.map((blob, i) => ({ blob, alt: `Flash photo ${i + 1}` }));
  series.shots.forEach((blob, i) => form.append("flash", blob, `flash${i + 1}.jpg`));
  if (series.guide) {
    form.append("noflash", series.guide, "noflash.jpg");
    thumbs.push({ blob: series.guide, alt: "No-flash photo" });
  }
  page.upload(form, thumbs, guideRefused);
}

// A refused upload whose no-flash photo does not line up with photo 1 goes back to the guide's step
// (retake or skip it): the flash photos are kept.
function guideRefused(error) {
  if (!series.guide || !GUIDE_REFUSALS.includes(error.code)) return false;
  series.guide = null;
  offerGuide("The photo without the flash does not line up with photo 1, so the server refused it. Take it "
    + `again from exactly where photo 1 was taken, or skip it: your ${series.shots.length} flash photos are kept.`);
  return true;
}
