/**
 * The entry point of the page `retarget send --ws` and `retarget serve` serve at `/`: it builds
 * the app from the page's elements and exposes `window.retarget` and `window.fbaStream`.
 * @module main
 */

import bapsCsv from "../../src/retarget/fba/data/baps.csv";
import fapsCsv from "../../src/retarget/fba/data/faps.csv";
import { RetargetApp, pageApi } from "./app.js";
import { parseFbaTables } from "./tables.js";

const streamPath = document.querySelector('meta[name="retarget-stream"]')?.content || "/fba";
const scheme = location.protocol === "https:" ? "wss" : "ws";
const app = new RetargetApp({
  tables: parseFbaTables(bapsCsv, fapsCsv),
  canvas: document.getElementById("view"),
  status: document.getElementById("status"),
  stats: document.getElementById("stats"),
  overlay: document.getElementById("overlay"),
  streamUrl: `${scheme}://${location.host}${streamPath}`,
  avatarUrl: "/avatar.json",
  params: new URLSearchParams(location.search),
});
window.retarget = pageApi(app);
window.fbaStream = app.fbaStream; // the packet counters of the earlier test page
app.start();
