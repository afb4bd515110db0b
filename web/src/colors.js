// Class colours. LabelColor() of the C++ exports (src/graph/export/
// map_export.cc) hashes a label into 12 colours, so that in a map of 15
// classes several share one (tree and bus, car and bench): unreadable in a
// legend. The viewer gives the map's classes, sorted by name, distinct
// colours from a 20-colour palette instead (stable for a given set of
// classes), and falls back to the exports' hash colour past 20 classes.

const PALETTE = [
  // Strong colours first, then their light variants.
  [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
  [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
  [174, 199, 232], [255, 187, 120], [152, 223, 138], [255, 152, 150], [197, 176, 213],
  [196, 156, 148], [247, 182, 210], [219, 219, 141], [158, 218, 229], [107, 110, 207],
];

const EXPORT_PALETTE = [
  [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75],
  [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207], [255, 187, 120],
  [152, 223, 138],
];

// LabelColor() of the C++ exports: FNV-1a of the UTF-8 bytes into 12 colours.
export function exportLabelColor(label) {
  let hash = 2166136261 >>> 0;
  for (const byte of new TextEncoder().encode(label)) {
    hash ^= byte;
    hash = Math.imul(hash, 16777619) >>> 0;
  }
  return EXPORT_PALETTE[hash % EXPORT_PALETTE.length];
}

export class ClassColors {
  constructor(labels = []) {
    this.colors = new Map();
    const sorted = [...new Set(labels)].sort();
    if (sorted.length <= PALETTE.length) {
      sorted.forEach((label, i) => this.colors.set(label, PALETTE[i]));
    }
  }

  // [r, g, b] bytes (sRGB) of a class.
  of(label) {
    return this.colors.get(label) || exportLabelColor(label);
  }
}

export function cssColor([r, g, b]) {
  return `rgb(${r}, ${g}, ${b})`;
}

// sRGB byte -> linear float, for vertex colours (three.js treats buffer
// colours as linear and converts to sRGB on output).
export const SRGB_TO_LINEAR = (() => {
  const table = new Float32Array(256);
  for (let i = 0; i < 256; ++i) {
    const c = i / 255;
    table[i] = c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4);
  }
  return table;
})();
