// The desktop page's QR code of the access URL: a phone scans it to open this server with its token.
// Shown on the first screen of a computer (a fine pointer that hovers) that holds a token; the server
// draws it (GET /api/v1/access/qr.svg) only for a client that presents the token already.

import { accessQrCode } from "./api.js";

async function showAccessQr() {
  if (!matchMedia("(hover: hover) and (pointer: fine)").matches) return;
  const url = await accessQrCode();
  if (!url) return;
  document.getElementById("access-qr-img").src = url;
  document.getElementById("access-qr").hidden = false;
}

showAccessQr();
