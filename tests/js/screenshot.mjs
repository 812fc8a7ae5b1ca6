// Screenshot the radiosity viewer in headless Chromium (playwright-core).
//
//   node tests/js/screenshot.mjs URL SHOT [SHOT ...] [--size WxH]
//        [--chromium PATH] [--timeout MS]
//
// SHOT is OUT.png (the view the page opens with) or AZ,EL,DIST=OUT.png (after
// window.viewerSetView(AZ, EL, DIST)). Loads URL, waits for
// window.viewerReady, then takes each shot in turn in the same page. Prints one
// JSON line: { ok, title, info, console, error }. Exits 0 on success, 1 when
// the page failed (viewerError, a timeout, a crash), 2 on a usage error.
//
// The browser is the system Chromium (never a downloaded one), started with a
// new empty profile and the flags that keep it off the network, and software
// WebGL (SwiftShader), since test machines have no GPU.
import { mkdtemp, rm } from "node:fs/promises";
import os from "node:os";
import path from "node:path";
import { chromium } from "playwright-core";

function usage(message) {
  process.stderr.write(`${message}\nusage: node screenshot.mjs URL SHOT [SHOT ...] [--size WxH] ` +
                       "[--chromium PATH] [--timeout MS]\n  SHOT: OUT.png or AZ,EL,DIST=OUT.png\n");
  process.exit(2);
}

const args = process.argv.slice(2);
const positional = [];
const options = { size: "640x480", chromium: process.env.CHROMIUM || "/usr/bin/chromium",
                  timeout: "30000" };
for (let i = 0; i < args.length; i++) {
  if (args[i].startsWith("--")) {
    const key = args[i].slice(2);
    if (!(key in options) || i + 1 >= args.length) usage(`bad option ${args[i]}`);
    options[key] = args[++i];
  } else {
    positional.push(args[i]);
  }
}
if (positional.length < 2) usage("need URL and at least one SHOT");
const [url, ...shotArgs] = positional;
const [width, height] = options.size.split("x").map(Number);
if (!(width > 0 && height > 0)) usage(`bad --size ${options.size}`);
const shots = shotArgs.map((arg) => {
  const eq = arg.indexOf("=");
  if (eq < 0) return { view: null, out: arg };
  const view = arg.slice(0, eq).split(",").map(Number);
  if (view.length !== 3 || view.some((x) => !Number.isFinite(x))) usage(`bad SHOT ${arg}`);
  return { view, out: arg.slice(eq + 1) };
});
const timeout = Number(options.timeout);

const FLAGS = [
  "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
  "--disable-dev-shm-usage",
  // software WebGL: SwiftShader through ANGLE
  "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
];

const report = { ok: false, title: null, info: null, console: [], error: null };
const profile = await mkdtemp(path.join(os.tmpdir(), "radiosity-chromium-"));
let context = null;
try {
  context = await chromium.launchPersistentContext(profile, {
    executablePath: options.chromium,
    headless: true,
    args: FLAGS,
    viewport: { width, height },
    deviceScaleFactor: 1,
    timeout,
  });
  const page = context.pages()[0] || await context.newPage();
  page.on("console", (msg) => report.console.push(`${msg.type()}: ${msg.text()}`));
  page.on("pageerror", (err) => report.console.push(`pageerror: ${err.message}`));
  await page.goto(url, { waitUntil: "load", timeout });
  await page.waitForFunction(() => window.viewerReady === true || window.viewerError !== undefined,
                             null, { timeout });
  const failed = await page.evaluate(() => window.viewerError);
  if (failed !== undefined) throw new Error(`viewer error: ${failed}`);
  for (const shot of shots) {
    if (shot.view) await page.evaluate((v) => window.viewerSetView(...v), shot.view);
    await page.screenshot({ path: shot.out });
  }
  report.title = await page.title();
  report.info = await page.evaluate(() => window.viewerInfo || null);
  report.ok = true;
} catch (err) {
  report.error = String(err && err.message ? err.message : err).split("\n")[0];
} finally {
  if (context) await context.close().catch(() => {});
  await rm(profile, { recursive: true, force: true }).catch(() => {});
}
process.stdout.write(JSON.stringify(report) + "\n");
process.exit(report.ok ? 0 : 1);
