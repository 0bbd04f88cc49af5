/**
 * The MPEG-4 BAP and FAP tables the codec needs (ids, names, quantiser steps), parsed from the
 * package's `retarget/fba/data/baps.csv` and `faps.csv`: one source of truth for both languages.
 * The page bundles the two files as text; Node tests read them from disk.
 * @module tables
 */

/** Split one CSV text into rows of fields (RFC 4180 quoting). */
function parseCsv(text) {
  const rows = [];
  let row = [];
  let field = "";
  let quoted = false;
  for (let i = 0; i < text.length; i += 1) {
    const c = text[i];
    if (quoted) {
      if (c === '"' && text[i + 1] === '"') {
        field += '"';
        i += 1;
      } else if (c === '"') {
        quoted = false;
      } else {
        field += c;
      }
    } else if (c === '"') {
      quoted = true;
    } else if (c === ",") {
      row.push(field);
      field = "";
    } else if (c === "\n" || c === "\r") {
      if (c === "\r" && text[i + 1] === "\n") i += 1;
      row.push(field);
      if (row.length > 1 || row[0] !== "") rows.push(row);
      row = [];
      field = "";
    } else {
      field += c;
    }
  }
  if (field !== "" || row.length) {
    row.push(field);
    rows.push(row);
  }
  return rows;
}

/**
 * One table's parameters in id order.
 * @param {string} text the CSV (a header row with at least `id`, `name`, `quant_step`).
 * @param {string} what "BAP" or "FAP", for error messages.
 * @returns {{name: string, quantStep: number}[]} entry i is the parameter with id i + 1.
 */
function parseTable(text, what) {
  const [header, ...rows] = parseCsv(text);
  const column = (name) => {
    const index = header.indexOf(name);
    if (index < 0) throw new Error(`${what} table lacks the column ${name}; columns: ${header}`);
    return index;
  };
  const [id, name, step] = [column("id"), column("name"), column("quant_step")];
  return rows.map((row, i) => {
    if (Number(row[id]) !== i + 1) throw new Error(`${what} table row ${i + 2}: id ${row[id]}, expected ${i + 1}`);
    const quantStep = Number(row[step]);
    if (!Number.isInteger(quantStep) || quantStep < 1) {
      throw new Error(`${what} ${row[name]}: quant_step ${row[step]} is not a positive integer`);
    }
    return { name: row[name], quantStep };
  });
}

/**
 * The codec's tables.
 * @param {string} bapsCsv the text of baps.csv.
 * @param {string} fapsCsv the text of faps.csv.
 * @returns {{baps: {name: string, quantStep: number}[], faps: {name: string, quantStep: number}[]}}
 *   the tables, entry i being id i + 1.
 */
export function parseFbaTables(bapsCsv, fapsCsv) {
  return { baps: parseTable(bapsCsv, "BAP"), faps: parseTable(fapsCsv, "FAP") };
}
