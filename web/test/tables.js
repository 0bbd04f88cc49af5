// The BAP/FAP tables for Node tests, read from the Python package's CSV files (as the page bundles them).
import { readFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

import { parseFbaTables } from "../src/tables.js";

const data = join(dirname(fileURLToPath(import.meta.url)), "..", "..", "src", "retarget", "fba", "data");

/** @returns {object} the parsed tables. */
export function loadTables() {
  return parseFbaTables(readFileSync(join(data, "baps.csv"), "utf8"), readFileSync(join(data, "faps.csv"), "utf8"));
}
