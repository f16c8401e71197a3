// page_test.js - the operator's page driven in Debian's headless Chromium
// (puppeteer-core), as an operator uses it: the controls disabled without
// the token, the token pasted (Enter), a field's error shown at the field,
// a scan started from the form, its points and the running fit arriving,
// pause and resume, a second scan aborted (the confirmation accepted), a
// refit with another model, the history, a previous scan opened and a
// second one overlaid, the face's plots; every control request seen by
// goniod (its 202 and the state it made), the token in no URL, no console
// error, and screenshots at 1280 and 390 px in ART. Prints "ok"/"FAIL"
// lines and ends with "browser: N passed, N failed".
// Then a second goniod whose mock interlock opens 8 s after its start and
// closes 10 s later: the page shows the scan paused by the interlock with
// Resume disabled, and Resume works once it is closed.
// Usage: node page_test.js URL TOKEN_FILE GONIOD_LOG ART GONIOD MOCKLAB_INI
"use strict";
const fs = require("fs");
const os = require("os");
const path = require("path");
const {spawn} = require("child_process");
const puppeteer = require("puppeteer-core");

const [url, tokenFile, logFile, art, goniod, mocklab] = process.argv.slice(2);
const token = fs.readFileSync(tokenFile, "utf8").trim();
let pass = 0, fail = 0;
const ok = () => { pass++; };
const bad = msg => { fail++; console.log("FAIL: " + msg); };
const check = (cond, msg) => (cond ? ok() : bad(msg));
const sleep = ms => new Promise(r => setTimeout(r, ms));

async function api(p, base = url, tok = token) {
  const r = await fetch(base + p, {headers: {Authorization: "Bearer " + tok}});
  return r.json();
}
// Poll fn until it returns a truthy value or seconds pass; the value or null.
async function until(fn, seconds, what) {
  const end = Date.now() + seconds * 1000;
  for (;;) {
    const v = await fn().catch(() => null);
    if (v) return v;
    if (Date.now() > end) { bad("timed out waiting for " + what); return null; }
    await sleep(100);
  }
}
const scanState = async id => (await api("/api/v1/scans/" + id)).state;

async function main() {
  const browser = await puppeteer.launch({executablePath: "/usr/bin/chromium", headless: "new",
    args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"]});
  const page = await browser.newPage();
  await page.setViewport({width: 1280, height: 900});
  const consoleBad = [], posts = [], urls = [];
  // the browser logs every 4xx answer as an error: the one the test asks
  // for (the bad field, 400 from POST /api/v1/scans) is expected, once
  let expected400 = 1;
  page.on("console", m => {
    if (m.type() !== "error" && m.type() !== "warn") return;
    if (expected400 && /status of 400/.test(m.text()) && (m.location().url || "").endsWith("/api/v1/scans")) { expected400--; return; }
    consoleBad.push(m.type() + ": " + m.text() + " (" + (m.location().url || "") + ")");
  });
  page.on("pageerror", e => consoleBad.push("page error: " + e.message));
  page.on("request", q => {
    urls.push(q.url());
    if (q.method() === "POST") posts.push({url: q.url(), auth: q.headers().authorization || ""});
  });
  const answers = [];
  page.on("response", r => { if (r.request().method() === "POST") answers.push(r.url().replace(url, "") + " " + r.status()); });
  let dialogs = 0;
  page.on("dialog", d => { dialogs++; d.accept(); });
  const ready = new Promise(res => page.on("console", m => { if (m.text() === "goniolab page ready") res(); }));
  await page.goto(url + "/");
  await Promise.race([ready, sleep(10000)]);
  const $text = sel => page.$eval(sel, e => e.textContent);
  const $data = (sel, k) => page.$eval(sel, (e, k) => Number(e.dataset[k] || 0), k);

  // without the token: controls disabled, and the page says why
  check(await page.$eval("#start", b => b.disabled), "start enabled without the token");
  check(await page.$eval("#pause", b => b.disabled), "pause enabled without the token");
  check(/disabled.*token/i.test(await $text("#token-why")), "no reason shown for disabled controls");

  // every control has a name a screen reader can say
  const unnamed = await page.evaluate(() => [...document.querySelectorAll("input, select, textarea, button")]
    .filter(e => !(e.labels && e.labels.length) && !e.getAttribute("aria-label") && !(e.tagName === "BUTTON" && e.textContent.trim()))
    .map(e => e.id || e.outerHTML.slice(0, 60)));
  check(unnamed.length === 0, "controls without a label: " + unnamed.join(", "));

  // the token, pasted and submitted with the keyboard
  await page.focus("#token");
  await page.keyboard.type(token);
  await page.keyboard.press("Enter");
  check(await page.evaluate(() => sessionStorage.getItem("goniolab.token")) === token, "token not in sessionStorage");
  check(!(await page.$eval("#start", b => b.disabled)), "start still disabled with the token");
  check(await page.$eval("#token", e => e.value) === "", "the token left in its input");

  // the form's defaults come from the config; a bad field is refused by the API, shown at the field
  const defaults = (await api("/api/v1/defaults")).request;
  const shownIncidences = await until(async () => page.$eval("#f-incidences", e => e.value), 5, "the form's defaults");
  check(shownIncidences === defaults.incidences.join(", ") &&
        Number(await page.$eval("#f-averaging", e => e.value)) === defaults.averaging,
        "the form's defaults are not the config's: " + shownIncidences + " against " + defaults.incidences);
  const fill = async (id, v) => { await page.$eval(id, e => { e.value = ""; }); await page.type(id, v); };
  await fill("#f-sample-name", "browser plate");
  await fill("#f-sample-n", "glass");
  await fill("#f-sample-thickness_mm", "2");
  await fill("#f-incidences", "0, 30, 60");
  await fill("#f-averaging", "30");
  await fill("#f-operator", "browser test");
  await page.click("#start");
  const nErr = await until(async () => (await $text("#e-sample-n")).trim(), 5, "the field error");
  check(nErr && /^sample\.n must be a number/.test(nErr), "no error at the n field: " + nErr);
  check(await page.$eval("#f-sample-n", e => e.getAttribute("aria-invalid")) === "true", "n not marked invalid");
  await fill("#f-sample-n", "1.5");
  await page.click("#start");
  const started = await until(async () => /scan (\d+) started/.exec(await $text("#start-msg")), 5, "the start");
  const id = started ? Number(started[1]) : 0;
  check(id > 0 && (await api("/api/v1/scans/" + id)).sample.name === "browser plate", "the API has no scan from the form");
  check(await $text("#e-sample-n") === "", "the field error stayed after a good start");

  // points arrive; pause and resume
  await until(async () => await $data("#plot-T", "measured") > 0, 20, "points on the page");
  await page.screenshot({path: art + "/page-1280-scanning.png", fullPage: true});
  await until(async () => !(await page.$eval("#pause", b => b.disabled)), 10, "pause enabled");
  await page.click("#pause");
  check(await until(async () => (await scanState(id)) === "paused", 10, "the pause"), "scan not paused by the page");
  await until(async () => /paused/.test(await $text("#scan-state")), 5, "the page to show paused");
  const pausedAt = (await api("/api/v1/scans/" + id)).done;
  await until(async () => !(await page.$eval("#resume", b => b.disabled)), 5, "resume enabled");
  await sleep(1200);
  check((await api("/api/v1/scans/" + id)).done === pausedAt, "points measured while paused");
  await page.click("#resume");
  check(await until(async () => ["measuring", "fitting", "done"].includes(await scanState(id)), 10, "the resume"),
        "scan not resumed by the page");

  // the running fit is drawn while the scan goes on, then the stored fit
  let running = 0;
  await until(async () => {
    running = Math.max(running, await $data("#plot-T", "running"));
    return (await scanState(id)) === "done" && await $data("#plot-T", "fitted") > 0;
  }, 120, "the fit on the page");
  check(running > 0, "the running fit was never drawn");
  check(await $data("#plot-R", "fitted") > 0, "no fitted reflection curves");
  // the fit panel follows the curves (its /fit and /face reads come after them)
  check(await until(async () => /sigma/.test(await $text("#params")), 10, "the fitted sigma"), "no fitted sigma on the page");
  await until(async () => /gauss/.test(await $text("#face-note")), 10, "the face");
  check(await page.$$eval("#plot-D canvas", c => c.length) > 0, "no density plot");
  check(await page.$$eval("#plot-TIS canvas", c => c.length) > 0, "no TIS plot");
  check(/peak [0-9]/.test(await page.$eval("#polar-air", c => c.getAttribute("aria-label"))), "no polar plot");
  check(await page.$$eval("#plot-T .u-host canvas", c => c.length) >= 2, "no residual plot under the curves");

  // values under the pointer, and a zoom that changes the x scale
  await page.$eval("#plot-T .u-over", e => e.scrollIntoView({block: "center"}));
  const box = await (await page.$("#plot-T .u-over")).boundingBox();
  await page.mouse.move(box.x + 5, box.y + 5);
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2, {steps: 5});
  await sleep(200);
  const legend = await page.$$eval("#plot-T .u-legend .u-series", rows => rows.map(r => (r.querySelector(".u-value") || {}).textContent));
  check(/^-?[0-9]/.test(legend[0]) && legend.slice(1).some(t => /^[0-9]/.test(t)),
        "no values under the pointer: " + legend.join(" "));
  const before = await page.evaluate(() => plots.T.main.scales.x.max - plots.T.main.scales.x.min);
  await page.click("#plot-T .tools button[aria-label='zoom in']");
  const after = await page.evaluate(() => plots.T.main.scales.x.max - plots.T.main.scales.x.min);
  check(after < before * 0.7, "zoom in did not narrow the axis: " + before + " -> " + after);
  await page.click("#plot-T .tools button[aria-label='reset the zoom']");
  // a legend entry toggles its curve
  await page.click("#plot-T .u-legend .u-series:nth-child(2)");
  check(!(await page.evaluate(() => plots.T.main.series[1].show)), "the legend did not hide its curve");
  await page.click("#plot-T .u-legend .u-series:nth-child(2)");
  // and with the keyboard: the entry takes the focus, Enter toggles it, and it says so
  await page.focus("#plot-T .u-legend .u-series:nth-child(3)");
  await page.keyboard.press("Enter");
  check(!(await page.evaluate(() => plots.T.main.series[2].show)) &&
        await page.$eval("#plot-T .u-legend .u-series:nth-child(3)", e => e.getAttribute("aria-pressed")) === "false",
        "Enter on a legend entry did not hide its curve");
  await page.keyboard.press(" ");
  check(await page.evaluate(() => plots.T.main.series[2].show), "Space on a legend entry did not show its curve again");

  // a second scan, aborted after the confirmation
  await fill("#f-sample-name", "second plate");
  await page.click("#start");
  const s2 = await until(async () => { const m = /scan (\d+) started/.exec(await $text("#start-msg")); return m && Number(m[1]) !== id ? m : null; }, 5, "the second start");
  const id2 = s2 ? Number(s2[1]) : 0;
  await until(async () => !(await page.$eval("#abort", b => b.disabled)) && (await api("/api/v1/scans/" + id2)).done >= 10,
              20, "abort enabled and the second scan's first points");
  await page.click("#abort");
  check(await until(async () => (await scanState(id2)) === "aborted", 10, "the abort"), "second scan not aborted");
  check(dialogs === 1, "the abort asked " + dialogs + " confirmations");

  // an adaptive scan from the form: its chosen points are marked as such
  await fill("#f-sample-name", "adaptive plate");
  await fill("#f-incidences", "0, 30");
  await fill("#f-averaging", "10");
  await page.select("#f-grid-mode", "adaptive");
  await fill("#f-grid-target_rel_std", "0.00012");
  await fill("#f-grid-max_points", "120");
  await page.click("#start");
  const s3 = await until(async () => { const m = /scan (\d+) started/.exec(await $text("#start-msg")); return m && Number(m[1]) > id2 ? m : null; }, 5, "the adaptive start");
  const id3 = s3 ? Number(s3[1]) : 0;
  check(id3 > 0 && (await api("/api/v1/scans/" + id3)).request.grid.mode === "adaptive", "the adaptive scan is not adaptive");
  await until(async () => (await scanState(id3)) === "done" && await $data("#plot-T", "fitted") > 0, 120, "the adaptive scan's fit");
  const chosen = (await api("/api/v1/scans/" + id3 + "/points")).points.filter(p => p.side === "T" && (p.why === "adaptive" || p.why === "fallback")).length;
  const marked = await $data("#plot-T", "adaptive");
  check(chosen > 0 && marked === chosen, "adaptive points: " + chosen + " chosen (T), " + marked + " marked");
  await page.screenshot({path: art + "/page-1280-adaptive.png", fullPage: true});
  await page.select("#f-grid-mode", "fixed");

  // the history lists both; open the first, refit it with another model
  await until(async () => /aborted/.test(await $text("#history tbody")), 10, "the history");
  const rows = await page.$$eval("#history tbody tr", r => r.map(t => t.cells[0].textContent + " " + t.cells[1].textContent));
  check(rows.length === 3 && rows[0].startsWith(id3 + " done") && rows[1].startsWith(id2 + " aborted") &&
        rows[2].startsWith(id + " done"), "history (newest first): " + rows.join("; "));
  await page.click(`#history button[aria-label='open scan ${id}']`);
  await until(async () => page.url().endsWith("?scan=" + id) && await page.evaluate(() => page.curves && page.curves.scan) === id &&
              await $data("#plot-T", "measured") === (await api("/api/v1/scans/" + id + "/points")).points.filter(p => p.side === "T").length,
              10, "the first scan opened");
  await page.select("#refit-model", "cauchy");
  await page.select("#refit-hybrid", "off");
  await page.click("#refit");
  check(await until(async () => { const f = await api("/api/v1/scans/" + id + "/fit"); return f.model === "cauchy" && f.status !== "failed"; }, 60, "the refit"),
        "the refit did not reach goniod");
  check(await until(async () => /gamma/.test(await $text("#params")), 10, "the refit on the page"), "the refit's gamma not shown");
  await page.click(`#history button[aria-label='overlay scan ${id2}']`);
  const overlaid = async () => /curves of scan \d+ overlaid/.test(await $text("#plot-T h3") + await $text("#plot-R h3"));
  check(await until(overlaid, 5, "the overlay"), "no overlay drawn: " + await $text("#plot-R h3"));
  await page.screenshot({path: art + "/page-1280.png", fullPage: true});

  // a phone: nothing wider than the screen
  await page.setViewport({width: 390, height: 844, isMobile: true});
  await sleep(600);
  const wide = await page.evaluate(() => document.documentElement.scrollWidth);
  check(wide <= 392, "the page is " + wide + " px wide at 390");
  await page.screenshot({path: art + "/page-390.png", fullPage: true});

  // goniod saw each action, with the token in a header and in no URL
  const want = [["/api/v1/scans", 400], ["/api/v1/scans", 202], [`/api/v1/scans/${id}/pause`, 202],
                [`/api/v1/scans/${id}/resume`, 202], ["/api/v1/scans", 202], [`/api/v1/scans/${id2}/abort`, 202],
                ["/api/v1/scans", 202], [`/api/v1/scans/${id}/fit`, 202]];
  check(JSON.stringify(answers) === JSON.stringify(want.map(w => w.join(" "))), "control requests: " + answers.join(", "));
  check(posts.every(p => p.auth === "Bearer " + token), "a control request without the Bearer token");
  check(!urls.some(u => u.includes(token)), "the token in a URL");
  const foreign = urls.filter(u => !u.startsWith(url + "/") && !u.startsWith("data:") && !u.startsWith("blob:"));
  check(foreign.length === 0, "the page loaded from elsewhere: " + foreign.join(", "));
  const log = fs.readFileSync(logFile, "utf8");
  check(new RegExp(`scan ${id} paused: paused on request`).test(log), "goniod's log has no pause");
  check(new RegExp(`scan ${id} resumed`).test(log), "goniod's log has no resume");
  check(consoleBad.length === 0, "console: " + consoleBad.join(" | "));
  await interlockPause(browser);
  await browser.close();
}

// A scan paused by the interlock, as the page shows it.
async function interlockPause(browser) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), "goniolab-interlock-"));
  const ini = path.join(dir, "lab.ini");
  fs.writeFileSync(ini, fs.readFileSync(mocklab, "utf8") + "script = 8:open,18:closed\n"); // [io] is the last section
  const d = spawn(goniod, ["-c", ini, "--state-dir", dir, "--http-port", "0", "--port-file", path.join(dir, "port")],
                  {stdio: ["ignore", "ignore", fs.openSync(path.join(dir, "goniod.log"), "w")]});
  try {
    const port = await until(async () => fs.readFileSync(path.join(dir, "port"), "utf8").trim(), 10, "the second goniod");
    if (!port) return;
    const base = "http://127.0.0.1:" + port, tok = fs.readFileSync(path.join(dir, "token"), "utf8").trim();
    const req = {sample: {name: "door plate", n: 1.5, thickness_mm: 2, rough: "back"}, incidences: [0, 30, 60], averaging: 30};
    const r = await fetch(base + "/api/v1/scans", {method: "POST", headers: {Authorization: "Bearer " + tok}, body: JSON.stringify(req)});
    check(r.status === 202, "the interlock scan did not start: " + r.status);
    const page = await browser.newPage();
    await page.setViewport({width: 1280, height: 900});
    const errors = [];
    page.on("console", m => { if (m.type() === "error" || m.type() === "warn") errors.push(m.text()); });
    page.on("pageerror", e => errors.push(e.message));
    await page.goto(base + "/");
    await page.type("#token", tok);
    await page.keyboard.press("Enter");
    const $text = sel => page.$eval(sel, e => e.textContent);
    const note = await until(async () => { const t = await $text("#interlock-note"); return /paused by the interlock/.test(t) ? t : null; },
                             30, "the page to show the interlock pause");
    check(note && /interlock opened/.test(note), "the interlock pause not said: " + note);
    const st = await api("/api/v1/status", base, tok);
    check(st.scan.state === "paused" && !st.interlock_closed, "the API: " + JSON.stringify(st.scan) + " closed " + st.interlock_closed);
    check(await $text("#interlock") === "open", "the interlock not shown open");
    check(await page.$eval("#resume", b => b.disabled && b.title === "the interlock is open"), "Resume offered with the door open");
    await page.screenshot({path: art + "/page-1280-interlock.png"});
    await until(async () => (await $text("#interlock")) === "closed" && !(await page.$eval("#resume", b => b.disabled)), 30,
                "the interlock to close");
    await page.click("#resume");
    check(await until(async () => ["measuring", "fitting", "done"].includes((await api("/api/v1/status", base, tok)).scan.state), 10, "the resume"),
          "not resumed after the interlock closed");
    check(errors.length === 0, "console (interlock): " + errors.join(" | "));
    await page.close();
  } finally {
    d.kill("SIGTERM");
    await new Promise(res => { d.on("exit", res); setTimeout(res, 10000); });
    fs.rmSync(dir, {recursive: true, force: true});
  }
}

main().catch(e => bad("the test stopped: " + (e.stack || e))).finally(() => {
  console.log("browser: " + pass + " passed, " + fail + " failed");
  process.exit(fail ? 1 : 0);
});
