/**
 * CRC-32 as zlib computes it (polynomial 0xEDB88320), for the FBA packets' checks.
 * @module crc32
 */

const TABLE = (() => {
  const table = new Uint32Array(256);
  for (let n = 0; n < 256; n += 1) {
    let c = n;
    for (let k = 0; k < 8; k += 1) {
      c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    }
    table[n] = c >>> 0;
  }
  return table;
})();

/**
 * The CRC-32 of `bytes`, continuing from `start` (as Python's `zlib.crc32(bytes, start)`).
 * @param {Uint8Array} bytes the data.
 * @param {number} [start=0] the CRC of what came before [u32].
 * @returns {number} the CRC [u32].
 */
export function crc32(bytes, start = 0) {
  let crc = ~start >>> 0;
  for (let i = 0; i < bytes.length; i += 1) {
    crc = TABLE[(crc ^ bytes[i]) & 0xff] ^ (crc >>> 8);
  }
  return ~crc >>> 0;
}
