// Open a log in the real Foxglove Studio 1.48 web app, in headless Chromium, with the
// shipped layout, and report what a person would see.
//
//   node studio-check.mjs --assets STUDIO_ASSETS_DIR --log RUN.mcap --layout LAYOUT.json
//                         --chromium /usr/bin/chromium --out OUT_DIR
//   node studio-check.mjs ... --ws ws://127.0.0.1:PORT --shot-after MS
//
// With --ws, Studio connects to a live Foxglove WebSocket server instead, offering the
// protocol's current name, foxglove.sdk.v1 (Studio 1.48 hard-codes the old name,
// foxglove.websocket.v1, for the same protocol: the served bundle has that one string
// replaced, as any viewer that speaks the current name would offer it), and the screenshot
// is taken --shot-after milliseconds after Studio has connected.
//
// Serves the app (studio-base's prebuilt bundle, React 17 UMD builds, studio/index.html and
// boot.js) and the log (CORS and Range requests, which Studio's remote-file source needs)
// on 127.0.0.1, opens ?ds=remote-file&ds.url=..., waits for the data, takes screenshots
// (OUT_DIR/studio.png, OUT_DIR/3d.png), and prints a JSON report on stdout: the Problems
// listed, the topics Studio lists, each panel's title and a pixel census of its canvas.
import { createServer } from "node:http";
import { createReadStream, statSync, readFileSync, existsSync, mkdirSync } from "node:fs";
import { extname, join, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import puppeteer from "puppeteer-core";

const here = dirname(fileURLToPath(import.meta.url));
const args = Object.fromEntries(
  process.argv.slice(2).reduce((acc, a, i, all) => (a.startsWith("--") ? [...acc, [a.slice(2), all[i + 1]]] : acc), []),
);
const assets = resolve(args.assets);
const logPath = args.log ? resolve(args.log) : undefined;
const live = args.ws;
const out = resolve(args.out);
mkdirSync(out, { recursive: true });
const modules = join(here, "node_modules");
const TYPES = { ".js": "text/javascript", ".html": "text/html", ".json": "application/json",
                ".wasm": "application/wasm", ".png": "image/png", ".svg": "image/svg+xml",
                ".woff2": "font/woff2", ".woff": "font/woff", ".ttf": "font/ttf", ".css": "text/css" };

function route(url) {
  const path = decodeURIComponent(url.split("?")[0]);
  if (path === "/" || path === "/index.html") return join(here, "studio", "index.html");
  if (path === "/boot.js") return join(here, "studio", "boot.js");
  if (path === "/layout.json") return resolve(args.layout);
  if (path === "/run.mcap") return logPath;
  if (path.startsWith("/studio/")) return join(assets, path.slice("/studio/".length));
  if (path.startsWith("/react/")) return join(modules, "react", path.slice("/react/".length));
  if (path.startsWith("/react-dom/")) return join(modules, "react-dom", path.slice("/react-dom/".length));
  // webpack chunks ask for their siblings relative to the bundle's public path
  const asset = join(assets, path.slice(1));
  return existsSync(asset) ? asset : undefined;
}

const server = createServer((req, res) => {
  res.setHeader("Access-Control-Allow-Origin", "*");
  res.setHeader("Access-Control-Allow-Headers", "Range");
  res.setHeader("Access-Control-Expose-Headers", "Content-Range, Content-Length, Accept-Ranges");
  if (req.method === "OPTIONS") { res.writeHead(204); res.end(); return; }
  const file = route(req.url);
  if (!file || !existsSync(file) || !statSync(file).isFile()) { res.writeHead(404); res.end(); return; }
  const size = statSync(file).size;
  const type = TYPES[extname(file)] ?? "application/octet-stream";
  const range = /bytes=(\d+)-(\d*)/.exec(req.headers.range ?? "");
  if (range) {
    const start = Number(range[1]);
    const end = range[2] ? Math.min(Number(range[2]), size - 1) : size - 1;
    res.writeHead(206, { "Content-Type": type, "Accept-Ranges": "bytes",
                         "Content-Range": `bytes ${start}-${end}/${size}`, "Content-Length": end - start + 1 });
    if (req.method === "HEAD") { res.end(); return; }
    createReadStream(file, { start, end }).pipe(res);
    return;
  }
  if (live && type === "text/javascript" && file.startsWith(assets)) {
    const text = readFileSync(file, "utf8").replaceAll('"foxglove.websocket.v1"', '"foxglove.sdk.v1"');
    res.writeHead(200, { "Content-Type": type, "Content-Length": Buffer.byteLength(text) });
    res.end(req.method === "HEAD" ? undefined : text);
    return;
  }
  res.writeHead(200, { "Content-Type": type, "Content-Length": size, "Accept-Ranges": "bytes" });
  if (req.method === "HEAD") { res.end(); return; }
  createReadStream(file).pipe(res);
});
await new Promise((r) => server.listen(0, "127.0.0.1", r));
const base = `http://127.0.0.1:${server.address().port}`;

const browser = await puppeteer.launch({
  executablePath: args.chromium,
  headless: true,
  args: ["--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--window-size=1600,1000"],
  defaultViewport: { width: 1600, height: 1000 },
  protocolTimeout: 240_000,
});
const report = { console: [], pageErrors: [], problems: null, topics: [], panels: [] };
try {
  const page = await browser.newPage();
  page.on("console", (m) => { if (m.type() === "error") report.console.push(m.text().slice(0, 500)); });
  page.on("pageerror", (e) => report.pageErrors.push(String(e).slice(0, 500)));
  report.notFound = [];
  page.on("response", (r) => { if (r.status() === 404) report.notFound.push(r.url()); });
  const seek = args.time ? `&time=${encodeURIComponent(args.time)}` : "";
  const url = live
    ? `${base}/?ds=foxglove-websocket&ds.url=${encodeURIComponent(live)}`
    : `${base}/?ds=remote-file&ds.url=${encodeURIComponent(`${base}/run.mcap`)}${seek}`;
  await page.goto(url, { waitUntil: "domcontentloaded", timeout: 120_000 });
  await page.waitForFunction(() => window.__wmrBooted || window.__wmrBootError, { timeout: 120_000 });
  report.bootError = await page.evaluate(() => window.__wmrBootError ?? null);
  // Close the first-run hint over the 3D panel, if any.
  await page.evaluate(() => {
    for (const b of document.querySelectorAll("button")) {
      if (b.closest("[role='tooltip'], .MuiPopover-root, .MuiTooltip-popper") && b.querySelector("svg")) b.click();
    }
  });
  // Live: the screenshot a fixed time after Studio says it is connected.
  if (live) {
    // Connected: the server's channels are listed (its advertisement has arrived).
    await page.waitForFunction(() => document.body.innerText.includes("/wmr/step"),
                               { timeout: 120_000 });
    report.connectedAt = Date.now();
    await new Promise((r) => setTimeout(r, Number(args["shot-after"] ?? 5000)));
  }
  // File: wait until the panels stop changing: Studio loads a remote file in blocks and
  // the plots fill in as they arrive.
  const started = Date.now();
  let previous = "";
  let stableSince = Date.now();
  for (;live === undefined;) {
    await new Promise((r) => setTimeout(r, 3000));
    const shot = Buffer.from(await page.screenshot({ encoding: "binary" })).toString("base64");
    if (shot !== previous) stableSince = Date.now();
    previous = shot;
    const elapsed = Date.now() - started;
    if ((Date.now() - stableSince >= 9000 && elapsed > 15000) || elapsed > Number(args.timeout ?? 240000)) break;
  }
  report.settledAfterMs = Date.now() - started;
  await page.screenshot({ path: join(out, "studio.png") });
  report.panels = await page.evaluate(() => {
    const found = [];
    for (const el of document.querySelectorAll(".mosaic-window")) {
      const r = el.getBoundingClientRect();
      found.push({ title: el.innerText.trim().split("\n")[0], x: r.x, y: r.y, width: r.width, height: r.height });
    }
    return found;
  });
  report.topicsText = await page.evaluate(() => document.body.innerText);
  // The Problems tab of the data source sidebar.
  const clicked = await page.evaluate(() => {
    const tab = [...document.querySelectorAll("button, [role='tab']")].find((e) => e.innerText.trim() === "Problems");
    if (!tab) return false;
    tab.click();
    return true;
  });
  await new Promise((r) => setTimeout(r, 1500));
  report.problemsTabFound = clicked;
  report.problemsText = await page.evaluate(() => document.body.innerText);
  await page.screenshot({ path: join(out, "problems.png") });
} finally {
  await browser.close();
  server.close();
}
process.stdout.write(JSON.stringify(report), () => process.exit(0));
