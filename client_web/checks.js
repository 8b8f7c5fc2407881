// The capture checks of a photo before "Use photo": the server's own checks (POST /api/v1/checks, the
// code path of a job submission), so the phone and the server always agree. Only what needs no
// server runs here: a file this browser cannot decode is refused when the server cannot be asked, and
// a pair whose shapes differ (the server's size_mismatch, with its threshold) before it is uploaded.

import { checkPhotoOnServer, getJSON } from "./api.js";

let limits = null;  // the server's thresholds (GET /api/v1/checks), asked once

async function checkLimits() {
  if (!limits) limits = getJSON("/checks").then((answer) => answer.limits).catch(() => { limits = null; return null; });
  return limits;
}

// [width, height] of a photo upright (EXIF orientation applied, as the server reads it), or null.
async function photoSize(blob) {
  try {
    const bitmap = await createImageBitmap(blob, { imageOrientation: "from-image" });
    const size = [bitmap.width, bitmap.height];
    bitmap.close();
    return size;
  } catch {
    return null;
  }
}

const ROUTE_WORDS = { app: "with the camera app", live: "with this page's shutter" };

// The pair's shape check at the second photo's review: {code: "size_mismatch", message} when the two
// photos' aspect ratios differ by more than the server's max_aspect_difference (it would refuse the
// upload), else null. routes: how each photo came ({flash, noflash}: "live" or "app"), for the advice.
export async function pairShapeError(flash, noflash, routes = {}) {
  const [a, b, limit] = await Promise.all([photoSize(flash), photoSize(noflash), checkLimits()]);
  if (!a || !b || !limit) return null;  // the server checks it after the upload
  if (Math.abs((a[0] / a[1]) / (b[0] / b[1]) - 1) <= limit.max_aspect_difference) return null;
  const how = routes.flash && routes.flash !== routes.noflash ? ` Photo 1 was taken ${ROUTE_WORDS[routes.flash]}: `
    + `take this one ${ROUTE_WORDS[routes.flash]} too.` : "";
  return { code: "size_mismatch", message: `This photo (${b[0]} x ${b[1]}) and the flash photo (${a[0]} x ${a[1]}) `
    + "have different shapes, so the server cannot use them together. Take this one the same way as the flash "
    + `photo, holding the phone the same way (both upright or both sideways).${how}` };
}

// True if this browser can decode the blob as an image.
export async function decodable(blob) {
  try {
    const bitmap = await createImageBitmap(blob);
    bitmap.close();
    return true;
  } catch {
    return false;
  }
}

// The verdict on a photo (role "flash" or "noflash") for a method, with `reference` (optional) the
// first shot of a series it should overlap:
// {ok, errors: [{code, message}], warnings: [{code, message}], measures, overlap, checked}.
// measures are the server's (blur_px, luminance_p99, clipped_fraction, ...: what it could measure);
// overlap is the server's {overlap, inliers, ok, message}, null without a reference or a measure.
// checked is false when the server gave no verdict: then only the decoding was checked here.
export async function checkPhoto(blob, role, method, reference = null) {
  try {
    const verdict = await checkPhotoOnServer(blob, role, method, reference);
    return { ok: verdict.ok, errors: verdict.errors || [], warnings: verdict.warnings || [],
             measures: verdict.measures || {}, overlap: verdict.overlap || null, checked: true };
  } catch {
    if (!(await decodable(blob))) {
      return { ok: false, checked: false, warnings: [], measures: {}, overlap: null, errors: [{ code: "undecodable",
        message: "This file is not a photo this browser can read. Take the photo again." }] };
    }
    return { ok: true, checked: false, errors: [], measures: {}, overlap: null, warnings: [{ code: "checks_unavailable",
      message: "The photo could not be checked now; the server checks it after the upload." }] };
  }
}

// What a shot of a multi-flash series is checked for, in the order shown: each group gathers the
// server's issue codes of one question, and says it is fine (in the photo's role) only where the server
// measured it (`measure`, a key of its measures: a too small or too dark photo is measured no further).
const SHOT_GROUPS = [
  { group: "sharpness", label: "Sharpness", codes: ["blurred"], measure: { flash: "blur_px", noflash: "blur_px" },
    fine: { flash: "Sharp.", noflash: "Sharp." } },
  { group: "exposure", label: "Exposure", codes: ["too_dark", "clipped_highlight"],
    measure: { flash: "clipped_fraction", noflash: "blur_px" },
    fine: { flash: "Not too dark, no large overexposed patch.", noflash: "Not too dark." } },
  { group: "highlight", label: "Flash", codes: ["highlight_off_centre", "flash_not_fired"],
    measure: { flash: "clipped_fraction", noflash: "blur_px" },
    fine: { flash: "No problem found with the flash and its highlight.", noflash: "No sign that the flash fired." } },
];

// The check list of a multi-flash shot: [{className: "ok" | "warning" | "error", code, label, message}],
// one line per group (sharpness, exposure, the flash highlight, overlap with the first shot where
// measured) and one per other issue (too small, not a photo, ...), those first.
// role: "flash" or "noflash"; tilted: a shot from the side, whose highlight is expected near the edge.
export function shotChecks(verdict, { role = "flash", tilted = false } = {}) {
  const issues = [...verdict.errors.map((e) => ({ ...e, severity: "error" })),
                  ...verdict.warnings.map((w) => ({ ...w, severity: "warning" }))];
  const grouped = new Set(["low_overlap", ...SHOT_GROUPS.flatMap((g) => g.codes)]);
  const lines = issues.filter((i) => !grouped.has(i.code))
    .map((i) => ({ className: i.severity, code: i.code, label: "", message: i.message }));
  if (!verdict.checked) return lines;
  for (const { group, label, codes, measure, fine } of SHOT_GROUPS) {
    const found = issues.filter((i) => codes.includes(i.code)
      && !(tilted && i.code === "highlight_off_centre"));  // from the side, the highlight is meant to be there
    if (!found.length && !(measure[role] in verdict.measures)) continue;  // not measured: an error says why
    const worst = found.some((i) => i.severity === "error") ? "error" : found.length ? "warning" : "ok";
    const message = found.length ? found.map((i) => i.message).join(" ")
      : tilted && group === "highlight" && issues.some((i) => i.code === "highlight_off_centre")
        ? "The highlight is towards the edge, as it should be for a shot from the side." : fine[role];
    lines.push({ className: worst, code: group, label, message });
  }
  if (verdict.overlap) {
    lines.push({ className: verdict.overlap.ok ? "ok" : "warning", code: "overlap", label: "Overlap with photo 1",
                 message: verdict.overlap.message });
  }
  return lines;
}
