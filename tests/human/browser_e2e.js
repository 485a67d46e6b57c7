// Drives the labelling page of a real run (human_label_session web) in headless Chromium:
// answers both sessions with clicks and keys, checks a second tab shows the same comparison and
// that a duplicate submission is refused, then checks the trainer's labels.log holds the answers
// in order.  Screenshots go to the work dir (web_teacher.png, web_teacher_training.png,
// web_teacher_done.png).
"use strict";
const { chromium } = require("playwright-core");
const { spawn } = require("child_process");
const fs = require("fs");
const path = require("path");

const [prog, runDir, outDir] = process.argv.slice(2);
const token = "e2e-token";
const sleep = ms => new Promise(r => setTimeout(r, ms));
async function waitFor(fn, ms, what) {
  const end = Date.now() + ms;
  while (Date.now() < end) { if (fn()) return; await sleep(50); }
  throw new Error("timed out waiting for " + what);
}
function fail(msg) { throw new Error(msg); }

(async () => {
  const child = spawn(prog, ["web", runDir, token], { stdio: ["ignore", "inherit", "inherit"] });
  let exited = null;
  child.on("exit", code => { exited = code; });
  let context = null;
  try {
    const portFile = path.join(runDir, "port");
    await waitFor(() => fs.existsSync(portFile) || exited !== null, 30000, "the port file");
    if (exited !== null) fail("the session program exited with " + exited);
    const port = fs.readFileSync(portFile, "utf8").trim();
    const url = `http://127.0.0.1:${port}/?token=${token}`;
    const profile = fs.mkdtempSync(path.join(outDir, "chromium-profile-"));
    context = await chromium.launchPersistentContext(profile, {
      executablePath: "/usr/bin/chromium",
      headless: true,
      viewport: { width: 1000, height: 700 },
      args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    });
    const page = context.pages()[0] || await context.newPage();
    const tab2 = await context.newPage();
    await page.goto(url);
    await tab2.goto(url);

    // Session 1: click, key 2, key =.  Session 2: key s, click, ArrowLeft.
    const actions = [["click", "#btn-left"], ["key", "2"], ["key", "="],
                     ["key", "s"], ["click", "#btn-right"], ["key", "ArrowLeft"]];
    const expected = [0, 1, 2, 3, 1, 0];
    let lastId = "";
    for (let i = 0; i < actions.length; ++i) {
      if (i === 3) {
        await page.waitForFunction(() => document.body.dataset.phase !== "labelling", null, { timeout: 5000 }).catch(() => {});
        const phase = await page.evaluate(() => document.body.dataset.phase);
        if (phase === "training") await page.screenshot({ path: path.join(outDir, "web_teacher_training.png") });
      }
      await page.waitForFunction(prev => {
        const c = document.getElementById("comparison");
        return document.body.dataset.phase === "labelling" && c.dataset.id && c.dataset.id !== prev &&
               !document.getElementById("btn-left").disabled;
      }, lastId, { timeout: 60000 });
      const previous = lastId;
      lastId = await page.getAttribute("#comparison", "data-id");
      await tab2.waitForFunction(id => document.getElementById("comparison").dataset.id === id, lastId, { timeout: 15000 });
      const progress = await page.textContent("#progress");
      if (!progress.includes(`${i} of 6 answered`)) fail(`progress line "${progress}" lacks "${i} of 6 answered"`);
      if (i === 0) {
        // The task's target is drawn on both sides (a red disc in g.goal), at the same place.
        const goals = await page.evaluate(() => ["left", "right"].map(side => {
          const c = document.querySelector(`#${side} g.goal circle`);
          return c ? [Number(c.getAttribute("cx")), Number(c.getAttribute("cy"))] : null;
        }));
        if (!goals[0] || !goals[1]) fail(`the target is not drawn: ${JSON.stringify(goals)}`);
        if (goals[0][0] !== goals[1][0] || goals[0][1] !== goals[1][1]) fail(`the targets differ: ${JSON.stringify(goals)}`);
      }
      if (i === 1) {
        await sleep(1200);  // let the animations run a little
        await page.screenshot({ path: path.join(outDir, "web_teacher.png") });
        // A duplicate submission of the answered comparison is refused.
        const status = await page.evaluate(async ([id, tok]) => {
          const r = await fetch("/api/answer", { method: "POST", headers: { "X-Metapref-Token": tok, "Content-Type": "application/json" },
                                                 body: JSON.stringify({ id, label: "left" }) });
          return r.status;
        }, [previous, token]);
        if (status !== 409) fail("duplicate submission answered " + status);
      }
      const [kind, arg] = actions[i];
      if (kind === "click") await page.click(arg); else await page.keyboard.press(arg);
    }
    await page.waitForFunction(() => document.body.dataset.phase === "done", null, { timeout: 120000 });
    await page.screenshot({ path: path.join(outDir, "web_teacher_done.png") });
    await waitFor(() => fs.existsSync(path.join(runDir, "result.txt")), 30000, "result.txt");

    // labels.log: a header, then one line per session: session draws stop count (label first second)... crc32
    const rows = [];
    for (const l of fs.readFileSync(path.join(runDir, "labels.log"), "utf8").trim().split("\n")) {
      if (l.startsWith("#")) continue;
      const f = l.split(" ").map(Number);
      for (let i = 0; i < f[3]; ++i) rows.push([f[0], i, f[4 + 3 * i]]);
    }
    const got = rows.map(r => r[2]);
    if (JSON.stringify(got) !== JSON.stringify(expected)) fail(`trainer labels ${JSON.stringify(got)}, expected ${JSON.stringify(expected)}`);
    const order = rows.map(r => `${r[0]}:${r[1]}`).join(",");
    if (order !== "0:0,0:1,0:2,1:0,1:1,1:2") fail("sessions/indices out of order: " + order);
    const human = fs.readFileSync(path.join(runDir, "human_labels.jsonl"), "utf8").trim().split("\n");
    if (human.length !== 6) fail("human log has " + human.length + " lines, expected 6");
    const result = fs.readFileSync(path.join(runDir, "result.txt"), "utf8");
    if (!result.includes("asked 6") || !result.includes("labelled 5")) fail("unexpected result: " + result);
    console.log("browser e2e: 6 answers reached the trainer in order; screenshots in " + outDir);
  } finally {
    fs.writeFileSync(path.join(runDir, "quit"), "");
    if (context) await context.close();
    await waitFor(() => exited !== null, 10000, "the session program to exit").catch(() => child.kill("SIGKILL"));
  }
})().catch(e => { console.error("browser e2e FAILED:", e.message); process.exit(1); });
