// radiosity viewer: a small WebGL2 program that shows one glTF model, lit
// already (radiance per vertex), without lighting it again.
//
// It fetches /model.glb (a GLB container, or glTF JSON with embedded data:
// buffers), reads its node hierarchy and triangle primitives itself, and
// draws each vertex's linear colour through exposure and sRGB encoding.
// Colour source per primitive, first found: a texture (TEXCOORD_0 and the
// material's baseColorTexture, see loadLightmap) times the _IRRADIANCE
// attribute (an albedo texture: radiosity's export of textured surfaces) or
// times COLOR_0 (a lightmap), else the _RADIANCE attribute
// that `radiosity` exports (unclipped linear radiance), else COLOR_0 (times the
// material's baseColorFactor), else the baseColorFactor alone.
//
// Test hooks: after the first frame, window.viewerReady = true and
// document.title = "radiosity viewer: ready"; window.viewerSetView(azimuthDeg,
// elevationDeg, distanceFactor) places the camera (see setView); on failure
// window.viewerError holds the message and the title ends in "error".
//
// Light groups (`radiosity relight RESULT --export OUT.glb`): asset.extras.radiosity
// .light_groups lists each group's name and its vertex attribute (_RADIANCE_<k>, the
// group's radiance at strength 1); the panel gets a strength slider per group, and the
// displayed radiance is the sum of the groups' attributes times their strengths, mixed
// live in the vertex shader (up to SHADER_GROUPS groups, each its own vertex attribute;
// more are mixed per vertex on the CPU and uploaded to the colour buffer: mixGroups).
// Hooks: window.viewerSetGroup(index, strength) sets a slider, the page's ?strengths=S0,S1,...
// sets them all at load; viewerInfo.groups names them.
//
// Lightmaps (`radiosity render --lightmap`): the textures are decoded before
// the primitives are uploaded (loadTextures), and a primitive with TEXCOORD_0
// and a baseColorTexture is drawn from it (loadLightmap, the shader's uLightmap).
"use strict";

(() => {
  const MODEL_URL = "model.glb";
  const FOV_Y = 40 * Math.PI / 180;
  const BACKGROUND = [0.149, 0.153, 0.173];      // #26272c, as the page
  const COMPONENTS = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4, MAT2: 4, MAT3: 9, MAT4: 16 };
  const COMPONENT_BYTES = { 5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4 };
  const ATTR_POSITION = 0, ATTR_COLOR = 1, ATTR_TEXCOORD = 2;   // TEXCOORD_0: lightmaps
  const ATTR_GROUP = 3;                       // light group k's radiance: attribute 3 + k
  const SHADER_GROUPS = 8;                    // groups mixed in the shader (11 of 16 attributes)
  const GROUP_MAX = 4;                                           // a group slider's top

  const canvas = document.getElementById("view");
  const statusEl = document.getElementById("status");
  const exposureInput = document.getElementById("exposure");
  const exposureOut = document.getElementById("exposure-value");
  if (new URLSearchParams(location.search).get("ui") === "0") document.body.classList.add("noui");

  window.viewerReady = false;

  function setStatus(text) { statusEl.textContent = text; }

  function fail(message) {
    window.viewerError = message;
    statusEl.classList.add("error");
    setStatus(message);
    document.title = "radiosity viewer: error";
    console.error(message);
  }

  // ---------------------------------------------------------------- glTF ---

  function base64Bytes(text) {
    const bin = atob(text);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  function decodeDataUri(uri, label) {
    const comma = uri.indexOf(",");
    if (comma < 0 || !uri.slice(0, comma).endsWith(";base64")) {
      throw new Error(`${label}: only base64 data: URIs are supported`);
    }
    return base64Bytes(uri.slice(comma + 1));
  }

  // -> { json, buffers: [Uint8Array] }
  function parseModel(arrayBuffer) {
    const bytes = new Uint8Array(arrayBuffer);
    const dv = new DataView(arrayBuffer);
    let json, bin = null;
    if (bytes.length >= 12 && dv.getUint32(0, true) === 0x46546C67) {      // "glTF"
      const version = dv.getUint32(4, true);
      if (version !== 2) throw new Error(`GLB version ${version} is not supported (only 2)`);
      const length = Math.min(dv.getUint32(8, true), bytes.length);
      let pos = 12;
      while (pos + 8 <= length) {
        const size = dv.getUint32(pos, true), kind = dv.getUint32(pos + 4, true);
        if (pos + 8 + size > length) throw new Error("GLB chunk runs past the end of the file");
        const chunk = bytes.subarray(pos + 8, pos + 8 + size);
        if (kind === 0x4E4F534A && json === undefined) {
          json = JSON.parse(new TextDecoder().decode(chunk));
        } else if (kind === 0x004E4942 && bin === null) {
          bin = chunk;
        }
        pos += 8 + size;
      }
      if (json === undefined) throw new Error("GLB file has no JSON chunk");
    } else {
      json = JSON.parse(new TextDecoder().decode(bytes));
    }
    const buffers = (json.buffers || []).map((buf, i) => {
      let data;
      if (buf.uri === undefined) {
        if (i !== 0 || bin === null) throw new Error(`buffers[${i}] has no data`);
        data = bin;
      } else if (buf.uri.startsWith("data:")) {
        data = decodeDataUri(buf.uri, `buffers[${i}]`);
      } else {
        throw new Error(`buffers[${i}] is the external file '${buf.uri}': the viewer ` +
                        "reads only .glb files or .gltf files with embedded buffers");
      }
      if (data.length < buf.byteLength) throw new Error(`buffers[${i}] is truncated`);
      return data;
    });
    return { json, buffers };
  }

  function componentReader(dv, type, normalized) {
    switch (type) {
      case 5126: return (o) => dv.getFloat32(o, true);
      case 5125: return (o) => dv.getUint32(o, true);
      case 5123: return normalized ? (o) => dv.getUint16(o, true) / 65535 : (o) => dv.getUint16(o, true);
      case 5122: return normalized ? (o) => Math.max(dv.getInt16(o, true) / 32767, -1) : (o) => dv.getInt16(o, true);
      case 5121: return normalized ? (o) => dv.getUint8(o) / 255 : (o) => dv.getUint8(o);
      case 5120: return normalized ? (o) => Math.max(dv.getInt8(o) / 127, -1) : (o) => dv.getInt8(o);
      default: throw new Error(`unknown accessor component type ${type}`);
    }
  }

  // Read `count` elements of `size` components from a bufferView into `out`.
  function readElements(model, viewIndex, byteOffset, type, size, count, normalized, out, stride0) {
    const view = model.json.bufferViews[viewIndex];
    if (!view) throw new Error(`bufferViews[${viewIndex}] does not exist`);
    const buf = model.buffers[view.buffer];
    const dv = new DataView(buf.buffer, buf.byteOffset + (view.byteOffset || 0), view.byteLength);
    const bytes = COMPONENT_BYTES[type];
    const stride = stride0 || view.byteStride || size * bytes;
    if (count > 0 && byteOffset + (count - 1) * stride + size * bytes > view.byteLength) {
      throw new Error(`an accessor runs past the end of bufferViews[${viewIndex}]`);
    }
    const get = componentReader(dv, type, normalized);
    for (let i = 0; i < count; i++) {
      const base = byteOffset + i * stride;
      for (let c = 0; c < size; c++) out[i * size + c] = get(base + c * bytes);
    }
  }

  // Accessor -> { data: Float32Array | Uint32Array, size, count }
  function readAccessor(model, index, ArrayType = Float32Array) {
    const acc = (model.json.accessors || [])[index];
    if (!acc) throw new Error(`accessors[${index}] does not exist`);
    const size = COMPONENTS[acc.type];
    const out = new ArrayType(acc.count * size);
    if (acc.bufferView !== undefined) {
      readElements(model, acc.bufferView, acc.byteOffset || 0, acc.componentType, size,
                   acc.count, !!acc.normalized, out);
    }
    if (acc.sparse) {
      const sp = acc.sparse;
      const idx = new Uint32Array(sp.count);
      readElements(model, sp.indices.bufferView, sp.indices.byteOffset || 0,
                   sp.indices.componentType, 1, sp.count, false, idx);
      const vals = new ArrayType(sp.count * size);
      readElements(model, sp.values.bufferView, sp.values.byteOffset || 0, acc.componentType,
                   size, sp.count, !!acc.normalized, vals, size * COMPONENT_BYTES[acc.componentType]);
      for (let k = 0; k < sp.count; k++) {
        for (let c = 0; c < size; c++) out[idx[k] * size + c] = vals[k * size + c];
      }
    }
    return { data: out, size, count: acc.count };
  }

  // Triangle-list indices for modes 4, 5, 6; null for points and lines.
  function triangleIndices(model, prim, nVertices) {
    const mode = prim.mode === undefined ? 4 : prim.mode;
    let idx;
    if (prim.indices !== undefined) idx = readAccessor(model, prim.indices, Uint32Array).data;
    else idx = Uint32Array.from({ length: nVertices }, (_, i) => i);
    if (mode === 4) return idx.subarray(0, idx.length - (idx.length % 3));
    if (mode !== 5 && mode !== 6) return null;
    const n = Math.max(idx.length - 2, 0);
    const out = new Uint32Array(3 * n);
    for (let i = 0; i < n; i++) {
      if (mode === 5) {          // strip: every other triangle flipped back
        const odd = i % 2;
        out.set([idx[i], idx[i + 1 + odd], idx[i + 2 - odd]], 3 * i);
      } else {                   // fan
        out.set([idx[0], idx[i + 1], idx[i + 2]], 3 * i);
      }
    }
    return out;
  }

  // --------------------------------------------------------------- maths ---
  // 4x4 matrices are column-major Float32Arrays / arrays of 16, as glTF's.

  function identity() { return [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]; }

  function multiply(a, b) {
    const out = new Array(16);
    for (let c = 0; c < 4; c++) {
      for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        out[c * 4 + r] = s;
      }
    }
    return out;
  }

  function nodeMatrix(node) {
    if (node.matrix) return node.matrix.slice();
    const [tx, ty, tz] = node.translation || [0, 0, 0];
    const [x, y, z, w] = node.rotation || [0, 0, 0, 1];
    const [sx, sy, sz] = node.scale || [1, 1, 1];
    return [
      (1 - 2 * (y * y + z * z)) * sx, 2 * (x * y + z * w) * sx, 2 * (x * z - y * w) * sx, 0,
      2 * (x * y - z * w) * sy, (1 - 2 * (x * x + z * z)) * sy, 2 * (y * z + x * w) * sy, 0,
      2 * (x * z + y * w) * sz, 2 * (y * z - x * w) * sz, (1 - 2 * (x * x + y * y)) * sz, 0,
      tx, ty, tz, 1,
    ];
  }

  function determinant3(m) {
    return m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) +
           m[8] * (m[1] * m[6] - m[5] * m[2]);
  }

  function transformPoint(m, x, y, z) {
    return [m[0] * x + m[4] * y + m[8] * z + m[12],
            m[1] * x + m[5] * y + m[9] * z + m[13],
            m[2] * x + m[6] * y + m[10] * z + m[14]];
  }

  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                           a[0] * b[1] - a[1] * b[0]];
  const normalize = (a) => { const l = Math.hypot(...a) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };

  function lookAt(eye, target, up) {
    const f = normalize(sub(target, eye));
    const r = normalize(cross(f, up));
    const u = cross(r, f);
    return [r[0], u[0], -f[0], 0, r[1], u[1], -f[1], 0, r[2], u[2], -f[2], 0,
            -dot(r, eye), -dot(u, eye), dot(f, eye), 1];
  }

  function perspective(fovY, aspect, near, far) {
    const t = 1 / Math.tan(fovY / 2);
    return [t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (far + near) / (near - far), -1,
            0, 0, 2 * far * near / (near - far), 0];
  }

  // ---------------------------------------------------------------- WebGL ---

  const VERTEX_SHADER = `#version 300 es
    layout(location = 0) in vec3 aPosition;
    layout(location = 1) in vec3 aColor;
    layout(location = 2) in vec2 aTexcoord;
    layout(location = 3) in vec3 aGroup0;
    layout(location = 4) in vec3 aGroup1;
    layout(location = 5) in vec3 aGroup2;
    layout(location = 6) in vec3 aGroup3;
    layout(location = 7) in vec3 aGroup4;
    layout(location = 8) in vec3 aGroup5;
    layout(location = 9) in vec3 aGroup6;
    layout(location = 10) in vec3 aGroup7;
    uniform mat4 uModel, uView, uProjection;
    uniform int uGroups;             // light groups mixed here (0: aColor as it is)
    uniform vec3 uStrength[8];       // each group's strength per channel
    out vec3 vColor;
    out vec2 vTexcoord;
    void main() {
      if (uGroups > 0) {
        // unused groups' attributes are disabled: they read 0
        vColor = uStrength[0] * aGroup0 + uStrength[1] * aGroup1 + uStrength[2] * aGroup2
          + uStrength[3] * aGroup3 + uStrength[4] * aGroup4 + uStrength[5] * aGroup5
          + uStrength[6] * aGroup6 + uStrength[7] * aGroup7;
      } else {
        vColor = aColor;
      }
      vTexcoord = aTexcoord;
      gl_Position = uProjection * uView * uModel * vec4(aPosition, 1.0);
    }`;

  const FRAGMENT_SHADER = `#version 300 es
    precision highp float;
    in vec3 vColor;
    in vec2 vTexcoord;
    uniform float uScale;            // 2^EV, times the file's own exposure undone
    uniform bool uUseLightmap;       // lightmap hook: loadLightmap()
    uniform sampler2D uLightmap;     // linear radiance (sRGB textures decode on sampling)
    out vec4 fragColor;
    vec3 linearToSrgb(vec3 c) {
      c = clamp(c, 0.0, 1.0);
      return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
    }
    void main() {
      vec3 radiance = uUseLightmap ? vColor * texture(uLightmap, vTexcoord).rgb : vColor;
      fragColor = vec4(linearToSrgb(radiance * uScale), 1.0);
    }`;

  const gl = canvas.getContext("webgl2", { antialias: true, preserveDrawingBuffer: true });

  function compile(type, source) {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
      throw new Error("shader: " + gl.getShaderInfoLog(shader));
    }
    return shader;
  }

  function makeProgram() {
    const program = gl.createProgram();
    gl.attachShader(program, compile(gl.VERTEX_SHADER, VERTEX_SHADER));
    gl.attachShader(program, compile(gl.FRAGMENT_SHADER, FRAGMENT_SHADER));
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
      throw new Error("shader link: " + gl.getProgramInfoLog(program));
    }
    const u = {};
    for (const name of ["uModel", "uView", "uProjection", "uScale", "uUseLightmap", "uLightmap",
                        "uGroups", "uStrength"]) {
      u[name] = gl.getUniformLocation(program, name);
    }
    return { program, u };
  }

  // ------------------------------------------------------------ textures ---

  // The bytes and MIME type of images[index]: a bufferView or a data: URI.
  function imageBytes(model, index) {
    const image = (model.json.images || [])[index];
    if (!image) throw new Error(`images[${index}] does not exist`);
    if (image.bufferView !== undefined) {
      const view = (model.json.bufferViews || [])[image.bufferView];
      if (!view) throw new Error(`bufferViews[${image.bufferView}] does not exist`);
      const buf = model.buffers[view.buffer];
      if (!buf) throw new Error(`buffers[${view.buffer}] does not exist`);
      const start = view.byteOffset || 0;
      if (start + view.byteLength > buf.length) throw new Error(`images[${index}] runs past its buffer`);
      return { bytes: buf.subarray(start, start + view.byteLength), mimeType: image.mimeType || "image/png" };
    }
    if (image.uri !== undefined && image.uri.startsWith("data:")) {
      const mimeType = image.uri.slice(5, image.uri.indexOf(";")) || image.mimeType || "image/png";
      return { bytes: decodeDataUri(image.uri, `images[${index}]`), mimeType };
    }
    throw new Error(`images[${index}] is an external file: the viewer reads only embedded images`);
  }

  const MIPMAP_FILTERS = new Set([9984, 9985, 9986, 9987]);

  // textures[index] -> WebGLTexture (SRGB8_ALPHA8: sampling decodes sRGB to linear).
  async function loadTexture(model, index) {
    const tex = (model.json.textures || [])[index];
    if (!tex || tex.source === undefined) throw new Error(`textures[${index}] has no image`);
    const { bytes, mimeType } = imageBytes(model, tex.source);
    const bitmap = await createImageBitmap(new Blob([bytes], { type: mimeType }), {
      imageOrientation: "none", premultiplyAlpha: "none", colorSpaceConversion: "none",
    });
    const sampler = tex.sampler !== undefined ? (model.json.samplers || [])[tex.sampler] || {} : {};
    const minFilter = sampler.minFilter || gl.LINEAR;      // no mipmaps unless asked for
    const texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);        // glTF: UV (0, 0) is the first row
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, gl.RGBA, gl.UNSIGNED_BYTE, bitmap);
    if (bitmap.close) bitmap.close();
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, sampler.magFilter || gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, minFilter);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, sampler.wrapS || gl.REPEAT);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, sampler.wrapT || gl.REPEAT);
    if (MIPMAP_FILTERS.has(minFilter)) gl.generateMipmap(gl.TEXTURE_2D);
    gl.bindTexture(gl.TEXTURE_2D, null);
    return texture;
  }

  // Decode every texture a material uses as baseColorTexture into
  // model.textures[index]; one that fails is null (the primitive then falls
  // back to its vertex colours) and its message lands in model.textureErrors.
  async function loadTextures(model) {
    model.textures = [];
    model.textureErrors = [];
    const wanted = new Set();
    for (const m of model.json.materials || []) {
      const t = ((m || {}).pbrMetallicRoughness || {}).baseColorTexture;
      if (t && t.index !== undefined) wanted.add(t.index);
    }
    for (const index of wanted) {
      try {
        model.textures[index] = await loadTexture(model, index);
      } catch (err) {
        model.textures[index] = null;
        const message = `textures[${index}]: ${err && err.message ? err.message : err}`;
        model.textureErrors.push(message);
        console.warn(message);
      }
    }
  }

  // Lightmap of a primitive with TEXCOORD_0 whose material has a
  // baseColorTexture on texCoord 0: { texture } to have the fragment shader
  // multiply the vertex colour (white, or COLOR_0, times baseColorFactor) by
  // the texture; the caller uploads TEXCOORD_0 to attribute 2 (ATTR_TEXCOORD).
  // null: no lightmap (none, another texCoord, or the image did not decode).
  function loadLightmap(model, prim, material) {
    const info = (material.pbrMetallicRoughness || {}).baseColorTexture;
    if (!info || info.index === undefined || (info.texCoord || 0) !== 0) return null;
    const texture = (model.textures || [])[info.index];
    return texture ? { texture } : null;
  }

  function uploadPrimitive(model, prim, fileExposure, groups) {
    const attrs = prim.attributes || {};
    if (attrs.POSITION === undefined) return null;
    const pos = readAccessor(model, attrs.POSITION);
    if (pos.size !== 3) throw new Error("POSITION must be VEC3");
    const indices = triangleIndices(model, prim, pos.count);
    if (indices === null || indices.length === 0) return null;
    for (const i of indices) if (i >= pos.count) throw new Error("vertex index out of range");

    const material = prim.material !== undefined ? (model.json.materials || [])[prim.material] || {} : {};
    const pbr = material.pbrMetallicRoughness || {};
    const base = pbr.baseColorFactor || [1, 1, 1, 1];
    let lightmap = null, texcoords = null;
    if (attrs.TEXCOORD_0 !== undefined) {
      lightmap = loadLightmap(model, prim, material);
      if (lightmap) {
        const t = readAccessor(model, attrs.TEXCOORD_0);
        if (t.size !== 2 || t.count !== pos.count) throw new Error("TEXCOORD_0 must be VEC2, one per vertex");
        texcoords = t.data;
      }
    }
    // colour: albedo texture x _IRRADIANCE (HDR) > lightmap (x COLOR_0) x baseColorFactor
    //         > _RADIANCE (HDR)
    //         > COLOR_0 x baseColorFactor > baseColorFactor
    let colors, source, exposureOffset = 0, groupColors = null;
    if (lightmap && attrs._IRRADIANCE !== undefined) {
      // an albedo texture (radiosity's textured export): texture x irradiance term,
      // unclipped, times the scale the texture was divided by; no exposure in either
      const scale = (((material.extras || {}).radiosity || {}).albedo_scale) || 1;
      colors = Float32Array.from(toVec3(readAccessor(model, attrs._IRRADIANCE)));
      for (let i = 0; i < colors.length; i++) colors[i] *= scale * base[i % 3];
      source = "albedo x _IRRADIANCE";
    } else if (lightmap) {
      colors = new Float32Array(pos.count * 3);
      if (attrs.COLOR_0 !== undefined) colors.set(toVec3(readAccessor(model, attrs.COLOR_0)));
      else colors.fill(1);
      for (let i = 0; i < colors.length; i++) colors[i] *= base[i % 3];
      source = "lightmap";
      exposureOffset = fileExposure;      // COLOR_0 or the texture carries the file's exposure
    } else if (attrs._RADIANCE !== undefined) {
      const a = readAccessor(model, attrs._RADIANCE);
      colors = Float32Array.from(toVec3(a));
      source = "_RADIANCE";
      if (groups.length && groups.every((g) => attrs[g.attribute] !== undefined)) {
        groupColors = groups.map((g) => {
          const acc = readAccessor(model, attrs[g.attribute]);
          if (acc.count !== pos.count) throw new Error(`${g.attribute} must have one value per vertex`);
          return toVec3(acc);
        });
        source = "light groups";
      }
    } else if (attrs.COLOR_0 !== undefined) {
      const a = readAccessor(model, attrs.COLOR_0);
      colors = toVec3(a);
      for (let i = 0; i < colors.length; i++) colors[i] *= base[i % 3];
      source = "COLOR_0";
      exposureOffset = fileExposure;      // COLOR_0 already carries the file's exposure
    } else {
      colors = new Float32Array(pos.count * 3);
      for (let i = 0; i < colors.length; i++) colors[i] = base[i % 3];
      source = "baseColorFactor";
    }

    const vao = gl.createVertexArray();
    gl.bindVertexArray(vao);
    const attribute = (location, data, size) => {
      const buffer = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
      gl.enableVertexAttribArray(location);
      gl.vertexAttribPointer(location, size, gl.FLOAT, false, 0, 0);
      return buffer;
    };
    attribute(ATTR_POSITION, pos.data, 3);
    const colorBuffer = attribute(ATTR_COLOR, colors, 3);
    if (lightmap) attribute(ATTR_TEXCOORD, texcoords, 2);
    // few enough groups: each its own attribute, mixed in the shader by the sliders' uniforms
    const shaderGroups = !!groupColors && groupColors.length <= SHADER_GROUPS;
    if (shaderGroups) groupColors.forEach((values, k) => attribute(ATTR_GROUP + k, values, 3));
    const ebo = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ebo);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, indices, gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    return { vao, count: indices.length, positions: pos.data, source, exposureOffset,
             doubleSided: !!material.doubleSided, lightmap, colors, colorBuffer, groupColors,
             shaderGroups };
  }

  function toVec3(acc) {
    if (acc.size === 3) return acc.data instanceof Float32Array ? acc.data : Float32Array.from(acc.data);
    const out = new Float32Array(acc.count * 3);
    for (let i = 0; i < acc.count; i++) {
      for (let c = 0; c < 3; c++) out[3 * i + c] = acc.data[acc.size * i + c];
    }
    return out;
  }

  // Flatten the default scene into draws { prim, model (matrix), mirrored }.
  function buildDraws(model) {
    const json = model.json;
    const nodes = json.nodes || [];
    let roots;
    if (json.scenes && json.scenes.length) {
      roots = (json.scenes[json.scene || 0] || {}).nodes || [];
    } else {
      const children = new Set();
      nodes.forEach((n) => (n.children || []).forEach((c) => children.add(c)));
      roots = nodes.map((_, i) => i).filter((i) => !children.has(i));
    }
    const asset = json.asset || {};
    const extras = (asset.extras && asset.extras.radiosity) || {};
    const fileExposure = Number.isFinite(extras.exposure) ? extras.exposure : 0;
    const groups = (Array.isArray(extras.light_groups) ? extras.light_groups : [])
      .filter((g) => g && typeof g.attribute === "string" && g.attribute.startsWith("_"))
      .map((g) => ({ name: String(g.name || g.attribute), attribute: g.attribute,
                     strength: Array.isArray(g.strength) && g.strength.length === 3 &&
                       g.strength.every(Number.isFinite) ? g.strength.slice() : [1, 1, 1] }));
    const cache = new Map();
    const draws = [];
    const stack = roots.map((i) => [i, identity(), 0]);
    while (stack.length) {
      const [index, parent, depth] = stack.pop();
      const node = nodes[index];
      if (!node || depth > 64) continue;
      const world = multiply(parent, nodeMatrix(node));
      for (const c of node.children || []) stack.push([c, world, depth + 1]);
      if (node.mesh === undefined) continue;
      const mesh = (json.meshes || [])[node.mesh];
      if (!mesh) continue;
      (mesh.primitives || []).forEach((prim, k) => {
        const key = `${node.mesh}/${k}`;
        if (!cache.has(key)) cache.set(key, uploadPrimitive(model, prim, fileExposure, groups));
        const p = cache.get(key);
        if (p) draws.push({ prim: p, model: new Float32Array(world), mirrored: determinant3(world) < 0 });
      });
    }
    return { draws, fileExposure, groups: draws.some((d) => d.prim.groupColors) ? groups : [] };
  }

  // The displayed radiance of each primitive with light groups: sum_k s_k x _RADIANCE_k
  // (in the shader: draw() sets uStrength; here only for more than SHADER_GROUPS groups).
  function mixGroups() {
    const strengths = state.groups.map((g) => g.strength);
    const done = new Set();
    for (const d of state.draws) {
      const p = d.prim;
      if (!p.groupColors || p.shaderGroups || done.has(p)) continue;
      done.add(p);
      p.colors.fill(0);
      p.groupColors.forEach((values, k) => {
        const s = strengths[k];
        for (let i = 0; i < values.length; i++) p.colors[i] += s[i % 3] * values[i];
      });
      gl.bindBuffer(gl.ARRAY_BUFFER, p.colorBuffer);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, p.colors);
    }
    requestFrame();
  }

  function setGroup(index, strength) {
    const g = state.groups[index];
    if (!g || !Number.isFinite(strength)) return;
    const v = Math.max(0, Math.min(GROUP_MAX, strength));
    g.strength = [v, v, v];
    g.input.value = String(v);
    g.output.textContent = v.toFixed(2);
    mixGroups();
  }

  // One slider per light group, under the exposure slider; ?strengths=S0,S1,... sets them.
  function groupSliders(groups) {
    const panel = document.getElementById("panel");
    const help = document.getElementById("help");
    const asked = (new URLSearchParams(location.search).get("strengths") || "")
      .split(",").filter((t) => t !== "").map(Number);
    groups.forEach((g, k) => {
      if (Number.isFinite(asked[k]) && asked[k] >= 0) {
        const v = Math.min(GROUP_MAX, asked[k]);
        g.strength = [v, v, v];
      }
      const label = document.createElement("label");
      label.title = `strength of light group ${g.name} (1: as solved)`;
      const name = document.createElement("span");
      name.textContent = g.name;
      const input = document.createElement("input");
      Object.assign(input, { type: "range", min: "0", max: String(GROUP_MAX), step: "0.05" });
      const start = (g.strength[0] + g.strength[1] + g.strength[2]) / 3;
      input.value = String(start);
      const output = document.createElement("output");
      output.textContent = start.toFixed(2);
      label.append(name, input, output);
      panel.insertBefore(label, help);
      Object.assign(g, { input, output });
      input.addEventListener("input", () => setGroup(k, Number(input.value)));
    });
  }

  function bounds(draws) {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    for (const d of draws) {
      const p = d.prim.positions;
      for (let i = 0; i < p.length; i += 3) {
        const q = transformPoint(d.model, p[i], p[i + 1], p[i + 2]);
        for (let c = 0; c < 3; c++) { lo[c] = Math.min(lo[c], q[c]); hi[c] = Math.max(hi[c], q[c]); }
      }
    }
    const center = [0, 1, 2].map((c) => 0.5 * (lo[c] + hi[c]));
    const radius = Math.max(0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]), 1e-9);
    return { lo, hi, center, radius };
  }

  // ----------------------------------------------------- camera and input ---

  const state = {
    draws: [], box: null, programInfo: null,
    azimuth: 0, elevation: 0, distance: 1, target: [0, 0, 0],
    ev: 0, fileExposure: 0, framePending: false, groups: [],
  };

  function fitDistance() {
    const aspect = canvas.width / Math.max(canvas.height, 1);
    const fovX = 2 * Math.atan(Math.tan(FOV_Y / 2) * aspect);
    return state.box.radius / Math.sin(Math.min(FOV_Y, fovX) / 2);
  }

  function eye() {
    const a = state.azimuth * Math.PI / 180, e = state.elevation * Math.PI / 180;
    const d = state.distance;
    return [state.target[0] + d * Math.sin(a) * Math.cos(e),
            state.target[1] + d * Math.sin(e),
            state.target[2] - d * Math.cos(a) * Math.cos(e)];
  }

  // The camera orbits `target` (the model's centre unless panned) at
  // `distanceFactor` times the distance at which the bounding sphere fits the
  // view. Azimuth 0, elevation 0 is on the -z side looking toward +z, +y up;
  // azimuth 90 is on the +x side; elevation 90 is above.
  function setView(azimuthDeg, elevationDeg, distanceFactor) {
    state.azimuth = azimuthDeg;
    state.elevation = Math.max(-89.9, Math.min(89.9, elevationDeg));
    state.distance = fitDistance() * (distanceFactor > 0 ? distanceFactor : 1);
    state.target = state.box.center.slice();
    requestFrame();
  }

  function setExposure(ev) {
    state.ev = Math.max(-12, Math.min(12, Math.round(ev * 4) / 4));
    exposureInput.value = String(state.ev);
    exposureOut.textContent = (state.ev >= 0 ? "+" : "") + state.ev.toFixed(2);
    requestFrame();
  }

  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
      return true;
    }
    return false;
  }

  function draw() {
    resize();
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(...BACKGROUND, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (!state.box) return;
    const { program, u } = state.programInfo;
    const e = eye();
    const toCenter = Math.hypot(...sub(e, state.box.center));
    const r = state.box.radius;
    const near = Math.max(toCenter - 1.05 * r, 1e-3 * r);
    const far = toCenter + 1.05 * r;
    gl.useProgram(program);
    gl.uniformMatrix4fv(u.uView, false, new Float32Array(lookAt(e, state.target, [0, 1, 0])));
    gl.uniformMatrix4fv(u.uProjection, false,
                        new Float32Array(perspective(FOV_Y, canvas.width / canvas.height, near, far)));
    gl.uniform1i(u.uLightmap, 0);
    const strength = new Float32Array(3 * SHADER_GROUPS);
    (state.groups || []).slice(0, SHADER_GROUPS).forEach((g, k) => strength.set(g.strength, 3 * k));
    gl.uniform3fv(u.uStrength, strength);
    gl.enable(gl.DEPTH_TEST);
    for (const d of state.draws) {
      const p = d.prim;
      gl.uniformMatrix4fv(u.uModel, false, d.model);
      gl.uniform1i(u.uGroups, p.shaderGroups ? p.groupColors.length : 0);
      gl.uniform1f(u.uScale, Math.pow(2, state.ev - p.exposureOffset));
      gl.uniform1i(u.uUseLightmap, p.lightmap ? 1 : 0);
      if (p.lightmap) {
        gl.activeTexture(gl.TEXTURE0);
        gl.bindTexture(gl.TEXTURE_2D, p.lightmap.texture);
      }
      // glTF: one-sided unless doubleSided; a mirroring transform flips the winding
      if (p.doubleSided) gl.disable(gl.CULL_FACE); else gl.enable(gl.CULL_FACE);
      gl.frontFace(d.mirrored ? gl.CW : gl.CCW);
      gl.bindVertexArray(p.vao);
      gl.drawElements(gl.TRIANGLES, p.count, gl.UNSIGNED_INT, 0);
    }
    gl.bindVertexArray(null);
  }

  function requestFrame() {
    if (state.framePending) return;
    state.framePending = true;
    requestAnimationFrame(() => {
      state.framePending = false;
      draw();
      if (!window.viewerReady && state.box) {
        window.viewerReady = true;
        document.title = "radiosity viewer: ready";
      }
    });
  }

  function nextFrame() {
    return new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
  }

  window.viewerSetView = (azimuthDeg, elevationDeg, distanceFactor = 1) => {
    if (!state.box) throw new Error("the model is not loaded yet");
    setView(Number(azimuthDeg), Number(elevationDeg), Number(distanceFactor));
    return nextFrame();
  };

  function installInput() {
    let drag = null;
    canvas.addEventListener("contextmenu", (ev) => ev.preventDefault());
    canvas.addEventListener("pointerdown", (ev) => {
      const pan = ev.button === 2 || ev.button === 1 || ev.shiftKey;
      drag = { x: ev.clientX, y: ev.clientY, pan, id: ev.pointerId };
      canvas.setPointerCapture(ev.pointerId);
      canvas.classList.add("dragging");
    });
    const end = (ev) => {
      if (drag && drag.id === ev.pointerId) {
        drag = null;
        canvas.classList.remove("dragging");
      }
    };
    canvas.addEventListener("pointerup", end);
    canvas.addEventListener("pointercancel", end);
    canvas.addEventListener("pointermove", (ev) => {
      if (!drag || drag.id !== ev.pointerId || !state.box) return;
      const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
      drag.x = ev.clientX;
      drag.y = ev.clientY;
      if (drag.pan) {
        const perPixel = 2 * state.distance * Math.tan(FOV_Y / 2) / Math.max(canvas.clientHeight, 1);
        const f = normalize(sub(state.target, eye()));
        const right = normalize(cross(f, [0, 1, 0]));
        const up = cross(right, f);
        for (let c = 0; c < 3; c++) state.target[c] += (-dx * right[c] + dy * up[c]) * perPixel;
      } else {
        state.azimuth += dx * 0.4;        // drag right: the model turns right
        state.elevation = Math.max(-89.9, Math.min(89.9, state.elevation + dy * 0.4));
      }
      requestFrame();
    });
    canvas.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      if (!state.box) return;
      const scale = ev.deltaMode === 1 ? 40 : ev.deltaMode === 2 ? 800 : 1;
      const r = state.box.radius;
      state.distance = Math.max(1e-2 * r, Math.min(1e3 * r,
        state.distance * Math.exp(ev.deltaY * scale * 0.0015)));
      requestFrame();
    }, { passive: false });
    window.addEventListener("keydown", (ev) => {
      if (ev.target === exposureInput && ev.key.startsWith("Arrow")) return;
      if (ev.key === "+" || ev.key === "=") setExposure(state.ev + 0.25);
      else if (ev.key === "-" || ev.key === "_") setExposure(state.ev - 0.25);
      else if (ev.key === "0") setExposure(state.fileExposure);
      else if (ev.key === "f" || ev.key === "F") state.box && setView(0, 0, 1);
      else if (ev.key === "ArrowLeft") { state.azimuth -= 5; requestFrame(); }
      else if (ev.key === "ArrowRight") { state.azimuth += 5; requestFrame(); }
      else if (ev.key === "ArrowUp") { state.elevation = Math.min(89.9, state.elevation + 5); requestFrame(); }
      else if (ev.key === "ArrowDown") { state.elevation = Math.max(-89.9, state.elevation - 5); requestFrame(); }
    });
    exposureInput.addEventListener("input", () => setExposure(Number(exposureInput.value)));
    window.addEventListener("resize", requestFrame);
  }

  async function main() {
    if (!gl) throw new Error("WebGL2 is not available in this browser");
    state.programInfo = makeProgram();
    installInput();
    const response = await fetch(MODEL_URL, { cache: "no-store" });
    if (!response.ok) throw new Error(`cannot load the model: HTTP ${response.status}`);
    const model = parseModel(await response.arrayBuffer());
    await loadTextures(model);
    const { draws, fileExposure, groups } = buildDraws(model);
    if (!draws.length) throw new Error("the model has no triangles to draw");
    state.draws = draws;
    state.groups = groups;
    groupSliders(groups);
    if (groups.length) mixGroups();
    window.viewerSetGroup = setGroup;
    state.box = bounds(draws);
    state.fileExposure = fileExposure;
    resize();
    setExposure(fileExposure);
    setView(0, 0, 1);
    const triangles = draws.reduce((n, d) => n + d.prim.count / 3, 0);
    const sources = [...new Set(draws.map((d) => d.prim.source))];
    window.viewerInfo = { draws: draws.length, triangles, colourSource: sources,
                          bounds: { min: state.box.lo, max: state.box.hi }, fileExposure,
                          textures: model.textures.filter((t) => t).length,
                          textureErrors: model.textureErrors,
                          groups: groups.map((g) => g.name) };
    setStatus(`${draws.length} meshes, ${triangles} triangles; colour from ${sources.join(", ")}`);
  }

  main().catch((err) => fail(String(err && err.message ? err.message : err)));
})();
