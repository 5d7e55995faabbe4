// The A/B flip viewer. The linear images come from data.js (float16 RGB, base64);
// exposure (2^EV) and the sRGB curve are applied here, per pixel, on a canvas —
// the same display transform as reports.metrics.display: clip to [0, 1], then sRGB.
(function () {
  "use strict";
  var D = window.LIGHTGAP_DATA;
  var canvas = document.getElementById("view");
  if (!D || !canvas) return;
  var W = D.width, H = D.height, N = W * H;

  var HALF = new Float32Array(65536);  // float16 → float32 for every bit pattern
  for (var h = 0; h < 65536; h++) {
    var s = (h & 0x8000) ? -1 : 1, e = (h >> 10) & 0x1f, f = h & 0x3ff;
    HALF[h] = e === 0 ? s * Math.pow(2, -14) * (f / 1024)
            : e === 31 ? (f ? NaN : s * Infinity)
            : s * Math.pow(2, e - 15) * (1 + f / 1024);
  }
  function bytes(b64) {
    var bin = atob(b64), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function linear(b64) {
    var u8 = bytes(b64), out = new Float32Array(N * 3);
    for (var i = 0; i < N * 3; i++) out[i] = HALF[u8[2 * i] | (u8[2 * i + 1] << 8)];
    return out;
  }
  var A = linear(D.local), B = linear(D.reference);
  // every image the page offers (the chain's, real OpenGL's): any two can be A and B
  var IMAGES = { local: { label: "local", b64: D.local }, reference: { label: "reference", b64: D.reference } };
  (D.images || []).forEach(function (m) { IMAGES[m.key] = m; });
  var CACHE = {};
  function image(key) { return CACHE[key] || (CACHE[key] = linear(IMAGES[key].b64)); }
  var names = { A: "local", B: "reference" };
  function pick(which, key) {
    if (!IMAGES[key]) return;
    names[which] = key;
    if (which === "A") A = image(key); else B = image(key);
    var sel = document.getElementById("pick" + which);
    if (sel) sel.value = key;
  }
  window.lightgapPick = function (a, b) {  // the chain's "open in the viewer" links
    pick("A", a); pick("B", b); show("local");
    canvas.scrollIntoView({ behavior: "smooth", block: "center" });
  };
  var FLIP = D.flip ? bytes(D.flip) : null;

  var SRGB = new Uint8Array(4097);  // the sRGB curve on [0, 1], 4096 steps
  for (var i = 0; i <= 4096; i++) {
    var x = i / 4096;
    SRGB[i] = Math.round(255 * (x <= 0.0031308 ? 12.92 * x : 1.055 * Math.pow(x, 1 / 2.4) - 0.055));
  }
  function enc(v) { return v <= 0 || v !== v ? 0 : v >= 1 ? 255 : SRGB[Math.round(v * 4096)]; }
  // magma-like ramp for scalar maps (0 … 1)
  var RAMP = [[0, 0, 4], [59, 15, 112], [140, 41, 129], [222, 73, 104], [254, 159, 109], [252, 253, 191]];
  function ramp(t) {
    t = Math.max(0, Math.min(1, t)) * (RAMP.length - 1);
    var k = Math.min(RAMP.length - 2, Math.floor(t)), u = t - k, a = RAMP[k], b = RAMP[k + 1];
    return [a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u, a[2] + (b[2] - a[2]) * u];
  }

  // small renders are shown enlarged (pixelated), large ones fit the card
  canvas.style.width = Math.min(640, Math.max(W, 480)) + "px";
  var ctx = canvas.getContext("2d");
  var img = ctx.createImageData(W, H);
  var state = { show: "local", diff: "abs", ev: 0 };
  var slider = document.getElementById("exposure"), evOut = document.getElementById("exposure-value");
  var mode = document.getElementById("diffmode"), label = document.getElementById("showing");
  var buttons = document.querySelectorAll("#show button");

  function draw() {
    var px = img.data, g = Math.pow(2, state.ev), i, j, p;
    if (state.show === "diff") {
      for (i = 0; i < N; i++) {
        j = 3 * i; p = 4 * i;
        if (state.diff === "abs") {
          px[p] = enc(Math.abs(A[j] - B[j]) * g); px[p + 1] = enc(Math.abs(A[j + 1] - B[j + 1]) * g);
          px[p + 2] = enc(Math.abs(A[j + 2] - B[j + 2]) * g);
        } else {
          var t;
          if (state.diff === "rel") {
            t = (Math.abs(A[j] - B[j]) / (Math.abs(B[j]) + 0.01) + Math.abs(A[j + 1] - B[j + 1]) / (Math.abs(B[j + 1]) + 0.01)
               + Math.abs(A[j + 2] - B[j + 2]) / (Math.abs(B[j + 2]) + 0.01)) / 3 * g;
          } else {
            t = FLIP ? FLIP[i] / 255 : 0;
          }
          var c = ramp(t); px[p] = c[0]; px[p + 1] = c[1]; px[p + 2] = c[2];
        }
        px[p + 3] = 255;
      }
    } else {
      var S = state.show === "local" ? A : B;
      for (i = 0; i < N; i++) {
        j = 3 * i; p = 4 * i;
        px[p] = enc(S[j] * g); px[p + 1] = enc(S[j + 1] * g); px[p + 2] = enc(S[j + 2] * g); px[p + 3] = 255;
      }
    }
    ctx.putImageData(img, 0, 0);
    var shown = { local: "A · " + IMAGES[names.A].label, reference: "B · " + IMAGES[names.B].label,
                  diff: "difference · " + mode.options[mode.selectedIndex].text };
    label.textContent = shown[state.show] + (state.show === "diff" && state.diff === "flip" ? "" :
                        "  " + (state.ev >= 0 ? "+" : "") + state.ev.toFixed(2) + " EV");
    buttons.forEach(function (b) { b.classList.toggle("on", b.getAttribute("data-show") === state.show); });
    canvas.setAttribute("data-showing", state.show);
  }
  function show(what) { state.show = what; draw(); }
  function swap() { show(state.show === "local" ? "reference" : "local"); }

  buttons.forEach(function (b) { b.addEventListener("click", function () { show(b.getAttribute("data-show")); }); });
  ["A", "B"].forEach(function (which) {
    var sel = document.getElementById("pick" + which);
    if (!sel) return;
    Object.keys(IMAGES).forEach(function (key) {
      var o = document.createElement("option");
      o.value = key; o.textContent = IMAGES[key].label; sel.appendChild(o);
    });
    sel.value = names[which];
    sel.addEventListener("change", function () { pick(which, sel.value); show(which === "A" ? "local" : "reference"); });
  });
  canvas.addEventListener("click", swap);
  mode.addEventListener("change", function () { state.diff = mode.value; show("diff"); });
  slider.addEventListener("input", function () {
    state.ev = parseFloat(slider.value);
    evOut.textContent = (state.ev >= 0 ? "+" : "") + state.ev.toFixed(2) + " EV";
    draw();
  });
  document.addEventListener("keydown", function (ev) {
    if (ev.target && (ev.target.tagName === "INPUT" || ev.target.tagName === "SELECT") && ev.key !== " ") return;
    if (ev.key === " ") { ev.preventDefault(); swap(); }
    else if (ev.key === "a" || ev.key === "A") show("local");
    else if (ev.key === "b" || ev.key === "B") show("reference");
    else if (ev.key === "d" || ev.key === "D") show("diff");
    else if (ev.key === "+" || ev.key === "=") { slider.value = state.ev + 0.5; slider.dispatchEvent(new Event("input")); }
    else if (ev.key === "-") { slider.value = state.ev - 0.5; slider.dispatchEvent(new Event("input")); }
  });
  var readout = document.getElementById("readout");
  canvas.addEventListener("mousemove", function (ev) {
    var r = canvas.getBoundingClientRect();
    var x = Math.floor((ev.clientX - r.left) / r.width * W), y = Math.floor((ev.clientY - r.top) / r.height * H);
    if (x < 0 || y < 0 || x >= W || y >= H) return;
    var j = 3 * (y * W + x);
    function f(S) { return S[j].toFixed(4) + " " + S[j + 1].toFixed(4) + " " + S[j + 2].toFixed(4); }
    readout.textContent = "(" + x + ", " + y + ")  A " + f(A) + "   B " + f(B) +
      (FLIP ? "   FLIP " + (FLIP[y * W + x] / 255).toFixed(3) : "");
  });
  draw();
})();
