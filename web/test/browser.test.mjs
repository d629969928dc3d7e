// Browser test of the web viewer: serves the built folder on loopback, opens it in Debian's
// headless Chromium through playwright-core (no browser download), checks that the sample is
// drawn, drags on the picture and checks that the picture changed. Screenshots are kept.
//
// Environment: PTM_DIST (built folder, default ../../dist), PTM_SCREENSHOTS (default
// ../../target/web-screenshots), CHROMIUM (default /usr/bin/chromium).
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { createServer } from "node:http";
import { readFile, mkdir, writeFile } from "node:fs/promises";
import { join, extname, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const dist = resolve(process.env.PTM_DIST ?? join(here, "../../dist"));
const shots = resolve(process.env.PTM_SCREENSHOTS ?? join(here, "../../target/web-screenshots"));
const VIEWPORT = { width: 1024, height: 720 };
// Generous: the first start compiles about 10 MiB of wasm on a loaded 2-core machine, and
// SwiftShader draws WebGL on the CPU.
const START_TIMEOUT_MS = 120_000;

const TYPES = { ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm", ".png": "image/png" };

let server;
let origin;
let browser;
const consoleLines = [];

/** A static file server for `dist` on 127.0.0.1, on a port the system picks. */
async function serve() {
    server = createServer(async (request, response) => {
        const path = new URL(request.url, "http://127.0.0.1").pathname;
        const file = join(dist, path === "/" ? "index.html" : path);
        if (!file.startsWith(dist)) {
            response.writeHead(403).end();
            return;
        }
        try {
            const body = await readFile(file);
            response.writeHead(200, { "content-type": TYPES[extname(file)] ?? "application/octet-stream" });
            response.end(body);
        } catch {
            response.writeHead(404).end();
        }
    });
    await new Promise((ok) => server.listen(0, "127.0.0.1", ok));
    origin = `http://127.0.0.1:${server.address().port}`;
}

before(async () => {
    await mkdir(shots, { recursive: true });
    await serve();
    browser = await chromium.launch({
        executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
        // playwright starts each browser with a new, empty profile of its own.
        headless: true,
        args: [
            "--no-sandbox",
            "--disable-gpu",
            // WebGL2 on the CPU: without a GPU, Chromium only offers WebGL through SwiftShader
            // when asked to.
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            // The machine's network is closed: no background connections to fail.
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ],
    });
});

after(async () => {
    await browser?.close();
    await new Promise((ok) => (server ? server.close(ok) : ok()));
    await writeFile(join(shots, "console.log"), consoleLines.join("\n") + "\n");
});

/** Opens the viewer and waits until its start function reports the first frame. */
async function openViewer(query = "") {
    const context = await browser.newContext({ viewport: VIEWPORT });
    const page = await context.newPage();
    page.on("console", (message) => consoleLines.push(`[${message.type()}] ${message.text()}`));
    page.on("pageerror", (error) => consoleLines.push(`[pageerror] ${error.message}`));
    await page.goto(`${origin}/${query}`);
    await page.waitForSelector("#ptm_canvas", { state: "attached", timeout: START_TIMEOUT_MS });
    await page.waitForFunction(() => ["running", "failed"].includes(document.body.dataset.ptmState), null, {
        timeout: START_TIMEOUT_MS,
    });
    const state = await page.evaluate(() => document.body.dataset.ptmState);
    assert.equal(state, "running", `the viewer failed to start:\n${consoleLines.join("\n")}`);
    return { context, page };
}

/**
 * Statistics of a screenshot decoded by the browser itself: the number of distinct colours in
 * a rectangle, and, given a second screenshot, the fraction of pixels that differ in it.
 */
async function compare(page, pngA, pngB, rect) {
    return page.evaluate(
        async ({ a, b, rect }) => {
            const pixels = async (base64) => {
                const image = new Image();
                image.src = `data:image/png;base64,${base64}`;
                await image.decode();
                const canvas = new OffscreenCanvas(rect.width, rect.height);
                const context = canvas.getContext("2d");
                context.drawImage(image, -rect.x, -rect.y);
                return context.getImageData(0, 0, rect.width, rect.height).data;
            };
            const first = await pixels(a);
            const colours = new Set();
            for (let i = 0; i < first.length; i += 4) colours.add((first[i] << 16) | (first[i + 1] << 8) | first[i + 2]);
            let changed = 0;
            if (b) {
                const second = await pixels(b);
                for (let i = 0; i < first.length; i += 4) {
                    const delta = Math.abs(first[i] - second[i]) + Math.abs(first[i + 1] - second[i + 1]) + Math.abs(first[i + 2] - second[i + 2]);
                    if (delta > 12) changed += 1;
                }
            }
            return { colours: colours.size, changedFraction: changed / (first.length / 4) };
        },
        { a: pngA.toString("base64"), b: pngB?.toString("base64"), rect },
    );
}

/** Waits for egui to draw the frames that follow an input, then takes a screenshot. */
async function settledScreenshot(page, name) {
    await page.waitForTimeout(1500);
    const png = await page.screenshot();
    await writeFile(join(shots, name), png);
    return png;
}

test("the page shows the sample and a drag on the canvas relights it", async () => {
    const { context, page } = await openViewer();
    const before = await settledScreenshot(page, "01-start.png");

    // The middle of the window is the picture in every layout the viewer has: panels sit at
    // the edges.
    const middle = { x: VIEWPORT.width / 2, y: VIEWPORT.height / 2 };
    const rect = { x: middle.x - 150, y: middle.y - 150, width: 300, height: 300 };
    const start = await compare(page, before, null, rect);
    assert.ok(start.colours > 200, `the picture area looks empty: ${start.colours} colours`);

    await page.mouse.move(middle.x, middle.y);
    await page.mouse.down();
    for (let step = 1; step <= 10; step += 1) {
        await page.mouse.move(middle.x - 25 * step, middle.y + 20 * step);
    }
    await page.mouse.up();
    const after = await settledScreenshot(page, "02-after-drag.png");

    const difference = await compare(page, before, after, rect);
    assert.ok(
        difference.changedFraction > 0.05,
        `the drag changed only ${(difference.changedFraction * 100).toFixed(2)} % of the picture`,
    );
    await context.close();
});

test("a 2048 × 2048 LRGB map relights in the page, and the times are printed", async () => {
    const { context, page } = await openViewer("?lrgb=2048&bench=5");
    await page.waitForFunction(() => document.body.dataset.ptmBench !== undefined, null, { timeout: START_TIMEOUT_MS });
    const bench = await page.evaluate(() => document.body.dataset.ptmBench);
    // A light drag on the fitted view: what a user waits for per move.
    const middle = { x: VIEWPORT.width / 2, y: VIEWPORT.height / 2 };
    const moves = [];
    await page.mouse.move(middle.x, middle.y);
    await page.mouse.down();
    for (let step = 1; step <= 8; step += 1) {
        await page.mouse.move(middle.x + 20 * step, middle.y - 15 * step);
        await page.waitForTimeout(250);
        moves.push(Number(await page.evaluate(() => document.body.dataset.ptmFrameMs)));
    }
    await page.mouse.up();
    await settledScreenshot(page, "03-lrgb-2048.png");
    console.log(`web frame time: ${bench}`);
    console.log(`web frame time: fitted view of the 2048 × 2048 LRGB map while dragging the light: ${moves.map((m) => m.toFixed(1)).join(", ")} ms`);
    assert.match(bench, /^2048×2048 LRGB 5 full-resolution relights/);
    const median = Number(/median ([0-9.]+)/.exec(bench)[1]);
    assert.ok(median > 0, `no time measured: ${bench}`);
    await context.close();
});
