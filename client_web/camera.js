// The live camera: getUserMedia (rear camera), the flash through ImageCapture (fillLightMode "flash",
// else the torch; the torch first where asked), exposure and white balance locked for the no-flash shot
// where the browser allows.

export class Camera {
  constructor(video) {
    this.video = video;
    this.stream = null;
    this.track = null;
    this.capture = null;
    this.flashMode = "none"; // "flash" (fill light), "torch", or "none"
    this.locked = false;
  }

  static supported() {
    return !!(navigator.mediaDevices && navigator.mediaDevices.getUserMedia && window.isSecureContext);
  }

  // Open the camera (once) and find how it lights a flash photo: preferTorch picks the torch over the
  // flash where the track has both (the torch gives the same light shot after shot).
  async start({ preferTorch = false } = {}) {
    if (!this.stream) await this.open();
    this.flashMode = await this.detectFlash(preferTorch);
  }

  async open() {
    this.stream = await navigator.mediaDevices.getUserMedia({
      audio: false,
      video: { facingMode: { ideal: "environment" }, width: { ideal: 4096 }, height: { ideal: 3072 } },
    });
    this.track = this.stream.getVideoTracks()[0];
    this.video.srcObject = this.stream;
    await this.video.play().catch(() => {});
    await new Promise((resolve) => {
      if (this.video.videoWidth) resolve();
      else this.video.addEventListener("loadedmetadata", resolve, { once: true });
    });
    if ("ImageCapture" in window) {
      try { this.capture = new ImageCapture(this.track); } catch { this.capture = null; }
    }
  }

  async detectFlash(preferTorch) {
    const caps = this.track && this.track.getCapabilities ? this.track.getCapabilities() : {};
    if (preferTorch && caps.torch) return "torch";
    if (this.capture) {
      try {
        const photo = await this.capture.getPhotoCapabilities();
        if (photo.fillLightMode && photo.fillLightMode.includes("flash")) return "flash";
      } catch { /* no photo capabilities */ }
    }
    if (caps.torch) return "torch";
    return "none";
  }

  // Freeze exposure and white balance at their current values (for the no-flash shot).
  async lock() {
    const caps = this.track.getCapabilities ? this.track.getCapabilities() : {};
    const advanced = {};
    if (caps.exposureMode && caps.exposureMode.includes("manual")) advanced.exposureMode = "manual";
    if (caps.whiteBalanceMode && caps.whiteBalanceMode.includes("manual")) advanced.whiteBalanceMode = "manual";
    if (Object.keys(advanced).length) {
      try { await this.track.applyConstraints({ advanced: [advanced] }); this.locked = true; } catch { /* keep auto */ }
    }
    return this.locked;
  }

  async unlock() {
    if (!this.locked) return;
    this.locked = false;
    try {
      await this.track.applyConstraints({ advanced: [{ exposureMode: "continuous", whiteBalanceMode: "continuous" }] });
    } catch { /* already auto */ }
  }

  async setTorch(on) {
    try { await this.track.applyConstraints({ advanced: [{ torch: on }] }); return true; } catch { return false; }
  }

  // Take a photo; returns a JPEG/PNG Blob. flash: use the phone's flash if it can be controlled.
  async shoot({ flash }) {
    if (flash && this.flashMode === "torch") {
      await this.setTorch(true);
      await new Promise((r) => setTimeout(r, 700)); // let auto exposure settle under the torch
      try { return await this.grab(); } finally { await this.setTorch(false); }
    }
    if (this.capture) {
      try {
        const settings = this.flashMode === "flash" ? { fillLightMode: flash ? "flash" : "off" } : {};
        return await this.capture.takePhoto(settings);
      } catch { /* fall back to a video frame */ }
    }
    return this.grab();
  }

  // A full-resolution frame of the live video as a JPEG.
  async grab() {
    const { videoWidth: w, videoHeight: h } = this.video;
    const canvas = document.createElement("canvas");
    canvas.width = w;
    canvas.height = h;
    canvas.getContext("2d").drawImage(this.video, 0, 0, w, h);
    return new Promise((resolve, reject) =>
      canvas.toBlob((b) => (b ? resolve(b) : reject(new Error("could not encode the frame"))), "image/jpeg", 0.93));
  }

  stop() {
    if (this.stream) for (const t of this.stream.getTracks()) t.stop();
    this.stream = this.track = this.capture = null;
    this.video.srcObject = null;
  }
}

// Device tilt from DeviceOrientationEvent: calls onTilt(beta, gamma) in degrees (0, 0 = lying flat).
export function watchLevel(onTilt) {
  const handler = (e) => { if (e.beta !== null && e.gamma !== null) onTilt(e.beta, e.gamma); };
  window.addEventListener("deviceorientation", handler);
  return () => window.removeEventListener("deviceorientation", handler);
}

// iOS asks for permission to read the orientation, from a user gesture.
export async function askOrientationPermission() {
  const DOE = window.DeviceOrientationEvent;
  if (DOE && typeof DOE.requestPermission === "function") {
    try { await DOE.requestPermission(); } catch { /* the level stays unknown */ }
  }
}
