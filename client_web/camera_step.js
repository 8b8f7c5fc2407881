// The camera screen, one photo at a time: the live camera (camera.js) with a viewfinder, a level and the
// shutter where it can take the photo, else the phone's camera app through the file input
// (<input type=file capture=environment>) as the one way on. Used by the two-shot flow (app.js) and the
// multi-flash flow (multiflash.js).

import { Camera, watchLevel } from "./camera.js";
import { $ } from "./ui.js";

let show = null;     // the page's show(step)
let camera = null;
let stopLevel = null;
let shot = null;     // the photo being taken: openCamera's options
let opened = 0;      // openCamera calls, so that a camera start that ends late knows the screen moved on

// Wire the shutter and the camera-app button; `showStep` is the page's show(step).
export function initCameraStep(showStep) {
  show = showStep;
  $("shutter").addEventListener("click", shoot);
  $("camera-app").addEventListener("click", () => $("file-input").click());
  $("file-input").addEventListener("change", (e) => {
    const file = e.target.files && e.target.files[0];
    e.target.value = "";
    if (file && shot) shot.onPhoto(file, "app");
  });
}

// Show the camera screen for one photo.
//   title, hint (HTML), fileNote (HTML, under the camera-app button): the words of this photo;
//   light: "flash" (the flash, else the torch), "torch" (the torch, else the flash) or "off";
//   lock: freeze exposure and white balance once the camera runs (a pair's first photo);
//   tilt: [fewest, most] degrees the phone should be tilted by (the level's words), null: held flat;
//   target(svg): draws where this photo is taken from into the screen's small diagram (optional);
//   appOnly: the reason (text) this photo goes through the camera app only, without the live camera (optional);
//   onPhoto(blob, route): the photo and how it came, "live" (the shutter) or "app" (the camera app).
export async function openCamera({ title, hint, fileNote, light, lock = false, tilt = null, target = null, appOnly = null,
                                   onPhoto }) {
  const seq = ++opened;
  shot = { light, tilt, onPhoto };
  $("camera-title").textContent = title;
  $("camera-hint").innerHTML = hint;
  $("file-note").innerHTML = fileNote;
  const svg = $("shot-target");
  svg.toggleAttribute("hidden", !target);  // an SVG element has no `hidden` property
  $("step-camera").classList.toggle("with-target", Boolean(target));
  if (target) target(svg);
  $("level-text").textContent = tilt ? `Tilt unknown: aim for about ${Math.round((tilt[0] + tilt[1]) / 2)}°`
    : "Level: tilt unknown";
  $("flash-note").textContent = "";
  $("viewfinder").hidden = true;
  $("shutter").hidden = true;
  $("shutter").disabled = true;
  $("camera-message").hidden = false;
  $("camera-message").textContent = "Starting the camera…";
  useCameraApp(false);
  show("camera");
  if (appOnly) {
    stopCamera();
    cameraUnavailable(appOnly, "");
    return;
  }
  if (!Camera.supported()) {
    cameraUnavailable(window.isSecureContext
      ? "This browser gives no camera access to web pages."
      : "The live camera needs a secure (https) page.");
    return;
  }
  try {
    if (!camera) camera = new Camera($("video"));
    await camera.start({ preferTorch: light === "torch" });
  } catch (e) {
    stopCamera();
    cameraUnavailable(e && e.name === "NotAllowedError"
      ? "Camera access was refused. Allow it in the browser settings, or use the camera app."
      : "The camera could not be started.");
    return;
  }
  if (seq !== opened || document.body.dataset.step !== "camera") return; // left meanwhile
  const mode = camera.flashMode;
  if (light !== "off" && mode === "none") {
    // One path only: this browser cannot light the photo, so the camera app takes it with its flash.
    stopCamera();
    cameraUnavailable("This browser cannot fire the flash.", "Take this photo with your camera app, flash on.");
    return;
  }
  $("camera-message").hidden = true;
  $("viewfinder").hidden = false;
  $("shutter").hidden = false;
  $("shutter").disabled = false;
  $("flash-note").textContent = light === "off" ? "The flash stays off for this photo."
    : mode === "flash" ? "The flash fires when you take the photo."
    : "The light turns on for a moment when you take the photo.";
  if (lock) await camera.lock(); // same exposure and white balance for both shots
  if (!stopLevel) stopLevel = watchLevel(showLevel);
}

export function stopCamera() {
  if (camera) { camera.unlock(); camera.stop(); camera = null; }
  if (stopLevel) { stopLevel(); stopLevel = null; }
}

// No live camera for this photo: no viewfinder, the camera app is the one way on.
function cameraUnavailable(reason, advice = "Take the photo with your camera app instead.") {
  $("viewfinder").hidden = true;
  $("shutter").hidden = true;
  $("camera-message").hidden = false;
  $("camera-message").textContent = [reason, advice].filter(Boolean).join(" ");
  $("flash-note").textContent = "";
  useCameraApp(true);
}

// The camera-app button as the main action (true) or as the alternative under the shutter.
function useCameraApp(main) {
  const button = $("camera-app");
  button.className = main ? "primary big" : "secondary big small";
  button.textContent = main ? "Take the photo with the camera app" : "Use the camera app instead";
  $("file-note").hidden = !main;
}

function showLevel(beta, gamma) {
  const k = 1.2;
  const clamp = (v) => Math.max(-24, Math.min(24, v * k));
  const bubble = $("bubble");
  bubble.style.transform = `translate(${clamp(gamma)}px, ${clamp(beta)}px)`;
  const tilt = Math.round(Math.hypot(beta, gamma));
  const wanted = shot && shot.tilt;
  const good = wanted ? tilt >= wanted[0] && tilt <= wanted[1] : tilt <= 5;
  bubble.classList.toggle("level-ok", good);
  bubble.classList.toggle("level-off", !good);
  const middle = wanted && Math.round((wanted[0] + wanted[1]) / 2);
  $("level-text").textContent = !wanted ? (good ? "Level ✓" : `Tilted ${tilt}°: hold it flat`)
    : good ? `Tilted ${tilt}° ✓`
    : `Tilted ${tilt}°: tilt it ${tilt < wanted[0] ? "more" : "less"}, about ${middle}°`;
}

async function shoot() {
  $("shutter").disabled = true;
  const { light, onPhoto } = shot;
  let blob;
  try {
    blob = await camera.shoot({ flash: light !== "off" });
  } catch (e) {
    $("shutter").disabled = false;
    $("flash-note").textContent = `The photo could not be taken (${e.message || e}). Try again or use the camera app.`;
    return;
  }
  onPhoto(blob, "live");
}
