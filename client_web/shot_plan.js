// The multi-flash shot plan: where each photo is taken from, in words and as a small drawn top view (the
// sample square, your side of it at the bottom, and the phone where the next photo is taken from).

export const SHOTS = { fewest: 3, initial: 5, most: 9 };
export const TILT = [20, 40];  // degrees from flat: the level's "good" range for a tilted shot

// Straight above first (the reference the others are placed on), then the four sides, then the corners.
// dx, dy: direction from the centre in the top view (x to the right, y towards you).
const D = Math.SQRT1_2;
const PLACES = [
  { place: "above", dx: 0, dy: 0, name: "straight above the centre" },
  { place: "left", dx: -1, dy: 0, name: "from the left", where: "to the <b>left</b>" },
  { place: "right", dx: 1, dy: 0, name: "from the right", where: "to the <b>right</b>" },
  { place: "top", dx: 0, dy: -1, name: "from the top", where: "to the <b>top</b> side (away from you)" },
  { place: "bottom", dx: 0, dy: 1, name: "from the bottom", where: "to the <b>bottom</b> side (your side)" },
  { place: "top-left", dx: -D, dy: -D, name: "from the top left", where: "to the <b>top left</b> corner" },
  { place: "bottom-right", dx: D, dy: D, name: "from the bottom right", where: "to the <b>bottom right</b> corner" },
  { place: "top-right", dx: D, dy: -D, name: "from the top right", where: "to the <b>top right</b> corner" },
  { place: "bottom-left", dx: -D, dy: D, name: "from the bottom left", where: "to the <b>bottom left</b> corner" },
];

// How many photos the page offers for a method's photos.flash ({min, max}): 3 to 9 where the method
// allows, 5 at first.
export function countRange(flash) {
  const high = Math.min(SHOTS.most, flash.max);
  const low = Math.min(high, Math.max(SHOTS.fewest, flash.min));
  return { low, high, initial: Math.max(low, Math.min(high, SHOTS.initial)) };
}

// The plan of `count` photos: [{place, dx, dy, name, hint (HTML), tilted}], in the order they are taken.
export function shotPlan(count) {
  return PLACES.slice(0, count).map((p) => ({
    ...p,
    tilted: p.place !== "above",
    hint: p.place === "above"
      ? "Hold the phone <b>20 to 40 cm</b> straight above the centre of the sample, parallel to it. "
        + "Keep the whole sample in view."
      : `Move the phone ${p.where}, tilted about <b>30°</b> towards the centre, <b>20 to 40 cm</b> away. `
        + "Keep the whole sample in view.",
  }));
}

const NS = "http://www.w3.org/2000/svg";
const CENTRE = 60;
const REACH = 46;  // distance of a tilted shot's place from the centre, in the drawing's units

function add(parent, name, attrs, text) {
  const node = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  parent.append(node);
  return node;
}

function spot(p) {
  return [CENTRE + p.dx * REACH, CENTRE + p.dy * REACH];
}

// Draw the plan's top view into `svg`: every place numbered, those before `current` ticked as taken,
// and the phone at the place of photo `current` (none for -1) aiming at the centre.
export function drawPlan(svg, plan, current) {
  svg.textContent = "";
  svg.setAttribute("viewBox", "0 0 120 132");
  svg.setAttribute("role", "img");
  add(svg, "rect", { x: 36, y: 36, width: 48, height: 48, rx: 3, class: "sample" });
  add(svg, "text", { x: CENTRE, y: 128, class: "caption" }, "your side");
  plan.forEach((p, i) => {
    if (i === current) return;
    const [x, y] = spot(p);
    const group = add(svg, "g", { class: i < current ? "spot done" : "spot" });
    add(group, "circle", { cx: x, cy: y, r: 7 });
    add(group, "text", { x, y: y + 3.5 }, i < current ? "✓" : String(i + 1));
  });
  const p = plan[current];
  if (!p) {
    svg.setAttribute("aria-label", `Top view of the sample: photo 1 straight above it, then ${plan.length - 1} `
      + `from around it (${plan.slice(1).map((q) => q.name.replace("from the ", "")).join(", ")}).`);
    return;
  }
  const [x, y] = spot(p);
  if (p.tilted) add(svg, "line", { x1: x, y1: y, x2: CENTRE, y2: CENTRE, class: "aim" });
  const angle = (Math.atan2(p.dy, p.dx) * 180) / Math.PI;
  const phone = add(svg, "g", { class: p.tilted ? "phone" : "phone above",
                                transform: `rotate(${p.tilted ? angle : 0} ${x} ${y})` });
  add(phone, "rect", { x: x - 7, y: y - 12, width: 14, height: 24, rx: 3 });
  add(phone, "text", { x, y: y + 3.5, transform: `rotate(${p.tilted ? -angle : 0} ${x} ${y})` }, String(current + 1));
  svg.setAttribute("aria-label", `Top view of the sample: photo ${current + 1} of ${plan.length} is taken ${p.name}.`);
}
