// The parts of the result screen beside the relit view (app.js): the downloads, the map thumbnails and,
// for a multi-flash capture, the coverage picture.

import { withToken } from "./api.js";
import { formatBytes } from "./format.js";
import { $ } from "./ui.js";

const COVERAGE = "coverage.png";

// The downloads of job.downloads, as the server lists them (name, label, bytes, url, role).
export function showDownloads(job) {
  const downloads = job.downloads || [];
  const list = $("downloads");
  list.textContent = "";
  downloads.forEach((d, i) => {
    const li = document.createElement("li");
    const a = document.createElement("a");
    a.href = withToken(d.url);
    a.setAttribute("download", d.name);
    a.className = i === 0 ? "primary big download" : "secondary big download";
    a.dataset.name = d.name;
    a.innerHTML = `<span class="label"></span><span class="size"></span>`;
    a.querySelector(".label").textContent = d.label || d.name;
    a.querySelector(".size").textContent = [d.name, formatBytes(d.bytes)].filter(Boolean).join(" · ");
    li.append(a);
    list.append(li);
  });
  const model = downloads.find((d) => d.role === "model");
  $("blender-help").hidden = !model;
  if (model) for (const el of document.querySelectorAll("#blender-help .model-name")) el.textContent = model.name;
}

// The map files of job.files (role "map", with a thumbnail): each thumbnail links to its full-size file.
export function mapFiles(job) {
  return (job.files || []).filter((f) => f.role === "map" && f.thumbnail);
}

export function showThumbnails(job) {
  const maps = $("maps");
  maps.textContent = "";
  for (const file of mapFiles(job)) {
    const name = file.map;
    const fig = document.createElement("figure");
    const img = document.createElement("img");
    img.src = withToken(file.thumbnail);
    img.alt = `${name} map`;
    img.title = file.label;
    img.loading = "lazy";
    const cap = document.createElement("figcaption");
    cap.textContent = name;
    const full = file.url;
    if (full) {
      const a = document.createElement("a");
      a.href = withToken(full);
      a.target = "_blank";
      a.rel = "noopener";
      a.append(img);
      fig.append(a, cap);
    } else {
      fig.append(img, cap);
    }
    maps.append(fig);
  }
}

// The result file coverage.png where the job has one (a multi-flash capture: how many photos saw each
// point of the sample, and a small polar plot of the highlights' half-vectors), linked to its full size.
export function showCoverage(job) {
  const file = (job.files || []).find((f) => f.name === COVERAGE);
  const figure = $("coverage");
  figure.hidden = !file;
  if (!file) return;
  $("coverage-link").href = withToken(file.url);
  $("coverage-img").src = withToken(file.texture || file.url);
}
