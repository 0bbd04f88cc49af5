/**
 * Checks an avatar document (`/avatar.json`, written by `retarget/web_avatar.py`) before the page
 * builds anything from it, so a document that does not fit this page or the stream gives one
 * clear status line instead of an exception deep in the renderer.
 * @module avatar
 */

export const AVATAR_FORMAT = "retarget-avatar";
export const AVATAR_VERSION = 1;

/** The avatar document cannot be used: the message says what and where. */
export class AvatarError extends Error {
  /** @param {string} message what was wrong, expected and found. */
  constructor(message) {
    super(message);
    this.name = "AvatarError";
  }
}

const isFiniteArray = (value, length) =>
  Array.isArray(value) && (length === undefined || value.length === length) && value.every(Number.isFinite);
const isIndex = (value, size) => Number.isInteger(value) && value >= 0 && value < size;

function check(condition, message) {
  if (!condition) throw new AvatarError(message);
}

/**
 * Validate an avatar document for a decoder with the given tables.
 * @param {unknown} doc the parsed JSON.
 * @param {{packetFormat: number, numBaps: number, numFaps: number}} codec what this page decodes.
 * @returns {object} the same document, now known to be usable.
 * @throws {AvatarError} the document is not one, is another version, does not fit the codec, or
 *   has an entry out of range.
 */
export function validateAvatar(doc, codec) {
  check(doc !== null && typeof doc === "object" && !Array.isArray(doc), "avatar.json is not a JSON object");
  check(doc.format === AVATAR_FORMAT, `avatar.json has format ${JSON.stringify(doc.format)}, expected "${AVATAR_FORMAT}"`);
  check(
    doc.version === AVATAR_VERSION,
    `avatar.json is version ${JSON.stringify(doc.version)}; this page reads version ${AVATAR_VERSION} (reload the page after updating retarget)`,
  );
  const fba = doc.fba ?? {};
  check(
    fba.packet_format === codec.packetFormat && fba.num_baps === codec.numBaps && fba.num_faps === codec.numFaps,
    `avatar.json is for FBA packet format ${fba.packet_format} with ${fba.num_baps} BAPs and ${fba.num_faps} FAPs; ` +
      `this page decodes format ${codec.packetFormat} with ${codec.numBaps} BAPs and ${codec.numFaps} FAPs`,
  );
  const nq = doc.nq;
  check(Number.isInteger(nq) && nq >= 0, `avatar.json: nq ${JSON.stringify(nq)} is not a count`);
  check(isFiniteArray(doc.qpos0, nq) && isFiniteArray(doc.rest_qpos, nq), `avatar.json: qpos0 and rest_qpos need ${nq} numbers`);
  for (const key of ["bodies", "joints", "geoms", "cameras", "lights"]) {
    check(Array.isArray(doc[key]), `avatar.json: ${key} is not a list`);
  }
  const { bodies, joints } = doc;
  check(bodies.length >= 1, "avatar.json has no bodies (body 0 is the world)");
  bodies.forEach((body, b) => {
    const where = `avatar.json: body ${b} (${body?.name})`;
    check(b === 0 || (Number.isInteger(body.parent) && body.parent >= 0 && body.parent < b), `${where}: parent ${body?.parent} is not an earlier body`);
    check(isFiniteArray(body.pos, 3) && isFiniteArray(body.quat, 4), `${where}: pos needs 3 numbers and quat 4`);
    check(Array.isArray(body.joints) && body.joints.every((j) => isIndex(j, joints.length)), `${where}: joints are not joint indices`);
  });
  joints.forEach((joint, j) => {
    const where = `avatar.json: joint ${j} (${joint?.name})`;
    check(joint.type === "hinge" || joint.type === "slide", `${where}: type ${JSON.stringify(joint.type)}, this page moves hinge and slide joints`);
    check(isIndex(joint.qpos, nq) && isIndex(joint.body, bodies.length), `${where}: qpos or body index out of range`);
    check(isFiniteArray(joint.pos, 3) && isFiniteArray(joint.axis, 3) && isFiniteArray(joint.range, 2), `${where}: pos, axis need 3 numbers, range 2`);
  });
  doc.geoms.forEach((geom, g) => {
    const where = `avatar.json: geom ${g} (${geom?.name})`;
    check(isIndex(geom.body, bodies.length), `${where}: body index out of range`);
    check(typeof geom.type === "string", `${where}: no type`);
    check(isFiniteArray(geom.size, 3) && isFiniteArray(geom.pos, 3) && isFiniteArray(geom.quat, 4) && isFiniteArray(geom.rgba, 4), `${where}: size, pos (3), quat, rgba (4) must be numbers`);
  });
  check(doc.cameras.length >= 1, "avatar.json has no camera");
  doc.cameras.forEach((camera, c) => {
    const where = `avatar.json: camera ${c} (${camera?.name})`;
    check(isIndex(camera.body, bodies.length) && isFiniteArray(camera.pos, 3) && isFiniteArray(camera.quat, 4), `${where}: body, pos or quat invalid`);
    check(Number.isFinite(camera.fovy_deg) && camera.fovy_deg > 0 && camera.fovy_deg < 180, `${where}: fovy_deg ${camera.fovy_deg} is not an angle in (0, 180)`);
  });
  const map = doc.map ?? {};
  check(Number.isFinite(map.bap_unit_rad), "avatar.json: map.bap_unit_rad is not a number");
  for (const key of ["bap", "fap", "head", "neck_baps"]) check(Array.isArray(map[key]), `avatar.json: map.${key} is not a list`);
  const isBap = (id) => Number.isInteger(id) && id >= 1 && id <= codec.numBaps;
  const isFap = (id) => Number.isInteger(id) && id >= 1 && id <= codec.numFaps;
  map.bap.forEach((entry, i) => {
    check(isIndex(entry.qpos, nq) && Array.isArray(entry.ids) && entry.ids.length > 0 && entry.ids.every(isBap), `avatar.json: map.bap[${i}] (${entry?.joint}): qpos or BAP ids (1-${codec.numBaps}) out of range`);
  });
  map.fap.forEach((entry, i) => {
    check(isIndex(entry.qpos, nq) && Array.isArray(entry.ids) && entry.ids.length > 0 && entry.ids.every(isFap) && Number.isFinite(entry.scale), `avatar.json: map.fap[${i}] (${entry?.joint}): qpos, FAP ids (1-${codec.numFaps}) or scale invalid`);
  });
  map.head.forEach((entry, i) => {
    check(isIndex(entry.qpos, nq) && isFap(entry.fap), `avatar.json: map.head[${i}] (${entry?.joint}): qpos or FAP id out of range`);
  });
  check(map.neck_baps.every(isBap), "avatar.json: map.neck_baps holds an id that is not a BAP");
  return doc;
}
