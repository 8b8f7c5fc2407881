// WebGL2 viewer: the result maps rendered with the server's BRDF (server/material: ggx.py,
// microfacet.py, render.py) under a point light that follows the finger.
//
// Same conventions as the server: sample plane z = 0, camera at (0, 0, 1) looking down, texel (col, row)
// at ((col - cx) / f, (cy - row) / f, 0); L = I / r^2 * max(0, n.wi) * (rho / pi + F * D * G2 / (4 n.wi n.wo))
// with anisotropic GGX D (alpha = roughness^2 >= 1e-3, alpha_t = alpha + (1 - alpha) s^2, alpha_b = alpha),
// height-correlated Smith G2 and Schlick F with F0 = specular. Normals OpenGL (+Y up), anisotropy in the
// KHR_materials_anisotropy layout. Colour maps are sRGB-decoded; the output is clipped and sRGB-encoded,
// as server/export/previews.py does.
//
// A tileable result (one-shot: `tiled`) is repeated REPEAT x REPEAT times over the view, as a material
// is on a surface; the lighting geometry then spans the whole view. An optional confidence map (grey,
// white = trusted) can be shown as a tint over the texels that are a guess: those below the method's guess
// level, so that the tint covers the share its guess_fraction and its not_stationary warning speak of.

const VERT = `#version 300 es
in vec2 aPos;
out vec2 vUv;
void main() {
  vUv = vec2(aPos.x * 0.5 + 0.5, 0.5 - aPos.y * 0.5);  // u right, v down the image (row 0 at the top)
  gl_Position = vec4(aPos, 0.0, 1.0);
}`;

const FRAG = `#version 300 es
precision highp float;
in vec2 vUv;
out vec4 outColor;
uniform sampler2D uDiffuse, uSpecular, uRoughness, uNormal, uAnisotropy, uConfidence;
uniform bool uAnisotropic;
uniform vec2 uSize;       // size of the view in texels (W, H): the maps, times uRepeat for a tile
uniform float uFocal;     // focal length in texels
uniform float uRepeat;    // times the maps repeat across the view (1 for full maps)
uniform float uShowConfidence;  // 0: off, 1: tint the texels that are a guess
uniform float uGuessLevel;      // confidence below which a texel is a guess (the method's guess_level)
uniform vec3 uLight, uEye;
uniform float uIntensity, uExposure;
const float PI = 3.141592653589793;
const float ALPHA_MIN = 1e-3;
const float COS_EPS = 1e-8;

vec3 srgbToLinear(vec3 c) { return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(0.04045, c)); }
vec3 linearToSrgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}
float smithLambda(vec3 w, float at, float ab) {
  float tau = (at * at * w.x * w.x + ab * ab * w.y * w.y) / (w.z * w.z);
  return tau / (2.0 * (sqrt(1.0 + tau) + 1.0));
}

void main() {
  vec2 texel = vUv * uSize - 0.5;
  vec2 centre = (uSize - 1.0) * 0.5;
  vec3 p = vec3((texel.x - centre.x) / uFocal, (centre.y - texel.y) / uFocal, 0.0);

  vec2 uv = vUv * uRepeat;  // wraps (REPEAT) for a tile
  vec3 rho = srgbToLinear(texture(uDiffuse, uv).rgb);
  vec3 f0 = srgbToLinear(texture(uSpecular, uv).rgb);
  float rough = texture(uRoughness, uv).r;
  vec3 m = texture(uNormal, uv).rgb * 2.0 - 1.0;
  float mLen = length(m);
  vec3 n = mLen > 1e-12 ? m / mLen : vec3(0.0, 0.0, 1.0);

  float s = 0.0;
  vec3 t0;
  if (uAnisotropic) {
    vec4 a = texture(uAnisotropy, uv);
    vec2 d = a.rg * 2.0 - 1.0;
    float phi = atan(d.y, d.x);
    t0 = vec3(cos(phi), sin(phi), 0.0);
    s = a.b;
  } else {
    t0 = abs(n.x) > 0.9 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
  }
  vec3 u = t0 - dot(t0, n) * n;
  vec3 t = u / max(length(u), 1e-9);
  vec3 b = cross(n, t);

  float alpha = max(rough * rough, ALPHA_MIN);
  float at = max(alpha + (1.0 - alpha) * s * s, ALPHA_MIN);
  float ab = alpha;

  vec3 toLight = uLight - p;
  float r2 = dot(toLight, toLight);
  vec3 wi = toLight * inversesqrt(r2);
  vec3 wo = normalize(uEye - p);
  float ci = dot(n, wi);
  float co = dot(n, wo);
  vec3 radiance = vec3(0.0);
  if (wi.z > COS_EPS && wo.z > COS_EPS && ci > COS_EPS && co > COS_EPS) {
    vec3 h = normalize(wi + wo);
    vec3 hl = vec3(dot(h, t), dot(h, b), dot(h, n));
    vec3 il = vec3(dot(wi, t), dot(wi, b), ci);
    vec3 ol = vec3(dot(wo, t), dot(wo, b), co);
    float q = hl.x * hl.x / (at * at) + hl.y * hl.y / (ab * ab) + hl.z * hl.z;
    float D = 1.0 / (PI * at * ab * q * q);
    float G2 = 1.0 / (1.0 + smithLambda(il, at, ab) + smithLambda(ol, at, ab));
    float K = D * G2 / (4.0 * ci * co);
    float w5 = pow(1.0 - clamp(dot(wi, h), 0.0, 1.0), 5.0);
    vec3 F = f0 + (1.0 - f0) * w5;
    radiance = uIntensity / r2 * ci * (rho / PI + F * K);
  }
  vec3 shown = linearToSrgb(radiance * uExposure);
  float guess = uShowConfidence * (1.0 - step(uGuessLevel, texture(uConfidence, uv).r));
  outColor = vec4(mix(shown, vec3(1.0, 0.2, 0.6), 0.75 * guess), 1.0);
}`;

// The shader's sampler of each texture load() takes (the keys of its maps argument).
const SAMPLERS = { diffuse: "uDiffuse", specular: "uSpecular", roughness: "uRoughness", normal: "uNormal",
  anisotropy: "uAnisotropy", confidence: "uConfidence" };

function compile(gl, type, source) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(shader));
  return shader;
}

function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error("could not load " + url));
    img.src = url;
  });
}

export class Viewer {
  // canvas: the <canvas>. load() takes maps: {diffuse, specular, roughness, normal, anisotropy?,
  // confidence?} texture URLs (the `texture` URLs of the job's files, keyed by map; links.confidence); geometry: {width, height, focalPx} of the view in texels (for a tile:
  // the tile's size times `repeat`); repeat: how often the maps repeat across the view; guessLevel: the
  // confidence below which a texel is tinted as a guess (the manifest's method.confidence.guess_level, the
  // same level as the method's guess_fraction; without it there is no tint).
  constructor(canvas) {
    this.canvas = canvas;
    this.gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false });
    this.lightHeight = 0.6;
    this.exposure = 1;
    this.light = [0, 0, 1];
    this.frame = 0;
    this.showConfidence = false;
  }

  get supported() { return !!this.gl; }

  async load(maps, geometry, { repeat = 1, guessLevel = null } = {}) {
    const gl = this.gl;
    if (!gl) throw new Error("WebGL2 is not available");
    if (this.program) gl.deleteProgram(this.program);  // loading again (another result) replaces everything
    this.program = null;
    for (const tex of this.textures || []) gl.deleteTexture(tex);
    if (this.quad) gl.deleteBuffer(this.quad);
    this.textures = [];
    const program = gl.createProgram();
    gl.attachShader(program, compile(gl, gl.VERTEX_SHADER, VERT));
    gl.attachShader(program, compile(gl, gl.FRAGMENT_SHADER, FRAG));
    gl.bindAttribLocation(program, 0, "aPos");
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
    this.quad = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, this.quad);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);

    const names = Object.keys(SAMPLERS).filter((k) => maps[k]);
    const images = await Promise.all(names.map((k) => loadImage(maps[k])));
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);  // raw values: normals must not be colour-managed
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);                   // texture t = 0 is image row 0
    gl.useProgram(program);
    const wrap = repeat === 1 ? gl.CLAMP_TO_EDGE : gl.REPEAT;
    names.forEach((name, unit) => {
      const tex = gl.createTexture();
      this.textures.push(tex);
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, tex);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE, images[unit]);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, wrap);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, wrap);
      gl.uniform1i(gl.getUniformLocation(program, SAMPLERS[name]), unit);
    });
    gl.uniform1i(gl.getUniformLocation(program, "uAnisotropic"), maps.anisotropy ? 1 : 0);
    gl.uniform1f(gl.getUniformLocation(program, "uRepeat"), repeat);
    this.hasConfidence = !!maps.confidence && Number.isFinite(guessLevel);
    gl.uniform1f(gl.getUniformLocation(program, "uGuessLevel"), this.hasConfidence ? guessLevel : 0);
    this.uShowConfidence = gl.getUniformLocation(program, "uShowConfidence");
    this.size = [geometry.width, geometry.height];
    this.focal = geometry.focalPx;
    gl.uniform2f(gl.getUniformLocation(program, "uSize"), geometry.width, geometry.height);
    gl.uniform1f(gl.getUniformLocation(program, "uFocal"), geometry.focalPx);
    gl.uniform3f(gl.getUniformLocation(program, "uEye"), 0, 0, 1);
    this.uLight = gl.getUniformLocation(program, "uLight");
    this.uIntensity = gl.getUniformLocation(program, "uIntensity");
    this.uExposure = gl.getUniformLocation(program, "uExposure");

    const scale = Math.min(1, 1024 / Math.max(geometry.width, geometry.height));
    this.canvas.width = Math.round(geometry.width * scale);
    this.canvas.height = Math.round(geometry.height * scale);
    if (!this.bound) { this.bindPointer(); this.bound = true; }
    this.light = [0, 0, 1];
    this.program = program;
    this.draw();
  }

  // World position on the sample plane under a canvas point (client coordinates).
  planePoint(clientX, clientY) {
    const rect = this.canvas.getBoundingClientRect();
    const u = (clientX - rect.left) / rect.width;
    const v = (clientY - rect.top) / rect.height;
    const [w, h] = this.size;
    return [(u * w - 0.5 - (w - 1) / 2) / this.focal, ((h - 1) / 2 - (v * h - 0.5)) / this.focal];
  }

  bindPointer() {
    const move = (e) => {
      const [x, y] = this.planePoint(e.clientX, e.clientY);
      this.setLight([x, y, this.lightHeight]);
      e.preventDefault();
    };
    // The canvas lets vertical touch drags scroll the page (touch-action: pan-y in style.css): a tap or a
    // sideways drag moves the light, a vertical swipe scrolls (the browser then cancels the pointer).
    this.canvas.addEventListener("pointerdown", (e) => { this.canvas.setPointerCapture(e.pointerId); move(e); });
    this.canvas.addEventListener("pointermove", (e) => { if (e.buttons || e.pointerType === "touch") move(e); });
    const keys = { ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, 1], ArrowDown: [0, -1] };
    this.canvas.addEventListener("keydown", (e) => {
      const step = keys[e.key];
      if (!step) return;
      e.preventDefault();
      const reach = Math.max(...this.size) / (2 * this.focal);  // half the view, in plane units
      this.setLight([this.light[0] + 0.1 * reach * step[0], this.light[1] + 0.1 * reach * step[1], this.lightHeight]);
    });
  }

  // Show (true) or hide the confidence tint; no effect without a confidence map.
  setShowConfidence(on) {
    this.showConfidence = on && this.hasConfidence;
    this.requestDraw();
  }

  setLight(position) {
    this.light = position;
    this.requestDraw();
  }

  setExposure(stops) {
    this.exposure = Math.pow(2, stops);
    this.requestDraw();
  }

  requestDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => { this.pending = false; this.draw(); });
  }

  draw() {
    if (!this.program) return;  // nothing loaded yet
    const gl = this.gl;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.useProgram(this.program);
    gl.uniform3f(this.uLight, this.light[0], this.light[1], this.light[2]);
    // Keep the brightness under the light about that of the flash photo (I = 1 at height 1).
    gl.uniform1f(this.uIntensity, this.light[2] * this.light[2]);
    gl.uniform1f(this.uExposure, this.exposure);
    gl.uniform1f(this.uShowConfidence, this.showConfidence ? 1 : 0);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    this.frame += 1;
  }

  // RGBA bytes of the current image (row 0 at the bottom, as WebGL reads).
  pixels() {
    const gl = this.gl;
    const out = new Uint8Array(this.canvas.width * this.canvas.height * 4);
    gl.readPixels(0, 0, this.canvas.width, this.canvas.height, gl.RGBA, gl.UNSIGNED_BYTE, out);
    return out;
  }
}
