// Checks, in the web build of Foxglove Studio (headless Debian chromium driven by puppeteer-core)
// with docs/foxglove/gsg-patrol-layout.json, that every panel of the layout shows gsg's data, from
// the DOM and the rendered pixels. Two modes:
//
// bag: a recorded bag (Foxglove's remote-file source)
//   - the data-source sidebar lists every topic of the bag with its type and message count;
//   - after a seek, the raw-messages panel shows a /gsg/world/state that Foxglove decoded from our
//     CDR, field for field equal to `gsg bag dump`'s message at the log time Foxglove names;
//   - the 3D panel draws the density map and the markers that moment's state implies; both plots
//     draw their series beside their legends; the Problems tab says "No problems found".
// live: a running graph through `gsg node foxglove` (Foxglove's websocket source)
//   - the sidebar lists the layout's topics with their types;
//   - the raw-messages panel updates (reads 2 s apart show different steps), and each state it
//     showed equals the world's trace at that step (every agent's cell, the team reward);
//   - the 3D panel draws the map (latched: sent again to the browser that joined mid-run) and
//     the rangers; both plots draw their series.
//
// Usage: GSG_FOXGLOVE_MODULES=DIR node check.mjs bag URL INFO_JSON WORLD_STATES_JSONL SCREENSHOT_PNG
//        GSG_FOXGLOVE_MODULES=DIR node check.mjs live URL TRACE_JSONL TOPICS_JSON SCREENSHOT_PNG
//   (DIR: the node_modules folder of tests/foxglove/setup.sh, which holds puppeteer-core)
// Exit 0 only if every check passed; each failure is printed with what was seen.
import { createRequire } from "node:module";
import { readFileSync } from "node:fs";
import { join } from "node:path";

const puppeteer = createRequire(join(process.env.GSG_FOXGLOVE_MODULES ?? ".", "x.js"))("puppeteer-core");
const [mode, url, arg1, arg2, shotPath] = process.argv.slice(2);
if (!["bag", "live"].includes(mode) || !shotPath) {
  console.error("usage: node check.mjs bag URL INFO_JSON WORLD_STATES_JSONL SCREENSHOT_PNG\n" +
    "       node check.mjs live URL TRACE_JSONL TOPICS_JSON SCREENSHOT_PNG");
  process.exit(2);
}
const failures = [];
const check = (ok, what) => {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures.push(what);
};
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** The world state the raw-messages panel shows: log time, scalar fields, agent cells in order. */
async function shownState(page) {
  const raw = await page.evaluate(() => document.querySelector('[data-testid~="RawMessages!gsgstate"]')?.innerText ?? "");
  const m = /WorldState @ (\d+)\.(\d{9}) sec/.exec(raw);
  if (!m) return { raw };
  const rl = raw.split("\n").map((s) => s.trim());
  const field = (name) => {
    const i = rl.indexOf(name);
    return i >= 0 ? rl[i + 1] : undefined;
  };
  const fields = Object.fromEntries(
    ["episode", "t", "team_reward", "defender_utility", "captures", "fled", "missing_actions"].map((n) => [n, field(n)]),
  );
  const cells = [...raw.matchAll(/row\s*\n\s*(\d+)\s*\n\s*col\s*\n\s*(\d+)/g)].map((x) => [Number(x[1]), Number(x[2])]);
  return { raw, header: m[0], logTime: BigInt(m[1]) * 1000000000n + BigInt(m[2]), fields, cells };
}

/** Labels of each plot panel's series, from the served layout. */
async function plotLabels(page) {
  const layout = await page.evaluate(async () => (await fetch("/layout.json")).json());
  return Object.fromEntries(Object.entries(layout.configById).filter(([id]) => id.startsWith("Plot!"))
    .map(([id, cfg]) => [id, cfg.paths.map((p) => p.label)]));
}

/** Pixel statistics of the 3D panel and of each plot (outside its legend), from a screenshot
 * decoded in the page. */
async function panelPixels(page, labelsOf) {
  const shot = await page.screenshot({ encoding: "base64" });
  return page.evaluate(async (png, labelsById) => {
    const img = new Image();
    img.src = `data:image/png;base64,${png}`;
    await img.decode();
    const c = document.createElement("canvas");
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0);
    const scale = img.width / window.innerWidth;
    const box = (r) => [r.left, r.top, r.width, r.height].map((v) => Math.round(v * scale));
    const panel = (id) => document.querySelector(`[data-testid~="${id}"]`);
    const measure = (rect, skip) => {
      const [x, y, w, h] = box(rect);
      const d = g.getImageData(x, y, w, h).data;
      const skipBoxes = skip.map(box);
      const greys = new Set();
      const n = { blue: 0, green: 0, yellow: 0, red: 0, coloured: 0, dark: 0 };
      for (let j = 0; j < h; j++) {
        for (let i = 0; i < w; i++) {
          if (skipBoxes.some(([sx, sy, sw, sh]) => x + i >= sx && x + i < sx + sw && y + j >= sy && y + j < sy + sh)) continue;
          const k = 4 * (j * w + i);
          const [r, gg, b] = [d[k], d[k + 1], d[k + 2]];
          if (r === gg && gg === b) greys.add(r);
          if (r === gg && gg === b && r < 220) n.dark++;
          if (b > 200 && r < 90 && gg < 130) n.blue++;
          if (gg > 150 && r < 90 && b < 90) n.green++;
          if (r > 200 && gg > 180 && b < 80) n.yellow++;
          if (r > 180 && gg < 80 && b < 80) n.red++;
          if (Math.max(r, gg, b) - Math.min(r, gg, b) > 80) n.coloured++;
        }
      }
      return { greys: greys.size, ...n };
    };
    const out = {};
    const p3 = panel("3D!gsgpark");
    if (p3) out.park = measure((p3.querySelector("canvas") ?? p3).getBoundingClientRect(), []);
    for (const [id, labels] of Object.entries(labelsById)) {
      const p = panel(id);
      if (!p) continue;
      const area = (e) => e.getBoundingClientRect().width * e.getBoundingClientRect().height;
      const chart = [...p.querySelectorAll("canvas")].sort((a, b) => area(b) - area(a))[0];
      // The floating legend (a coloured square before each label) lies over the chart: leave out
      // the box around its labels, widened to the left over the squares.
      const shown = [...p.querySelectorAll("*")].filter((e) => e.children.length === 0 && labels.includes(e.innerText?.trim()));
      const rs = shown.map((e) => e.getBoundingClientRect());
      const legend = [];
      if (rs.length > 0) {
        const left = Math.min(...rs.map((r) => r.left)) - 40, top = Math.min(...rs.map((r) => r.top)) - 10;
        legend.push({ left, top, width: Math.max(...rs.map((r) => r.right)) + 10 - left, height: Math.max(...rs.map((r) => r.bottom)) + 10 - top });
      }
      if (chart) out[id] = { ...measure(chart.getBoundingClientRect(), legend), labels: shown.length };
    }
    return out;
  }, shot, labelsOf);
}

function checkMap(park) {
  check(park && park.greys >= 8 && park.dark >= 20000,
    `3D panel draws the density map (${park?.greys} grey levels, want >= 8; ${park?.dark} grey px darker than the background, want >= 20000)`);
}

function checkPlots(stats, labelsOf, minColoured) {
  for (const [id, labels] of Object.entries(labelsOf)) {
    const s = stats[id];
    check(s && s.labels === labels.length, `${id} shows its legend ${JSON.stringify(labels)} (${s?.labels} labels found)`);
    check(s && s.coloured >= minColoured[id], `${id} draws its series (${s?.coloured} coloured px outside the legend, want >= ${minColoured[id]})`);
  }
}

/** The sidebar's topic rows (topic, type, then count and rate for a bag). */
async function sidebarAfter(page, topic) {
  const lines = (await page.evaluate(() => document.body.innerText)).split("\n").map((s) => s.trim());
  const i = lines.indexOf(topic);
  return i >= 0 ? lines.slice(i + 1, i + 3) : [];
}

async function checkBag(page) {
  const info = JSON.parse(readFileSync(arg1, "utf8"));
  const states = new Map(
    readFileSync(arg2, "utf8").split("\n").filter(Boolean).map((l) => [
      // log_time (ns since the epoch) exceeds 2^53: read it from the text, not through a Number.
      BigInt(/"log_time":(\d+)/.exec(l)[1]),
      JSON.parse(l).msg,
    ]),
  );
  for (const [topic, type, count] of info.topics) {
    const shown = await sidebarAfter(page, topic);
    // Foxglove writes counts with thousands separators ("1,840").
    const shownCount = typeof shown[1] === "string" ? shown[1].replace(/[,\u202f\u00a0]/g, "") : shown[1];
    check(shown[0] === type && shownCount === (count > 0 ? String(count) : "—"),
      `sidebar lists ${topic} as ${type} with ${count} messages (saw ${JSON.stringify(shown)})`);
  }
  // Seek to three quarters of the bag on the timeline (the scrubber spans the window's width just
  // above the playback controls). A seek answered before the source is ready shows nothing:
  // click again (at most 3 times).
  const bar = await page.evaluate(() => {
    const t = document.querySelector('[data-testid="PlaybackTime-text"]').getBoundingClientRect();
    return { y: t.top - 27, width: window.innerWidth };
  });
  let st = { raw: "" };
  for (let attempt = 0; attempt < 3 && st.logTime === undefined; attempt++) {
    await page.mouse.click(Math.round(8 + (bar.width - 16) * 0.75), Math.round(bar.y));
    await page.waitForFunction(
      () => document.querySelector('[data-testid~="RawMessages!gsgstate"]')?.innerText.includes("WorldState @"),
      { timeout: 8000 },
    ).catch(() => {});
    await sleep(1000);
    st = await shownState(page);
  }
  const expected = st.logTime !== undefined ? states.get(st.logTime) : undefined;
  check(expected !== undefined, `raw-messages panel shows a /gsg/world/state of the bag (header: ${st.header ?? st.raw.slice(0, 120)})`);
  if (expected) {
    for (const [name, seen] of Object.entries(st.fields)) {
      check(seen !== undefined && Number(seen) === Number(expected[name]), `world state field ${name} = ${expected[name]} (Foxglove shows ${seen})`);
    }
    const want = [...expected.drones, ...expected.rangers, ...expected.attackers].map((c) => [c.row, c.col]);
    check(JSON.stringify(st.cells) === JSON.stringify(want), `agent cells ${JSON.stringify(want)} (Foxglove shows ${JSON.stringify(st.cells)})`);
  }
  const labelsOf = await plotLabels(page);
  const stats = await panelPixels(page, labelsOf);
  const park = stats.park;
  checkMap(park);
  // The markers of the moment the raw-messages panel shows (contract §3 colours: drones blue,
  // grey while signalling, yellow while notifying; rangers green; attackers red while in the
  // park). A grey drone cannot be told from the grey map by colour, so it is not counted.
  if (expected) {
    const some = (v) => expected.drone_comm.some((c) => c === v);
    const want = (n, on, what) =>
      check(park && (on ? park[n] >= 40 : park[n] < 40), `3D panel ${on ? "draws" : "draws no"} ${what} (${park?.[n]} ${n} px; ${on ? "want >= 40" : "want < 40"})`);
    want("blue", some(2), "silent drones' blue markers");
    want("yellow", some(1), "notifying drones' yellow markers");
    want("green", true, "the rangers' green markers");
    want("red", expected.attacker_status.some((s) => s <= 1), "an attacker's red marker");
  }
  checkPlots(stats, labelsOf, Object.fromEntries(Object.keys(labelsOf).map((id) => [id, 150])));
  await page.evaluate(() => [...document.querySelectorAll('[role="tab"], button')].find((b) => b.innerText.trim() === "Problems")?.click());
  await sleep(1000);
  check(/No problems found/i.test(await page.evaluate(() => document.body.innerText)), `the Problems tab says "No problems found"`);
  await page.evaluate(() => [...document.querySelectorAll('[role="tab"], button')].find((b) => b.innerText.trim() === "Topics")?.click());
  await sleep(500);
}

async function checkLive(page) {
  const topics = JSON.parse(readFileSync(arg2, "utf8"));
  await page.waitForFunction(
    () => document.querySelector('[data-testid~="RawMessages!gsgstate"]')?.innerText.includes("WorldState @"),
    { timeout: 60000 },
  ).catch(() => {});
  for (const [topic, type] of topics) {
    const shown = await sidebarAfter(page, topic);
    check(shown[0] === type, `sidebar lists ${topic} as ${type} (saw ${JSON.stringify(shown)})`);
  }
  const seen = [];
  for (let k = 0; k < 3; k++) {
    seen.push(await shownState(page));
    if (k < 2) await sleep(2000);
  }
  const steps = seen.filter((s) => s.logTime !== undefined).map((s) => `${s.fields.episode}/${s.fields.t}`);
  check(steps.length === 3 && new Set(steps).size === 3, `the raw-messages panel updates live (episode/step read 2 s apart: ${JSON.stringify(steps)})`);
  const labelsOf = await plotLabels(page);
  // Each summary is one point per episode; the per-step plot has a point per step. The summaries
  // reach the page only as episodes end after it subscribed, so the plots are read again (up to
  // 30 s) until each has drawn its minimum; the checks below are the same either way.
  const minColoured = Object.fromEntries(Object.keys(labelsOf).map((id) => [id, id === "Plot!gsgstep" ? 150 : 10]));
  let stats = await panelPixels(page, labelsOf);
  for (let k = 0; k < 15 && !Object.keys(minColoured).every((id) => stats[id]?.coloured >= minColoured[id]); k++) {
    await sleep(2000);
    stats = await panelPixels(page, labelsOf);
  }
  checkMap(stats.park);
  check(stats.park && stats.park.green >= 40, `3D panel draws the rangers' green markers (${stats.park?.green} green px; want >= 40)`);
  checkPlots(stats, labelsOf, minColoured);
  // The states shown equal the world's trace: state (episode, t) follows trace step (episode, t - 1).
  // The world writes an episode's lines at its end: wait for them (at most 60 s).
  const shownSteps = seen.filter((s) => s.logTime !== undefined && Number(s.fields.t) >= 1);
  let byStep = new Map();
  for (let k = 0; k < 60; k++) {
    // The file grows while the world runs: its last line may be half written.
    const trace = readFileSync(arg1, "utf8").split("\n").flatMap((l) => {
      try {
        return [JSON.parse(l)];
      } catch {
        return [];
      }
    }).filter((r) => r.type === "step");
    byStep = new Map(trace.map((r) => [`${r.episode}/${r.t}`, r]));
    if (shownSteps.every((s) => byStep.has(`${s.fields.episode}/${Number(s.fields.t) - 1}`))) break;
    await sleep(1000);
  }
  check(shownSteps.length > 0, `some state shown is past its episode's first step (${shownSteps.length})`);
  for (const s of shownSteps) {
    const r = byStep.get(`${s.fields.episode}/${Number(s.fields.t) - 1}`);
    const ids = r ? Object.keys(r.positions) : [];
    const want = ids.map((id) => r.positions[id]);
    check(r !== undefined && JSON.stringify(s.cells) === JSON.stringify(want) && Number(s.fields.team_reward) === r.rewards.team,
      `state ${s.fields.episode}/${s.fields.t} equals the trace (cells ${JSON.stringify(s.cells)} vs ${JSON.stringify(want)}; team reward ${s.fields.team_reward} vs ${r?.rewards.team})`);
  }
}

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
  if (mode === "bag") {
    await page.waitForFunction(() => document.body.innerText.includes("DURATION"), { timeout: 120000 });
  }
  // Every panel of the layout mounted (a panel's test ids include its layout id).
  const panelIds = await page.evaluate(async () => Object.keys((await (await fetch("/layout.json")).json()).configById));
  await page.waitForFunction((ids) => ids.every((id) => document.querySelector(`[data-testid~="${id}"]`)),
    { timeout: 60000 }, panelIds);
  console.log(`layout panels mounted: ${panelIds.join(", ")}`);
  await sleep(3000);
  await (mode === "bag" ? checkBag(page) : checkLive(page));
  await page.screenshot({ path: shotPath });
  console.log(`screenshot: ${shotPath}`);
} finally {
  await browser.close();
}
if (failures.length > 0) {
  console.log(`foxglove ${mode}: ${failures.length} check(s) FAILED`);
  process.exit(1);
}
console.log(`foxglove ${mode}: every check passed`);
