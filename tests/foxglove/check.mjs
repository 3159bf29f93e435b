// Opens a recorded gsg bag in the web build of Foxglove Studio (headless Debian chromium, driven
// by puppeteer-core) with docs/foxglove/gsg-patrol-layout.json and checks, from the DOM and the
// rendered pixels, that every panel of the layout shows the bag's data:
//   - the data-source sidebar lists every topic of the bag with its message count;
//   - after a seek, the raw-messages panel shows a /gsg/world/state message decoded by Foxglove
//     from our CDR, field for field equal to `gsg bag dump`'s decoding of the message at the log
//     time Foxglove names;
//   - the 3D panel draws the density map (many grey levels) with the drone (blue) and ranger
//     (green) markers; both plot panels draw coloured series beside their legends;
//   - Foxglove reports no problem with the source.
// Usage: GSG_FOXGLOVE_MODULES=DIR node check.mjs URL INFO_JSON WORLD_STATES_JSONL SCREENSHOT_PNG
//   (DIR: the node_modules folder of tests/foxglove/setup.sh, which holds puppeteer-core)
// Exit 0 only if every check passed; each failure is printed with what was seen.
import { createRequire } from "node:module";
import { readFileSync } from "node:fs";
import { join } from "node:path";

const puppeteer = createRequire(join(process.env.GSG_FOXGLOVE_MODULES ?? ".", "x.js"))("puppeteer-core");

const [url, infoPath, statesPath, shotPath] = process.argv.slice(2);
if (!shotPath) {
  console.error("usage: node check.mjs URL INFO_JSON WORLD_STATES_JSONL SCREENSHOT_PNG");
  process.exit(2);
}
const info = JSON.parse(readFileSync(infoPath, "utf8"));
const states = new Map(
  readFileSync(statesPath, "utf8").split("\n").filter(Boolean).map((l) => {
    // log_time (ns since the epoch) exceeds 2^53: read it from the text, not through a Number.
    return [BigInt(/"log_time":(\d+)/.exec(l)[1]), JSON.parse(l).msg];
  }),
);
const failures = [];
const check = (ok, what) => {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures.push(what);
};
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const browser = await puppeteer.launch({
  executablePath: process.env.GSG_CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  // The flags the machine notes give for a closed network; swiftshader renders WebGL without a GPU.
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
  defaultViewport: { width: 1600, height: 1000 },
});
try {
  const page = await browser.newPage();
  page.on("pageerror", (e) => console.log(`page error: ${String(e).slice(0, 300)}`));
  page.on("console", (m) => {
    if (m.type() === "error") console.log(`console error: ${m.text().slice(0, 300)}`);
  });
  await page.goto(url, { waitUntil: "load", timeout: 60000 });
  await page.waitForFunction(() => document.body.innerText.includes("DURATION"), { timeout: 120000 });
  // Every panel of the layout mounted (a panel's test ids include its layout id).
  const panelIds = await page.evaluate(async () => Object.keys((await (await fetch("/layout.json")).json()).configById));
  await page.waitForFunction((ids) => ids.every((id) => document.querySelector(`[data-testid~="${id}"]`)),
    { timeout: 60000 }, panelIds);
  console.log(`layout panels mounted: ${panelIds.join(", ")}`);
  await sleep(3000);

  // 1. Every topic with its count, in the sidebar (rows: topic, type, count, rate).
  const lines = (await page.evaluate(() => document.body.innerText)).split("\n").map((s) => s.trim());
  for (const [topic, type, count] of info.topics) {
    const i = lines.indexOf(topic);
    const shown = i >= 0 ? lines.slice(i + 1, i + 3) : [];
    check(i >= 0 && shown[0] === type && shown[1] === (count > 0 ? String(count) : "—"),
      `sidebar lists ${topic} as ${type} with ${count} messages (saw ${JSON.stringify(shown)})`);
  }

  // 2. Seek to three quarters of the bag on the timeline (the scrubber spans the window's width
  // just above the playback controls) and read the world state Foxglove decoded.
  const bar = await page.evaluate(() => {
    const t = document.querySelector('[data-testid="PlaybackTime-text"]').getBoundingClientRect();
    return { y: t.top - 27, width: window.innerWidth };
  });
  // A seek answered before the source is ready shows nothing: click again (at most 3 times).
  let raw = "";
  for (let attempt = 0; attempt < 3 && !raw.includes("WorldState @"); attempt++) {
    await page.mouse.click(Math.round(8 + (bar.width - 16) * 0.75), Math.round(bar.y));
    await page.waitForFunction(
      () => document.querySelector('[data-testid~="RawMessages!gsgstate"]')?.innerText.includes("WorldState @"),
      { timeout: 8000 },
    ).catch(() => {});
    await sleep(1000);
    raw = await page.evaluate(() => document.querySelector('[data-testid~="RawMessages!gsgstate"]')?.innerText ?? "");
  }
  const m = /WorldState @ (\d+)\.(\d{9}) sec/.exec(raw);
  const logTime = m ? BigInt(m[1]) * 1000000000n + BigInt(m[2]) : undefined;
  const expected = logTime !== undefined ? states.get(logTime) : undefined;
  check(expected !== undefined, `raw-messages panel shows a /gsg/world/state of the bag (header: ${m ? m[0] : raw.slice(0, 120)})`);
  if (expected) {
    const rl = raw.split("\n").map((s) => s.trim());
    const field = (name) => {
      const i = rl.indexOf(name);
      return i >= 0 ? rl[i + 1] : undefined;
    };
    for (const name of ["episode", "t", "team_reward", "defender_utility", "captures", "fled", "missing_actions"]) {
      const seen = field(name);
      check(seen !== undefined && Number(seen) === Number(expected[name]),
        `world state field ${name} = ${expected[name]} (Foxglove shows ${seen})`);
    }
    const cells = [...raw.matchAll(/row\s*\n\s*(\d+)\s*\n\s*col\s*\n\s*(\d+)/g)].map((x) => [Number(x[1]), Number(x[2])]);
    const want = [...expected.drones, ...expected.rangers, ...expected.attackers].map((c) => [c.row, c.col]);
    check(JSON.stringify(cells) === JSON.stringify(want),
      `agent cells ${JSON.stringify(want)} (Foxglove shows ${JSON.stringify(cells)})`);
  }

  // 3. Pixels of each panel (a screenshot decoded in the page). The plots' series labels come from
  // the layout.
  const layout = await page.evaluate(async () => (await fetch("/layout.json")).json());
  const labelsOf = Object.fromEntries(Object.entries(layout.configById).filter(([id]) => id.startsWith("Plot!"))
    .map(([id, cfg]) => [id, cfg.paths.map((p) => p.label)]));
  const shot = await page.screenshot({ encoding: "base64" });
  const stats = await page.evaluate(async (png, labelsById) => {
    const labels_of = (id) => labelsById[id] ?? [];
    const img = new Image();
    img.src = `data:image/png;base64,${png}`;
    await img.decode();
    const c = document.createElement("canvas");
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0);
    const scale = img.width / window.innerWidth;
    const box = (el) => {
      const r = el.getBoundingClientRect();
      return [r.left, r.top, r.width, r.height].map((v) => Math.round(v * scale));
    };
    const panel = (id) => document.querySelector(`[data-testid~="${id}"]`);
    const measure = (el, skip) => {
      const [x, y, w, h] = box(el);
      const d = g.getImageData(x, y, w, h).data;
      const skipBoxes = skip.map(box);
      const greys = new Set();
      let blue = 0, green = 0, yellow = 0, red = 0, coloured = 0, dark = 0;
      for (let j = 0; j < h; j++) {
        for (let i = 0; i < w; i++) {
          if (skipBoxes.some(([sx, sy, sw, sh]) => x + i >= sx && x + i < sx + sw && y + j >= sy && y + j < sy + sh)) continue;
          const k = 4 * (j * w + i);
          const [r, gg, b] = [d[k], d[k + 1], d[k + 2]];
          if (r === gg && gg === b) greys.add(r);
          if (r === gg && gg === b && r < 220) dark++;
          if (b > 200 && r < 90 && gg < 130) blue++;
          if (gg > 150 && r < 90 && b < 90) green++;
          if (r > 200 && gg > 180 && b < 80) yellow++;
          if (r > 180 && gg < 80 && b < 80) red++;
          if (Math.max(r, gg, b) - Math.min(r, gg, b) > 80) coloured++;
        }
      }
      return { greys: greys.size, dark, blue, green, yellow, red, coloured };
    };
    const out = {};
    const p3 = panel("3D!gsgpark");
    if (p3) out.park = measure(p3.querySelector("canvas") ?? p3, []);
    for (const id of ["Plot!gsgutility", "Plot!gsgstep"]) {
      const p = panel(id);
      if (!p) continue;
      const canvases = [...p.querySelectorAll("canvas")];
      const area = (e) => e.getBoundingClientRect().width * e.getBoundingClientRect().height;
      const chart = canvases.sort((a, b) => area(b) - area(a))[0];
      // The floating legend (a coloured square before each label) lies over the chart: leave out
      // the box around its labels, widened to the left over the squares.
      const labels = [...p.querySelectorAll("*")].filter((e) => e.children.length === 0 && labels_of(id).includes(e.innerText?.trim()));
      const rs = labels.map((e) => e.getBoundingClientRect());
      const legend = rs.length === 0 ? [] : [{ getBoundingClientRect: () => {
        const left = Math.min(...rs.map((r) => r.left)) - 40, top = Math.min(...rs.map((r) => r.top)) - 10;
        return { left, top, width: Math.max(...rs.map((r) => r.right)) + 10 - left, height: Math.max(...rs.map((r) => r.bottom)) + 10 - top };
      } }];
      if (chart) out[id] = { ...measure(chart, legend), labels: labels.length };
    }
    return out;
  }, shot, labelsOf);
  const park = stats.park;
  check(park && park.greys >= 8 && park.dark >= 20000,
    `3D panel draws the density map (${park?.greys} grey levels, want >= 8; ${park?.dark} grey px darker than the background, want >= 20000)`);
  // The markers of the moment the raw-messages panel shows (contract §3 colours: drones blue,
  // grey while signalling, yellow while notifying; rangers green; attackers red while in the
  // park). A grey drone cannot be told from the grey map by colour, so it is not counted.
  if (expected) {
    const comm = expected.drone_comm;
    const some = (v) => comm.some((c) => c === v);
    const want = (n, on, what) =>
      check(park && (on ? park[n] >= 40 : park[n] < 40), `3D panel ${on ? "draws" : "draws no"} ${what} (${park?.[n]} ${n} px; ${on ? "want >= 40" : "want < 40"})`);
    want("blue", some(2), "silent drones' blue markers");
    want("yellow", some(1), "notifying drones' yellow markers");
    want("green", true, "the rangers' green markers");
    want("red", expected.attacker_status.some((st) => st <= 1), "an attacker's red marker");
  }
  for (const id of ["Plot!gsgutility", "Plot!gsgstep"]) {
    const s = stats[id];
    check(s && s.labels === labelsOf[id].length, `${id} shows its legend ${JSON.stringify(labelsOf[id])} (${s?.labels} labels found)`);
    check(s && s.coloured >= 150, `${id} draws its series (${s?.coloured} coloured px outside the legend, want >= 150)`);
  }

  // 4. No problems with the source.
  await page.evaluate(() => [...document.querySelectorAll('[role="tab"], button')].find((b) => b.innerText.trim() === "Problems")?.click());
  await sleep(1000);
  const problems = await page.evaluate(() => document.body.innerText);
  check(/No problems found/i.test(problems), `the Problems tab says "No problems found"`);
  await page.evaluate(() => [...document.querySelectorAll('[role="tab"], button')].find((b) => b.innerText.trim() === "Topics")?.click());
  await sleep(500);
  await page.screenshot({ path: shotPath });
  console.log(`screenshot: ${shotPath}`);
} finally {
  await browser.close();
}
if (failures.length > 0) {
  console.log(`foxglove: ${failures.length} check(s) FAILED`);
  process.exit(1);
}
console.log("foxglove: every check passed");

