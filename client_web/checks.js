// Instant checks on the phone, before uploading: the measures of the server's server.capture checks
// (which have the last word) on a copy at most SIDE px wide, with the server's own thresholds from
// GET /api/v1/checks (server.capture.DEFAULT_LIMITS). Those are in linear units; the pixels here are
// 8-bit sRGB codes, converted through LINEAR (the sRGB curve of server.capture):
//   clipped highlight: area with a channel whose linear value >= clip_level: clip_warning, clip_error
//   too dark: 99th percentile of linear luminance < dark_level
//   blurred: blur effect of Crete-Roffet et al. (2007), 0 sharp .. 1 blurred: blur_warning, blur_error
// Without the thresholds (the server did not answer) nothing is judged here: the page says the server
// will check the photo.

import { getJSON } from "./api.js";

const SIDE = 512;

const LINEAR = new Float32Array(256);
for (let i = 0; i < 256; i++) {
  const v = i / 255;
  LINEAR[i] = v <= 0.04045 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4);
}

// The smallest 8-bit sRGB code whose linear value is at least `level` (256 if none is).
export function saturationCode(level) {
  const code = LINEAR.findIndex((v) => v >= level);
  return code < 0 ? 256 : code;
}

let served = null;

// The server's thresholds ({clip_level, clip_warning, ...}), fetched once; null if it did not answer
// (asked again at the next photo).
export async function loadLimits() {
  if (!served) {
    try {
      served = (await getJSON("/checks")).limits;
    } catch {
      return null;
    }
  }
  return served;
}

// Pixels of an image source (ImageBitmap, <img>, <video>, <canvas>) scaled to at most `side` pixels.
export function samplePixels(source, width, height, side = SIDE) {
  const scale = Math.min(1, side / Math.max(width, height));
  const w = Math.max(1, Math.round(width * scale));
  const h = Math.max(1, Math.round(height * scale));
  const canvas = document.createElement("canvas");
  canvas.width = w;
  canvas.height = h;
  const ctx = canvas.getContext("2d", { willReadFrequently: true });
  ctx.drawImage(source, 0, 0, w, h);
  return ctx.getImageData(0, 0, w, h);
}

// Crete-Roffet blur effect of a grey image (Float32Array, w x h), the maximum over both axes.
export function blurEffect(grey, w, h, size = 11) {
  const half = size >> 1;
  let worst = 0;
  for (const axis of [0, 1]) {
    const blurred = new Float32Array(grey.length);
    for (let y = 0; y < h; y++) {
      for (let x = 0; x < w; x++) {
        let sum = 0;
        for (let k = -half; k <= half; k++) {
          const xx = axis === 1 ? Math.min(w - 1, Math.max(0, x + k)) : x;
          const yy = axis === 0 ? Math.min(h - 1, Math.max(0, y + k)) : y;
          sum += grey[yy * w + xx];
        }
        blurred[y * w + x] = sum / size;
      }
    }
    let sF = 0, sV = 0;
    const step = axis === 0 ? w : 1;
    for (let y = axis === 0 ? 1 : 0; y < h; y++) {
      for (let x = axis === 1 ? 1 : 0; x < w; x++) {
        const i = y * w + x;
        const dF = Math.abs(grey[i] - grey[i - step]);
        const dB = Math.abs(blurred[i] - blurred[i - step]);
        sF += dF;
        sV += Math.max(0, dF - dB);
      }
    }
    if (sF > 0) worst = Math.max(worst, (sF - sV) / sF);
  }
  return worst;
}

// Run the checks on ImageData with the server's thresholds;
// returns {issues: [{code, severity: ok|warning|error, message}], measures (null without thresholds)}.
export async function checkPhoto(image, role) {
  const limits = await loadLimits();
  if (!limits) {
    return { issues: [{ code: "checks_unavailable", severity: "warning",
      message: "The photo could not be checked on the phone; the server will check it after the upload." }],
      measures: null };
  }
  const clipCode = saturationCode(limits.clip_level);
  const { data, width: w, height: h } = image;
  const n = w * h;
  const lum = new Float32Array(n);
  const grey = new Float32Array(n);
  let clipped = 0;
  for (let i = 0, p = 0; i < n; i++, p += 4) {
    const r = data[p], g = data[p + 1], b = data[p + 2];
    if (r >= clipCode || g >= clipCode || b >= clipCode) clipped++;
    lum[i] = 0.2126 * LINEAR[r] + 0.7152 * LINEAR[g] + 0.0722 * LINEAR[b];
    grey[i] = (0.2126 * r + 0.7152 * g + 0.0722 * b) / 255;
  }
  const sorted = Float32Array.from(lum).sort();
  const p99 = sorted[Math.min(n - 1, Math.floor(0.99 * n))];
  const clipFraction = clipped / n;
  const blur = blurEffect(grey, w, h);
  const out = [];
  if (p99 < limits.dark_level) {
    out.push({ code: "too_dark", severity: "error",
      message: role === "flash" ? "Too dark: is the flash on? Move closer (20 to 40 cm) and try again."
                                : "Too dark: turn on the room light (not the flash) and try again." });
  } else {
    out.push({ code: "exposure", severity: "ok", message: "Bright enough." });
  }
  const pct = Math.round(clipFraction * 100);
  if (role === "flash" && clipFraction >= limits.clip_error) {
    out.push({ code: "clipped_highlight", severity: "error",
      message: `The flash reflection is blown out over ${pct} % of the photo. Hold the phone a little higher or tilt it slightly.` });
  } else if (clipFraction >= limits.clip_warning) {
    out.push({ code: "clipped_highlight", severity: "warning",
      message: `${pct} % of the photo is pure white. A little is fine; a large white spot loses detail.` });
  } else {
    out.push({ code: "clipped_highlight", severity: "ok", message: "No blown-out highlight." });
  }
  if (blur >= limits.blur_error) {
    out.push({ code: "blurred", severity: "error", message: "Blurred: hold still (brace your elbows) and tap to focus." });
  } else if (blur >= limits.blur_warning) {
    out.push({ code: "blurred", severity: "warning", message: "A little soft. Sharper photos give more detail." });
  } else {
    out.push({ code: "blurred", severity: "ok", message: "Sharp." });
  }
  return { issues: out, measures: { p99, clipFraction, blur, width: w, height: h } };
}
