// Builds the browser client into the Python package (src/retarget/net/web_page/), which the
// wheel carries: app.js (three.js and the sources, bundled and minified by esbuild, licences
// kept at its end), index.html, app.css. Run by `make` (npm run build).
import { copyFile, mkdir, writeFile } from "node:fs/promises";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

import { build } from "esbuild";

const here = dirname(fileURLToPath(import.meta.url));
const out = join(here, "..", "src", "retarget", "net", "web_page");

await mkdir(out, { recursive: true });
await build({
  entryPoints: [join(here, "src", "main.js")],
  bundle: true,
  format: "esm",
  minify: true,
  target: ["es2022"],
  legalComments: "eof",
  loader: { ".csv": "text" },
  outfile: join(out, "app.js"),
  logLevel: "warning",
});
await copyFile(join(here, "src", "index.html"), join(out, "index.html"));
await copyFile(join(here, "src", "app.css"), join(out, "app.css"));
await writeFile(join(out, ".gitignore"), "# built by web/build.mjs (make)\n*\n");
console.log(`built the browser client into ${out}`);
