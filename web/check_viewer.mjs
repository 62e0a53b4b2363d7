// Open papilio's viewer in headless Chromium (Debian's), wait until it plays,
// and report: console errors, whether the animation time advances, and a
// screenshot with the scene canvas's place in it. Usage:
// node web/check_viewer.mjs URL SCREENSHOT.png
import { chromium } from "playwright-core";

const [url, screenshot] = process.argv.slice(2);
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
  const foreign = requests.filter((r) => !r.startsWith(url));
  const targets = await page.evaluate(() => window.papilioViewer.targets);
  console.log(JSON.stringify({ errors, first, second, paused, stillPaused, duration, plots,
                               canvas, foreign, targets, viewerErrors: await page.evaluate(
                                 () => window.papilioViewer.errors) }));
} finally {
  await browser.close();
}
