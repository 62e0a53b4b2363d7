// Open papilio's viewer in headless Chromium (Debian's), wait until it plays,
// and report: console errors, whether the animation time advances, a screenshot
// with the scene canvas's place in it, and the colours of each flight followed in
// turn at the same paused time (SHARE of the flight, 0.5 unless given). Usage:
// node web/check_viewer.mjs URL SCREENSHOT.png [SHARE]
import { chromium } from "playwright-core";

const [url, screenshot, share = "0.5"] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
});
const errors = [];
const requests = [];
try {
  const page = await browser.newPage({ viewport: { width: 1200, height: 700 } });
  page.on("console", (message) => { if (message.type() === "error") errors.push(message.text()); });
  page.on("pageerror", (error) => errors.push(String(error)));
  page.on("request", (request) => requests.push(request.url()));
  await page.goto(url);
  try {
    await page.waitForFunction(() => window.papilioViewer && window.papilioViewer.ready,
                               null, { timeout: 60000 });
  } catch (error) {  // say why the page never got ready
    console.log(JSON.stringify({ errors, notReady: String(error), viewerErrors:
      await page.evaluate(() => window.papilioViewer && window.papilioViewer.errors) }));
    process.exitCode = 1;
    throw error;
  }
  const first = await page.evaluate(() => window.papilioViewer.time);
  await page.waitForTimeout(1500);
  const second = await page.evaluate(() => window.papilioViewer.time);
  await page.click("#play");  // pause
  const paused = await page.evaluate(() => window.papilioViewer.time);
  await page.waitForTimeout(500);
  const stillPaused = await page.evaluate(() => window.papilioViewer.time);
  await page.click("#play");
  const duration = await page.evaluate(() => window.papilioViewer.duration);
  const plots = await page.locator("aside img").count();
  await page.screenshot({ path: screenshot });
  const canvas = await page.locator("#scene").boundingBox();  // CSS pixels of the scene
  // the .glb's embedded texture reaches three.js as a blob: URL of the page's own origin
  const local = [url, `blob:${new URL(url).origin}/`];
  const foreign = requests.filter((r) => !local.some((start) => r.startsWith(start)));
  const targets = await page.evaluate(() => window.papilioViewer.targets);
  const movingTargets = await page.evaluate(() => window.papilioViewer.movingTargets);
  // each flight followed in turn, paused at the same time: the colours the scene shows
  // of it (the pattern's yellow, black, blue and red) and of the ground grid (green)
  await page.click("#play");  // pause
  const flights = [];
  for (const option of await page.locator("#followed option").all()) {
    const index = await option.getAttribute("value");
    await page.selectOption("#followed", index);
    await page.evaluate((value) => {
      const slider = document.getElementById("time");
      slider.value = String(Math.round(value * 1000));
      slider.dispatchEvent(new Event("input"));
    }, Number(share));
    await page.waitForTimeout(500);
    await page.locator("#scene").screenshot({ path: screenshot.replace(/\.png$/, `-${index}.png`) });
    flights.push(await page.evaluate(() => {
      const scene = document.getElementById("scene");
      const copy = document.createElement("canvas");
      copy.width = scene.width;
      copy.height = scene.height;
      const context = copy.getContext("2d");
      context.drawImage(scene, 0, 0);
      const pixels = context.getImageData(0, 0, copy.width, copy.height).data;
      // the followed butterfly fills the middle; the others stand a wingspan or more off
      let yellow = 0, black = 0, blue = 0, red = 0, ground = 0;
      for (let i = 0; i < pixels.length; i += 4) {
        const x = (i / 4) % copy.width, y = Math.floor(i / 4 / copy.width);
        const [r, g, b] = [pixels[i], pixels[i + 1], pixels[i + 2]];
        if (g > r + 15 && g > b + 15) ground++;
        if (Math.abs(x / copy.width - 0.5) > 0.25 || Math.abs(y / copy.height - 0.5) > 0.3) {
          continue;
        }
        // the pattern's colours, as tests/test_looks.py's classify() tells them apart
        if (Math.max(r, g, b) < 75) black++;
        if (r > 150 && g > 110 && b < 0.55 * g && g <= r) yellow++;
        if (b > r + 60 && b > g + 30 && r < 100) blue++;
        if (r > 140 && g < 0.45 * r && b < 0.45 * r) red++;
      }
      return { yellow, black, blue, red, ground, time: window.papilioViewer.time };
    }));
  }
  console.log(JSON.stringify({ errors, first, second, paused, stillPaused, duration, plots,
                               canvas, foreign, targets, movingTargets, flights, viewerErrors: await page.evaluate(
                                 () => window.papilioViewer.errors) }));
} finally {
  await browser.close();
}
