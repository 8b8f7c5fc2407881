// The capture checks of a photo before "Use photo": the server's own checks (POST /api/v1/checks, the
// code path of a job submission), so the phone and the server always agree. Only what needs no
// server runs here: a file this browser cannot decode is refused when the server cannot be asked.

import { checkPhotoOnServer } from "./api.js";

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

// The verdict on a photo (role "flash" or "noflash") for a method:
// {ok, errors: [{code, message}], warnings: [{code, message}], checked}.
// checked is false when the server gave no verdict: then only the decoding was checked here.
export async function checkPhoto(blob, role, method) {
  try {
    const verdict = await checkPhotoOnServer(blob, role, method);
    return { ok: verdict.ok, errors: verdict.errors || [], warnings: verdict.warnings || [], checked: true };
  } catch {
    if (!(await decodable(blob))) {
      return { ok: false, checked: false, warnings: [], errors: [{ code: "undecodable",
        message: "This file is not a photo this browser can read. Take the photo again." }] };
    }
    return { ok: true, checked: false, errors: [], warnings: [{ code: "checks_unavailable",
      message: "The photo could not be checked now; the server checks it after the upload." }] };
  }
}
